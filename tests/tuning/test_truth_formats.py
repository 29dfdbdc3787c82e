"""Truth files: the label CSV, the simulator's truth, and matching them against detections.

The matching is checked against :mod:`safety_audit.sim.compare`, the judge every simulator
test uses, on a few missions of the session corpus; the CSV form of a simulated truth must
score as the truth file itself does.
"""

from __future__ import annotations

import csv
import json
import shutil
import warnings
from pathlib import Path

import pytest
from tunekit import SimCorpus

from safety_audit.errors import ConfigError
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import load_profile
from safety_audit.reports import build_tuning_report, render_tuning_html
from safety_audit.sim import SimResult, truth_path
from safety_audit.sim.compare import compare_outcome, false_alarms, match_faults
from safety_audit.tuning import load_truths, tune
from safety_audit.tuning.corpus import Mission, MissionTruth
from safety_audit.tuning.metrics import MissionScore, score_mission

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"

SUBSET = (
    "nominal",
    "thruster_cutouts",
    "thruster_intermittent",
    "thruster_stuck",
    "software_line",
    "software_rotation",
    "gps_jumps",
    "imu_spikes",
    "compass_bias",
)
"""Missions for the matching checks: clean, hardware, software, sensor, missed, /timeout."""


def _write_csv(path: Path, rows: list[dict[str, str]], header: list[str] | None = None) -> None:
    names = header or ["recording", "target", "start_s", "end_s", "persistence", "source", "note"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)


def test_csv_rows_become_labels(tmp_path: Path) -> None:
    labels = tmp_path / "labels.csv"
    _write_csv(
        labels,
        [
            {"recording": "a.mcap", "target": "goto.line", "start_s": "10", "end_s": "14.5",
             "persistence": "intermittent", "source": "hardware", "note": "left thruster"},
            {"recording": "a.mcap", "target": "goto", "start_s": "30", "end_s": ""},
            {"recording": "a.mcap", "target": "abort", "start_s": "50", "end_s": ""},
            {"recording": "b_bag", "target": "none", "start_s": "", "end_s": ""},
        ],
    )  # fmt: skip
    truths = load_truths([labels], load_profile())
    a = truths.by_name["a.mcap"]
    assert a.kind == "csv"
    assert a.abort
    assert a.abort_s == 50.0
    assert a.judged_skills == ("goto",)
    line, anyone = a.labels
    assert (line.skill, line.primitive, line.start_s, line.end_s) == ("goto", "line", 10.0, 14.5)
    assert (line.persistence, line.source, line.cause) == (
        "intermittent",
        "hardware",
        "left thruster",
    )
    assert (anyone.primitive, anyone.end_s, anyone.persistence) == (None, None, None)
    b = truths.by_name["b_bag"]
    assert b.labels == ()
    assert not b.abort
    assert truths.find(tmp_path / "b_bag") is b


def _row(target: str, start: str, end: str, **extra: str) -> dict[str, str]:
    return {"recording": "a", "target": target, "start_s": start, "end_s": end, **extra}


@pytest.mark.parametrize(
    ("row", "header", "needle"),
    [
        (
            {"recording": "a", "target": "goto.line", "start_s": "1"},
            ["recording", "target", "start_s"],
            "lacks column(s) end_s",
        ),
        (_row("goto.wheel", "1", "2"), None, "line 2: target 'goto.wheel'"),
        (_row("drive", "1", "2"), None, "names no skill"),
        (_row("goto.line", "5", "2"), None, "end_s 2 is before start_s 5"),
        (_row("goto.line", "", "2"), None, "start_s is empty"),
        (_row("goto.line", "x", "2"), None, "must be a number"),
        (_row("goto.line", "1", "2", persistence="often"), None, "persistence"),
        (_row("goto.line", "1", "2", recording=""), None, "recording is empty"),
    ],
)
def test_csv_errors_name_the_file_line_and_column(
    tmp_path: Path, row: dict[str, str], header: list[str] | None, needle: str
) -> None:
    labels = tmp_path / "labels.csv"
    _write_csv(labels, [row], header)
    with pytest.raises(ConfigError, match=r"labels\.csv") as info:
        load_truths([labels], load_profile())
    assert needle in str(info.value)


def test_sim_truth_file_becomes_labels() -> None:
    file = SAMPLES / "zarco_thruster_fault.truth.json"
    truths = load_truths([file], load_profile())
    truth = truths.find(SAMPLES / "zarco_thruster_fault.mcap")
    assert truth is not None
    assert truth.kind == "sim"
    assert truth.abort
    assert truth.abort_s == 122.0
    assert truth.fault_mode_s == 24.0  # the first mode change of expected.modes
    promotions = [label for label in truth.labels if label.promotion]
    assert {label.primitive for label in promotions} == {"line", "rotation", "acceleration_control"}
    assert all(label.cause == "timeout" for label in promotions)
    assert len(truth.labels) > len(promotions) >= 3


@pytest.fixture(scope="module")
def audited(sim_corpus: SimCorpus) -> list[tuple[SimResult, AuditResult]]:
    """One mission of each scenario of ``SUBSET``, audited once with the shipped profile."""
    first: dict[str, SimResult] = {}
    for sim in sim_corpus.sims:
        first.setdefault(sim.scenario.name, sim)
    out = []
    for name in SUBSET:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.append((first[name], audit(first[name].path, progress=False)))
    return out


def _scored(sim: SimResult, result: AuditResult, truth: MissionTruth) -> MissionScore:
    mission = Mission(sim.path, result.signals, truth)
    return score_mission(mission, result.profile, result.detection, result.replay, result.verdict)


