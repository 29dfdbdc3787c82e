"""Ground truth: what a perfect auditor would report about a simulated mission.

A perfect auditor sees every injected fault exactly while it lasts, on the primitives the
scenario says it impairs, with the declared persistence and source. It applies the model's own
rules on top: the /timeout of a GoTo makes its primitives permanent (``timeout_scope`` of the
profile) and a primitive whose input is silent is UNKNOWN. Its fault records are then scored and
replayed with the shipped profile, by the package's own model and supervisor, which gives the
expected supervisor outcome. The same records, replayed with the onboard supervisor's own
thresholds, give the modes the robot records on ``/zarco/supervisor/mode``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from safety_audit.detectors._records import Detection, FaultRecord, SkillRun, Unknown
from safety_audit.domains import FaultSource, Persistence
from safety_audit.model.timeline import ScoreTimeline, score
from safety_audit.profile import Profile, load_profile
from safety_audit.sim._engine import GotoRun, Occurrence
from safety_audit.sim._scenarios import OnboardSpec
from safety_audit.supervisor.machine import Mode
from safety_audit.supervisor.replay import Replay, replay

__all__ = ["Outcome", "TruthFault", "onboard_profile", "perfect_audit"]


@dataclass(frozen=True, slots=True)
class TruthFault:
    """One fault as a perfect auditor records it.

    Attributes:
        primitive: GoTo primitive.
        goto: 0-based GoTo index.
        raised_ns: When it became active. [ns]
        cleared_ns: When it cleared, or None while still active at the end. [ns]
        persistence: ``intermittent`` or ``permanent``.
        source: ``hardware``, ``software`` or ``unknown``.
        cause: Id of the injected fault, or ``timeout``.
    """

    primitive: str
    goto: int
    raised_ns: int
    cleared_ns: int | None
    persistence: str
    source: str
    cause: str


@dataclass(frozen=True, slots=True)
class Outcome:
    """The perfect auditor's findings and the supervisor's replay of them.

    Attributes:
        faults: Fault records, in raise order.
        unknown: (primitive, goto, start, end [ns]) where an input is silent.
        timeline: The model's score timeline.
        replay: The supervisor's replay.
    """

    faults: tuple[TruthFault, ...]
    unknown: tuple[tuple[str, int, int, int], ...]
    timeline: ScoreTimeline
    replay: Replay

    @property
    def goto_max_risk(self) -> float:
        """The largest GoTo score R over the recording."""
        column = self.timeline.skills["goto"]
        return float(column.max()) if column.notna().any() else 0.0

    def modes(self) -> list[tuple[int, Mode]]:
        """(time [ns], mode) after every instant at which the mode changed."""
        out: list[tuple[int, Mode]] = []
        for tr in self.replay.tasks[0].transitions:
            if out and out[-1][0] == tr.t_ns:
                out[-1] = (tr.t_ns, tr.dst)
            else:
                out.append((tr.t_ns, tr.dst))
        return out


def _t_ns(step: int, start_ns: int, step_ns: int) -> int:
    return start_ns + step * step_ns


def perfect_audit(
    runs: Sequence[GotoRun],
    occurrences: Sequence[Occurrence],
    task: str,
    start_ns: int,
    end_ns: int,
    step_ns: int,
    profile: Profile | None = None,
    *,
    apply_timeout: bool = True,
) -> Outcome:
    """Score and replay the injected faults as a perfect auditor would.

    Args:
        runs: The GoTos that ran.
        occurrences: The injected fault occurrences.
        task: Task name of the mission.
        start_ns: Recording start (log time of step 0). [ns]
        end_ns: Recording end. [ns]
        step_ns: Simulation step. [ns]
        profile: Profile to score and replay with; the shipped one when None.
        apply_timeout: Whether the /timeout rule applies (an onboard supervisor may skip it).

    Returns:
        Fault records, UNKNOWN intervals, scores and the replay.
    """
    profile = profile or load_profile()
    faults: list[TruthFault] = []
    unknown: list[tuple[str, int, int, int]] = []
    skill_runs: list[SkillRun] = []
    for run in runs:
        run_start = _t_ns(run.start_step, start_ns, step_ns)
        run_end = _t_ns(run.end_step, start_ns, step_ns)
        params = run.waypoint.params.as_event_params()
        skill_runs.append(SkillRun("goto", task, run.index, run_start, run_end, params, run.result))
        own: list[TruthFault] = []
        for occ in occurrences:
            lo = _t_ns(occ.start_step, start_ns, step_ns)
            hi = end_ns if occ.end_step is None else _t_ns(occ.end_step, start_ns, step_ns)
            lo, hi = max(lo, run_start), min(hi, run_end)
            if hi <= lo:
                continue
            fault = occ.fault
            if fault.target == "imu" and fault.mode == "dropout":
                unknown.append(("acceleration_control", run.index, lo, hi))
            for primitive in fault.affects:
                own.append(
                    TruthFault(
                        primitive,
                        run.index,
                        lo,
                        hi if hi < run_end else run_end,
                        fault.persistence,
                        fault.source,
                        fault.id if fault.count == 1 else f"{fault.id}.{occ.index + 1}",
                    )
                )
        at = run_start + round(params["timeout_s"] * 1e9)
        if apply_timeout and run_end > at:
            for prim in profile.skills["goto"].primitives:
                prior = [f for f in own if f.primitive == prim.name and f.raised_ns <= at]
                active = [f for f in prior if f.cleared_ns is None or f.cleared_ns > at]
                if profile.model.timeout_scope == "active_only" and not active:
                    continue
                source = prior[-1].source if prior else "unknown"
                own.append(
                    TruthFault(prim.name, run.index, at, run_end, "permanent", source, "timeout")
                )
        faults.extend(own)
    faults.sort(key=lambda f: (f.raised_ns, f.primitive, f.cause))
    records = tuple(
        FaultRecord(
            id=f"T{i:03d}",
            skill="goto",
            primitive=f.primitive,
            rule=f.cause,
            persistence=Persistence[f.persistence.upper()],
            source=FaultSource(f.source),
            raised_ns=f.raised_ns,
            cleared_ns=f.cleared_ns,
        )
        for i, f in enumerate(faults, start=1)
    )
    gaps = tuple(Unknown("goto", p, lo, hi, "imu silent") for p, _, lo, hi in unknown)
    detection = Detection(faults=records, unknown=gaps, runs=tuple(skill_runs))
    timeline = score(detection, profile, start_ns, end_ns)
    return Outcome(tuple(faults), tuple(unknown), timeline, replay(timeline, profile, detection))


def onboard_profile(onboard: OnboardSpec, base: Profile | None = None) -> Profile:
    """The shipped profile with the onboard supervisor's own thresholds."""
    base = base or load_profile()
    given: Mapping[str, float] = onboard.supervisor
    if not given:
        return base
    sup = base.supervisor
    onboard_params = dataclasses.replace(
        sup,
        zcrit=given.get("zcrit", sup.zcrit),
        zzcrit=given.get("zzcrit", sup.zzcrit),
        zmin=given.get("zmin", sup.zmin),
        xcrit=given.get("xcrit", sup.xcrit),
        ycrit=given.get("ycrit", sup.ycrit),
        w=int(given.get("w", sup.w)),
    )
    return dataclasses.replace(base, supervisor=onboard_params)
