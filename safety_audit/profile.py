"""The robot profile: one YAML file, read once into frozen, validated dataclasses.

A profile says which topics and fields carry which signals, which tasks, skills and primitives
the mission has with the paper's static factors, the supervisor's parameters, and the detector
settings. A user audits another robot by writing another profile, not code.

Unknown keys are rejected rather than ignored (coverage.py only warns): for a safety tool a typo
must not silently disable a check. Every error names the key path, for example
``skills.goto.primitives.line.severity must be one of 0, 2, 6, got 3``.
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from itertools import pairwise
from pathlib import Path
from typing import Literal, TypeVar, cast

import yaml

from safety_audit.domains import (
    Availability,
    Extent,
    FaultSource,
    Occurrence,
    Severity,
    coerce,
)
from safety_audit.errors import ConfigError, SafetyAuditWarning, ScoringError

__all__ = [
    "MONITOR_RULES",
    "DetectorParams",
    "ModelParams",
    "MonitorSpec",
    "PrimitiveSpec",
    "Profile",
    "ResourceSpec",
    "SignalSpec",
    "SkillSpec",
    "SupervisorParams",
    "TaskSpec",
    "default_profile_path",
    "load_profile",
    "parse_profile",
    "shipped_profiles",
]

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
}
"""Per generic rule: its input roles, required and optional numeric parameters."""

_SIGNAL_ROLES = {"watchdog": ("signal",), "distance_check": ("a", "b")}
"""Roles that name a whole signal rather than ``signal.column``."""

_SIGNED_PARAMS = {"lo", "hi", "minimum", "margin", "floor"}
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
    """

    name: str
    essential: bool
    primitives: tuple[PrimitiveSpec, ...]
    params: Mapping[str, float]
    active: Literal["events", "always"] = "events"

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
            counted skill of the task; by default once per skill, as the paper's sum does
            (MODEL.md 6.2). Each skill's own R is the same either way.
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

    def skill_order(self) -> tuple[str, ...]:
        """Return the skill names in a stable id order (used for tie-breaking)."""
        return tuple(sorted(self.skills))


def default_profile_path() -> Path:
    """Return the path of the shipped Zarco profile."""
    return Path(str(resources.files("safety_audit") / "profiles" / "zarco.yaml"))


def shipped_profiles() -> tuple[str, ...]:
    """Return the names of the profiles shipped with the package (``zarco``...)."""
    folder = resources.files("safety_audit") / "profiles"
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml")))


def load_profile(
    path: Path | str | None = None, overrides: Mapping[str, object] | None = None
) -> Profile:
    """Read and validate a profile: a YAML file, a shipped profile's name, or None for Zarco.

    Args:
        path: The YAML file, a shipped profile's name, or None for the shipped Zarco profile.
        overrides: Values to set before validation, by key path (see `apply_overrides`).

    Raises:
        ConfigError: The file is missing, not YAML, or not a valid profile (every message names
            the key path).
    """
    name = None if path is not None else "zarco"
    if path is not None and not Path(path).is_file() and str(path) in shipped_profiles():
        name = str(path)
    file = (
        Path(str(resources.files("safety_audit") / "profiles" / f"{name}.yaml"))
        if name
        else Path(str(path))
    )
    # A shipped profile is named by its package path, not by where it was installed, so that
    # reports of the same recording are the same bytes on every machine.
    source = str(file) if name is None else f"safety_audit/profiles/{name}.yaml (shipped)"
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as err:
        shipped = ", ".join(shipped_profiles())
        msg = f"{file}: cannot read profile: {err.strerror or err} (shipped profiles: {shipped})"
        raise ConfigError(msg) from err
    except UnicodeDecodeError as err:
        msg = f"{file}: profile is not UTF-8 text"
        raise ConfigError(msg) from err
    return parse_profile(text, source=source, overrides=overrides)


