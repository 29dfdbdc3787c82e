"""Replay of the supervisor over a recording's score timeline (MODEL.md 4.8, 6.3, 6.6).

The recording cannot say what a reconfiguration that never happened would have done, so its
outcome is a declared policy (MODEL.md 6.3):

- ``logged``: outcomes read from the recording (``Detection.reconfig_outcomes``).
- ``assume_success`` / ``assume_failure``: the outcome arrives at the request's own time.
- ``score_drop``: success when the first skill of the request falls below its R at the request
  within ``settle_s``; otherwise failure ``settle_s`` after the request.
- ``auto`` (the default): ``logged`` where the profile maps a ``reconfig_result`` signal, else
  ``score_drop``.

UNKNOWN scores (NaN) enter as ``unknown_policy`` says: ``hold`` the primitive's last known score
(0 before any), or ``worst``, the primitive's maximum reachable score.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from itertools import count

import numpy as np
import pandas as pd

from safety_audit.detectors import Detection, ReconfigOutcome
from safety_audit.domains import Availability, Persistence
from safety_audit.model.score import Level, leite2018_score
from safety_audit.model.timeline import ScoreTimeline
from safety_audit.profile import Profile, TaskSpec
from safety_audit.supervisor.machine import (
    Anomaly,
    Event,
    Mode,
    ReconfigRequest,
    ReconfigResult,
    Supervisor,
    Thresholds,
    Transition,
    Update,
)
from safety_audit.supervisor.onboard import ModeDisagreement, disagreements

__all__ = ["Replay", "TaskReplay", "replay", "resolve_policy"]


@dataclass(frozen=True, slots=True)
class TaskReplay:
    """The supervisor's replay over one task.

    Attributes:
        task: Task name.
        transitions: Every mode change, in order.
        requests: Reconfiguration requests.
        outcomes: (time [ns], success, how it was decided) for each outcome fed back.
        anomalies: Events the machine ignored.
        advisory: (time [ns], worst level, §3.3 decision primitive) where it changed.
        final_mode: Mode at the end of the recording.
        abort_t_ns: First abort, or None. [ns]
        abort_reason: The first abort's guard and numbers, or None.
        unknown_intervals: (start, end) [ns] where some R entered by ``unknown_policy``.
        thresholds: The absolute thresholds the task's supervisor ran with (percent mode
            resolved).
    """

    task: str
    transitions: tuple[Transition, ...]
    requests: tuple[ReconfigRequest, ...]
    outcomes: tuple[tuple[int, bool, str], ...]
    anomalies: tuple[Anomaly, ...]
    advisory: tuple[tuple[int, Level, str], ...]
    final_mode: Mode
    abort_t_ns: int | None
    abort_reason: str | None
    unknown_intervals: tuple[tuple[int, int], ...]
    thresholds: Thresholds

    def modes(self, start_ns: int, end_ns: int) -> list[tuple[int, int, Mode]]:
        """Return the mode as intervals (start, end, mode) covering [start_ns, end_ns]."""
        out: list[tuple[int, int, Mode]] = []
        t, mode = start_ns, Mode.NORMAL
        for tr in self.transitions:
            if tr.t_ns > t:
                out.append((t, tr.t_ns, mode))
                t = tr.t_ns
            mode = tr.dst
        out.append((t, max(end_ns, t), mode))
        return out


@dataclass(frozen=True, slots=True)
class Replay:
    """The supervisor replay over every task of a recording.

    Attributes:
        policy: The reconfiguration-outcome policy used (resolved, never ``auto``).
        unknown_policy: How UNKNOWN scores were entered.
        tasks: One replay per task, in profile order.
        onboard: Where the robot's recorded mode (``Detection.recorded_modes``) differs from a
            task's recomputed one, task by task in profile order; empty without recorded
            modes.
    """

    policy: str
    unknown_policy: str
    tasks: tuple[TaskReplay, ...]
    onboard: tuple[ModeDisagreement, ...]

    @property
    def aborted(self) -> bool:
        """Whether any task's supervisor would have aborted."""
        return any(t.final_mode is Mode.ABORT for t in self.tasks)

    def first_abort(self) -> TaskReplay | None:
        """Return the task that aborted first, or None."""
        aborted = [t for t in self.tasks if t.abort_t_ns is not None]
        return min(aborted, key=lambda t: t.abort_t_ns or 0) if aborted else None


def resolve_policy(profile: Profile) -> str:
    """Return the reconfiguration-outcome policy the profile asks for, ``auto`` resolved."""
    policy = profile.supervisor.reconfig_policy
    if policy == "auto":
        return "logged" if "reconfig_result" in profile.signals else "score_drop"
    return policy


def _replay_scores(scores: ScoreTimeline, profile: Profile) -> tuple[pd.DataFrame, pd.Series]:
    """Skill R as the replay sees it (UNKNOWN resolved) and where that resolution applied."""
    prim = scores.primitives
    unknown = prim.isna()
    if profile.supervisor.unknown_policy == "hold":
        filled = prim.ffill().fillna(0.0)
    else:
        worst: dict[str, float] = {}
        for skill in profile.skills.values():
            for p in skill.primitives:
                worst[f"{skill.name}.{p.name}"] = leite2018_score(
                    int(p.severity),
                    int(p.extent),
                    int(Availability.SINGULAR),
                    int(Persistence.PERMANENT),
                    int(p.occurrence),
                )
        filled = prim.fillna(pd.Series(worst))
    skills: dict[str, np.ndarray] = {}
    for name, skill in profile.skills.items():
        cols = [f"{name}.{p.name}" for p in skill.primitives]
        skills[name] = filled[cols].max(axis=1).to_numpy(dtype=np.float64)
    return pd.DataFrame(skills, index=prim.index), unknown.any(axis=1)


