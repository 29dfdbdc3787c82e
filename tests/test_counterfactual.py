"""Counterfactual replay: changed profile values against the baseline, and the detection cache.

The expected Fault Mode entries come from the simulator's ground truth and the paper's scores
(MODEL.md SC-07: an intermittent thruster fault scores Rotation 16, Line 36, AccelerationControl
60), with the supervisor's guard S > Xcrit (MODEL.md 4.8), never from the replay itself.
"""

from __future__ import annotations

import contextlib
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

import safety_audit.counterfactual as cf
from safety_audit.cli import EXIT_OK, EXIT_UNASSESSABLE, EXIT_USAGE, main
from safety_audit.counterfactual import Recording, counterfactual, detection_key, reading_key
from safety_audit.errors import SafetyAuditWarning
from safety_audit.pipeline import audit
from safety_audit.profile import default_profile_path, load_profile
from safety_audit.readers import extract_signals
from safety_audit.reports import result_to_dict
from safety_audit.supervisor.machine import Mode

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_logs"
THRUSTER = SAMPLES / "zarco_thruster_fault.mcap"
ONBOARD = SAMPLES / "zarco_onboard_misconfigured.mcap"

# MODEL.md SC-07 / SC-08: the thruster fault's scores on each GoTo primitive (hardware, χ = 2).
INTERMITTENT = {"rotation": 16.0, "line": 36.0, "acceleration_control": 60.0}
S = 1_000_000_000