def parse_profile(
    text: str, source: str = "<string>", overrides: Mapping[str, object] | None = None
) -> Profile:
    """Validate a profile's YAML text.

    Args:
        text: The YAML document.
        source: Where it came from, for messages and provenance.
        overrides: Values to set before validation, by key path (see `apply_overrides`). The
            profile's ``sha256`` then covers them too, and ``source`` lists them.

    Raises:
        ConfigError: The text is not a valid profile, or an override names no key.
    """
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        msg = f"{source}: not valid YAML: {err}"
        raise ConfigError(msg) from err
    if overrides:
        doc = apply_overrides(doc, overrides, source)
        listed = ", ".join(f"{k}={_dump_value(v)}" for k, v in sorted(overrides.items()))
        text = f"{text}\n# overrides: {listed}\n"
        source = f"{source} with {listed}"
    root = _Node(doc, "", source)
    top = root.mapping(
        required=("name", "signals", "tasks", "skills"),
        optional=("description", "supervisor", "model", "detectors", "resources"),
    )
    resources = _resources(top["resources"]) if "resources" in top else {}
    skills = _skills(top["skills"], resources)
    signals = _signals(top["signals"])
    tasks = _tasks(top["tasks"], skills)
    for skill in skills.values():
        for prim in skill.primitives:
            for i, sig in enumerate(prim.inputs):
                if sig not in signals:
                    path = f"skills.{skill.name}.primitives.{prim.name}.inputs[{i}]"
                    msg = f"{source}: {path} names signal {sig!r}, which signals does not declare"
                    raise ConfigError(msg)
            for i, mon in enumerate(prim.monitors):
                path = f"skills.{skill.name}.primitives.{prim.name}.monitors[{i}]"
                _check_refs(mon, signals, f"{source}: {path}")
            for i, fed in enumerate(prim.feeds):
                fed_skill, dot, fed_prim = fed.partition(".")
                known = fed_skill in skills and fed_skill != skill.name
                if known and dot:
                    known = fed_prim in {p.name for p in skills[fed_skill].primitives}
                if not known:
                    path = f"skills.{skill.name}.primitives.{prim.name}.feeds[{i}]"
                    msg = (
                        f"{source}: {path} must name another declared skill, or one of its "
                        f"primitives as skill.primitive, got {fed!r}"
                    )
                    raise ConfigError(msg)
    supervisor = _supervisor(top.get("supervisor"))
    _warn_thresholds(supervisor, tasks, source)
    return Profile(
        name=top["name"].string(),
        description=top["description"].string() if "description" in top else "",
        signals=signals,
        tasks=tasks,
        skills=skills,
        supervisor=supervisor,
        model=_model(top.get("model")),
        detectors=_detectors(top.get("detectors"), skills),
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
        source=source,
        resources=resources,
    )


def _dump_value(value: object) -> str:
    return (
        yaml.safe_dump(value, default_flow_style=True, width=10_000)
        .strip()
        .removesuffix("...")
        .strip()
    )


def parse_override(assignment: str) -> tuple[str, object]:
    """Split ``PATH=VALUE`` as the command line gives it; VALUE is read as YAML (``30`` is 30).

    Raises:
        ConfigError: There is no ``=``, the path is empty, or the value is not YAML.
    """
    path, eq, raw = assignment.partition("=")
    path = path.strip()
    if not eq or not path:
        msg = f"--set {assignment!r}: expected PATH=VALUE, for example supervisor.xcrit=30"
        raise ConfigError(msg)
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as err:
        msg = f"--set {assignment!r}: the value is not YAML: {err}"
        raise ConfigError(msg) from err
    return path, value


