"""Stage one of the report: an audit result condensed into plain, sorted, frozen data.

:func:`build_report` is pure. It knows nothing of HTML; the renderers and the JSON result read
only what it returns. Every time in the report data is seconds since the recording's first
message (log time), and every table is sorted by an explicit key, so two runs over the same
inputs give the same data in the same order. The records themselves are in
:mod:`safety_audit.reports._rows`.

Nothing here scores: the scores, levels, factors, the fault behind every R, the observed
occurrence and the supervisor's thresholds are read from what the model and the supervisor
returned (:class:`~safety_audit.model.ScoreTimeline`, :class:`~safety_audit.supervisor.Replay`).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from safety_audit.errors import ConfigError
from safety_audit.model.score import Level
from safety_audit.readers import IntegrityKind
from safety_audit.reports._decompose import Decomposition, decomposition
from safety_audit.reports._format import SCORE_PLACES_REAL, seconds_since
from safety_audit.reports._rows import (
    NOT_RUN,
    UNKNOWN,
    AdvisoryRow,
    AnomalyRow,
    ClockRow,
    FactorRow,
    FaultRow,
    IntegrityRow,
    LevelBand,
    MissionSummary,
    ModeInterval,
    OccurrenceRow,
    OnboardRow,
    OutcomeRow,
    PolicyView,
    Provenance,
    ReportData,
    RequestRow,
    RunRow,
    Scalar,
    SkillView,
    TaskView,
    ThresholdsView,
    TimelineStep,
    TopicRow,
    TransitionRow,
    UnknownRow,
    VerdictView,
)
from safety_audit.reports._trajectory import MapMarker, TrackView, TrajectoryView, trajectory
from safety_audit.supervisor.machine import Guard, Mode

if TYPE_CHECKING:
    from safety_audit.detectors import FaultRecord
    from safety_audit.model import Cause
    from safety_audit.model.timeline import ScoreTimeline
    from safety_audit.pipeline import AuditResult
    from safety_audit.profile import Profile
    from safety_audit.supervisor.onboard import ModeDisagreement
    from safety_audit.supervisor.replay import TaskReplay

__all__ = [
    "NOT_RUN",
    "UNKNOWN",
    "AdvisoryRow",
    "AnomalyRow",
    "ClockRow",
    "Decomposition",
    "FactorRow",
    "FaultRow",
    "IntegrityRow",
    "LevelBand",
    "MapMarker",
    "MissionSummary",
    "ModeInterval",
    "OccurrenceRow",
    "OnboardRow",
    "OutcomeRow",
    "PolicyView",
    "Provenance",
    "ReportData",
    "RequestRow",
    "RunRow",
    "RunTime",
    "SkillView",
    "TaskView",
    "ThresholdsView",
    "TimelineStep",
    "TopicRow",
    "TrackView",
    "TrajectoryView",
    "TransitionRow",
    "UnknownRow",
    "VerdictView",
    "build_report",
    "recording_span",
    "run_time",
]


@dataclasses.dataclass(frozen=True, slots=True)
class RunTime:
    """When the audit ran (not the recording's log time), and where that time came from.

    Attributes:
        at: The time, UTC, whole seconds.
        source: ``"clock"`` (the wall clock when the report was made), ``"SOURCE_DATE_EPOCH"``
            (pinned by that environment variable, for byte-identical output) or ``"given"``
            (passed in by the caller).
    """

    at: datetime
    source: str

    @property
    def iso(self) -> str:
        """ISO 8601 UTC text, as the JSON result carries it (``2026-06-01T10:02:12Z``)."""
        return self.at.strftime("%Y-%m-%dT%H:%M:%SZ")

    @property
    def label(self) -> str:
        """The line a report shows: ``2026-06-01 10:02:12 UTC (wall clock)``."""
        how = {"clock": "wall clock", "given": "given by the caller"}.get(self.source, self.source)
        return f"{self.at.strftime('%Y-%m-%d %H:%M:%S')} UTC ({how})"


def run_time(at: datetime | RunTime | None = None) -> RunTime:
    """Return when the audit ran: ``at``, else ``SOURCE_DATE_EPOCH``, else the wall clock now.

    ``SOURCE_DATE_EPOCH`` follows reproducible-builds.org: a non-negative integer number of
    seconds since 1970-01-01 00:00:00 UTC. A malformed value is an error (the convention asks a
    build to fail rather than silently use the clock).

    Args:
        at: An explicit time (a naive one is taken as UTC), or a run time already resolved.

    Returns:
        The run time, truncated to whole seconds.

    Raises:
        ConfigError: ``SOURCE_DATE_EPOCH`` is set but is not a non-negative integer.
    """
    if isinstance(at, RunTime):
        return at
    if at is not None:
        when = at.replace(tzinfo=UTC) if at.tzinfo is None else at.astimezone(UTC)
        return RunTime(when.replace(microsecond=0), "given")
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is not None:
        text = epoch.strip()
        try:
            if not text.isdigit():
                raise ValueError(text)
            return RunTime(datetime.fromtimestamp(int(text), UTC), "SOURCE_DATE_EPOCH")
        except (ValueError, OverflowError, OSError) as err:
            msg = (
                "SOURCE_DATE_EPOCH must be a non-negative integer number of seconds since "
                f"1970-01-01 UTC, got {epoch[:40]!r}"
            )
            raise ConfigError(msg) from err
    return RunTime(datetime.now(UTC).replace(microsecond=0), "clock")


def _utc(t_ns: int) -> datetime | None:
    """A log time as a UTC datetime (whole seconds), or None when it is not a calendar date."""
    try:
        return datetime.fromtimestamp(t_ns // 1_000_000_000, UTC)
    except (ValueError, OverflowError, OSError):
        return None


def recording_span(provenance: Provenance) -> str:
    """The recording's own first and last message, log time, as a report shows them.

    Args:
        provenance: The report's provenance.

    Returns:
        ``2026-06-01 10:00:00 – 10:02:12 UTC (log time)`` (the date repeated when the
        recording crosses midnight), or a note when the recording has no message.
    """
    start, end = provenance.start_ns, provenance.end_ns
    if start == 0 and end == 0:
        return "no message (no log time)"
    first, last = _utc(start), _utc(end)
    if first is None or last is None:
        return f"{start} ns \N{EN DASH} {end} ns (log time, not a calendar date)"
    tail = "%H:%M:%S" if first.date() == last.date() else "%Y-%m-%d %H:%M:%S"
    return f"{first.strftime('%Y-%m-%d %H:%M:%S')} \N{EN DASH} {last.strftime(tail)} UTC (log time)"


_LOSSY = (IntegrityKind.UNREADABLE, IntegrityKind.TRUNCATED, IntegrityKind.DECODE_ERROR)
"""Integrity findings that lose data: a level of High over what was read is not High."""


def build_report(result: AuditResult) -> ReportData:
    """Condense an audit result into report data (no HTML, no I/O).

    Every score, level, factor and threshold comes from the model's and the supervisor's
    results as they carry them (``result.scores``, ``result.replay``); nothing is scored again.

    Args:
        result: The audit result.

    Returns:
        The report data; times in seconds since ``result.recording.start_ns``.
    """
    start = result.recording.start_ns
    profile = result.profile
    scoring = result.scores.profile
    task_rank = {task.name: i for i, task in enumerate(profile.tasks)}
    replays = result.replay.tasks
    ran = result.scores.ran
    assessed = result.scores.assessed
    unknown = _unknown_rows(result, start)
    paired = [_requests(tr, start) for tr in replays]
    transitions = _sorted_by_time(
        task_rank,
        (
            TransitionRow(
                task=tr.task,
                seq=i,
                t_s=seconds_since(t.t_ns, start),
                src=t.src.value,
                dst=t.dst.value,
                guard=t.guard.value,
                s=float(t.s),
                max_r=float(t.max_r),
                skill=t.skill,
                fails=t.fails,
            )
            for tr in replays
            for i, t in enumerate(tr.transitions)
        ),
    )
    faults = tuple(
        sorted(
            (
                _fault(f, peak, start)
                for f, peak in zip(result.detection.faults, result.scores.fault_peaks, strict=True)
            ),
            key=lambda r: (r.raised_t_s, r.skill, r.primitive, r.id),
        )
    )
    # A mode marker where a task's mode settled at a time (the last of same-time transitions).
    settled: dict[tuple[float, str], str] = {}
    for t in transitions:
        settled[(t.t_s, t.task)] = t.dst
    topics = {name: spec.topic for name, spec in profile.signals.items()}
    frames = {
        name: result.signals.frames[name]
        for name in profile.signals
        if name in result.signals.frames
    }
    track_map, distance, distance_source = trajectory(
        frames,
        topics,
        start,
        [(t_s, mode) for (t_s, _), mode in settled.items()],
        [(f.raised_t_s, f.id, f.level) for f in faults],
    )
    mission = _mission(result, start)
    return ReportData(
        verdict=_verdict(result, start),
        integrity=_integrity(result, start),
        clocks=_clocks(result),
        mission=dataclasses.replace(mission, distance_m=distance, distance_source=distance_source),
        skills=tuple(
            _skill(
                result,
                name,
                start,
                [u for u in unknown if u.skill == name],
                ran=name in ran,
            )
            for name in profile.skill_order()
        ),
        tasks=tuple(_task(result, tr, start, assessed) for tr in replays),
        transitions=transitions,
        requests=_sorted_by_time(task_rank, (row for rows, _ in paired for row in rows)),
        outcomes=_sorted_by_time(task_rank, (row for _, rows in paired for row in rows)),
        anomalies=_sorted_by_time(
            task_rank,
            (
                AnomalyRow(tr.task, i, seconds_since(a.t_ns, start), a.kind, a.detail)
                for tr in replays
                for i, a in enumerate(tr.anomalies)
            ),
        ),
        advisory=_sorted_by_time(
            task_rank,
            (
                _advisory(result, tr, i, t_ns, level, measure, ran, assessed)
                for tr in replays
                for i, (t_ns, level, measure) in enumerate(tr.advisory)
            ),
        ),
        onboard_recorded=bool(result.detection.recorded_modes),
        onboard=tuple(
            sorted(
                (_onboard(result, d, start) for d in result.replay.onboard),
                key=lambda r: (r.start_t_s, task_rank[r.task]),
            )
        ),
        occurrence=tuple(
            OccurrenceRow(
                o.skill,
                o.primitive,
                o.declared.name,
                None if o.observed is None else o.observed.name,
                o.episodes,
                round(o.skill_hours * 3600.0, 3),
                None if o.rate_per_h is None else round(o.rate_per_h, 3),
                o.worse_than_declared,
            )
            for o in result.scores.occurrence
        ),
        occurrence_scoring=profile.model.occurrence,
        faults=faults,
        unknown=unknown,
        policy=PolicyView(
            reconfig=result.replay.policy,
            reconfig_configured=profile.supervisor.reconfig_policy,
            settle_s=float(profile.supervisor.settle_s),
            unknown=result.replay.unknown_policy,
            abort_on_exhausted=profile.supervisor.abort_on_exhausted,
            threshold_mode=profile.supervisor.threshold_mode,
            timeout_scope=profile.model.timeout_scope,
        ),
        provenance=_provenance(result),
        bands=level_bands(profile.model.cutpoints),
        score_places=0 if _unit_coefficients(profile) else SCORE_PLACES_REAL,
        trajectory=track_map,
        factors=_factors(profile, scoring),
    )


def _factors(profile: Profile, scoring: Profile) -> tuple[FactorRow, ...]:
    rows: list[FactorRow] = []
    for name in profile.skill_order():
        used = {p.name: p for p in scoring.skills[name].primitives}
        for prim in profile.skills[name].primitives:
            rows.append(
                FactorRow(
                    skill=name,
                    primitive=prim.name,
                    severity=int(prim.severity),
                    extent=int(prim.extent),
                    occurrence=int(prim.occurrence),
                    occurrence_used=int(used[prim.name].occurrence),
                    chi_by_source=tuple(
                        sorted((src.value, int(chi)) for src, chi in prim.chi_by_source.items())
                    ),
                    inputs=prim.inputs,
                    monitors=tuple(f"{m.name} ({m.rule})" for m in prim.monitors),
                )
            )
    return tuple(rows)


_Row = TypeVar("_Row", TransitionRow, RequestRow, OutcomeRow, AnomalyRow, AdvisoryRow)


def _sorted_by_time(task_rank: Mapping[str, int], rows: Iterable[_Row]) -> tuple[_Row, ...]:
    """Sort rows by (time, task in profile order, position in the task's own sequence)."""

    def key(row: _Row) -> tuple[float, int, int]:
        return (row.t_s, task_rank.get(row.task, len(task_rank)), row.seq)

    return tuple(sorted(rows, key=key))


def _verdict(result: AuditResult, start: int) -> VerdictView:
    verdict = result.verdict
    first = result.replay.first_abort()
    if verdict.aborted:
        status = "abort"
    elif not verdict.assessable or verdict.nothing_assessed:
        status = "unassessable"
    else:
        status = "ok"
    return VerdictView(
        status=status,
        final_mode=verdict.final_mode.value,
        aborted=verdict.aborted,
        abort_task=first.task if first is not None else None,
        abort_t_s=None if verdict.abort_t_ns is None else seconds_since(verdict.abort_t_ns, start),
        abort_reason=verdict.abort_reason,
        worst_level=UNKNOWN if verdict.worst_level is None else verdict.worst_level.name,
        assessable=verdict.assessable,
        not_assessed=tuple(verdict.not_assessed),
        nothing_assessed=verdict.nothing_assessed,
        not_run=tuple(verdict.not_run),
    )


def _integrity(result: AuditResult, start: int) -> tuple[IntegrityRow, ...]:
    rank = {kind: i for i, kind in enumerate(IntegrityKind)}
    issues = sorted(
        result.signals.integrity,
        key=lambda i: (rank[i.kind], i.start_ns, i.end_ns, i.topic, i.detail),
    )
    return tuple(
        IntegrityRow(
            kind=i.kind.value,
            topic=i.topic,
            start_t_s=seconds_since(i.start_ns, start),
            end_t_s=seconds_since(i.end_ns, start),
            detail=i.detail,
            size=i.size,
            unit=i.unit,
        )
        for i in issues
    )


def _clocks(result: AuditResult) -> tuple[ClockRow, ...]:
    return tuple(
        ClockRow(signal=name, topic=spec.topic, stamp=spec.stamp)
        for name, spec in result.profile.signals.items()
    )


def _mission(result: AuditResult, start: int) -> MissionSummary:
    runs = sorted(result.detection.runs, key=lambda r: (r.start_ns, r.skill, r.index))
    return MissionSummary(
        start_ns=start,
        end_ns=result.recording.end_ns,
        duration_s=seconds_since(result.recording.end_ns, start),
        runs=tuple(
            RunRow(
                skill=r.skill,
                task=r.task,
                index=r.index,
                start_t_s=seconds_since(r.start_ns, start),
                end_t_s=None if r.end_ns is None else seconds_since(r.end_ns, start),
                result=r.result,
                params=tuple(sorted((k, float(v)) for k, v in r.params.items())),
            )
            for r in runs
        ),
        topics=tuple(
            TopicRow(topic, msgtype, count)
            for topic, (msgtype, count) in sorted(result.signals.topics.items())
        ),
    )


def _level_name(code: int) -> str:
    return UNKNOWN if code < 0 else Level(code).name


def _not_run(result: AuditResult, name: str, start: int) -> SkillView:
    """A skill that never ran: one step over the recording with no score and no level."""
    spec = result.profile.skills[name]
    end = seconds_since(result.scores.end_ns, start)
    return SkillView(
        name=name,
        essential=spec.essential,
        tasks=tuple(t.name for t in result.profile.tasks if name in t.skills),
        max_score=None,
        worst_level=NOT_RUN,
        steps=(TimelineStep(0.0, max(end, 0.0), None, NOT_RUN, True, False, ""),),
        unknown=(),
        primitives=tuple(p.name for p in spec.primitives),
        worst=None,
        ran=False,
    )


def _skill(
    result: AuditResult,
    name: str,
    start: int,
    unknown: list[UnknownRow],
    *,
    ran: bool = True,
) -> SkillView:
    if not ran:
        return _not_run(result, name, start)
    scores: ScoreTimeline = result.scores
    values = np.asarray(scores.skills[name], dtype=np.float64)
    codes = np.asarray(scores.level_codes[name], dtype=np.int64)
    partial = np.asarray(scores.partial_unknown[name], dtype=bool)
    argmax = scores.argmax[name].tolist()
    times = [seconds_since(int(t), start) for t in scores.t_ns]
    end = seconds_since(scores.end_ns, start)
    raw: list[tuple[float, float | None, int, bool, str]] = []
    for i, t in enumerate(times):
        if 0 < i == len(times) - 1 and scores.t_ns[i] >= scores.end_ns:
            # The grid keeps a change point at the very end (a fault cleared, or an UNKNOWN
            # interval ended, at end_ns); that row holds for no time, so it is no step.
            continue
        value = float(values[i])
        score = None if math.isnan(value) else value
        row = (t, score, int(codes[i]), bool(partial[i]), str(argmax[i]))
        if raw and raw[-1][1:] == row[1:]:
            continue  # same step as before: the timeline grid is shared by every skill
        raw.append(row)
    steps = tuple(
        TimelineStep(
            t_s=t,
            end_t_s=raw[k + 1][0] if k + 1 < len(raw) else max(end, t),
            score=score,
            level=_level_name(code),
            unknown=score is None,
            partial_unknown=part,
            primitive=prim,
        )
        for k, (t, score, code, part, prim) in enumerate(raw)
    )
    known = [step.score for step in steps if step.score is not None]
    worst = scores.worst_level(name) if name in scores.assessed else None
    lossy = any(i.kind in _LOSSY for i in result.signals.integrity)
    if worst is Level.HIGH and lossy:
        worst = None  # High where read, but the file lost data: not High
    spec = result.profile.skills[name]
    return SkillView(
        name=name,
        essential=spec.essential,
        tasks=tuple(t.name for t in result.profile.tasks if name in t.skills),
        max_score=max(known) if known else None,
        worst_level=UNKNOWN if worst is None else worst.name,
        steps=steps,
        unknown=tuple(unknown),
        primitives=tuple(p.name for p in spec.primitives),
        worst=_worst_moment(scores, name, start, values),
    )


def _worst_moment(
    scores: ScoreTimeline, name: str, start: int, values: np.ndarray
) -> Decomposition | None:
    """R's factors at the first grid row where R is highest (rows that hold for no time skipped)."""
    rows = [i for i in range(len(values)) if scores.t_ns[i] < scores.end_ns or i == 0]
    known = [i for i in rows if not math.isnan(float(values[i])) and float(values[i]) > 0.0]
    if not known:
        return None
    top = max(float(values[i]) for i in known)
    at = next(i for i in known if float(values[i]) == top)
    cause = scores.causes[name][at]
    if cause is None:
        return None
    return decomposition(cause, seconds_since(int(scores.t_ns[at]), start))


def _thresholds(tr: TaskReplay) -> ThresholdsView:
    th = tr.thresholds
    return ThresholdsView(
        zcrit=float(th.zcrit),
        zzcrit=float(th.zzcrit),
        zmin=float(th.zmin),
        xcrit=float(th.xcrit),
        ycrit=float(th.ycrit),
        w=th.w,
    )


def _task(result: AuditResult, tr: TaskReplay, start: int, assessed: frozenset[str]) -> TaskView:
    profile = result.profile
    spec = next(t for t in profile.tasks if t.name == tr.task)
    counted = tuple(s for s in spec.skills if profile.skills[s].essential)
    modes = tr.modes(start, result.recording.end_ns)
    task_assessed = any(s in assessed for s in spec.skills)
    s_steps: list[tuple[float, float]] = []
    if task_assessed and tr.task in result.scores.tasks.columns:
        column = np.asarray(result.scores.tasks[tr.task], dtype=np.float64)
        for t_ns, value in zip(result.scores.t_ns, column, strict=True):
            if not s_steps or s_steps[-1][1] != float(value):
                s_steps.append((seconds_since(int(t_ns), start), float(value)))
    return TaskView(
        name=tr.task,
        skills=spec.skills,
        counted=counted,
        final_mode=tr.final_mode.value,
        abort_t_s=None if tr.abort_t_ns is None else seconds_since(tr.abort_t_ns, start),
        abort_reason=tr.abort_reason,
        thresholds=_thresholds(tr),
        modes=tuple(
            ModeInterval(seconds_since(a, start), seconds_since(b, start), mode.value)
            for a, b, mode in modes
        ),
        s_steps=tuple(s_steps),
        unknown_intervals=tuple(
            (seconds_since(a, start), seconds_since(b, start)) for a, b in tr.unknown_intervals
        ),
        assessed=task_assessed,
    )


def _advisory(
    result: AuditResult,
    tr: TaskReplay,
    seq: int,
    t_ns: int,
    level: Level,
    measure: str,
    ran: frozenset[str],
    assessed: frozenset[str],
) -> AdvisoryRow:
    """One advisory row; High on no data is shown as what it is (not run, or UNKNOWN)."""
    start = result.recording.start_ns
    skills = next(t.skills for t in result.profile.tasks if t.name == tr.task)
    name = level.name
    if not any(s in ran for s in skills):
        name, measure = NOT_RUN, "none (no skill of the task ran)"
    elif not any(s in assessed for s in skills):
        name, measure = UNKNOWN, "none (nothing assessed)"
    elif level is Level.HIGH and any(a <= t_ns < b for a, b in tr.unknown_intervals):
        name, measure = UNKNOWN, "none (some score UNKNOWN)"
    return AdvisoryRow(tr.task, seq, seconds_since(t_ns, start), name, measure)


_ANSWERING = {Guard.RECONFIG_SUCCESS, Guard.RECONFIG_FAIL, Guard.EXHAUSTED}


def _requests(tr: TaskReplay, start: int) -> tuple[list[RequestRow], list[OutcomeRow]]:
    """Pair a task's requests with the outcomes that answered them.

    The replay lists requests and outcomes separately. The machine has at most one open
    request, and an outcome answers it exactly when the outcome is processed while the machine
    is RECONFIGURING, which shows as a transition out of RECONFIGURING at the outcome's time
    with a reconfiguration guard. Outcomes without such a transition were ignored (an anomaly,
    or after the abort).
    """
    exits: dict[int, int] = {}
    for t in tr.transitions:
        if t.src is Mode.RECONFIGURING and t.guard in _ANSWERING:
            exits[t.t_ns] = exits.get(t.t_ns, 0) + 1
    answered: list[int | None] = []
    next_request = 0
    for t_ns, _success, _how in tr.outcomes:
        open_request = next_request < len(tr.requests) and tr.requests[next_request].t_ns <= t_ns
        if open_request and exits.get(t_ns, 0) > 0:
            exits[t_ns] -= 1
            answered.append(next_request)
            next_request += 1
        else:
            answered.append(None)
    by_request = {seq: k for k, seq in enumerate(answered) if seq is not None}
    requests: list[RequestRow] = []
    for seq, req in enumerate(tr.requests):
        k = by_request.get(seq)
        if k is not None:
            t_ns, success, how = tr.outcomes[k]
            outcome, outcome_t, decided = (
                "success" if success else "failure",
                seconds_since(t_ns, start),
                how,
            )
        else:
            aborted_after = tr.abort_t_ns is not None and tr.abort_t_ns >= req.t_ns
            outcome, outcome_t, decided = ("moot" if aborted_after else "pending"), None, None
        requests.append(
            RequestRow(
                task=tr.task,
                seq=seq,
                t_s=seconds_since(req.t_ns, start),
                skills=req.skills,
                scores=tuple(float(s) for s in req.scores),
                outcome=outcome,
                outcome_t_s=outcome_t,
                decided_by=decided,
            )
        )
    outcomes = [
        OutcomeRow(tr.task, k, seconds_since(t_ns, start), success, how, answered[k])
        for k, (t_ns, success, how) in enumerate(tr.outcomes)
    ]
    return requests, outcomes


def _onboard(result: AuditResult, d: ModeDisagreement, start: int) -> OnboardRow:
    scores = result.scores
    at = int(np.searchsorted(scores.t_ns, d.start_ns, side="right")) - 1
    task = np.asarray(scores.tasks[d.task], dtype=np.float64) if d.task in scores.tasks else None
    spec = next(t for t in result.profile.tasks if t.name == d.task)
    s_value = None if task is None or at < 0 or np.isnan(task[at]) else float(task[at])
    row = (
        np.asarray([scores.skills[s][at] for s in spec.skills], dtype=np.float64)
        if at >= 0
        else np.asarray([np.nan])
    )
    max_r = None if np.isnan(row).all() else float(np.nanmax(row))
    return OnboardRow(
        d.task,
        seconds_since(d.start_ns, start),
        seconds_since(d.end_ns, start),
        d.recorded,
        d.recomputed.value,
        s_value,
        max_r,
    )


def _fault(f: FaultRecord, peak: Cause | None, start: int) -> FaultRow:
    evidence: list[tuple[str, Scalar]] = []
    for key, item in sorted(f.evidence.items()):
        evidence.append((str(key), _scalar(item)))
    return FaultRow(
        id=f.id,
        skill=f.skill,
        primitive=f.primitive,
        rule=f.rule,
        persistence=f.persistence.name,
        source=f.source.value,
        chi=None if peak is None else int(peak.availability),
        score=None if peak is None else peak.score,
        level=UNKNOWN if peak is None else peak.level.name,
        raised_t_s=seconds_since(f.raised_ns, start),
        cleared_t_s=None if f.cleared_ns is None else seconds_since(f.cleared_ns, start),
        evidence=tuple(evidence),
        permanent_t_s=None if f.permanent_ns is None else seconds_since(f.permanent_ns, start),
        unit=f.unit,
    )


def _scalar(value: object) -> Scalar:
    """Evidence values as JSON-safe scalars: numpy numbers unwrapped, NaN and the rest as text."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        number = float(value)
        return number if math.isfinite(number) else str(number)
    return str(value)


def _unknown_rows(result: AuditResult, start: int) -> tuple[UnknownRow, ...]:
    rows = (
        UnknownRow(
            skill=u.skill,
            primitive=u.primitive,
            start_t_s=seconds_since(u.start_ns, start),
            end_t_s=seconds_since(u.end_ns, start),
            reason=u.reason,
        )
        for u in result.detection.unknown
    )
    return tuple(
        sorted(rows, key=lambda u: (u.start_t_s, u.skill, u.primitive, u.end_t_s, u.reason))
    )


def _unit_coefficients(profile: Profile) -> bool:
    return all(v == 1.0 for v in profile.model.coefficients.values())


def level_bands(cutpoints: tuple[float, float, float, float]) -> tuple[LevelBand, ...]:
    """Return the five level bands for the given cut points (MODEL.md 4.5).

    With integer cut points the labels use the paper's integer ranges (``Medium 6-20``);
    otherwise half-open intervals (``Medium (5, 20]``).

    Args:
        cutpoints: Upper bounds of High, Medium, Weak and Serious.
    """
    top = 120.0
    edges = [0.0, *(float(c) for c in cutpoints), max(top, float(cutpoints[-1]) + 1.0)]
    integral = all(float(c).is_integer() for c in edges)
    bands: list[LevelBand] = []
    for code, level in enumerate(Level):
        low, high = edges[code], edges[code + 1]
        name = level.name.capitalize()
        if integral:
            first = int(low) if code == 0 else int(low) + 1
            label = f"{name} {first}-{int(high)}"
        else:
            label = f"{name} ({low:g}, {high:g}]"
        bands.append(LevelBand(level.name, low, high, label))
    return tuple(bands)


def _provenance(result: AuditResult) -> Provenance:
    rec = result.recording
    sup = result.profile.supervisor
    supervisor: tuple[tuple[str, Scalar | None], ...] = (
        ("zcrit", float(sup.zcrit)),
        ("zzcrit", float(sup.zzcrit)),
        ("zmin", float(sup.zmin)),
        ("xcrit", float(sup.xcrit)),
        ("ycrit", float(sup.ycrit)),
        ("w", sup.w),
        ("abort_on_exhausted", sup.abort_on_exhausted),
        ("threshold_mode", sup.threshold_mode),
        ("percent_reference", None if sup.percent_reference is None else sup.percent_reference),
        ("reconfig_policy", sup.reconfig_policy),
        ("settle_s", float(sup.settle_s)),
        ("unknown_policy", sup.unknown_policy),
    )
    cut = result.profile.model.cutpoints
    model = result.profile.model
    return Provenance(
        tool_version=result.tool_version,
        recording_path=str(rec.path),
        recording_format=rec.format,
        recording_sha256=rec.sha256,
        recording_size_bytes=rec.size_bytes,
        start_ns=rec.start_ns,
        end_ns=rec.end_ns,
        profile_name=result.profile.name,
        profile_sha256=result.profile.sha256,
        profile_source=result.profile.source,
        supervisor=supervisor,
        cutpoints=(float(cut[0]), float(cut[1]), float(cut[2]), float(cut[3])),
        coefficients=tuple(
            sorted((k, float(v)) for k, v in result.profile.model.coefficients.items())
        ),
        model=(
            ("occurrence", model.occurrence),
            ("occurrence_rates_per_h", tuple(float(r) for r in model.occurrence_rates_per_h)),
            ("timeout_scope", model.timeout_scope),
            ("dedupe_shared_faults", model.dedupe_shared_faults),
        ),
    )
