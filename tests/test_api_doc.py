"""The notebook API as ``docs/api.md`` documents it, and what the page does not show.

The page runs as written: its ``python`` blocks in order in one namespace, from the repository
root, each ``text`` block right after one being what it prints. The other tests hold the
profile and overrides arguments to the command line's validation, the frames to the model's
outputs (nothing scored again, missing data never 0 or HIGH), ``to_json`` to ``--json``, and
`Level` and `Mode` to printing their names.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import inspect
import io
import json
import math
import re
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import safety_audit
from safety_audit import ConfigError, Level, Mode
from safety_audit.cli import main
from safety_audit.pipeline import AuditResult, resolve_profile
from safety_audit.profile import load_profile

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "api.md"
SAMPLES = ROOT / "sample_logs"
THRUSTER = SAMPLES / "zarco_thruster_fault.mcap"
HUSKY_BAG = ROOT.parent / "shared" / "realdata" / "ros1" / "robot_localization" / "test1.bag"

_BLOCK = re.compile(r"^```(\w*)\n(.*?)^```\n", re.MULTILINE | re.DOTALL)


def _blocks(text: str) -> Iterator[tuple[str, str | None]]:
    """Each python block of a page, with the text block right after it (its output), if any."""
    found = [(m.group(1), m.group(2), m.start(), m.end()) for m in _BLOCK.finditer(text)]
    for i, (lang, body, _, end) in enumerate(found):
        if lang != "python":
            continue
        after = found[i + 1] if i + 1 < len(found) else None
        shown = None
        if after is not None and after[0] == "text" and not text[end : after[2]].strip():
            shown = after[1]
        yield body, shown


def test_the_block_reader_pairs_code_with_its_output() -> None:
    page = "```python\na\n```\n\n```text\n1\n```\n\nx\n\n```python\nb\n```\nno\n```text\n2\n```\n"
    assert list(_blocks(page)) == [("a\n", "1\n"), ("b\n", None)]


def test_the_api_page_runs_as_written(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    blocks = list(_blocks(PAGE.read_text(encoding="utf-8")))
    assert len(blocks) >= 8
    namespace: dict[str, object] = {"__name__": "api_doc"}
    for number, (code, shown) in enumerate(blocks, start=1):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, f"docs/api.md block {number}", "exec"), namespace)
        if shown is not None:
            assert out.getvalue() == shown, f"block {number} of docs/api.md prints otherwise"


def test_the_readme_example_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    blocks = list(_blocks((ROOT / "README.md").read_text(encoding="utf-8")))
    assert len(blocks) == 1
    namespace: dict[str, object] = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(blocks[0][0], "README.md", "exec"), namespace)
    assert out.getvalue() == "FATAL\n"  # as its comment says
    assert isinstance(namespace["frames"], safety_audit.Frames)


def test_the_page_is_in_the_guide() -> None:
    assert "(api.md)" in (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    assert "(docs/api.md)" in (ROOT / "README.md").read_text(encoding="utf-8")


# --- the profile and its overrides ---------------------------------------------------------------


@pytest.fixture(scope="module")
def thruster() -> AuditResult:
    return safety_audit.audit(THRUSTER, "zarco", progress=False)


def test_a_profile_is_a_name_a_file_a_profile_or_none(tmp_path: Path) -> None:
    shipped = load_profile("husky")
    file = tmp_path / "robot.yaml"
    file.write_text((ROOT / "safety_audit" / "profiles" / "husky.yaml").read_text())
    assert resolve_profile("husky") == shipped
    assert resolve_profile(shipped) is shipped
    assert resolve_profile(None) == load_profile()
    assert resolve_profile(file).sha256 == resolve_profile(str(file)).sha256 == shipped.sha256


@pytest.mark.parametrize(
    ("profile", "overrides", "message"),
    [
        ("nosuch", None, "shipped profiles: husky, zarco"),
        (Path("nosuch.yaml"), None, "nosuch.yaml"),
        (3, None, "profile: a shipped name, a YAML file or a Profile, got int"),
        ("zarco", {"supervisor.nosuch": 1}, "unknown key supervisor.nosuch"),
        ("zarco", {"nosuch.xcrit": 1}, "the profile has no key nosuch"),
        ("zarco", {"supervisor.xcrit": math.nan}, "must be a finite number"),
        ("zarco", {"supervisor.xcrit": "high"}, "supervisor.xcrit"),
        ("zarco", {1: 2}, "keys are key paths"),
        ("zarco", {"": 2}, "keys are key paths"),
        ("zarco", ["supervisor.xcrit=30"], "a mapping of key paths to values or a file"),
        ("zarco", "nosuch_overrides.yaml", "nosuch_overrides.yaml"),
    ],
)
def test_a_bad_profile_or_override_is_a_config_error(
    profile: object, overrides: object, message: str
) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        resolve_profile(profile, overrides)  # type: ignore[arg-type]


def test_overrides_need_the_profiles_yaml() -> None:
    with pytest.raises(ConfigError, match="overrides need the profile's YAML"):
        resolve_profile(load_profile(), {"supervisor.xcrit": 30})
    assert resolve_profile(load_profile(), {}) == load_profile()  # nothing to set: as given


def test_overrides_are_the_ones_set_and_overrides_give(tmp_path: Path) -> None:
    """A mapping is what ``--set`` gives, a file what ``--overrides`` reads: the same profile."""
    file = tmp_path / "recommended.yaml"
    file.write_text("supervisor.xcrit: 30\ngoto.p1_s: 8\n")
    by_file = resolve_profile("zarco", file)
    by_name = resolve_profile("zarco", str(file))
    by_mapping = resolve_profile("zarco", {"supervisor.xcrit": 30, "goto.p1_s": 8})
    by_cli = load_profile("zarco", overrides={"supervisor.xcrit": 30, "skills.goto.params.p1_s": 8})
    assert by_file.sha256 == by_name.sha256 == by_mapping.sha256
    assert by_mapping.supervisor.xcrit == by_cli.supervisor.xcrit == 30
    assert by_mapping.skills["goto"].params["p1_s"] == 8
    file.write_text("supervisor.xcrit: .nan\n")
    with pytest.raises(ConfigError, match="must be a finite number"):
        resolve_profile("zarco", file)


def test_the_audit_takes_a_profile_name_and_overrides(thruster: AuditResult) -> None:
    overridden = safety_audit.audit(
        THRUSTER, "zarco", overrides={"supervisor.zcrit": 97, "supervisor.zzcrit": 97}
    )
    assert thruster.verdict.aborted
    assert not overridden.verdict.aborted
    assert overridden.profile.supervisor.zcrit == 97
    assert overridden.detection == thruster.detection  # only the supervisor changed


@pytest.mark.skipif(not HUSKY_BAG.is_file(), reason="needs ../shared/realdata")
def test_the_husky_profile_by_name_on_its_recording() -> None:
    by_name = safety_audit.audit(HUSKY_BAG, "husky", progress=False)
    by_profile = safety_audit.audit(HUSKY_BAG, load_profile("husky"), progress=False)
    assert by_name.profile.name == "husky"
    assert by_name.verdict == by_profile.verdict
    assert by_name.verdict.worst_level is not None  # it was assessed
    frames = by_name.frames()
    assert set(frames.skills.columns) == {"t_ns", *by_name.profile.skills}
    assert set(frames.signals) == set(by_name.signals.frames)


# --- the frames ----------------------------------------------------------------------------------


def _timed(frame: pd.DataFrame, start_ns: int) -> None:
    """Index ``t_s`` in seconds since the start, ``t_ns`` the same instant, first."""
    assert frame.index.name == "t_s"
    assert frame.columns[0] == "t_ns"
    assert frame["t_ns"].dtype == np.int64
    expected = (frame["t_ns"].to_numpy() - start_ns) / 1e9
    np.testing.assert_array_equal(frame.index.to_numpy(dtype=np.float64), expected)


def test_every_frame_has_the_time_axis(thruster: AuditResult) -> None:
    frames = thruster.frames()
    start = thruster.recording.start_ns
    tables = [getattr(frames, f.name) for f in dataclasses.fields(frames) if f.name != "signals"]
    for frame in [*tables, *frames.signals.values()]:
        _timed(frame, start)
    for name, frame in frames.signals.items():
        source = thruster.signals.frames[name]
        np.testing.assert_array_equal(frame["t_ns"].to_numpy(), source.t_ns)
        assert list(frame.columns[1:]) == list(source.columns)
        pd.testing.assert_frame_equal(
            frame.drop(columns="t_ns").reset_index(drop=True),
            source.to_pandas().reset_index(drop=True),
        )


def test_the_score_frames_are_the_timelines(thruster: AuditResult) -> None:
    frames, scores = thruster.frames(), thruster.scores
    np.testing.assert_array_equal(frames.skills["t_ns"].to_numpy(), scores.t_ns)
    for name, table in (
        ("primitives", scores.primitives),
        ("skills", scores.skills),
        ("tasks", scores.tasks),
    ):
        frame = getattr(frames, name)
        assert list(frame.columns[1:]) == [str(c) for c in table.columns]
        np.testing.assert_array_equal(
            frame.drop(columns="t_ns").to_numpy(), table.to_pandas().to_numpy()
        )
    names = {-1: "UNKNOWN", **{level.value: level.name for level in Level}}
    for skill in scores.skills.columns:
        codes = scores.level_codes[skill].tolist()
        assert frames.levels[skill].tolist() == [names[c] for c in codes]


def test_the_fault_unknown_and_mode_frames_are_the_records() -> None:
    result = safety_audit.audit(SAMPLES / "zarco_nominal_no_imu.mcap", progress=False)
    thruster = safety_audit.audit(THRUSTER, progress=False)
    for audited in (result, thruster):
        frames = audited.frames()
        faults = audited.detection.faults
        assert frames.faults["id"].tolist() == [f.id for f in faults]
        assert frames.faults["t_ns"].tolist() == [f.raised_ns for f in faults]
        assert frames.faults["persistence"].tolist() == [f.persistence.name for f in faults]
        assert frames.faults["source"].tolist() == [f.source.value for f in faults]
        cleared = [None if pd.isna(v) else int(v) for v in frames.faults["cleared_ns"]]
        assert cleared == [f.cleared_ns for f in faults]
        peaks = audited.scores.fault_peaks
        assert frames.faults["level"].tolist() == [
            "UNKNOWN" if p is None else p.level.name for p in peaks
        ]
        spans = sorted((u.start_ns, u.end_ns, u.reason) for u in audited.detection.unknown)
        rows = frames.unknown
        assert list(zip(rows["t_ns"], rows["end_ns"], rows["reason"], strict=True)) == spans
        for task in audited.replay.tasks:
            mine = frames.modes[frames.modes["task"] == task.task]
            intervals = task.modes(audited.recording.start_ns, audited.recording.end_ns)
            assert list(zip(mine["t_ns"], mine["end_ns"], mine["mode"], strict=True)) == [
                (a, b, m.name) for a, b, m in intervals
            ]
    assert len(result.frames().unknown) == len(result.detection.unknown) > 0
    assert len(thruster.frames().faults) == len(thruster.detection.faults) > 0


def test_missing_data_is_never_zero_or_high(thruster: AuditResult) -> None:
    """A skill that did not run, a task none of whose skills was assessed: NaN, never 0."""
    scores = dataclasses.replace(thruster.scores, ran=frozenset(), assessed=frozenset())
    verdict = dataclasses.replace(thruster.verdict, nothing_assessed=True)
    frames = dataclasses.replace(thruster, scores=scores, verdict=verdict).frames()
    assert frames.skills["goto"].isna().all()
    assert frames.primitives.drop(columns="t_ns").isna().all().all()
    assert set(frames.levels["goto"]) == {"NOT_RUN"}
    assert frames.tasks["inspection"].isna().all()
    assert not frames.modes["assessed"].any()
    assert thruster.frames().modes["assessed"].all()  # the same, assessed


def test_an_audit_without_faults_has_empty_frames_of_the_right_shape() -> None:
    result = safety_audit.audit(SAMPLES / "zarco_nominal.mcap", progress=False)
    frames = result.frames()
    assert frames.faults.empty
    assert frames.unknown.empty
    assert "cleared_ns" in frames.faults.columns
    assert "reason" in frames.unknown.columns
    _timed(frames.faults, result.recording.start_ns)


def _model_functions() -> list[tuple[Any, str, Callable[..., Any]]]:
    """Every function of the model and the supervisor's replay, where it is defined."""
    modules = [importlib.import_module(f"safety_audit.model{s}") for s in ("", ".score")]
    modules += [
        importlib.import_module(f"safety_audit.{n}")
        for n in ("model.timeline", "model.occurrence", "model.cause", "supervisor.replay")
    ]
    found: list[tuple[Any, str, Callable[..., Any]]] = []
    for module in modules:
        for name, value in vars(module).items():
            if inspect.isfunction(value) and value.__module__.startswith(
                ("safety_audit.model", "safety_audit.supervisor")
            ):
                found.append((module, name, value))
    return found