def resolve_override_path(doc: Mapping[str, object], path: str) -> tuple[str, ...]:
    """The full key path an override names, with the short forms a user types.

    ``supervisor.xcrit`` and ``skills.goto.params.p1_s`` are full paths. A path that starts with
    a skill's name is short: ``goto.p1_s`` is that skill's parameter
    (``skills.goto.params.p1_s``) and ``goto.line.occurrence`` its primitive's key
    (``skills.goto.primitives.line.occurrence``).

    Raises:
        ConfigError: The path names no key of the profile, or names a section, not a value.
    """
    keys = tuple(path.split("."))
    if any(not k for k in keys):
        msg = f"override {path!r}: empty key in the path"
        raise ConfigError(msg)
    skills = doc.get("skills")
    if keys[0] not in doc and isinstance(skills, Mapping) and keys[0] in skills:
        skill = skills[keys[0]]
        params = skill.get("params") if isinstance(skill, Mapping) else None
        prims = skill.get("primitives") if isinstance(skill, Mapping) else None
        if len(keys) == 2 and isinstance(params, Mapping) and keys[1] in params:
            keys = ("skills", keys[0], "params", keys[1])
        elif len(keys) >= 3 and isinstance(prims, Mapping) and keys[1] in prims:
            keys = ("skills", keys[0], "primitives", *keys[1:])
        else:
            keys = ("skills", *keys)
    node: object = doc
    for i, key in enumerate(keys[:-1]):
        if not isinstance(node, Mapping) or key not in node:
            msg = f"override {path!r}: the profile has no key {'.'.join(keys[: i + 1])}"
            raise ConfigError(msg)
        node = node[key]
    if not isinstance(node, Mapping):
        msg = f"override {path!r}: {'.'.join(keys[:-1])} is not a mapping"
        raise ConfigError(msg)
    if isinstance(node.get(keys[-1]), Mapping | list):
        msg = f"override {path!r}: {'.'.join(keys)} is a section; set one of its values"
        raise ConfigError(msg)
    return keys


def apply_overrides(doc: object, overrides: Mapping[str, object], source: str = "") -> object:
    """Return a copy of a profile document with values set by key path.

    A key may be new (an optional setting the profile leaves at its default, such as
    ``supervisor.threshold_mode``) if its parent exists; validation then judges it as it judges
    the file. Paths are resolved by `resolve_override_path`.

    Raises:
        ConfigError: The document is not a mapping, or a path names no key.
    """
    import copy  # noqa: PLC0415 - only overrides copy the document

    if not isinstance(doc, Mapping):
        msg = f"{source}: a profile must be a mapping at the top level"
        raise ConfigError(msg)
    out = copy.deepcopy(dict(doc))
    for path, value in overrides.items():
        try:
            keys = resolve_override_path(out, path)
        except ConfigError as err:
            msg = f"{source}: {err}" if source else str(err)
            raise ConfigError(msg) from None
        node = out
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value
    return out


def _check_refs(mon: MonitorSpec, signals: Mapping[str, SignalSpec], where: str) -> None:
    """Every input of a monitor names a declared signal and one of its (derived) columns."""
    for role, (sig, column) in mon.refs.items():
        if sig not in signals:
            msg = f"{where}.{role} names signal {sig!r}, which signals does not declare"
            raise ConfigError(msg)
        fields = signals[sig].fields
        if column and column not in fields:
            needs = DERIVED_COLUMNS.get(column)
            if needs is None or not all(f in fields for f in needs):
                known = ", ".join(
                    [
                        *fields,
                        *(d for d, n in DERIVED_COLUMNS.items() if all(f in fields for f in n)),
                    ]
                )
                msg = f"{where}.{role}: signal {sig} has no column {column!r} (it has {known})"
                raise ConfigError(msg)
        if mon.rule == "watchdog" and signals[sig].period_s is None:
            msg = f"{where}.{role}: a watchdog needs signals.{sig}.period_s"
            raise ConfigError(msg)
        if not column and mon.rule == "distance_check":
            planar = {"lat_deg", "lon_deg"} <= set(fields) or {"x_m", "y_m"} <= set(fields)
            if not planar:
                msg = f"{where}.{role}: signal {sig} has neither lat_deg/lon_deg nor x_m/y_m"
                raise ConfigError(msg)


# --- validation helpers -----------------------------------------------------------------------