def _intervals(mask: pd.Series, end_ns: int) -> tuple[tuple[int, int], ...]:
    out: list[tuple[int, int]] = []
    index = mask.index.to_numpy(dtype=np.int64)
    values = mask.to_numpy(dtype=bool)
    start: int | None = None
    for i, flag in enumerate(values):
        if flag and start is None:
            start = int(index[i])
        elif not flag and start is not None:
            out.append((start, int(index[i])))
            start = None
    if start is not None:
        out.append((start, end_ns))
    return tuple(out)


def replay(scores: ScoreTimeline, profile: Profile, detection: Detection | None = None) -> Replay:
    """Run the supervisor of every task over the score timeline.

    Args:
        scores: The model's score timeline.
        profile: Supervisor parameters and policies.
        detection: Source of logged reconfiguration outcomes for the ``logged`` policy.

    Returns:
        The replay, one entry per task.
    """
    policy = resolve_policy(profile)
    r_frame, unknown = _replay_scores(scores, profile)
    unknown_spans = _intervals(unknown, scores.end_ns)
    logged = detection.reconfig_outcomes if detection is not None else ()
    tasks = tuple(
        _replay_task(task, r_frame, scores, profile, policy, logged, unknown_spans)
        for task in profile.tasks
    )
    recorded = detection.recorded_modes if detection is not None else ()
    onboard = tuple(
        d for tr in tasks for d in disagreements(recorded, tr, scores.start_ns, scores.end_ns)
    )
    return Replay(
        policy=policy,
        unknown_policy=profile.supervisor.unknown_policy,
        tasks=tasks,
        onboard=onboard,
    )


def _replay_task(
    task: TaskSpec,
    r_frame: pd.DataFrame,
    scores: ScoreTimeline,
    profile: Profile,
    policy: str,
    logged: tuple[ReconfigOutcome, ...],
    unknown_spans: tuple[tuple[int, int], ...],
) -> TaskReplay:
    counted = [s for s in task.skills if profile.skills[s].essential]
    thresholds = Thresholds.from_params(profile.supervisor, len(counted))
    machine = Supervisor(
        thresholds,
        skills=task.skills,
        counted=counted,
        cutpoints=profile.model.cutpoints,
    )
    frame = r_frame[list(task.skills)]
    times = frame.index.to_numpy(dtype=np.int64)
    values = frame.to_numpy(dtype=np.float64)
    names = list(frame.columns)
    shared = np.zeros(len(times))
    if profile.model.dedupe_shared_faults and counted:
        # The timeline's S counts each physical fault once; the sum of its skills' R (UNKNOWN
        # as none) minus that S is what one fault adds again in another skill. Known faults
        # are never UNKNOWN, so the difference holds for the R the replay resolves too.
        summed = scores.skills[counted].fillna(0.0).sum(axis=1)
        shared = (summed - scores.tasks[task.name]).reindex(frame.index).to_numpy()

    # Events in time order; ties keep input order: updates, then logged outcomes, then the
    # outcomes this replay decides (they are scheduled as the requests appear).
    seq = count()
    queue: list[tuple[int, int, int, Event, str]] = []
    for i, t in enumerate(times):
        row = dict(zip(names, values[i].tolist(), strict=True))
        update = Update(int(t), row, float(shared[i]))
        heapq.heappush(queue, (int(t), 0, next(seq), update, "update"))
    if policy == "logged":
        for outcome in logged:
            result = ReconfigResult(outcome.t_ns, outcome.success)
            heapq.heappush(queue, (outcome.t_ns, 1, next(seq), result, "logged"))
    outcomes: list[tuple[int, bool, str]] = []
    settle_ns = int(profile.supervisor.settle_s * 1e9)
    while queue:
        _, _, _, event, how = heapq.heappop(queue)
        if (
            isinstance(event, ReconfigResult)
            and how != "logged"
            and machine.mode is not Mode.RECONFIGURING
        ):
            continue  # the request this replay answered is moot (e.g. aborted meanwhile)
        if isinstance(event, ReconfigResult):
            outcomes.append((event.t_ns, event.success, how))
        for request in machine.process(event):
            scheduled = _decide(request, policy, times, frame, settle_ns)
            if scheduled is not None:
                heapq.heappush(queue, (scheduled.t_ns, 2, next(seq), scheduled, policy))
    return TaskReplay(
        task=task.name,
        transitions=tuple(machine.transitions),
        requests=tuple(machine.requests),
        outcomes=tuple(outcomes),
        anomalies=tuple(machine.anomalies),
        advisory=tuple(machine.advisory),
        final_mode=machine.mode,
        abort_t_ns=machine.abort_t_ns,
        abort_reason=machine.abort_reason,
        unknown_intervals=unknown_spans,
        thresholds=thresholds,
    )


def _decide(
    request: ReconfigRequest,
    policy: str,
    times: np.ndarray,
    frame: pd.DataFrame,
    settle_ns: int,
) -> ReconfigResult | None:
    """The outcome of a request under a non-logged policy, or None for ``logged``."""
    if policy == "assume_success":
        return ReconfigResult(request.t_ns, success=True)
    if policy == "assume_failure":
        return ReconfigResult(request.t_ns, success=False)
    if policy != "score_drop":
        return None
    skill, before = request.skills[0], request.scores[0]
    series = frame[skill].to_numpy(dtype=np.float64)
    window = (times > request.t_ns) & (times <= request.t_ns + settle_ns) & (series < before)
    hits = np.flatnonzero(window)
    if len(hits):
        return ReconfigResult(int(times[hits[0]]), success=True)
    return ReconfigResult(request.t_ns + settle_ns, success=False)