@pytest.fixture(autouse=True)
def private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every test gets its own empty disk cache."""
    cache = tmp_path / "xdg-cache"
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache))
    return cache / "safety-audit"


def truth(recording: Path) -> dict[str, object]:
    doc: dict[str, object] = json.loads(recording.with_suffix(".truth.json").read_text())
    return doc


def expected_entry(xcrit: float) -> tuple[float, float] | None:
    """The truth interval of the first injected fault whose model score exceeds Xcrit.

    The detectors confirm a fault some seconds into it, so the entry must fall inside that
    fault's interval; None where no intermittent fault exceeds Xcrit (then the next rise is
    the /timeout's 96, which aborts directly: T1 before T3).
    """
    expected = truth(THRUSTER)["expected"]
    assert isinstance(expected, dict)
    for fault in expected["faults"]:
        if fault["persistence"] == "intermittent" and INTERMITTENT[fault["primitive"]] > xcrit:
            return float(fault["raised_s"]), float(fault["cleared_s"])
    return None


@pytest.fixture(scope="module")
def thruster_recording(tmp_path_factory: pytest.TempPathFactory) -> Recording:
    """One Recording shared by the Xcrit cases: read once, detected once."""
    return Recording(THRUSTER, cache_dir=tmp_path_factory.mktemp("cache"))


@pytest.mark.parametrize(("xcrit", "direction"), [(15, "earlier"), (40, "later"), (60, "none")])
def test_a_changed_xcrit_moves_the_first_fault_mode_entry_as_the_model_says(
    thruster_recording: Recording, xcrit: float, direction: str
) -> None:
    # Above Zmin (42) the profile warns that every Fault Mode entry would reconfigure.
    expect_warning = (
        pytest.warns(SafetyAuditWarning, match="every Fault Mode entry reconfigures")
        if xcrit > 42
        else contextlib.nullcontext()
    )
    with expect_warning:
        result = counterfactual(THRUSTER, {"supervisor.xcrit": xcrit}, recording=thruster_recording)
    (task,) = result.tasks
    start = result.baseline.signals.start_ns
    base_window = expected_entry(20)
    assert base_window is not None
    assert task.baseline.first_fault_ns is not None
    base_s = (task.baseline.first_fault_ns - start) / S
    assert base_window[0] <= base_s <= base_window[1]

    window = expected_entry(xcrit)
    if direction == "none":
        assert window is None
        assert task.variant.first_fault_ns is None
        assert all(m is not Mode.FAULT for _, _, m in task.variant.modes)
    else:
        assert window is not None
        assert task.variant.first_fault_ns is not None
        var_s = (task.variant.first_fault_ns - start) / S
        assert window[0] <= var_s <= window[1]
        shift = task.first_fault_shift_ns
        assert shift is not None
        assert (shift < 0) == (direction == "earlier")
        assert (shift > 0) == (direction == "later")
    # The abort is the /timeout's 96 >= Zcrit (T1), which no Xcrit below ZZcrit can move.
    expected = truth(THRUSTER)["expected"]
    assert isinstance(expected, dict)
    assert result.variant.verdict.aborted
    assert task.variant.abort_ns == task.baseline.abort_ns
    assert task.variant.abort_ns is not None
    assert (task.variant.abort_ns - start) / S == pytest.approx(expected["abort_at_s"], abs=0.5)
    # The differences cover the baseline's first episode exactly where the variant left it.
    first = task.differences[0]
    assert first.start_ns == min(
        task.baseline.first_fault_ns, task.variant.first_fault_ns or 10**30
    )
    if direction == "earlier":
        assert (first.baseline, first.variant) == (Mode.NORMAL, Mode.FAULT)
    else:
        assert (first.baseline, first.variant) == (Mode.FAULT, Mode.NORMAL)


def test_the_shared_recording_was_read_and_detected_once(thruster_recording: Recording) -> None:
    counterfactual(THRUSTER, {"supervisor.ycrit": 12}, recording=thruster_recording)
    assert thruster_recording.reads == 1
    assert thruster_recording.detections == 1


def test_a_supervisor_only_change_calls_neither_the_reader_nor_the_detectors_again(
    monkeypatch: pytest.MonkeyPatch, private_cache: Path
) -> None:
    calls = {"read": 0, "detect": 0}
    real_detect = cf.detect  # type: ignore[attr-defined]

    def counting_reader(*args: object, **kwargs: object) -> object:
        calls["read"] += 1
        return extract_signals(*args, **kwargs)  # type: ignore[arg-type]

    def counting_detect(*args: object, **kwargs: object) -> object:
        calls["detect"] += 1
        return real_detect(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(cf, "extract_signals", counting_reader)
    monkeypatch.setattr(cf, "detect", counting_detect)

    # One run: baseline and variant share one read and one detection.
    first = counterfactual(THRUSTER, {"supervisor.xcrit": 30})
    assert calls == {"read": 1, "detect": 1}
    assert not first.detection_rerun
    assert list(private_cache.rglob("*.npz"))

    # A later run (a new process would start the same way): nothing is read or detected.
    second = counterfactual(THRUSTER, {"supervisor.xcrit": 40, "supervisor.zmin": 50})
    assert calls == {"read": 1, "detect": 1}
    assert (second.reads, second.detections) == (0, 0)
    # ... and the cached audit is the audit: same JSON result as a fresh one.
    fresh = audit(THRUSTER, second.variant.profile, progress=False)
    assert result_to_dict(second.variant) == result_to_dict(fresh)

    # A detector window reaches detection: the baseline comes from the cache, the variant is
    # read and detected.
    third = counterfactual(THRUSTER, {"goto.p1_s": 8})
    assert third.detection_rerun
    assert calls == {"read": 2, "detect": 2}
    assert result_to_dict(third.variant) == result_to_dict(
        audit(THRUSTER, third.variant.profile, progress=False)
    )

    # Without the disk cache everything is read again, once.
    counterfactual(THRUSTER, {"supervisor.xcrit": 40}, use_disk_cache=False)
    assert calls == {"read": 3, "detect": 3}


def test_what_reaches_detection_is_in_its_key() -> None:
    base = load_profile()
    same: list[dict[str, object]] = [
        {"supervisor.xcrit": 30},
        {"supervisor.w": 2},
        {"model.dedupe_shared_faults": True},
        {"model.occurrence": "observed"},
        {"goto.line.occurrence": 3},
        {"goto.rotation.severity": 6},
    ]
    for change in same:
        assert detection_key(load_profile(None, change)) == detection_key(base), change
    different: list[dict[str, object]] = [
        {"goto.p1_s": 8},
        {"model.timeout_scope": "active_only"},
        {"goto.a_max_mps2": 2},
    ]
    for change in different:
        assert detection_key(load_profile(None, change)) != detection_key(base), change
    assert reading_key(load_profile(None, {"goto.p1_s": 8})) == reading_key(base)


def test_a_damaged_cache_entry_is_recomputed(private_cache: Path) -> None:
    counterfactual(THRUSTER, {"supervisor.xcrit": 30})
    entries = list(private_cache.rglob("*.npz"))
    assert entries
    for entry in entries:
        entry.write_bytes(b"not an entry")
    with pytest.warns(SafetyAuditWarning, match="detection cache: entry .* is refused"):
        again = counterfactual(THRUSTER, {"supervisor.xcrit": 30})
    assert again.reads == 1
    assert again.detections == 1
    assert again.baseline.verdict.aborted


def test_the_robots_own_thresholds_reproduce_its_decisions() -> None:
    """The onboard supervisor of the sample runs Xcrit 40 (its truth file says so): replayed
    with that value the model agrees with the robot, while the profile's 20 disagrees."""
    onboard = truth(ONBOARD)["onboard_supervisor"]
    assert isinstance(onboard, dict)
    result = counterfactual(
        ONBOARD, {f"supervisor.{k}": v for k, v in onboard["thresholds"].items()}
    )
    (task,) = result.tasks
    assert task.baseline.onboard_disagreements == 1
    assert task.variant.onboard_disagreements == 0
    # The robot never left Normal Mode, and neither does the variant.
    assert {m for _, _, m in task.variant.modes} == {Mode.NORMAL}
    assert [(d.baseline, d.variant) for d in task.differences] == [(Mode.FAULT, Mode.NORMAL)]


