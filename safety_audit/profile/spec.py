"""The profile's schema: frozen dataclasses a validated profile is made of, and its vocabularies.

`safety_audit.profile.load` reads a YAML file into them; `safety_audit.profile.sections` holds
the parser of each section.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from safety_audit.domains import (
    Availability,
    Extent,
    FaultSource,
    Occurrence,
    Severity,
)
from safety_audit.profile.yamlio import Issue

ReconfigPolicy = Literal["auto", "logged", "assume_success", "assume_failure", "score_drop"]
UnknownPolicy = Literal["hold", "worst"]
TimeoutScope = Literal["all", "active_only"]
ThresholdMode = Literal["absolute", "percent"]

MONITOR_RULES: Mapping[str, tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]] = {
    "limit": (("x",), (), ("lo", "hi")),
    "floor": (("x",), ("minimum",), ()),
    "rate": (("x",), ("max_rate",), ("wrap",)),
    "trend": (("x",), ("window_s", "margin"), ("floor",)),
    "watchdog": (("signal",), (), ("factor",)),
    "cross_check": (("a", "b"), ("tolerance",), ("max_age_s", "wrap")),
    "distance_check": (("a", "b"), ("tolerance_m",), ("max_age_s",)),
    "tracking": (("command", "feedback"), ("tolerance",), ("max_age_s", "min_command")),
    "frozen": (("x", "reference"), ("window_s", "tolerance", "min_motion"), ("max_age_s", "wrap")),
}
"""Per generic rule: its input roles, required and optional numeric parameters."""

OPTIONAL_ROLES: Mapping[str, tuple[str, ...]] = {"frozen": ("y",)}
"""Per generic rule: input roles it may be given (``signal.column``), beside its required ones."""

SIGNAL_ROLES = {"watchdog": ("signal",), "distance_check": ("a", "b")}
"""Roles that name a whole signal rather than ``signal.column``."""

SIGNED_PARAMS = {"lo", "hi", "minimum", "margin", "floor"}
"""Parameters that may be zero or negative; every other one must be > 0."""

DERIVED_COLUMNS: Mapping[str, tuple[str, ...]] = {
    "yaw_rad": ("qz", "qw"),
    "yaw_from_heading_rad": ("heading_deg",),
    "east_m": ("lat_deg", "lon_deg"),
    "north_m": ("lat_deg", "lon_deg"),
    "accel_mps2": ("vx_mps",),
}
"""Columns a monitor may read that are computed from declared ones: ENU yaw from a planar
quaternion; ENU yaw from a compass heading (0 north, clockwise); east and north metres of a
fix from the recording's first fix (the first of the fix signals, by name, that has one);
surge acceleration from a speed, by a centred difference over half a second."""

SKILL_PARAM_KEYS = (
    "tolerance_m",
    "tolerance_deg",
    "vn_mps",
    "timeout_s",
    "p1_s",
    "p2_s",
    "a_max_mps2",
)


@dataclass(frozen=True, slots=True)
class SignalSpec:
    """Where one canonical signal lives in a recording.

    Attributes:
        name: Canonical signal name (``odom``, ``gps1``...).
        topic: Topic name in the recording.
        msgtype: ROS 2 spelling of the message type (``nav_msgs/msg/Odometry``).
        fields: Column name to attribute path in the decoded message (``data[0]`` indexes).
        period_s: Expected period; a longer silence is a gap. None for event topics. [s]
        required: Whether a recording without this topic is missing data.
        stamp: ``log`` for the recording's log time, ``header`` for the message header stamp.
    """

    name: str
    topic: str
    msgtype: str
    fields: Mapping[str, str]
    period_s: float | None = None
    required: bool = True
    stamp: Literal["log", "header"] = "log"


@dataclass(frozen=True, slots=True)
class ResourceSpec:
    """Interchangeable units a primitive depends on, and how many it needs (paper §3.2, χ).

    χ of a fault follows what is still healthy: more than ``need`` units healthy is Redundant,
    exactly ``need`` is Eminent (one more failure removes the service), fewer is Singular. With
    the paper's four motors and ``need: 2``: one lost is Redundant, two lost Eminent, and a
    power fault taking all four Singular.

    Attributes:
        name: snake_case id.
        units: The units (``gps1``, ``gps2``).
        need: How many must be healthy for the service to exist at all.
    """

    name: str
    units: tuple[str, ...]
    need: int = 1


@dataclass(frozen=True, slots=True)
class MonitorSpec:
    """One generic safety rule bound to a primitive (see ``safety_audit.detectors.generic``).

    Attributes:
        rule: ``limit``, ``floor``, ``rate``, ``trend``, ``watchdog``, ``cross_check``,
            ``distance_check`` or ``tracking``.
        name: Rule id in the fault records (``rule`` unless the profile names it).
        refs: The rule's inputs by role: ``x``, ``a``/``b``, ``command``/``feedback`` to
            ``(signal, column)``; ``signal`` to ``(signal, "")`` for a watchdog or a whole fix.
        params: The rule's numeric parameters, units in the names.
        source: The fault source a raised episode is attributed to.
        unit: ``resource.unit`` a raised episode takes out of its resource, if any; a bare
            ``resource`` takes all its units out (a disagreement that corrupts what the units
            make together, whichever unit is wrong).
        confirm_s: How long the condition must hold before the fault is raised. [s]
        heal_s: How long it must be gone before the fault clears. [s]
        permanent_after_s: An episode lasting this long becomes permanent. [s]
    """

    rule: str
    name: str
    refs: Mapping[str, tuple[str, str]]
    params: Mapping[str, float]
    source: FaultSource = FaultSource.HARDWARE
    unit: str | None = None
    confirm_s: float = 0.0
    heal_s: float = 0.0
    permanent_after_s: float | None = None


@dataclass(frozen=True, slots=True)
class PrimitiveSpec:
    """One primitive of a skill with its static factors (paper §3.2).

    Attributes:
        name: snake_case id, unique in its skill.
        severity: Functional severity.
        extent: Isolated or external.
        occurrence: Static occurrence level.
        chi_by_source: χ for a fault of each source; an unknown source not listed is Singular.
        inputs: Signals the primitive's detectors need; when any is missing or stale the
            primitive is UNKNOWN over that interval.
        resources: Resources whose healthy units decide χ over time.
        monitors: Generic safety rules that raise its faults.
        feeds: Skills, or ``skill.primitive``, whose own rules read what this primitive
            provides (Localization's position feeds ``goto.line``): its hardware faults are the
            source of theirs while they overlap, and while it has no redundancy left (Singular)
            the fed primitive is impaired too.
    """

    name: str
    severity: Severity
    extent: Extent
    occurrence: Occurrence
    chi_by_source: Mapping[FaultSource, Availability]
    inputs: tuple[str, ...] = ()
    resources: tuple[str, ...] = ()
    monitors: tuple[MonitorSpec, ...] = ()
    feeds: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class SkillSpec:
    """One operational skill.

    Attributes:
        name: snake_case id (``goto``).
        essential: Whether the skill counts in the task's cumulative score S.
        primitives: Its primitives, in id order for tie-breaking.
        params: Default skill parameters for recordings whose events lack them.
        active: ``events``: the skill runs from each skill_start to its skill_end event;
            ``always``: it runs over the whole recording (localisation, the link, energy).
        pinned: Parameters set by an override (``goto.p1_s=6``): a what-if, so they win over
            the recording's skill_start values, which otherwise win over ``params``.
    """

    name: str
    essential: bool
    primitives: tuple[PrimitiveSpec, ...]
    params: Mapping[str, float]
    active: Literal["events", "always"] = "events"
    pinned: frozenset[str] = frozenset()

    def primitive(self, name: str) -> PrimitiveSpec:
        """Return the primitive called ``name``.

        Raises:
            KeyError: The skill has no such primitive.
        """
        for prim in self.primitives:
            if prim.name == name:
                return prim
        raise KeyError(name)


@dataclass(frozen=True, slots=True)
class TaskSpec:
    """A task: the skills whose scores add up to its S."""

    name: str
    skills: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class SupervisorParams:
    """The fault-supervision parameters (MODEL.md 4.7), absolute scores by default.

    Attributes:
        zcrit: Fatal threshold for a single skill's R.
        zzcrit: Mission-abort threshold for S.
        zmin: Above it, reconfigure; at or below, re-evaluate Fault Mode (E6).
        xcrit: Above it, enter Fault Mode.
        ycrit: Below it, return to Normal.
        w: Failed reconfigurations allowed in one fault episode.
        abort_on_exhausted: Abort instead of holding when W is used up (MODEL.md 6.1).
        threshold_mode: ``absolute``, or ``percent`` of ``percent_reference`` (E9).
        percent_reference: Reference for percent mode; default 120 × counted skills.
        reconfig_policy: How a replay decides a reconfiguration's outcome (MODEL.md 6.3);
            ``auto`` is ``logged`` where the profile maps ``reconfig_result``, else ``score_drop``.
        settle_s: Time a reconfiguration has to lower its skill's score under ``score_drop``. [s]
        unknown_policy: How UNKNOWN scores enter the replay (MODEL.md 6.6).
    """

    zcrit: float = 61
    zzcrit: float = 61
    zmin: float = 42
    xcrit: float = 20
    ycrit: float = 11
    w: int = 1
    abort_on_exhausted: bool = False
    threshold_mode: ThresholdMode = "absolute"
    percent_reference: float | None = None
    reconfig_policy: ReconfigPolicy = "auto"
    settle_s: float = 10.0
    unknown_policy: UnknownPolicy = "hold"


@dataclass(frozen=True, slots=True)
class ModelParams:
    """Scoring options (MODEL.md 4.2-4.5).

    Attributes:
        cutpoints: Upper bounds of High, Medium, Weak and Serious; strictly increasing.
        timeout_scope: ``all`` primitives become permanent at /timeout, or ``active_only``.
        coefficients: Optional per-factor multipliers (§3.2); all 1 reproduces the paper.
        occurrence: Score with each primitive's ``declared`` occurrence (the paper's static
            level) or the level ``observed`` in the recording.
        occurrence_rates_per_h: Upper bounds of Very low, Low and High for the observed level,
            in fault episodes per hour of the skill's running time; above the last is
            Relatively high. [1/h]
        dedupe_shared_faults: Count a fault that feeds several skills once in S, in the first
            counted skill of the task, in the timeline and the supervisor alike; by default
            once per skill, as the paper's sum does (MODEL.md 6.2). One fault's records are
            those of one id, and those a shared unit or a feed links while they overlap.
            Each skill's own R is the same either way.
    """

    cutpoints: tuple[float, float, float, float] = (5, 20, 42, 60)
    timeout_scope: TimeoutScope = "all"
    occurrence: Literal["declared", "observed"] = "declared"
    occurrence_rates_per_h: tuple[float, float, float] = (0.5, 2.0, 10.0)
    dedupe_shared_faults: bool = False
    coefficients: Mapping[str, float] = field(
        default_factory=lambda: {
            "severity": 1.0,
            "extent": 1.0,
            "availability": 1.0,
            "persistence": 1.0,
            "occurrence": 1.0,
        }
    )


@dataclass(frozen=True, slots=True)
class DetectorParams:
    """Settings of the GoTo rules beyond the skill parameters.

    Attributes:
        distance_margin_m: How much the distance to goal must fall within P1. [m]
        orientation_margin_deg: How much the orientation error must fall within P1. [deg]
        thrust_tolerance: |feedback - command| above which a thruster departs. [normalised]
        thrust_min_s: How long a departure must last to count as hardware evidence. [s]
        heal_s: How long a P1 rule must stop holding before its fault clears; shorter lapses
            within the phase join one fault (0, the paper: it clears at once). [s]
    """

    distance_margin_m: float = 0.05
    orientation_margin_deg: float = 1.0
    thrust_tolerance: float = 0.2
    thrust_min_s: float = 0.5
    heal_s: float = 0.0


@dataclass(frozen=True, slots=True)
class Profile:
    """A robot profile, validated.

    Attributes:
        name: Profile name.
        description: Free text.
        signals: Canonical signal name to where it lives.
        tasks: The mission's tasks.
        skills: Skill name to its spec.
        supervisor: Fault-supervision parameters.
        model: Scoring options.
        detectors: Detector settings per skill.
        sha256: SHA-256 of the profile's YAML text.
        source: Where the profile was read from.
        resources: Resources (redundant units) primitives depend on.
        types: Folders and files of message definitions (``.msg``/``.idl``) for the types a
            recording carries none of: ``load_profile`` resolves each against the profile
            file's folder (``parse_profile`` keeps them as written).
    """

    name: str
    description: str
    signals: Mapping[str, SignalSpec]
    tasks: tuple[TaskSpec, ...]
    skills: Mapping[str, SkillSpec]
    supervisor: SupervisorParams
    model: ModelParams
    detectors: Mapping[str, DetectorParams]
    sha256: str
    source: str
    resources: Mapping[str, ResourceSpec] = field(default_factory=dict)
    types: tuple[Path, ...] = ()

    def skill_order(self) -> tuple[str, ...]:
        """Return the skill names in a stable id order (used for tie-breaking)."""
        return tuple(sorted(self.skills))


ProfileIssue = Issue
"""One problem of a profile, found by `safety_audit.profile.validate_profile_text` (the
document reader's `safety_audit.profile.yamlio.Issue`: key path, message, error or warning)."""
