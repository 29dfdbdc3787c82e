"""Stage one of the report: an audit result condensed into plain, sorted, frozen data.

:func:`build_report` is pure. It knows nothing of HTML; the renderers and the JSON result read
only what it returns. Every time in the report data is seconds since the recording's first
message (log time), and every table is sorted by an explicit key, so two runs over the same
inputs give the same data in the same order.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from safety_audit.model.score import Level
from safety_audit.readers._types import IntegrityKind
from safety_audit.reports._decompose import Decomposition, decomposition
from safety_audit.reports._format import SCORE_PLACES_REAL, seconds_since
from safety_audit.reports._trajectory import MapMarker, TrackView, TrajectoryView, trajectory
from safety_audit.supervisor.machine import Guard, Mode

if TYPE_CHECKING:
    from safety_audit.audit import AuditResult
    from safety_audit.detectors._records import FaultRecord
    from safety_audit.model import Cause
    from safety_audit.model.timeline import ScoreTimeline
    from safety_audit.profile import Profile
    from safety_audit.supervisor.onboard import ModeDisagreement
    from safety_audit.supervisor.replay import TaskReplay

__all__ = [
    "AdvisoryRow",
    "AnomalyRow",
    "Decomposition",
    "FactorRow",
    "FaultRow",
    "IntegrityRow",
    "LevelBand",
    "MapMarker",
    "MissionSummary",
    "ModeInterval",
    "OutcomeRow",
    "PolicyView",
    "Provenance",
    "ReportData",
    "RequestRow",
    "RunRow",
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
]

UNKNOWN = "UNKNOWN"
"""The level name of a score that could not be assessed."""

_LOSSY = (IntegrityKind.UNREADABLE, IntegrityKind.TRUNCATED, IntegrityKind.DECODE_ERROR)
"""Integrity findings that lose data: a level of High over what was read is not High."""

NOT_RUN = "NOT_RUN"
"""The level name of a skill that never ran: no score, no level, never High (MODEL.md 4.6)."""

Scalar = float | int | str


@dataclass(frozen=True, slots=True)
class VerdictView:
    """The verdict, as the top of the report shows it.

    Attributes:
        status: ``abort`` (red), ``ok`` (green) or ``unassessable`` (amber: no abort found, but
            part of the recording could not be assessed).
        final_mode: The supervisor's final mode (the aborted task's, else the first task's).
        aborted: Whether the supervisor would have aborted the mission.
        abort_task: The task that aborted first, or None.
        abort_t_s: When, since the recording start, or None. [s]
        abort_reason: The abort guard and its numbers, or None.
        worst_level: Worst level name over the skills that ran, or ``UNKNOWN`` (nothing
            assessed, or only High with gaps): never High on missing data.
        assessable: False when some primitive was UNKNOWN or the file was lossy.
        not_assessed: Why not, one line each, most important first.
        nothing_assessed: No skill could be assessed at any time (``final_mode`` and
            ``aborted`` then describe a replay on no data).
        not_run: Skills that never ran, in profile order.
    """

    status: str
    final_mode: str
    aborted: bool
    abort_task: str | None
    abort_t_s: float | None
    abort_reason: str | None
    worst_level: str
    assessable: bool
    not_assessed: tuple[str, ...]
    nothing_assessed: bool
    not_run: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class IntegrityRow:
    """One data-integrity finding.

    Attributes:
        kind: The :class:`~safety_audit.readers._types.IntegrityKind` value.
        topic: The topic ('' for the whole file); untrusted text, kept verbatim.
        start_t_s: Start of the affected interval since the recording start. [s]
        end_t_s: End of the affected interval. [s]
        detail: Untrusted text from the reader, kept verbatim.
    """

    kind: str
    topic: str
    start_t_s: float
    end_t_s: float
    detail: str

    @property
    def duration_s(self) -> float:
        """Length of the affected interval, in seconds."""
        return self.end_t_s - self.start_t_s


@dataclass(frozen=True, slots=True)
class RunRow:
    """One execution of a skill.

    Attributes:
        skill: Skill name.
        task: Task name.
        index: 0-based execution count.
        start_t_s: skill_start. [s]
        end_t_s: skill_end, or None when the recording ends first. [s]
        result: ``success``, ``failure``, ``aborted`` or None.
        params: Resolved parameters, sorted by name (units in the names).
    """

    skill: str
    task: str
    index: int
    start_t_s: float
    end_t_s: float | None
    result: str | None
    params: tuple[tuple[str, float], ...]


@dataclass(frozen=True, slots=True)
class TopicRow:
    """One topic of the recording: its message type and message count."""

    topic: str
    msgtype: str
    count: int


@dataclass(frozen=True, slots=True)
class MissionSummary:
    """What the recording covers.

    Attributes:
        start_ns: First message, log time. [ns]
        end_ns: Last message, log time. [ns]
        duration_s: end - start. [s]
        runs: Skill executions by (start, skill, index).
        topics: Topics by name.
        distance_m: Distance travelled along ``distance_source``'s track, or None without a
            position track. [m]
        distance_source: The signal it was measured on ('' when None).
    """

    start_ns: int
    end_ns: int
    duration_s: float
    runs: tuple[RunRow, ...]
    topics: tuple[TopicRow, ...]
    distance_m: float | None = None
    distance_source: str = ""


@dataclass(frozen=True, slots=True)
class TimelineStep:
    """One step of a skill's safety state R; holds from ``t_s`` until ``end_t_s``.

    Attributes:
        t_s: Start of the step. [s]
        end_t_s: End of the step (the next step's start, or the recording end). [s]
        score: R, or None where UNKNOWN or the skill never ran.
        level: Level name, ``UNKNOWN``, or ``NOT_RUN`` for a skill that never ran.
        unknown: R is UNKNOWN (some primitive UNKNOWN and no known fault), or not run.
        partial_unknown: Some primitive is UNKNOWN (R may be a lower bound).
        primitive: The primitive giving R ('' when R is 0 or UNKNOWN).
    """

    t_s: float
    end_t_s: float
    score: float | None
    level: str
    unknown: bool
    partial_unknown: bool
    primitive: str


@dataclass(frozen=True, slots=True)
class UnknownRow:
    """An interval over which a primitive could not be assessed.

    Attributes:
        skill: Skill name.
        primitive: Primitive name.
        start_t_s: Start. [s]
        end_t_s: End. [s]
        reason: Which input was missing or stale.
    """

    skill: str
    primitive: str
    start_t_s: float
    end_t_s: float
    reason: str


@dataclass(frozen=True, slots=True)
class SkillView:
    """One skill's safety state over the recording.

    Attributes:
        name: Skill name.
        essential: Whether it counts in its tasks' S.
        tasks: The tasks it belongs to, in profile order.
        max_score: Highest known R, or None when never assessed or never run.
        worst_level: Worst level name, ``UNKNOWN`` (never assessed while it ran, or only High
            with gaps), or ``NOT_RUN`` (it never ran).
        steps: The step function of R, consecutive equal steps merged.
        unknown: Its UNKNOWN intervals by (start, primitive, end).
        primitives: Its primitives, in id order.
        worst: R at the first moment it reached its maximum, split into its factors; None when
            R never rose above 0.
        ran: False when the skill never ran (no execution, no fault): "not run".
    """

    name: str
    essential: bool
    tasks: tuple[str, ...]
    max_score: float | None
    worst_level: str
    steps: tuple[TimelineStep, ...]
    unknown: tuple[UnknownRow, ...]
    primitives: tuple[str, ...] = ()
    worst: Decomposition | None = None
    ran: bool = True


@dataclass(frozen=True, slots=True)
class ModeInterval:
    """The supervisor's mode over [start_t_s, end_t_s), in seconds."""

    start_t_s: float
    end_t_s: float
    mode: str


@dataclass(frozen=True, slots=True)
class ThresholdsView:
    """A task's supervisor thresholds, absolute (percent mode resolved).

    Attributes:
        zcrit: Single-skill abort threshold on R.
        zzcrit: Cumulative abort threshold on S.
        zmin: Above it reconfigure, at or below re-evaluate (on S).
        xcrit: Above it enter Fault Mode (on S).
        ycrit: Below it return to Normal (on S).
        w: Failed reconfigurations allowed per fault episode.
    """

    zcrit: float
    zzcrit: float
    zmin: float
    xcrit: float
    ycrit: float
    w: int


@dataclass(frozen=True, slots=True)
class TaskView:
    """One task's supervisor replay.

    Attributes:
        name: Task name.
        skills: Its skills, in profile order.
        counted: The essential skills whose R adds up to S.
        final_mode: Mode at the end of the recording.
        abort_t_s: First abort, or None. [s]
        abort_reason: First abort's guard and numbers, or None.
        thresholds: Its absolute thresholds.
        modes: Mode intervals covering the recording.
        s_steps: (t [s], S) where the model's S changes (UNKNOWN counted as 0); empty when no
            skill of the task was assessed (an S of 0 on no data is no score).
        unknown_intervals: (start, end) [s] where the replay entered some R by unknown_policy.
        assessed: False when no skill of the task was assessed while it ran (none ran, or
            all were UNKNOWN): its modes are a replay on no data.
    """

    name: str
    skills: tuple[str, ...]
    counted: tuple[str, ...]
    final_mode: str
    abort_t_s: float | None
    abort_reason: str | None
    thresholds: ThresholdsView
    modes: tuple[ModeInterval, ...]
    s_steps: tuple[tuple[float, float], ...]
    unknown_intervals: tuple[tuple[float, float], ...]
    assessed: bool = True


@dataclass(frozen=True, slots=True)
class TransitionRow:
    """One mode change of a task's supervisor.

    Attributes:
        task: Task name.
        seq: Position in the task's transition sequence (orders same-time transitions).
        t_s: Time of the event that caused it. [s]
        src: Mode before.
        dst: Mode after.
        guard: Guard name.
        s: Cumulative score S.
        max_r: The worst skill's R.
        skill: The worst skill ('' when every R is 0).
        fails: Failed reconfigurations in the current episode.
    """

    task: str
    seq: int
    t_s: float
    src: str
    dst: str
    guard: str
    s: float
    max_r: float
    skill: str
    fails: int


@dataclass(frozen=True, slots=True)
class RequestRow:
    """A reconfiguration request and its outcome.

    Attributes:
        task: Task name.
        seq: Position in the task's request sequence.
        t_s: When it was requested. [s]
        skills: Skills to reconfigure, R descending (ties by id).
        scores: Their R at the request.
        outcome: ``success``, ``failure``, ``pending`` (the recording ended first) or ``moot``
            (the mission aborted first).
        outcome_t_s: When the outcome arrived, or None. [s]
        decided_by: How the outcome was decided (``logged``, ``score_drop``...), or None.
    """

    task: str
    seq: int
    t_s: float
    skills: tuple[str, ...]
    scores: tuple[float, ...]
    outcome: str
    outcome_t_s: float | None
    decided_by: str | None


@dataclass(frozen=True, slots=True)
class OutcomeRow:
    """A reconfiguration outcome fed to the supervisor.

    Attributes:
        task: Task name.
        seq: Position in the task's outcome sequence.
        t_s: When. [s]
        success: The outcome.
        decided_by: ``logged`` or the replay policy that decided it.
        request_seq: The request it answered, or None when the supervisor ignored it.
    """

    task: str
    seq: int
    t_s: float
    success: bool
    decided_by: str
    request_seq: int | None


@dataclass(frozen=True, slots=True)
class AnomalyRow:
    """An event the supervisor could not use. Times in [s]."""

    task: str
    seq: int
    t_s: float
    kind: str
    detail: str


@dataclass(frozen=True, slots=True)
class AdvisoryRow:
    """§3.3's decision primitive for the worst skill's level, where it changed (advisory only).

    Attributes:
        task: Task name.
        seq: Position in the task's advisory sequence.
        t_s: When. [s]
        level: Worst skill's level name; ``NOT_RUN`` when no skill of the task ran, ``UNKNOWN``
            when none was assessed or the level is High while some score was UNKNOWN.
        measure: The decision primitive.
    """

    task: str
    seq: int
    t_s: float
    level: str
    measure: str


@dataclass(frozen=True, slots=True)
class FaultRow:
    """One fault record with its score.

    Attributes:
        id: Fault id.
        skill: Skill.
        primitive: Primitive.
        rule: Detector rule that raised it.
        persistence: ``INTERMITTENT`` or ``PERMANENT``.
        source: ``hardware``, ``software`` or ``unknown``.
        chi: χ at the fault's worst moment (explicit, from the redundancy left, or from the
            primitive's table), or None for an unknown primitive.
        score: Υ × (χ + ψ) of this fault at its worst moment, or None for an unknown primitive.
        level: Level name of that score, or ``UNKNOWN``.
        raised_t_s: When it became active. [s]
        cleared_t_s: When it cleared, or None while active at the end. [s]
        evidence: (name, value) pairs sorted by name; strings are untrusted and kept verbatim.
        permanent_t_s: When an intermittent fault became permanent, or None. [s]
        unit: ``resource.unit`` it took out, or None.
    """

    id: str
    skill: str
    primitive: str
    rule: str
    persistence: str
    source: str
    chi: int | None
    score: float | None
    level: str
    raised_t_s: float
    cleared_t_s: float | None
    evidence: tuple[tuple[str, Scalar], ...]
    permanent_t_s: float | None = None
    unit: str | None = None


@dataclass(frozen=True, slots=True)
class LevelBand:
    """One safety level's band of scores, for figures and legends.

    Attributes:
        level: Level name.
        low: Lower edge (exclusive except for the first band).
        high: Upper edge (inclusive).
        label: Human label, for example ``Medium 6-20``.
    """

    level: str
    low: float
    high: float
    label: str


@dataclass(frozen=True, slots=True)
class PolicyView:
    """The replay's declared policies (MODEL.md 6.3, 6.6).

    Attributes:
        reconfig: Reconfiguration-outcome policy actually used (never ``auto``).
        reconfig_configured: As the profile states it (may be ``auto``).
        settle_s: Settling time of ``score_drop``. [s]
        unknown: How UNKNOWN scores entered the replay (``hold`` or ``worst``).
        abort_on_exhausted: Abort instead of holding when W is used up.
        threshold_mode: ``absolute`` or ``percent``.
        timeout_scope: Which primitives become permanent at /timeout.
    """

    reconfig: str
    reconfig_configured: str
    settle_s: float
    unknown: str
    abort_on_exhausted: bool
    threshold_mode: str
    timeout_scope: str


@dataclass(frozen=True, slots=True)
class Provenance:
    """Where the result came from, so it can be reproduced.

    Attributes:
        tool_version: safety-audit version.
        recording_path: As given by the user.
        recording_format: ``mcap``, ``ros2`` or ``ros1``.
        recording_sha256: SHA-256 of the recording.
        recording_size_bytes: Size on disk. [B]
        start_ns: First message, log time. [ns]
        end_ns: Last message, log time. [ns]
        profile_name: Profile name.
        profile_sha256: SHA-256 of the profile's YAML text.
        profile_source: Where the profile was read from.
        supervisor: The profile's supervisor parameters as (name, value), in MODEL.md 4.7 order.
        cutpoints: Level cut points.
        coefficients: Scoring coefficients by name.
        model: The profile's other scoring options as (name, value).
    """

    tool_version: str
    recording_path: str
    recording_format: str
    recording_sha256: str
    recording_size_bytes: int
    start_ns: int
    end_ns: int
    profile_name: str
    profile_sha256: str
    profile_source: str
    supervisor: tuple[tuple[str, Scalar | None], ...]
    cutpoints: tuple[float, float, float, float]
    coefficients: tuple[tuple[str, float], ...]
    model: tuple[tuple[str, Scalar | tuple[float, ...]], ...] = ()


@dataclass(frozen=True, slots=True)
class FactorRow:
    """A primitive's static factors, as the profile declares them and as the scores used them.

    Attributes:
        skill: Skill.
        primitive: Primitive.
        severity: Severity (0, 2 or 6).
        extent: Extent (1 or 2).
        occurrence: Declared occurrence (1 to 4).
        occurrence_used: Occurrence the scores used (the observed one under
            ``model.occurrence: observed``).
        chi_by_source: χ of a fault of each source, by source name.
        inputs: Signals whose absence makes it UNKNOWN.
        monitors: Its generic monitors, as ``name (kind)``.
    """

    skill: str
    primitive: str
    severity: int
    extent: int
    occurrence: int
    occurrence_used: int
    chi_by_source: tuple[tuple[str, int], ...]
    inputs: tuple[str, ...]
    monitors: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class OnboardRow:
    """An interval where the robot's recorded mode differs from the recomputed one.

    Attributes:
        task: Task whose recomputed mode it is.
        start_t_s: Start. [s]
        end_t_s: End. [s]
        recorded: The mode the robot recorded (untrusted text, escaped on output).
        recomputed: The replay's mode.
        s: The task's S at the start, or None where UNKNOWN.
        max_r: The highest skill R of the task at the start, or None where UNKNOWN.
    """

    task: str
    start_t_s: float
    end_t_s: float
    recorded: str
    recomputed: str
    s: float | None
    max_r: float | None


@dataclass(frozen=True, slots=True)
class OccurrenceRow:
    """A primitive's declared and observed occurrence (see :mod:`safety_audit.model.occurrence`).

    Attributes:
        skill: Skill.
        primitive: Primitive.
        declared: Declared level name.
        observed: Observed level name, or None when the skill never ran.
        episodes: Fault episodes raised on it.
        skill_s: Its skill's running time. [s]
        rate_per_h: Episodes per hour of skill time, or None. [1/h]
        worse_than_declared: Observed above declared.
    """

    skill: str
    primitive: str
    declared: str
    observed: str | None
    episodes: int
    skill_s: float
    rate_per_h: float | None
    worse_than_declared: bool


@dataclass(frozen=True, slots=True)
class ReportData:
    """Everything a report shows, as plain data.

    Attributes:
        verdict: The verdict.
        integrity: Data-integrity findings by (kind order, start, end, topic, detail).
        mission: Duration, skill runs and topics.
        skills: One per skill, in id order.
        tasks: One per task, in profile order.
        transitions: By (time, task order, sequence).
        requests: By (time, task order, sequence).
        outcomes: By (time, task order, sequence).
        anomalies: By (time, task order, sequence).
        advisory: By (time, task order, sequence).
        faults: By (raised, skill, primitive, id).
        onboard_recorded: Whether the recording carries the onboard supervisor's mode.
        onboard: Where that mode differs from the recomputed one, by (start, task).
        occurrence: Declared and observed occurrence per primitive, in skill then id order.
        occurrence_scoring: Which of the two the scores use (``declared`` or ``observed``).
        unknown: UNKNOWN intervals by (start, skill, primitive, end, reason).
        policy: The replay's policies.
        provenance: Tool, recording and profile identity.
        bands: The five level bands, High first.
        score_places: Decimal places for scores (0 while every coefficient is 1).
        trajectory: The map: odometry and GNSS tracks, mode changes and fault onsets.
        factors: Every primitive's factors, in skill then id order.
    """

    verdict: VerdictView
    integrity: tuple[IntegrityRow, ...]
    mission: MissionSummary
    skills: tuple[SkillView, ...]
    tasks: tuple[TaskView, ...]
    transitions: tuple[TransitionRow, ...]
    requests: tuple[RequestRow, ...]
    outcomes: tuple[OutcomeRow, ...]
    anomalies: tuple[AnomalyRow, ...]
    advisory: tuple[AdvisoryRow, ...]
    faults: tuple[FaultRow, ...]
    onboard_recorded: bool
    onboard: tuple[OnboardRow, ...]
    occurrence: tuple[OccurrenceRow, ...]
    occurrence_scoring: str
    unknown: tuple[UnknownRow, ...]
    policy: PolicyView
    provenance: Provenance
    bands: tuple[LevelBand, ...]
    score_places: int
    trajectory: TrajectoryView
    factors: tuple[FactorRow, ...]


def build_report(result: AuditResult) -> ReportData:
    """Condense an audit result into report data (no HTML, no I/O).

    Args:
        result: The audit result.

    Returns:
        The report data; times in seconds since ``result.recording.start_ns``.

    Every score, level, factor and threshold comes from the model's and the supervisor's
    results as they carry them (``result.scores``, ``result.replay``); nothing is scored again.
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
        )
        for i in issues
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
    values = scores.skills[name].to_numpy(dtype=np.float64)
    codes = scores.level_codes[name].to_numpy(dtype=np.int64)
    partial = scores.partial_unknown[name].to_numpy(dtype=bool)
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
        column = result.scores.tasks[tr.task].to_numpy(dtype=np.float64)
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
    task = scores.tasks[d.task].to_numpy(dtype=np.float64) if d.task in scores.tasks else None
    spec = next(t for t in result.profile.tasks if t.name == d.task)
    skills = scores.skills[list(spec.skills)].to_numpy(dtype=np.float64)
    s_value = None if task is None or at < 0 or np.isnan(task[at]) else float(task[at])
    row = skills[at] if at >= 0 else np.asarray([np.nan])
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