# --- the command ---------------------------------------------------------------------------


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.refs: list[str] = []
        self.scripts: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        self._in_script = tag == "script"
        self.refs += [v or "" for k, v in attrs if k in {"href", "src"}]

    def handle_endtag(self, tag: str) -> None:
        self._in_script = False

    def handle_data(self, data: str) -> None:
        if self._in_script:
            self.scripts.append(data)


def test_replay_command_writes_text_json_and_a_deterministic_page(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pages = []
    for run in (1, 2):
        out = tmp_path / f"run{run}"
        out.mkdir()
        args = ["replay", str(THRUSTER), "--set", "supervisor.xcrit=40", "-q"]
        args += ["--json", str(out / "r.json"), "-o", str(out / "r.html")]
        assert main(args) == EXIT_OK
        pages.append((out / "r.html").read_bytes())
    text = capsys.readouterr().out
    assert "supervisor.xcrit=40 (was 20)" in text
    assert re.search(r"first Fault Mode entry 31\.\d+ s -> 43\.\d+ s \(\d+\.\d+ s later\)", text)
    assert "detection: reused" in text
    assert pages[0] == pages[1]
    doc = json.loads((tmp_path / "run1" / "r.json").read_text())
    assert doc["schema"] == "safety-audit/replay"
    assert doc["changes"] == [
        {"path": "supervisor.xcrit", "key": "supervisor.xcrit", "baseline": "20", "variant": "40"}
    ]
    (task,) = doc["tasks"]
    assert task["first_fault_shift_s"] > 0
    assert all(d["baseline"] == "FAULT" and d["variant"] == "NORMAL" for d in task["differences"])
    page = _Page()
    page.feed(pages[0].decode("ascii"))
    assert not [r for r in page.refs if re.match(r"(?i)https?:|//", r)]
    assert "link" not in page.tags
    assert json.loads(page.scripts[-1]) == doc


def test_recorded_text_is_escaped_on_the_page(tmp_path: Path) -> None:
    hostile = "</script><img src=x onerror=alert(1)>"
    text = default_profile_path().read_text(encoding="utf-8")
    assert "name: inspection" in text
    profile = tmp_path / "hostile.yaml"
    profile.write_text(text.replace("name: inspection", f"name: {json.dumps(hostile)}"))
    out = tmp_path / "r.html"
    args = ["replay", str(THRUSTER), "--profile", str(profile), "--set", "supervisor.xcrit=40"]
    assert main([*args, "-q", "-o", str(out)]) == EXIT_OK
    html = out.read_text(encoding="ascii")
    assert "<img" not in html
    assert html.count("</script>") == 1  # only the JSON block's own end
    assert "&lt;/script&gt;&lt;img src=x onerror=alert(1)&gt;" in html


def test_replay_command_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(THRUSTER)]) == EXIT_USAGE
    assert main(["replay", str(THRUSTER), "--set", "supervisor.xcritt=3"]) == EXIT_USAGE
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 40)
    assert main(["replay", str(bad), "--set", "supervisor.xcrit=30"]) == EXIT_UNASSESSABLE
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line]
    assert len(lines) == 3, err
    assert "--set" in lines[0]
    assert "xcritt" in lines[1]
    assert str(bad) in lines[2]
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "change",
    [{"goto.acceleration_control.occurrence": 4}, {"model.occurrence": "observed"}],
)
def test_a_scoring_change_on_a_reused_detection_is_the_fresh_audit(
    change: dict[str, object],
) -> None:
    result = counterfactual(THRUSTER, change)
    assert not result.detection_rerun
    assert result.detections == 1  # the baseline's, shared with the variant
    fresh = audit(THRUSTER, result.variant.profile, progress=False)
    assert result_to_dict(result.variant) == result_to_dict(fresh)
    assert result_to_dict(result.variant) != result_to_dict(result.baseline)


