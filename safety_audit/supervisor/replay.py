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
import numpy.typing as npt

from safety_audit.detectors import Detection, ReconfigOutcome
from safety_audit.domains import Availability, Persistence
from safety_audit.model.score import Level, leite2018_score
from safety_audit.model.timeline import ScoreTimeline, known_sum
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
from safety_audit.tables import Table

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


def _held(values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Each NaN replaced by the last value before it, 0 before any (pandas' ffill, fillna)."""
    known = ~np.isnan(values)
    last = np.maximum.accumulate(np.where(known, np.arange(len(values)), -1))
    return np.where(last >= 0, values[np.maximum(last, 0)], 0.0)


def _replay_scores(scores: ScoreTimeline, profile: Profile) -> tuple[Table, npt.NDArray[np.bool_]]:
    """Skill R as the replay sees it (UNKNOWN resolved) and where that resolution applied.

    Returns:
        Per skill of the profile, R with UNKNOWN resolved, on the timeline's grid; and per grid
        row, whether any primitive was UNKNOWN there.
    """
    prim = scores.primitives
    unknown = np.zeros(len(prim), dtype=np.bool_)
    for _, values in prim.items():
        unknown |= np.isnan(values)
    filled: dict[str, npt.NDArray[np.float64]] = {}
    if profile.supervisor.unknown_policy == "hold":
        for name, values in prim.items():
            filled[name] = _held(np.asarray(values, dtype=np.float64))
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
        for name, values in prim.items():
            column = np.asarray(values, dtype=np.float64)
            filled[name] = np.where(np.isnan(column), worst.get(name, np.nan), column)
    skills: dict[str, npt.NDArray[np.float64]] = {}
    for name, skill in profile.skills.items():
        cols = [filled[f"{name}.{p.name}"] for p in skill.primitives]
        # The max over the primitives that are known (pandas' skipna): NaN only where none is.
        skills[name] = (
            np.fmax.reduce(np.stack(cols), axis=0) if cols else np.full(len(prim), np.nan)
        )
    return Table(prim.t_ns, skills), unknown


def _on_grid(
    t_ns: npt.NDArray[np.int64], values: npt.ArrayLike, grid: npt.NDArray[np.int64]
) -> npt.NDArray[np.float64]:
    """``values`` (at the times ``t_ns`` [ns]) at each time of ``grid`` [ns]; NaN where absent.

    The timeline's tables share the replay's grid, so this is the values themselves; a table on
    another grid gives its value where a time is on both (pandas' ``reindex``).
    """
    column = np.asarray(values, dtype=np.float64)
    if np.array_equal(t_ns, grid):
        return column
    out = np.full(len(grid), np.nan)
    at = np.searchsorted(t_ns, grid)
    found = at < len(t_ns)
    found[found] = t_ns[at[found]] == grid[found]
    out[found] = column[at[found]]
    return out


def _intervals(
    t_ns: npt.NDArray[np.int64], mask: npt.NDArray[np.bool_], end_ns: int
) -> tuple[tuple[int, int], ...]:
    """The spans [start, stop) [ns] where ``mask`` holds, the last one closing at ``end_ns``."""
    flags = np.asarray(mask, dtype=np.int8)
    edges = np.diff(flags, prepend=np.int8(0), append=np.int8(0))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    times = [int(t) for t in t_ns.tolist()] + [int(end_ns)]
    return tuple((times[a], times[b]) for a, b in zip(starts.tolist(), stops.tolist(), strict=True))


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
    r_table, unknown = _replay_scores(scores, profile)
    unknown_spans = _intervals(r_table.t_ns, unknown, scores.end_ns)
    logged = detection.reconfig_outcomes if detection is not None else ()
    tasks = tuple(
        _replay_task(task, r_table, scores, profile, policy, logged, unknown_spans)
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
    r_table: Table,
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
    names = list(task.skills)
    times = r_table.t_ns
    rows = [np.asarray(r_table[name], dtype=np.float64).tolist() for name in names]
    shared = np.zeros(len(times))
    if profile.model.dedupe_shared_faults and counted:
        # The timeline's S counts each physical fault once; the sum of its skills' R (UNKNOWN
        # as none) minus that S is what one fault adds again in another skill. Known faults
        # are never UNKNOWN, so the difference holds for the R the replay resolves too.
        summed = _on_grid(scores.skills.t_ns, known_sum(scores.skills, counted), times)
        total = _on_grid(scores.tasks.t_ns, scores.tasks[task.name], times)
        shared = summed - total

    # Events in time order; ties keep input order: updates, then logged outcomes, then the
    # outcomes this replay decides (they are scheduled as the requests appear).
    seq = count()
    queue: list[tuple[int, int, int, Event, str]] = []
    for i, t in enumerate(times.tolist()):
        row = {name: column[i] for name, column in zip(names, rows, strict=True)}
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
            scheduled = _decide(request, policy, times, r_table, settle_ns)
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
    times: npt.NDArray[np.int64],
    table: Table,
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
    series = np.asarray(table[skill], dtype=np.float64)
    window = (times > request.t_ns) & (times <= request.t_ns + settle_ns) & (series < before)
    hits = np.flatnonzero(window)
    if len(hits):
        return ReconfigResult(int(times[hits[0]]), success=True)
    return ReconfigResult(request.t_ns + settle_ns, success=False)
