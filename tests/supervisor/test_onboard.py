"""The robot's recorded mode against the recomputed one."""

from __future__ import annotations

from pathlib import Path

import pytest

from safety_audit.detectors._records import RecordedMode
from safety_audit.pipeline import audit
from safety_audit.profile import load_profile
from safety_audit.reports import build_report
from safety_audit.supervisor.machine import Guard, Mode, Thresholds, Transition
from safety_audit.supervisor.onboard import disagreements, parse_mode
from safety_audit.supervisor.replay import TaskReplay

S = 1_000_000_000


def replay(*changes: tuple[float, Mode]) -> TaskReplay:
    """A task replay with mode changes at the given seconds."""
    transitions = []
    mode = Mode.NORMAL
    for t_s, dst in changes:
        transitions.append(
            Transition(
                t_ns=round(t_s * S),
                src=mode,
                dst=dst,
                guard=Guard.ABORT_CUM,  # the guard plays no part here
                s=30.0,
                max_r=30.0,
                skill="goto",
                fails=0,
            )
        )
        mode = dst
    return TaskReplay(
        task="t",
        transitions=tuple(transitions),
        requests=(),
        outcomes=(),
        anomalies=(),
        advisory=(),
        final_mode=mode,
        abort_t_ns=None,
        abort_reason=None,
        unknown_intervals=(),
        thresholds=Thresholds.from_params(load_profile().supervisor, 1),
    )


def rec(*modes: tuple[float, str]) -> tuple[RecordedMode, ...]:
    return tuple(RecordedMode(round(t_s * S), text) for t_s, text in modes)


def spans(found: tuple[object, ...]) -> list[tuple[float, float, str, str]]:
    return [
        (d.start_ns / S, d.end_ns / S, d.recorded, d.recomputed.value)  # type: ignore[attr-defined]
        for d in found
    ]


@pytest.mark.parametrize(
    ("text", "mode"),
    [
        ("NORMAL", Mode.NORMAL),
        (" normal\n", Mode.NORMAL),
        ("Fault Mode", Mode.FAULT),
        ("fault-mode", Mode.FAULT),
        ("RECONFIGURATION", Mode.RECONFIGURING),
        ("aborted", Mode.ABORT),
        ("cruising", None),
        ("", None),
    ],
)
def test_recorded_modes_are_read_in_their_common_spellings(text: str, mode: Mode | None) -> None:
    assert parse_mode(text) is mode


def test_nothing_recorded_compares_nothing() -> None:
    assert disagreements((), replay((10, Mode.FAULT)), 0, 100 * S) == ()


def test_agreement_within_the_tolerance_is_agreement() -> None:
    """The robot switches 0.3 s after the recomputed transition: online latency, not a decision."""
    robot = rec((0, "NORMAL"), (10.3, "FAULT"), (40.2, "NORMAL"))
    model = replay((10, Mode.FAULT), (40, Mode.NORMAL))
    assert disagreements(robot, model, 0, 100 * S) == ()
    assert spans(disagreements(robot, model, 0, 100 * S, tolerance_ns=0)) == [
        (10.0, 10.3, "NORMAL", "FAULT"),
        (40.0, 40.2, "FAULT", "NORMAL"),
    ]


def test_a_robot_that_stays_normal_where_the_model_enters_fault_mode() -> None:
    robot = rec((0, "NORMAL"), (50, "normal"))  # a repeated message does not split it
    model = replay((10, Mode.FAULT), (30, Mode.NORMAL))
    assert spans(disagreements(robot, model, 0, 100 * S)) == [(10.0, 30.0, "NORMAL", "FAULT")]


def test_before_the_first_recorded_mode_nothing_is_compared() -> None:
    robot = rec((20, "FAULT"))
    model = replay((5, Mode.FAULT), (60, Mode.NORMAL))
    assert spans(disagreements(robot, model, 0, 100 * S)) == [(60.0, 100.0, "FAULT", "NORMAL")]


def test_an_unknown_recorded_mode_differs_from_every_mode() -> None:
    robot = rec((0, "cruising"))
    (d,) = disagreements(robot, replay(), 0, 10 * S)
    assert (d.recorded, d.recorded_mode, d.recomputed) == ("cruising", None, Mode.NORMAL)
    assert (d.start_ns, d.end_ns) == (0, 10 * S)


def test_the_misconfigured_robot_of_the_samples_stayed_normal_in_fault_mode() -> None:
    """sample_logs: the onboard supervisor runs Xcrit 40, so Line's 36 never made it leave
    NORMAL; the profile's Xcrit 20 enters Fault Mode for as long as the fault lasts."""
    sample = (
        Path(__file__).resolve().parents[2] / "sample_logs" / "zarco_onboard_misconfigured.mcap"
    )
    data = build_report(audit(sample, load_profile(), progress=False))
    assert data.onboard_recorded
    (row,) = data.onboard
    assert (row.recorded, row.recomputed, row.s) == ("NORMAL", "FAULT", 36.0)
    entry = next(t for t in data.transitions if t.dst == "FAULT")
    assert row.start_t_s == entry.t_s
