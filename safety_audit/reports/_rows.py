"""The report data's rows and views: plain, frozen records, one per table row or section.

:func:`safety_audit.reports._data.build_report` fills them from an audit result; the renderers
and the JSON result read them. Times are seconds since the recording's first message.
"""

from __future__ import annotations

from dataclasses import dataclass

from safety_audit.reports._decompose import Decomposition
from safety_audit.reports._trajectory import TrajectoryView

__all__ = [
    "NOT_RUN",
    "UNKNOWN",
    "AdvisoryRow",
    "AnomalyRow",
    "FactorRow",
    "FaultRow",
    "IntegrityRow",
    "LevelBand",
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
    "Scalar",
    "SkillView",
    "TaskView",
    "ThresholdsView",
    "TimelineStep",
    "TopicRow",
    "TransitionRow",
    "UnknownRow",
    "VerdictView",
]

UNKNOWN = "UNKNOWN"
"""The level name of a score that could not be assessed."""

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
        size: The finding's size in ``unit`` (the clock findings: offset, drift, jump, step
            back, count), or None.
        unit: ``s``, ``s/h``, ``messages``, or '' without a size.
    """

    kind: str
    topic: str
    start_t_s: float
    end_t_s: float
    detail: str
    size: float | None = None
    unit: str = ""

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
class ClockRow:
    """Which clock one signal's frame is indexed by (and its checks' times are on).

    Attributes:
        signal: The profile's signal name.
        topic: Its topic; untrusted text, kept verbatim.
        stamp: ``log`` (the recording's log time) or ``header`` (the message's header stamp).
    """

    signal: str
    topic: str
    stamp: str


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
        clocks: Which clock each signal used, in profile order.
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
    clocks: tuple[ClockRow, ...] = ()