def test_matching_agrees_with_the_simulator_judge(
    audited: list[tuple[SimResult, AuditResult]],
) -> None:
    """Found, missed, false alarms and the abort as ``sim.compare`` counts them."""
    profile = load_profile()
    for sim, result in audited:
        truth = load_truths([truth_path(sim.path)], profile).find(sim.path)
        assert truth is not None
        score = _scored(sim, result, truth)
        matches = [
            m for m in match_faults(sim, result.detection.faults) if m.truth.cause != "timeout"
        ]
        assert score.labels == len(matches), sim.scenario.name
        assert score.found == sum(bool(m.hits) for m in matches), sim.scenario.name
        assert score.false_alarms == len(false_alarms(sim, result.detection.faults)), (
            sim.scenario.name
        )
        outcome = compare_outcome(sim, result)
        assert score.aborted == outcome.aborted
        assert score.truth_abort == outcome.truth_aborted
        latencies = sorted(m.latency_ns / 1e9 for m in matches if m.latency_ns is not None)
        assert sorted(score.delays_s) == pytest.approx([max(x, 0.0) for x in latencies])


def test_a_label_csv_scores_as_the_simulator_truth(
    audited: list[tuple[SimResult, AuditResult]], tmp_path: Path
) -> None:
    profile = load_profile()
    rows: list[dict[str, str]] = []
    for sim, _ in audited:
        name = sim.path.name
        t0 = sim.start_ns
        rows.append({"recording": name, "target": "none", "start_s": "", "end_s": ""})
        for f in sim.expected.faults:
            if f.cause == "timeout":
                continue
            rows.append(
                {
                    "recording": name,
                    "target": f"goto.{f.primitive}",
                    "start_s": f"{(f.raised_ns - t0) / 1e9:.3f}",
                    "end_s": "" if f.cleared_ns is None else f"{(f.cleared_ns - t0) / 1e9:.3f}",
                    "persistence": f.persistence,
                    "source": f.source,
                    "note": f.cause,
                }
            )
        abort = next(
            (t for t in sim.expected.replay.tasks[0].transitions if t.dst.value == "ABORT"), None
        )
        if abort is not None:
            rows.append(
                {
                    "recording": name,
                    "target": "abort",
                    "start_s": f"{(abort.t_ns - t0) / 1e9:.3f}",
                    "end_s": "",
                }
            )
    labels = tmp_path / "labels.csv"
    _write_csv(labels, rows)
    from_csv = load_truths([labels], profile)
    for sim, result in audited:
        truth_csv = from_csv.by_name[sim.path.name]
        truth_sim = load_truths([truth_path(sim.path)], profile).find(sim.path)
        assert truth_sim is not None
        assert truth_csv.abort == truth_sim.abort
        assert truth_csv.abort_s == truth_sim.abort_s
        a = _scored(sim, result, truth_csv)
        b = _scored(sim, result, truth_sim)
        assert (a.labels, a.found, a.wrong_source, a.wrong_persistence) == (
            b.labels, b.found, b.wrong_source, b.wrong_persistence,
        ), sim.scenario.name  # fmt: skip
        assert a.delays_s == b.delays_s
        assert (a.wrong_abort, a.missed_abort) == (b.wrong_abort, b.missed_abort)
        if not any(label.promotion for label in truth_sim.labels):
            # Only a /timeout label (which the CSV has no row for) may explain more.
            assert a.false_alarms == b.false_alarms


HOSTILE = "<img src=x onerror=alert(1)>"


def test_hostile_names_are_escaped(sim_corpus: SimCorpus, tmp_path: Path) -> None:
    source = next(s for s in sim_corpus.sims if s.scenario.name == "thruster_cutouts")
    folder = tmp_path / "corpus"
    folder.mkdir()
    name = f"{HOSTILE}.mcap"
    shutil.copy(source.path, folder / name)
    labels = tmp_path / "labels.csv"
    _write_csv(
        labels,
        [
            {"recording": name, "target": "goto.line", "start_s": "30", "end_s": "40",
             "note": "</script><script>alert(2)</script>"},
        ],
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = tune([folder], [labels], sweeps=["supervisor.xcrit=20,30"])
    html = render_tuning_html(build_tuning_report(result))
    assert HOSTILE not in html
    assert "&lt;img src=x onerror=alert(1)&gt;" in html
    assert "<script>alert" not in html
    assert html.count("<script") == 1  # the JSON data block only


def test_same_names_in_two_folders_label_the_recordings_beside_them(tmp_path: Path) -> None:
    for folder, seed in (("a", 1), ("b", 2)):
        (tmp_path / folder).mkdir()
        shutil.copy(SAMPLES / "zarco_nominal.mcap", tmp_path / folder / "zarco_nominal.mcap")
        doc = json.loads((SAMPLES / "zarco_nominal.truth.json").read_text(encoding="utf-8"))
        doc["seed"] = seed
        doc["expected"]["faults"] = [] if seed == 1 else [
            {"primitive": "line", "goto": 0, "raised_s": 10.0, "cleared_s": 12.0,
             "persistence": "intermittent", "source": "hardware", "cause": "X"}
        ]  # fmt: skip
        text = json.dumps(doc)
        (tmp_path / folder / "zarco_nominal.truth.json").write_text(text, encoding="utf-8")
    truths = load_truths([tmp_path / "a", tmp_path / "b"], load_profile())
    assert truths.ambiguous == {"zarco_nominal.mcap"}
    a = truths.find(tmp_path / "a" / "zarco_nominal.mcap")
    b = truths.find(tmp_path / "b" / "zarco_nominal.mcap")
    assert a is not None
    assert b is not None
    assert (len(a.labels), len(b.labels)) == (0, 1)
    assert truths.find(tmp_path / "zarco_nominal.mcap") is None
