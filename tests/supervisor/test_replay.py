"""The replay over score timelines: outcome policies (MODEL.md 6.3) and UNKNOWN (6.6)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safety_audit.detectors._records import Detection, FaultRecord, ReconfigOutcome, Unknown
from safety_audit.domains import FaultSource, Persistence
from safety_audit.errors import ReplayError
from safety_audit.model import score
from safety_audit.profile import Profile, SupervisorParams, load_profile
from safety_audit.supervisor import Guard, Mode, Supervisor, Thresholds, Update, replay

NS = 1_000_000_000
BASE = load_profile()


def with_supervisor(**kw: object) -> Profile:
    return dataclasses.replace(BASE, supervisor=dataclasses.replace(BASE.supervisor, **kw))  # type: ignore[arg-type]


def fault(
    fid: str,
    prim: str,
    start_s: float,
    end_s: float | None,
    persistence: Persistence = Persistence.INTERMITTENT,
) -> FaultRecord:
    return FaultRecord(
        fid,
        "goto",
        prim,
        "test",
        persistence,
        FaultSource.HARDWARE,
        round(start_s * NS),
        None if end_s is None else round(end_s * NS),
    )


def paper_story() -> Detection:
    """AccCtrl 60 at 10 s, cleared at 14 s; all permanent (96) at 120 s."""
    return Detection(
        faults=(
            fault("F001", "acceleration_control", 10, 14),
            fault("F002", "acceleration_control", 120, None, Persistence.PERMANENT),
        )
    )


def modes(profile: Profile, detection: Detection) -> list[tuple[float, str, str, str]]:
    timeline = score(detection, profile, 0, 130 * NS)
    result = replay(timeline, profile, detection)
    return [
        (t.t_ns / NS, t.src.value, t.dst.value, t.guard.value) for t in result.tasks[0].transitions
    ]


def test_score_drop_success_when_score_falls_within_settle() -> None:
    got = modes(with_supervisor(reconfig_policy="score_drop"), paper_story())
    assert got[:5] == [
        (10, "NORMAL", "FAULT", "ENTER"),
        (10, "FAULT", "ASSESSMENT", "ASSESS"),
        (10, "ASSESSMENT", "RECONFIGURING", "RECONFIGURE"),
        (14, "RECONFIGURING", "FAULT", "RECONFIG_SUCCESS"),
        (14, "FAULT", "NORMAL", "BACK"),  # the fault cleared, so the success ends the episode
    ]
    assert got[-1] == (120, "NORMAL", "ABORT", "ABORT_SINGLE")


def test_score_drop_failure_after_settle() -> None:
    det = Detection(faults=(fault("F001", "acceleration_control", 10, 40),))
    got = modes(with_supervisor(reconfig_policy="score_drop", settle_s=10.0), det)
    assert (20, "RECONFIGURING", "FAULT", "EXHAUSTED") in got


def test_assume_policies_answer_at_request_time() -> None:
    ok = modes(with_supervisor(reconfig_policy="assume_success"), paper_story())
    assert (10, "RECONFIGURING", "FAULT", "RECONFIG_SUCCESS") in ok
    bad = modes(with_supervisor(reconfig_policy="assume_failure"), paper_story())
    assert (10, "RECONFIGURING", "FAULT", "EXHAUSTED") in bad


def test_logged_outcomes_are_used_and_stray_ones_are_anomalies() -> None:
    det = dataclasses.replace(
        paper_story(),
        reconfig_outcomes=(ReconfigOutcome(5 * NS, True), ReconfigOutcome(12 * NS, False)),
    )
    profile = with_supervisor(reconfig_policy="logged")
    timeline = score(det, profile, 0, 130 * NS)
    task = replay(timeline, profile, det).tasks[0]
    assert [a.t_ns for a in task.anomalies] == [5 * NS]
    assert any(t.guard is Guard.EXHAUSTED and t.t_ns == 12 * NS for t in task.transitions)
    assert task.final_mode is Mode.ABORT


def test_auto_policy_is_score_drop_without_an_outcome_topic() -> None:
    timeline = score(paper_story(), BASE, 0, 130 * NS)
    assert replay(timeline, BASE).policy == "score_drop"


def unknown_rotation() -> Detection:
    return Detection(
        faults=(fault("F001", "line", 0, 50),),  # 36: Fault Mode, hold
        unknown=(
            Unknown("goto", "rotation", 20 * NS, 30 * NS, "odom gap"),
            Unknown("goto", "acceleration_control", 20 * NS, 30 * NS, "imu gap"),
        ),
    )


def test_unknown_hold_keeps_last_known_scores() -> None:
    profile = with_supervisor(unknown_policy="hold")
    timeline = score(unknown_rotation(), profile, 0, 60 * NS)
    result = replay(timeline, profile)
    assert result.tasks[0].unknown_intervals == ((20 * NS, 30 * NS),)
    assert all(t.dst is not Mode.ABORT for t in result.tasks[0].transitions)


def test_unknown_worst_uses_maximum_reachable_score() -> None:
    profile = with_supervisor(unknown_policy="worst")
    timeline = score(unknown_rotation(), profile, 0, 60 * NS)
    result = replay(timeline, profile)
    # AccCtrl's maximum reachable score is 96: Fatal, so the replay aborts at 20 s.
    assert result.tasks[0].abort_t_ns == 20 * NS


def test_skill_is_unknown_only_without_a_known_fault() -> None:
    det = Detection(faults=(), unknown=(Unknown("goto", "line", 0, 10 * NS, "no odom"),))
    timeline = score(det, BASE, 0, 20 * NS)
    assert np.isnan(timeline.skills["goto"][0])
    assert timeline.worst_level("goto") is None  # High elsewhere, UNKNOWN here: not High


def test_percent_mode_resolves_against_reference() -> None:
    params = SupervisorParams(threshold_mode="percent", xcrit=20, ycrit=10)
    th = Thresholds.from_params(params, counted_skills=1)
    assert (th.xcrit, th.ycrit) == (24.0, 12.0)  # 20 % and 10 % of 120


def test_events_must_come_in_time_order() -> None:
    m = Supervisor(Thresholds.from_params(SupervisorParams(), 1), ["goto"])
    m.process(Update(10, {"goto": 0}))
    with pytest.raises(ReplayError, match="comes before"):
        m.process(Update(5, {"goto": 12}))
