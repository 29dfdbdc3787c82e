"""Fault records: what the detectors rebuild from a recording and the model scores."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from safety_audit.domains import Availability, FaultSource, Persistence

__all__ = ["Detection", "FaultRecord", "ReconfigOutcome", "RecordedMode", "SkillRun", "Unknown"]

Evidence = Mapping[str, float | int | str]


@dataclass(frozen=True, slots=True)
class SkillRun:
    """One execution of a skill, from its skill_start to its skill_end event.

    Attributes:
        skill: Skill name.
        task: Task name from the event.
        index: 0-based execution count over the recording.
        start_ns: skill_start log time. [ns]
        end_ns: skill_end log time, or None when the recording ends first. [ns]
        params: Resolved parameters (event values over profile defaults), units in the names.
        result: ``success``, ``failure``, ``aborted``, or None.
    """

    skill: str
    task: str
    index: int
    start_ns: int
    end_ns: int | None
    params: Mapping[str, float]
    result: str | None = None


@dataclass(frozen=True, slots=True)
class FaultRecord:
    """One fault on one primitive, active from ``raised_ns`` until ``cleared_ns``.

    Attributes:
        id: Stable id, ``F001``... in raise order.
        skill: Skill whose primitive failed.
        primitive: The primitive.
        rule: The detector rule that raised it (``p1_distance``, ``timeout``...).
        persistence: INTERMITTENT or PERMANENT.
        source: Hardware, software or unknown.
        raised_ns: When it became active. [ns]
        cleared_ns: When it cleared, or None while active at the end of the recording. [ns]
        chi: Explicit availability; None to take it from the primitive's chi_by_source.
        evidence: Values that decided it (names carry units), including what decided the source.
        permanent_ns: For a PERMANENT fault that began intermittent, when it became permanent
            (it scores as intermittent before). None: permanent, or intermittent, throughout. [ns]
        chi_steps: χ from each time on, as the redundancy left changes while it is active;
            overrides ``chi`` from the first step on. [ns]
        unit: ``resource.unit`` the fault takes out while it is active, if any.
        episode: 1-based count of this rule's episodes on the primitive.
    """

    id: str
    skill: str
    primitive: str
    rule: str
    persistence: Persistence
    source: FaultSource
    raised_ns: int
    cleared_ns: int | None
    chi: Availability | None = None
    evidence: Evidence = field(default_factory=dict)
    permanent_ns: int | None = None
    chi_steps: tuple[tuple[int, Availability], ...] = ()
    unit: str | None = None
    episode: int = 1


@dataclass(frozen=True, slots=True)
class Unknown:
    """An interval over which a primitive cannot be assessed (missing or stale inputs).

    Attributes:
        skill: Skill name.
        primitive: Primitive name.
        start_ns: Start. [ns]
        end_ns: End. [ns]
        reason: Which input is missing or stale.
    """

    skill: str
    primitive: str
    start_ns: int
    end_ns: int
    reason: str


@dataclass(frozen=True, slots=True)
class ReconfigOutcome:
    """A reconfiguration outcome logged by the robot."""

    t_ns: int
    success: bool


@dataclass(frozen=True, slots=True)
class RecordedMode:
    """A mode the onboard supervisor logged."""

    t_ns: int
    mode: str


@dataclass(frozen=True, slots=True)
class Detection:
    """Everything the detectors rebuilt from one recording.

    Attributes:
        faults: Fault records sorted by (raised_ns, skill, primitive, id).
        unknown: Intervals where a primitive cannot be assessed.
        runs: Skill executions, in time order.
        reconfig_outcomes: Logged reconfiguration outcomes, where the profile maps them.
        recorded_modes: The onboard supervisor's logged modes, where the recording has them.
    """

    faults: tuple[FaultRecord, ...]
    unknown: tuple[Unknown, ...] = ()
    runs: tuple[SkillRun, ...] = ()
    reconfig_outcomes: tuple[ReconfigOutcome, ...] = ()
    recorded_modes: tuple[RecordedMode, ...] = ()
