"""build_report: plain, sorted data with times relative to the recording start."""

from __future__ import annotations

import dataclasses
import math
import random
from typing import Any

import pytest

from safety_audit.detectors._records import SkillRun, Unknown
from safety_audit.pipeline import AuditResult
from safety_audit.readers._types import IntegrityIssue, IntegrityKind
from safety_audit.reports import ReportData, build_report, fmt
from safety_audit.reports._data import level_bands


def _is_sorted(rows: tuple[Any, ...], key: Any) -> bool:
    keys = [key(r) for r in rows]
    return keys == sorted(keys)


def test_verdict_of_the_abort_case(abort_result: AuditResult) -> None:
    v = build_report(abort_result).verdict
    assert v.status == "abort"
    assert v.aborted
    assert v.abort_t_s == pytest.approx(40.0)
    assert v.abort_task == "inspection"
    assert v.abort_reason is not None
    assert v.abort_reason.startswith("ABORT_SINGLE")
    assert v.worst_level == "FATAL"
    assert v.assessable
    assert v.final_mode == "ABORT"


def test_paper_narrative_in_the_tables(abort_result: AuditResult) -> None:
    data = build_report(abort_result)
    path = [(t.src, t.dst, t.guard) for t in data.transitions]
    assert path == [
        ("NORMAL", "FAULT", "ENTER"),
        ("FAULT", "ASSESSMENT", "ASSESS"),
        ("ASSESSMENT", "RECONFIGURING", "RECONFIGURE"),
        ("RECONFIGURING", "FAULT", "EXHAUSTED"),
        ("FAULT", "ABORT", "ABORT_SINGLE"),
    ]
    assert [t.t_s for t in data.transitions] == pytest.approx([10, 10, 10, 20, 40])
    assert [(t.s, t.max_r, t.fails) for t in data.transitions][-1] == (96.0, 96.0, 1)
    # score_drop: GoTo stays at 60 for settle_s = 10 s, so the reconfiguration failed at 20 s.
    (request,) = data.requests
    assert (request.skills, request.scores) == (("goto",), (60.0,))
    assert (request.outcome, request.decided_by) == ("failure", "score_drop")
    assert request.outcome_t_s == pytest.approx(20.0)
    assert data.outcomes[0].request_seq == 0
    assert data.policy.reconfig == "score_drop"
    assert data.policy.unknown == "hold"
    scores = {f.id: (f.score, f.level, f.chi) for f in data.faults}
    assert scores["F001"] == (60.0, "SERIOUS", 2)  # AccCtrl, SC-07
    assert scores["F002"] == (36.0, "WEAK", 2)  # Line, erratum E2
    assert scores["F003"] == (16.0, "MEDIUM", 2)  # Rotation, erratum E3
    assert scores["F004"] == (96.0, "FATAL", 2)  # AccCtrl permanent, SC-08
    assert [(a.level, a.measure) for a in data.advisory][-1] == ("FATAL", "Definitive stop")


def test_times_are_seconds_since_the_recording_start(abort_result: AuditResult) -> None:
    data = build_report(abort_result)
    (goto,) = data.skills
    assert goto.steps[0].t_s == 0.0
    assert [(s.t_s, s.score) for s in goto.steps] == [(0.0, 0.0), (10.0, 60.0), (40.0, 96.0)]
    assert goto.steps[-1].end_t_s == pytest.approx(60.0)
    assert data.integrity[0].start_t_s == pytest.approx(20.0)
    assert data.integrity[0].duration_s == pytest.approx(1.5)
    assert data.mission.duration_s == pytest.approx(60.0)
    assert data.mission.runs[0].start_t_s == pytest.approx(2.0)
    assert data.mission.runs[0].end_t_s is None
    modes = data.tasks[0].modes
    assert modes[0].start_t_s == 0.0
    assert modes[-1].end_t_s == pytest.approx(60.0)
    assert [m.mode for m in modes] == ["NORMAL", "RECONFIGURING", "FAULT", "ABORT"]


def test_unknown_is_unknown_not_zero(unknown_result: AuditResult) -> None:
    data = build_report(unknown_result)
    assert data.verdict.status == "unassessable"
    assert not data.verdict.assessable
    assert data.verdict.worst_level == "UNKNOWN"
    assert any("UNKNOWN" in reason for reason in data.verdict.not_assessed)
    (goto,) = data.skills
    gap = [s for s in goto.steps if s.unknown]
    assert [(s.t_s, s.end_t_s, s.score, s.level) for s in gap] == [(5.0, 15.0, None, "UNKNOWN")]
    assert goto.worst_level == "UNKNOWN"
    assert goto.unknown[0].reason == "imu stale"


def test_ok_case(ok_result: AuditResult) -> None:
    data = build_report(ok_result)
    assert data.verdict.status == "ok"
    assert data.transitions == ()
    assert data.faults == ()
    assert data.skills[0].worst_level == "HIGH"