class _Node:
    """A YAML value with its key path, so every error can say where it is."""

    __slots__ = ("path", "source", "value")

    def __init__(self, value: object, path: str, source: str) -> None:
        self.value = value
        self.path = path
        self.source = source

    def fail(self, expected: str) -> ConfigError:
        where = self.path or "the profile"
        return ConfigError(f"{self.source}: {where} must be {expected}, got {self.value!r}")

    def child(self, key: str | int) -> _Node:
        sub = f"{self.path}[{key}]" if isinstance(key, int) else _join(self.path, key)
        if isinstance(self.value, Mapping):
            return _Node(self.value[key], sub, self.source)
        if isinstance(self.value, list) and isinstance(key, int):
            return _Node(self.value[key], sub, self.source)
        raise self.fail("a mapping")

    def mapping(
        self, required: tuple[str, ...] = (), optional: tuple[str, ...] = ()
    ) -> dict[str, _Node]:
        if not isinstance(self.value, Mapping):
            raise self.fail("a mapping")
        known = set(required) | set(optional)
        for key in self.value:
            if not isinstance(key, str):
                raise _Node(key, self.path, self.source).fail("a mapping with string keys")
            if key not in known:
                where = _join(self.path, key)
                allowed = ", ".join(sorted(known))
                msg = f"{self.source}: unknown key {where} (allowed here: {allowed})"
                raise ConfigError(msg)
        for key in required:
            if key not in self.value:
                msg = f"{self.source}: missing key {_join(self.path, key)}"
                raise ConfigError(msg)
        return {key: self.child(key) for key in self.value}

    def free_mapping(self) -> dict[str, _Node]:
        if not isinstance(self.value, Mapping) or not all(isinstance(k, str) for k in self.value):
            raise self.fail("a mapping with string keys")
        return {key: self.child(key) for key in self.value}

    def items(self) -> list[_Node]:
        if not isinstance(self.value, list):
            raise self.fail("a list")
        return [self.child(i) for i in range(len(self.value))]

    def string(self) -> str:
        if not isinstance(self.value, str) or not self.value:
            raise self.fail("a non-empty string")
        return self.value

    def number(self, minimum: float | None = None, *, positive: bool = False) -> float:
        if isinstance(self.value, bool) or not isinstance(self.value, int | float):
            raise self.fail("a number")
        number = float(self.value)
        if positive and not number > 0:
            raise self.fail("a number > 0")
        if minimum is not None and number < minimum:
            raise self.fail(f"a number >= {minimum:g}")
        return number

    def integer(self, minimum: int = 0) -> int:
        if isinstance(self.value, bool) or not isinstance(self.value, int):
            raise self.fail("an integer")
        if self.value < minimum:
            raise self.fail(f"an integer >= {minimum}")
        return self.value

    def boolean(self) -> bool:
        if not isinstance(self.value, bool):
            raise self.fail("true or false")
        return self.value

    def choice(self, *options: str) -> str:
        if self.value not in options:
            raise self.fail("one of " + ", ".join(options))
        return str(self.value)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _signals(node: _Node) -> dict[str, SignalSpec]:
    out: dict[str, SignalSpec] = {}
    for name, sub in node.free_mapping().items():
        keys = sub.mapping(
            required=("topic", "type", "fields"),
            optional=("period_s", "required", "stamp"),
        )
        fields = {col: path.string() for col, path in keys["fields"].free_mapping().items()}
        if not fields:
            raise keys["fields"].fail("a mapping of at least one column to a field path")
        out[name] = SignalSpec(
            name=name,
            topic=keys["topic"].string(),
            msgtype=keys["type"].string(),
            fields=fields,
            period_s=keys["period_s"].number(positive=True) if "period_s" in keys else None,
            required=keys["required"].boolean() if "required" in keys else True,
            stamp=cast(
                Literal["log", "header"],
                keys["stamp"].choice("log", "header") if "stamp" in keys else "log",
            ),
        )
    return out


_D = TypeVar("_D", Severity, Extent, Occurrence, Availability)


def _domain(node: _Node, enum: type[_D]) -> _D:
    try:
        return coerce(enum, node.value, node.path)
    except ScoringError as err:
        raise ConfigError(f"{node.source}: {err}") from None


def _resources(node: _Node) -> dict[str, ResourceSpec]:
    out: dict[str, ResourceSpec] = {}
    for name, sub in node.free_mapping().items():
        keys = sub.mapping(required=("units",), optional=("need",))
        units = tuple(u.string() for u in keys["units"].items())
        if not units or len(set(units)) != len(units):
            raise keys["units"].fail("a list of distinct unit names")
        need = keys["need"].integer(minimum=1) if "need" in keys else 1
        if need > len(units):
            raise keys["need"].fail(f"at most the number of units ({len(units)})")
        out[name] = ResourceSpec(name=name, units=units, need=need)
    return out