# --- recorded versus recomputed ------------------------------------------------------------


def test_a_robot_that_ignores_the_timeout_is_listed_where_the_model_aborts(
    tmp_path: Path,
) -> None:
    """The paper's thruster mission with an onboard supervisor that publishes its mode but does
    not apply the /timeout rule: the model aborts at the timeout (GoTo 96, MODEL.md SC-08) and
    the robot carries on, which the audit lists with both modes and the scores there."""
    import yaml  # noqa: PLC0415

    from safety_audit import sim  # noqa: PLC0415
    from safety_audit.reports import build_report  # noqa: PLC0415

    shipped = Path(sim.__file__).resolve().parent / "scenarios" / "thruster_intermittent.yaml"
    spec = yaml.safe_load(shipped.read_text(encoding="utf-8"))
    spec["name"] = "thruster_onboard_without_timeout"
    spec["onboard"] = {
        "abort_after_timeout_s": 7.0,
        "supervisor": {"publish_mode": True, "ignore_timeout": True},
    }
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(yaml.safe_dump(spec), encoding="utf-8")
    recording = tmp_path / "mission.mcap"
    truth_doc = sim.truth_document(sim.simulate(scenario, recording))
    expected = truth_doc["expected"]
    onboard = truth_doc["onboard_supervisor"]
    assert isinstance(expected, dict)
    assert isinstance(onboard, dict)
    changes = [(c["t_s"], c["mode"]) for c in onboard["mode_changes"]]
    assert "ABORT" not in {mode for _, mode in changes}

    def recorded_at(t_s: float) -> str:
        return str([mode for t, mode in changes if t <= t_s + 1e-9][-1])

    data = build_report(audit(recording, load_profile(), progress=False))
    assert data.onboard_recorded
    assert data.onboard
    for row in data.onboard:
        assert row.recorded == recorded_at(row.start_t_s)
        assert row.recorded != row.recomputed
        assert row.end_t_s - row.start_t_s >= 1.0
    last = data.onboard[-1]
    assert last.recomputed == "ABORT"
    assert last.start_t_s == pytest.approx(expected["abort_at_s"], abs=0.5)
    assert last.end_t_s == pytest.approx(truth_doc["duration_s"], abs=0.05)
    assert (last.s, last.max_r) == (expected["goto_max_risk"], expected["goto_max_risk"])
