"""The robot's own supervisor against the recomputed one: where their decisions differed.

A recording may carry the onboard supervisor's mode (a text topic the profile maps as
``supervisor_mode``). The replay recomputes the mode from the recording's scores under the
profile's thresholds; every interval where the two differ is listed with both modes and the
scores at its start, so a reader sees where the robot's own decision and the model's part ways.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from safety_audit.detectors import RecordedMode
from safety_audit.supervisor.machine import Mode

if TYPE_CHECKING:  # the replay records its disagreements, so it imports this module
    from safety_audit.supervisor.replay import TaskReplay

__all__ = ["DEFAULT_TOLERANCE_NS", "ModeDisagreement", "disagreements", "parse_mode"]

DEFAULT_TOLERANCE_NS = 1_000_000_000
"""Disagreements shorter than this are left out: an onboard supervisor decides online, one
control cycle or a message's latency after the recomputed transition. [ns]"""

_ALIASES = {
    "FAULT_MODE": Mode.FAULT,
    "FAULTMODE": Mode.FAULT,
    "RECONFIGURATION": Mode.RECONFIGURING,
    "RECONFIGURE": Mode.RECONFIGURING,
    "ASSESS": Mode.ASSESSMENT,
    "ABORTED": Mode.ABORT,
}
"""Spellings of the modes onboard supervisors publish, besides the mode names themselves."""


@dataclass(frozen=True, slots=True)
class ModeDisagreement:
    """An interval where the recorded mode is not the recomputed one.

    Attributes:
        task: The task whose recomputed mode it is.
        start_ns: Start. [ns]
        end_ns: End. [ns]
        recorded: The recorded mode as the robot wrote it (untrusted text, for display).
        recorded_mode: That text as a mode, or None when it names none.
        recomputed: The replay's mode.
    """

    task: str
    start_ns: int
    end_ns: int
    recorded: str
    recorded_mode: Mode | None
    recomputed: Mode


def parse_mode(text: str) -> Mode | None:
    """Read a recorded mode: a mode name or a common spelling of one, any case; else None."""
    key = text.strip().upper().replace(" ", "_").replace("-", "_")
    try:
        return Mode(key)
    except ValueError:
        return _ALIASES.get(key)


def disagreements(
    recorded: Sequence[RecordedMode],
    replay: TaskReplay,
    start_ns: int,
    end_ns: int,
    tolerance_ns: int = DEFAULT_TOLERANCE_NS,
) -> tuple[ModeDisagreement, ...]:
    """Intervals where the recorded mode differs from the task's recomputed mode.

    The recorded mode holds from each message until the next; before the first one nothing is
    compared. Adjacent intervals with the same pair of modes are joined, and those shorter than
    ``tolerance_ns`` are left out.

    Args:
        recorded: The onboard supervisor's modes, in time order.
        replay: The task's replay.
        start_ns: Recording start. [ns]
        end_ns: Recording end. [ns]
        tolerance_ns: Shortest disagreement reported. [ns]
    """
    if not recorded:
        return ()
    computed = replay.modes(start_ns, end_ns)
    cuts = sorted(
        {r.t_ns for r in recorded if start_ns <= r.t_ns < end_ns}
        | {a for a, _, _ in computed if recorded[0].t_ns <= a < end_ns}
    )
    out: list[ModeDisagreement] = []
    r_i = c_i = 0
    for i, a in enumerate(cuts):
        b = cuts[i + 1] if i + 1 < len(cuts) else end_ns
        while r_i + 1 < len(recorded) and recorded[r_i + 1].t_ns <= a:
            r_i += 1
        while c_i + 1 < len(computed) and computed[c_i + 1][0] <= a:
            c_i += 1
        text = recorded[r_i].mode
        mine = parse_mode(text)
        theirs = computed[c_i][2]
        if mine is theirs or b <= a:
            continue
        last = out[-1] if out else None
        if last and last.end_ns == a and last.recorded == text and last.recomputed is theirs:
            out[-1] = ModeDisagreement(replay.task, last.start_ns, b, text, mine, theirs)
        else:
            out.append(ModeDisagreement(replay.task, a, b, text, mine, theirs))
    return tuple(d for d in out if d.end_ns - d.start_ns >= tolerance_ns)