def _monitor(node: _Node, resources: Mapping[str, ResourceSpec]) -> MonitorSpec:
    if not isinstance(node.value, Mapping) or "rule" not in node.value:
        raise node.fail("a mapping with a rule")
    rule = node.child("rule").choice(*MONITOR_RULES)
    roles, required, optional = MONITOR_RULES[rule]
    common = ("rule", "name", "source", "unit", "confirm_s", "heal_s", "permanent_after_s")
    keys = node.mapping(required=(*roles, *required), optional=(*common, *optional))
    refs: dict[str, tuple[str, str]] = {}
    for role in roles:
        text = keys[role].string()
        if role in _SIGNAL_ROLES.get(rule, ()):
            if "." in text:
                raise keys[role].fail("a signal name")
            refs[role] = (text, "")
        else:
            sig, dot, column = text.partition(".")
            if not dot or not sig or not column:
                raise keys[role].fail("signal.column")
            refs[role] = (sig, column)
    params = {
        k: keys[k].number() if k in _SIGNED_PARAMS else keys[k].number(positive=True)
        for k in (*required, *optional)
        if k in keys
    }
    if rule == "watchdog":
        for key in ("confirm_s", "heal_s"):
            if key in keys:  # a silence is confirmed after factor periods and heals at a message
                raise keys[key].fail("absent on a watchdog (its factor sets when it raises)")
    if rule == "limit" and not params:
        raise node.fail("a limit with lo, hi or both")
    if rule == "limit" and "lo" in params and "hi" in params and params["lo"] >= params["hi"]:
        raise keys["hi"].fail(f"a number > lo ({params['lo']:g})")
    unit = keys["unit"].string() if "unit" in keys else None
    if unit is not None:
        res, dot, name = unit.partition(".")
        # A bare resource: the whole resource (this monitor cannot tell its units apart).
        whole = not dot and res in resources
        if not whole and (not dot or res not in resources or name not in resources[res].units):
            raise keys["unit"].fail(
                "resource.unit naming a unit of a declared resource, or a declared resource"
            )
    return MonitorSpec(
        rule=rule,
        name=keys["name"].string() if "name" in keys else rule,
        refs=refs,
        params=params,
        source=FaultSource(
            keys["source"].choice(*(s.value for s in FaultSource))
            if "source" in keys
            else "hardware"
        ),
        unit=unit,
        confirm_s=keys["confirm_s"].number(minimum=0) if "confirm_s" in keys else 0.0,
        heal_s=keys["heal_s"].number(minimum=0) if "heal_s" in keys else 0.0,
        permanent_after_s=(
            keys["permanent_after_s"].number(positive=True) if "permanent_after_s" in keys else None
        ),
    )


def _skills(node: _Node, resources: Mapping[str, ResourceSpec]) -> dict[str, SkillSpec]:
    out: dict[str, SkillSpec] = {}
    for name, sub in node.free_mapping().items():
        keys = sub.mapping(required=("primitives",), optional=("essential", "params", "active"))
        prims: list[PrimitiveSpec] = []
        for pname, pnode in keys["primitives"].free_mapping().items():
            pkeys = pnode.mapping(
                required=("severity", "extent", "occurrence"),
                optional=("chi_by_source", "inputs", "resources", "monitors", "feeds"),
            )
            used: list[str] = []
            for rnode in pkeys["resources"].items() if "resources" in pkeys else []:
                if rnode.string() not in resources:
                    raise rnode.fail("a resource declared under resources")
                used.append(rnode.string())
            monitors = tuple(
                _monitor(m, resources)
                for m in (pkeys["monitors"].items() if "monitors" in pkeys else [])
            )
            feeds = tuple(f.string() for f in pkeys["feeds"].items()) if "feeds" in pkeys else ()
            if feeds and _domain(pkeys["extent"], Extent) is not Extent.EXTERNAL:
                raise pkeys["feeds"].fail("absent on a primitive of isolated extent (1)")
            names = [m.name for m in monitors]
            if len(set(names)) != len(names):
                raise pkeys["monitors"].fail("monitors with distinct names (set name:)")
            chi: dict[FaultSource, Availability] = {}
            if "chi_by_source" in pkeys:
                for src, cnode in pkeys["chi_by_source"].free_mapping().items():
                    if src not in {s.value for s in FaultSource}:
                        raise ConfigError(
                            f"{node.source}: unknown key {cnode.path} "
                            "(allowed here: hardware, software, unknown)"
                        )
                    chi[FaultSource(src)] = _domain(cnode, Availability)
            inputs = tuple(i.string() for i in pkeys["inputs"].items()) if "inputs" in pkeys else ()
            prims.append(
                PrimitiveSpec(
                    name=pname,
                    severity=_domain(pkeys["severity"], Severity),
                    extent=_domain(pkeys["extent"], Extent),
                    occurrence=_domain(pkeys["occurrence"], Occurrence),
                    chi_by_source=chi,
                    inputs=inputs,
                    resources=tuple(used),
                    monitors=monitors,
                    feeds=feeds,
                )
            )
        if not prims:
            raise keys["primitives"].fail("a mapping of at least one primitive")
        params: dict[str, float] = {}
        if "params" in keys:
            pmap = keys["params"].mapping(optional=SKILL_PARAM_KEYS)
            params = {k: v.number(positive=True) for k, v in pmap.items()}
        out[name] = SkillSpec(
            name=name,
            essential=keys["essential"].boolean() if "essential" in keys else True,
            primitives=tuple(sorted(prims, key=lambda p: p.name)),
            params=params,
            active=cast(
                Literal["events", "always"],
                keys["active"].choice("events", "always") if "active" in keys else "events",
            ),
        )
    if not out:
        raise node.fail("a mapping of at least one skill")
    return out