def test_tables_are_sorted_whatever_the_input_order(cases: Any) -> None:
    at = cases.at
    faults = cases.thruster_faults()
    integrity = [
        IntegrityIssue(IntegrityKind.GAP, "/b", at(9.0), at(9.5), "gap"),
        IntegrityIssue(IntegrityKind.MISSING_TOPIC, "/zarco/goal", at(0.0), at(60.0), "absent"),
        IntegrityIssue(IntegrityKind.GAP, "/a", at(9.0), at(9.5), "gap"),
        IntegrityIssue(IntegrityKind.DECODE_ERROR, "/c", at(3.0), at(3.0), "bad"),
        IntegrityIssue(IntegrityKind.GAP, "/a", at(1.0), at(1.5), "gap"),
    ]
    unknown = [
        Unknown("goto", "rotation", at(30.0), at(31.0), "odom stale"),
        Unknown("goto", "line", at(30.0), at(31.0), "odom stale"),
        Unknown("goto", "acceleration_control", at(5.0), at(6.0), "imu stale"),
    ]
    runs = [
        SkillRun("goto", "inspection", 1, at(30.0), at(50.0), {"vn_mps": 1.0, "p1_s": 5.0}),
        SkillRun("goto", "inspection", 0, at(2.0), at(29.0), {"vn_mps": 1.0}),
    ]
    shuffled = random.Random(7)
    reports: list[ReportData] = []
    for _ in range(3):
        for items in (faults, integrity, unknown, runs):
            shuffled.shuffle(items)
        # Signals promise integrity sorted by (start, kind, topic), and the verdict's reasons
        # follow that order; the report re-sorts it for its own table (kind first).
        ordered = sorted(integrity, key=lambda i: (i.start_ns, i.kind.value, i.topic))
        result = cases.make_result(faults=faults, integrity=ordered, unknown=unknown, runs=runs)
        reports.append(build_report(result))
    data = reports[0]
    assert all(r == data for r in reports)  # the input order does not matter
    kinds = [k.value for k in IntegrityKind]
    assert _is_sorted(
        data.integrity, lambda i: (kinds.index(i.kind), i.start_t_s, i.end_t_s, i.topic)
    )
    assert data.integrity[0].kind == "missing_topic"
    assert _is_sorted(data.faults, lambda f: (f.raised_t_s, f.skill, f.primitive, f.id))
    assert _is_sorted(data.unknown, lambda u: (u.start_t_s, u.skill, u.primitive))
    assert _is_sorted(data.mission.runs, lambda r: (r.start_t_s, r.skill, r.index))
    assert [p for p, _ in data.mission.runs[1].params] == ["p1_s", "vn_mps"]
    for table in (data.transitions, data.requests, data.outcomes, data.advisory, data.anomalies):
        assert _is_sorted(table, lambda r: (r.t_s, r.task, r.seq))
    assert _is_sorted(data.mission.topics, lambda t: t.topic)
    for fault in data.faults:
        assert [k for k, _ in fault.evidence] == sorted(k for k, _ in fault.evidence)
    for skill in data.skills:
        assert _is_sorted(skill.steps, lambda s: s.t_s)
        assert all(a.end_t_s == b.t_s for a, b in zip(skill.steps, skill.steps[1:], strict=False))


def test_report_data_is_frozen(abort_result: AuditResult) -> None:
    data = build_report(abort_result)
    with pytest.raises(dataclasses.FrozenInstanceError):
        data.verdict = data.verdict  # type: ignore[misc]
    assert build_report(abort_result) == data  # pure: the same input gives the same data


def test_level_bands_follow_the_paper() -> None:
    labels = [b.label for b in level_bands((5, 20, 42, 60))]
    assert labels == ["High 0-5", "Medium 6-20", "Weak 21-42", "Serious 43-60", "Fatal 61-120"]
    assert level_bands((5.5, 20, 42, 60))[0].label == "High (0, 5.5]"


def test_one_float_helper() -> None:
    assert fmt(1.23456) == "1.235"
    assert fmt(60.0, 0) == "60"
    assert fmt(-0.0001) == "0.000"
    assert fmt(None) == "\N{EM DASH}"
    assert fmt(math.nan) == "UNKNOWN"


def test_the_worst_moment_is_the_cause_the_timeline_carries(abort_result: AuditResult) -> None:
    """The decomposition lays out the fault piece the model kept for R; it scores nothing."""
    (goto,) = build_report(abort_result).skills
    w = goto.worst
    assert w is not None
    causes = [c for c in abort_result.scores.causes["goto"] if c is not None]
    top = max(causes, key=lambda c: c.score)  # the first piece at the highest R
    assert (w.fault_id, w.primitive, w.score) == (top.fault_id, top.primitive, top.score)
    assert (w.upsilon, w.chi_term, w.psi) == (top.upsilon, top.chi, top.psi)
    assert w.score == w.upsilon * (w.chi_term + w.psi)


def test_thresholds_and_occurrence_come_from_the_results(multi_result: AuditResult) -> None:
    data = build_report(multi_result)
    for view, task in zip(data.tasks, multi_result.replay.tasks, strict=True):
        th = task.thresholds
        assert (view.thresholds.xcrit, view.thresholds.zzcrit, view.thresholds.w) == (
            th.xcrit,
            th.zzcrit,
            th.w,
        )
    assert [(o.skill, o.primitive, o.episodes) for o in data.occurrence] == [
        (o.skill, o.primitive, o.episodes) for o in multi_result.scores.occurrence
    ]