def test_the_frames_score_nothing_again(
    thruster: AuditResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    expected = thruster.frames()
    calls: list[str] = []
    for module, name, _ in _model_functions():

        def refuse(*_args: object, _name: str = name, **_kwargs: object) -> None:
            calls.append(_name)
            raise AssertionError(_name)

        monkeypatch.setattr(module, name, refuse)
    again = thruster.frames()
    assert calls == []
    pd.testing.assert_frame_equal(again.faults, expected.faults)
    pd.testing.assert_frame_equal(again.levels, expected.levels)


# --- the JSON ------------------------------------------------------------------------------------


def test_to_json_is_what_the_cli_writes(
    thruster: AuditResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1780000000")  # a report's run time, if it has one
    out = tmp_path / "result.json"
    assert main(["audit", str(THRUSTER), "--json", str(out), "-q"]) == 0
    result = safety_audit.audit(THRUSTER, progress=False)
    text = out.read_text(encoding="utf-8")
    assert result.to_json() == text
    assert json.loads(text)["recording"]["path"] == str(THRUSTER)


def test_to_json_and_frames_load_no_plotting_or_templating() -> None:
    code = (
        "import sys, safety_audit\n"
        f"result = safety_audit.audit({str(THRUSTER)!r}, 'zarco', progress=False)\n"
        "result.to_json(); result.frames()\n"
        "print(','.join(m for m in ('matplotlib', 'jinja2') if m in sys.modules))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == ""


# --- Level and Mode ------------------------------------------------------------------------------


@pytest.mark.parametrize("level", list(Level))
def test_a_level_prints_its_name_and_keeps_its_code(level: Level) -> None:
    assert str(level) == f"{level}" == level.name
    assert f"{level:>9}" == f"{level.name:>9}"
    assert f"{level:d}" == str(level.value) == str(int(level))
    assert f"{level:.1f}" == f"{level.value:.1f}"
    assert repr(level) == f"<Level.{level.name}: {level.value}>"
    assert json.dumps({"level": level}) == f'{{"level": {level.value}}}'
    assert level == level.value
    assert [lv for lv in Level if lv > level] == list(Level)[level.value + 1 :]
    assert Level(level.value) is level


@pytest.mark.parametrize("mode", list(Mode))
def test_a_mode_prints_its_name(mode: Mode) -> None:
    assert str(mode) == f"{mode}" == mode.name == mode.value
    assert Mode(mode.value) is mode


def test_a_verdict_prints_names(thruster: AuditResult, capsys: pytest.CaptureFixture[str]) -> None:
    print(thruster.verdict.worst_level, thruster.verdict.final_mode)
    assert capsys.readouterr().out == "FATAL ABORT\n"