def _tasks(node: _Node, skills: Mapping[str, SkillSpec]) -> tuple[TaskSpec, ...]:
    out: list[TaskSpec] = []
    for item in node.items():
        keys = item.mapping(required=("name", "skills"))
        names: list[str] = []
        for sk in keys["skills"].items():
            skill = sk.string()
            if skill not in skills:
                raise ConfigError(f"{node.source}: {sk.path} names skill {skill!r}, not declared")
            names.append(skill)
        out.append(TaskSpec(name=keys["name"].string(), skills=tuple(names)))
    if not out:
        raise node.fail("a list of at least one task")
    return tuple(out)


_SUPERVISOR_KEYS = (
    "zcrit",
    "zzcrit",
    "zmin",
    "xcrit",
    "ycrit",
    "w",
    "abort_on_exhausted",
    "threshold_mode",
    "percent_reference",
    "reconfig_policy",
    "settle_s",
    "unknown_policy",
)


def _supervisor(node: _Node | None) -> SupervisorParams:
    if node is None:
        return SupervisorParams()
    keys = node.mapping(optional=_SUPERVISOR_KEYS)
    base = SupervisorParams()

    def num(key: str, default: float) -> float:
        return keys[key].number(minimum=0) if key in keys else default

    ref = keys.get("percent_reference")
    params = SupervisorParams(
        zcrit=num("zcrit", base.zcrit),
        zzcrit=num("zzcrit", base.zzcrit),
        zmin=num("zmin", base.zmin),
        xcrit=num("xcrit", base.xcrit),
        ycrit=num("ycrit", base.ycrit),
        w=keys["w"].integer() if "w" in keys else base.w,
        abort_on_exhausted=(
            keys["abort_on_exhausted"].boolean()
            if "abort_on_exhausted" in keys
            else base.abort_on_exhausted
        ),
        threshold_mode=cast(
            ThresholdMode,
            keys["threshold_mode"].choice("absolute", "percent")
            if "threshold_mode" in keys
            else base.threshold_mode,
        ),
        percent_reference=(
            ref.number(positive=True) if ref is not None and ref.value is not None else None
        ),
        reconfig_policy=cast(
            ReconfigPolicy,
            keys["reconfig_policy"].choice(
                "auto", "logged", "assume_success", "assume_failure", "score_drop"
            )
            if "reconfig_policy" in keys
            else base.reconfig_policy,
        ),
        settle_s=keys["settle_s"].number(positive=True) if "settle_s" in keys else base.settle_s,
        unknown_policy=cast(
            UnknownPolicy,
            keys["unknown_policy"].choice("hold", "worst")
            if "unknown_policy" in keys
            else base.unknown_policy,
        ),
    )
    where = f"{node.source}: supervisor"
    if params.ycrit > params.xcrit:
        msg = f"{where}.ycrit ({params.ycrit:g}) must be <= xcrit ({params.xcrit:g}): hysteresis"
        raise ConfigError(msg)
    if params.xcrit >= params.zzcrit:
        msg = f"{where}.xcrit ({params.xcrit:g}) must be < zzcrit ({params.zzcrit:g})"
        raise ConfigError(msg)
    if params.zmin >= params.zzcrit:
        msg = f"{where}.zmin ({params.zmin:g}) must be < zzcrit ({params.zzcrit:g})"
        raise ConfigError(msg)
    return params


def _warn_thresholds(params: SupervisorParams, tasks: tuple[TaskSpec, ...], source: str) -> None:
    """Warn about thresholds that are legal but probably not meant (MODEL.md 4.7)."""
    notes = []
    if params.zmin < params.xcrit:
        notes.append(
            f"supervisor.zmin ({params.zmin:g}) < xcrit ({params.xcrit:g}): every Fault Mode "
            "entry reconfigures"
        )
    if params.ycrit > params.zmin:
        notes.append(
            f"supervisor.ycrit ({params.ycrit:g}) > zmin ({params.zmin:g}): the supervisor "
            "returns to Normal above the reconfiguration threshold"
        )
    if any(len(t.skills) == 1 for t in tasks) and params.zzcrit != params.zcrit:
        notes.append(
            f"supervisor.zzcrit ({params.zzcrit:g}) != zcrit ({params.zcrit:g}) with a "
            "single-skill task: R and S are the same there, so the paper sets ZZcrit = Zcrit"
        )
    for note in notes:
        warnings.warn(f"{source}: {note}", SafetyAuditWarning, stacklevel=3)


def _model(node: _Node | None) -> ModelParams:
    if node is None:
        return ModelParams()
    keys = node.mapping(
        optional=(
            "cutpoints",
            "timeout_scope",
            "coefficients",
            "occurrence",
            "occurrence_rates_per_h",
            "dedupe_shared_faults",
        )
    )
    base = ModelParams()
    cutpoints = base.cutpoints
    if "cutpoints" in keys:
        items = keys["cutpoints"].items()
        values = [i.number(minimum=0) for i in items]
        if len(values) != 4 or any(b <= a for a, b in pairwise(values)):
            raise keys["cutpoints"].fail("four strictly increasing numbers")
        cutpoints = (values[0], values[1], values[2], values[3])
    coefficients = dict(base.coefficients)
    if "coefficients" in keys:
        cmap = keys["coefficients"].mapping(optional=tuple(base.coefficients))
        coefficients.update({k: v.number(positive=True) for k, v in cmap.items()})
    rates = base.occurrence_rates_per_h
    if "occurrence_rates_per_h" in keys:
        values = [i.number(positive=True) for i in keys["occurrence_rates_per_h"].items()]
        if len(values) != 3 or any(b <= a for a, b in pairwise(values)):
            raise keys["occurrence_rates_per_h"].fail("three strictly increasing rates")
        rates = (values[0], values[1], values[2])
    return ModelParams(
        cutpoints=cutpoints,
        timeout_scope=cast(
            TimeoutScope,
            keys["timeout_scope"].choice("all", "active_only")
            if "timeout_scope" in keys
            else base.timeout_scope,
        ),
        coefficients=coefficients,
        occurrence=cast(
            Literal["declared", "observed"],
            keys["occurrence"].choice("declared", "observed")
            if "occurrence" in keys
            else base.occurrence,
        ),
        occurrence_rates_per_h=rates,
        dedupe_shared_faults=(
            keys["dedupe_shared_faults"].boolean()
            if "dedupe_shared_faults" in keys
            else base.dedupe_shared_faults
        ),
    )


def _detectors(node: _Node | None, skills: Mapping[str, SkillSpec]) -> dict[str, DetectorParams]:
    out = {name: DetectorParams() for name in skills}
    if node is None:
        return out
    fields = (
        "distance_margin_m",
        "orientation_margin_deg",
        "thrust_tolerance",
        "thrust_min_s",
        "heal_s",
    )
    for name, sub in node.mapping(optional=tuple(skills)).items():
        keys = sub.mapping(optional=fields)
        values = {
            k: v.number(minimum=0) if k == "heal_s" else v.number(positive=True)
            for k, v in keys.items()
        }
        out[name] = DetectorParams(**values)
    return out
