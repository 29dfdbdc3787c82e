"""The robot profile: one YAML file, read once into frozen, validated dataclasses.

A profile says which topics and fields carry which signals, which tasks, skills and primitives
the mission has with the paper's static factors, the supervisor's parameters, and the detector
settings. A user audits another robot by writing another profile, not code.

Unknown keys are rejected rather than ignored (coverage.py only warns): for a safety tool a typo
must not silently disable a check. Every error names the key path, for example
``skills.goto.primitives.line.severity must be one of 0, 2, 6, got 3``, and one reading finds
them all (`validate_profile_text` returns them as `ProfileIssue` records).
"""

from __future__ import annotations

import hashlib
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from itertools import pairwise
from pathlib import Path
from typing import Literal, ParamSpec, TypeVar, cast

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
from safety_audit.yamlio import (
    YamlError,
    clip,
    load_yaml,
    read_integer,
    read_number,
    read_text,
    shorten,
)

__all__ = [
    "MONITOR_RULES",
    "DetectorParams",
    "ModelParams",
    "MonitorSpec",
    "PrimitiveSpec",
    "Profile",
    "ProfileIssue",
    "ResourceSpec",
    "SignalSpec",
    "SkillSpec",
    "SupervisorParams",
    "TaskSpec",
    "default_profile_path",
    "load_profile",
    "parse_profile",
    "read_overrides",
    "read_profile_text",
    "shipped_profiles",
    "validate_profile_text",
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


@dataclass(frozen=True, slots=True)
class ProfileIssue:
    """One problem of a profile, found by `validate_profile_text`.

    Attributes:
        path: Key path of the value at fault (``skills.goto.primitives.line.severity``,
            ``tasks[0].skills[1]``); empty for the document as a whole.
        message: What is wrong and what was expected, naming the path (``skills.goto.primitives
            .line.severity must be one of 0, 2, 6, got 3``).
        severity: ``error`` (the profile is rejected) or ``warning`` (legal, probably not
            meant).
    """

    path: str
    message: str
    severity: Literal["error", "warning"] = "error"

    def __str__(self) -> str:
        return self.message


def read_profile_text(path: Path | str | None = None) -> tuple[str, str]:
    """Read a profile's YAML text without validating it.

    Args:
        path: A YAML file, a shipped profile's name, or None for the shipped Zarco profile.

    Returns:
        The text, and its source as messages and provenance name it (a shipped profile by its
        package path, so that reports are the same bytes on every machine).

    Raises:
        ConfigError: The file cannot be read, is larger than `yamlio.MAX_FILE_BYTES`, or is not
            UTF-8 text (the same errors, and so the same exit code, as `load_profile`'s).
    """
    file, source = _profile_file(path)
    return _read_profile_file(file), source


def _read_profile_file(file: Path) -> str:
    try:
        return read_text(file, "profile")
    except YamlError as err:
        if not file.is_file():
            shipped = ", ".join(shipped_profiles())
            msg = f"{err} (shipped profiles: {shipped})"
            raise ConfigError(msg) from None
        raise


def _profile_file(path: Path | str | None) -> tuple[Path, str]:
    """The file a profile argument names, and its source as messages and provenance say it."""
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
    return file, source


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
    file, source = _profile_file(path)
    text = _read_profile_file(file)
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
        ConfigError: The text is not a valid profile, or an override names no key. The message
            lists every error found, each with its key path.
    """
    profile, issues, source = _parse(text, source, overrides)
    errors = [i for i in issues if i.severity == "error"]
    if errors or profile is None:
        raise ConfigError(_message(source, errors))
    for issue in issues:
        warnings.warn(f"{source}: {issue.message}", SafetyAuditWarning, stacklevel=2)
    return profile


def validate_profile_text(
    text: str, source: str = "<string>", overrides: Mapping[str, object] | None = None
) -> tuple[ProfileIssue, ...]:
    """Every problem of a profile's YAML text at once: its errors, then its warnings.

    It checks exactly what `parse_profile` checks, but does not stop at the first error: the
    sections, keys and list items around a bad value are still checked. An error that only
    follows from another (a task naming a skill that is declared but invalid) is not repeated.

    Args:
        text: The YAML document.
        source: Where it came from (not part of the messages).
        overrides: Values to set first, by key path, as `parse_profile` takes them.

    Returns:
        The issues in document order, errors first; empty for a valid profile without warnings.

    Raises:
        ConfigError: An override names no key of the profile.
    """
    _, issues, _ = _parse(text, source, overrides)
    return (
        *(i for i in issues if i.severity == "error"),
        *(i for i in issues if i.severity == "warning"),
    )


def _message(source: str, errors: Sequence[ProfileIssue]) -> str:
    if len(errors) == 1:
        return f"{source}: {errors[0].message}"
    listed = "; ".join(e.message for e in errors)
    return f"{source}: {len(errors)} errors: {listed}"


def _parse(
    text: str, source: str, overrides: Mapping[str, object] | None
) -> tuple[Profile | None, list[ProfileIssue], str]:
    """The profile (None when there is an error), every issue, and the source with overrides."""
    try:
        doc = load_yaml(text)
    except YamlError as err:
        return None, [ProfileIssue("", err.problem)], source
    if overrides:
        doc = apply_overrides(doc, overrides, source)
        ordered = sorted(overrides.items())
        listed = ", ".join(f"{k}={_dump_value(v)}" for k, v in ordered)
        text = f"{text}\n# overrides: {listed}\n"
        shown = ", ".join(f"{clip(k, 80)}={_dump_value(v, 80)}" for k, v in ordered)
        source = f"{source} with {shown}"
    sink: list[ProfileIssue] = []
    root = _Node(doc, "", source, sink)
    top = _collect(
        sink,
        root.mapping,
        required=("name", "signals", "tasks", "skills"),
        optional=("description", "supervisor", "model", "detectors", "resources"),
        abort_on_missing=False,
    )
    if top is None:
        return None, sink, source
    resources = _collect(sink, _resources, top["resources"]) if "resources" in top else {}
    declared_resources = _declared(top.get("resources"))
    skills = (
        _collect(sink, _skills, top["skills"], resources or {}, declared_resources)
        if "skills" in top
        else None
    )
    signals = _collect(sink, _signals, top["signals"]) if "signals" in top else None
    declared_skills = _declared(top.get("skills"))
    tasks = _collect(sink, _tasks, top["tasks"], declared_skills) if "tasks" in top else None
    if skills is not None:
        _cross_check(skills, signals, _declared(top.get("signals")), top.get("skills"), sink)
    supervisor = _collect(sink, _supervisor, top.get("supervisor"))
    model = _collect(sink, _model, top.get("model"))
    detectors = _collect(sink, _detectors, top.get("detectors"), declared_skills)
    name = _collect(sink, top["name"].string) if "name" in top else None
    description = _collect(sink, top["description"].string) if "description" in top else ""
    if supervisor is not None and tasks is not None:
        sink.extend(_threshold_notes(supervisor, tasks))
    if any(i.severity == "error" for i in sink):
        return None, sink, source
    if overrides and skills is not None and isinstance(doc, Mapping):
        # A skill parameter set by an override is a what-if: it wins over the recording's
        # skill_start values, which otherwise win over the profile's params.
        for path in overrides:
            try:
                keys = resolve_override_path(doc, path)
            except ConfigError:  # a list value set whole (applied already): not a parameter
                continue
            if len(keys) == 4 and keys[0] == "skills" and keys[2] == "params":
                spec = skills[keys[1]]
                skills[keys[1]] = replace(spec, pinned=spec.pinned | {keys[3]})
    profile = Profile(
        name=_known(name),
        description=_known(description),
        signals=_known(signals),
        tasks=_known(tasks),
        skills=_known(skills),
        supervisor=_known(supervisor),
        model=_known(model),
        detectors=_known(detectors),
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
        source=source,
        resources=resources or {},
    )
    return profile, sink, source


def _dump_value(value: object, limit: int | None = None) -> str:
    """An override's value as YAML text; cut to ``limit`` characters where one is given."""
    if limit is not None and not isinstance(value, str | int | float | bool | None):
        return shorten(value, limit)  # a large list is not dumped whole to be cut
    try:
        text = (
            yaml.safe_dump(value, default_flow_style=True, width=10_000)
            .strip()
            .removesuffix("...")
            .strip()
        )
    except (yaml.YAMLError, ValueError):  # not a YAML value, or an integer too long to print
        text = shorten(value)
    return text if limit is None or len(text) <= limit else text[: limit - 3] + "..."


def parse_override(assignment: str) -> tuple[str, object]:
    """Split ``PATH=VALUE`` as the command line gives it; VALUE is read as YAML (``30`` is 30).

    The value is read as a profile is (`safety_audit.yamlio`), with the same limits; a
    non-finite number (``.nan``, ``.inf``, ``1e400``) is refused here with its key path.

    Raises:
        ConfigError: There is no ``=``, the path is empty, the value is not YAML, or it is a
            number that is not finite.
    """
    path, eq, raw = assignment.partition("=")
    path = path.strip()
    if not eq or not path:
        msg = f"--set {shorten(assignment)}: expected PATH=VALUE, for example supervisor.xcrit=30"
        raise ConfigError(msg)
    try:
        value = load_yaml(raw) if raw.strip() else ""
    except YamlError as err:
        msg = f"--set {shorten(path)}: the value is not YAML: {err.problem}"
        raise ConfigError(msg) from None
    if isinstance(value, float) and not math.isfinite(value):  # as the user typed it
        msg = f"--set {clip(path)} must be a finite number, got {clip(raw.strip())}"
        raise ConfigError(msg)
    _check_finite(value, path, "--set ")
    return path, value


def read_overrides(path: Path | str) -> dict[str, object]:
    """Read an overrides file: a YAML mapping of key paths to values (what ``tune`` writes).

    The file is read as a profile is (`safety_audit.yamlio`): bounded in size, UTF-8, no key
    twice, no alias bomb; a non-finite number is refused with its key path.

    Args:
        path: The file (``recommended.yaml``).

    Returns:
        Key path to value, as `load_profile`'s ``overrides`` takes them; empty for an empty
        file.

    Raises:
        ConfigError: The file cannot be read, is not YAML, is not a mapping of key paths to
            values, or holds a number that is not finite.
    """
    text = read_text(path, "overrides file")
    doc = load_yaml(text, str(path))
    if doc is None:
        return {}
    if not isinstance(doc, Mapping) or not all(isinstance(k, str) and k for k in doc):
        msg = f"{path}: an overrides file must be a YAML mapping of key paths to values"
        raise ConfigError(msg)
    out = {str(k): v for k, v in doc.items()}
    for key, value in out.items():
        _check_finite(value, key, f"{path}: ")
    return out


def _check_finite(value: object, path: str, prefix: str) -> None:
    """Refuse a non-finite number in an override's value, however deep in a list."""
    stack: list[tuple[object, str]] = [(value, path)]
    while stack:
        item, where = stack.pop()
        if isinstance(item, float) and not math.isfinite(item):
            msg = f"{prefix}{clip(where)} must be a finite number, got {shorten(item)}"
            raise ConfigError(msg)
        if isinstance(item, list):
            stack.extend((v, f"{where}[{i}]") for i, v in enumerate(item))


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
        msg = f"override {shorten(path)}: empty key in the path"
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
            known = clip(".".join(keys[: i + 1]))
            msg = f"override {shorten(path)}: the profile has no key {known}"
            raise ConfigError(msg)
        node = node[key]
    if not isinstance(node, Mapping):
        msg = f"override {shorten(path)}: {clip('.'.join(keys[:-1]))} is not a mapping"
        raise ConfigError(msg)
    current = node.get(keys[-1])
    # A list of values (model.cutpoints) is one value; a mapping or a list of them (tasks,
    # monitors) is a section.
    if isinstance(current, Mapping) or (
        isinstance(current, list) and any(isinstance(v, Mapping | list) for v in current)
    ):
        msg = f"override {shorten(path)}: {'.'.join(keys)} is a section; set one of its values"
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


# --- the sections ------------------------------------------------------------------------------
#
# Each section function raises `_InvalidError` where it cannot go on (the section is not a mapping),
# and otherwise records a bad value in the sink and goes on with the next key or item, so that
# one run finds every error. A spec whose own values are bad is left out of the result; the
# names a document declares are kept apart (`_declared`), so that a reference to a declared but
# invalid item is not reported a second time.


def _signals(node: _Node) -> dict[str, SignalSpec]:
    out: dict[str, SignalSpec] = {}
    for name, sub in node.free_mapping().items():
        spec = _collect(node.sink, _signal, name, sub)
        if spec is not None:
            out[name] = spec
    return out


def _signal(name: str, sub: _Node) -> SignalSpec | None:
    mark = len(sub.sink)
    keys = sub.mapping(
        required=("topic", "type", "fields"),
        optional=("period_s", "required", "stamp"),
    )
    topic = _collect(sub.sink, keys["topic"].string)
    msgtype = _collect(sub.sink, keys["type"].string)
    fields = _collect(sub.sink, _fields, keys["fields"])
    period_s = (
        _collect(sub.sink, keys["period_s"].number, positive=True) if "period_s" in keys else None
    )
    required = _collect(sub.sink, keys["required"].boolean) if "required" in keys else True
    stamp = _collect(sub.sink, keys["stamp"].choice, "log", "header") if "stamp" in keys else "log"
    if len(sub.sink) > mark or topic is None or msgtype is None or fields is None:
        return None
    return SignalSpec(
        name=name,
        topic=topic,
        msgtype=msgtype,
        fields=fields,
        period_s=period_s,
        required=bool(required),
        stamp=cast(Literal["log", "header"], stamp),
    )


def _fields(node: _Node) -> dict[str, str]:
    mark = len(node.sink)
    fields: dict[str, str] = {}
    for col, path in node.free_mapping().items():
        value = _collect(node.sink, path.string)
        if value is not None:
            fields[col] = value
    if not node.value:
        raise node.fail("a mapping of at least one column to a field path")
    if len(node.sink) > mark:
        raise _InvalidError([])
    return fields


_D = TypeVar("_D", Severity, Extent, Occurrence, Availability)


def _domain(node: _Node, enum: type[_D]) -> _D:
    value = node.value
    if not isinstance(value, enum) and (
        isinstance(value, bool) or not isinstance(value, int) or abs(value) > 1000
    ):
        raise node.fail("one of " + ", ".join(str(int(m)) for m in enum))
    try:
        return coerce(enum, node.value, node.path)
    except ScoringError as err:
        raise _InvalidError([ProfileIssue(node.path, str(err))]) from None


def _resources(node: _Node) -> dict[str, ResourceSpec]:
    out: dict[str, ResourceSpec] = {}
    for name, sub in node.free_mapping().items():
        spec = _collect(node.sink, _resource, name, sub)
        if spec is not None:
            out[name] = spec
    return out


def _resource(name: str, sub: _Node) -> ResourceSpec:
    keys = sub.mapping(required=("units",), optional=("need",))
    units = tuple(u.string() for u in keys["units"].items())
    if not units or len(set(units)) != len(units):
        raise keys["units"].fail("a list of distinct unit names")
    need = keys["need"].integer(minimum=1) if "need" in keys else 1
    if need > len(units):
        raise keys["need"].fail(f"at most the number of units ({len(units)})")
    return ResourceSpec(name=name, units=units, need=need)


_MONITOR_COMMON = ("rule", "name", "source", "unit", "confirm_s", "heal_s", "permanent_after_s")
"""Keys every monitor may have, whatever its rule."""


def _monitor(
    node: _Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> MonitorSpec | None:
    if not isinstance(node.value, Mapping) or "rule" not in node.value:
        raise node.fail("a mapping with a rule")
    rule = node.child("rule").choice(*MONITOR_RULES)
    roles, required, optional = MONITOR_RULES[rule]
    mark = len(node.sink)
    keys = node.mapping(required=(*roles, *required), optional=(*_MONITOR_COMMON, *optional))
    refs: dict[str, tuple[str, str]] = {}
    for role in roles:
        ref = _collect(node.sink, _ref, keys[role], signal_only=role in _SIGNAL_ROLES.get(rule, ()))
        if ref is not None:
            refs[role] = ref
    params: dict[str, float] = {}
    for k in (*required, *optional):
        if k in keys:
            value = _collect(node.sink, keys[k].number, positive=k not in _SIGNED_PARAMS)
            if value is not None:
                params[k] = value
    if rule == "watchdog":
        for key in ("confirm_s", "heal_s"):
            if key in keys:  # a silence is confirmed after factor periods and heals at a message
                node.sink.extend(
                    keys[key].fail("absent on a watchdog (its factor sets when it raises)").issues
                )
    if rule == "limit" and not any(k in keys for k in ("lo", "hi")):
        node.sink.extend(node.fail("a limit with lo, hi or both").issues)
    if rule == "limit" and "lo" in params and "hi" in params and params["lo"] >= params["hi"]:
        node.sink.extend(keys["hi"].fail(f"a number > lo ({params['lo']:g})").issues)
    unit = (
        _collect(node.sink, _unit, keys["unit"], resources, declared_resources)
        if "unit" in keys
        else None
    )
    name = _collect(node.sink, keys["name"].string) if "name" in keys else rule
    source = (
        _collect(node.sink, keys["source"].choice, *(s.value for s in FaultSource))
        if "source" in keys
        else "hardware"
    )
    confirm_s = _collect(node.sink, keys["confirm_s"].number, 0) if "confirm_s" in keys else 0.0
    heal_s = _collect(node.sink, keys["heal_s"].number, 0) if "heal_s" in keys else 0.0
    after_s = (
        _collect(node.sink, keys["permanent_after_s"].number, positive=True)
        if "permanent_after_s" in keys
        else None
    )
    if len(node.sink) > mark:
        return None
    return MonitorSpec(
        rule=rule,
        name=_known(name),
        refs=refs,
        params=params,
        source=FaultSource(_known(source)),
        unit=unit,
        confirm_s=_known(confirm_s),
        heal_s=_known(heal_s),
        permanent_after_s=after_s,
    )


def _ref(node: _Node, *, signal_only: bool) -> tuple[str, str]:
    text = node.string()
    if signal_only:
        if "." in text:
            raise node.fail("a signal name")
        return (text, "")
    sig, dot, column = text.partition(".")
    if not dot or not sig or not column:
        raise node.fail("signal.column")
    return (sig, column)


def _unit(
    node: _Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> str:
    unit = node.string()
    res, dot, name = unit.partition(".")
    if res in declared_resources and res not in resources:
        return unit  # the resource is invalid, and reported where it is declared
    if not dot and res in resources:
        return unit  # the whole resource: its units cannot be told apart by this monitor
    if not dot or res not in resources or name not in resources[res].units:
        raise node.fail(
            "resource.unit naming a unit of a declared resource, or a declared resource"
        )
    return unit


def _skills(
    node: _Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> dict[str, SkillSpec]:
    out: dict[str, SkillSpec] = {}
    for name, sub in node.free_mapping().items():
        spec = _collect(node.sink, _skill, name, sub, resources, declared_resources)
        if spec is not None:
            out[name] = spec
    if not node.value:
        raise node.fail("a mapping of at least one skill")
    return out


def _skill(
    name: str, sub: _Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> SkillSpec:
    keys = sub.mapping(required=("primitives",), optional=("essential", "params", "active"))
    prims: list[PrimitiveSpec] = []
    for pname, pnode in keys["primitives"].free_mapping().items():
        prim = _collect(sub.sink, _primitive, pname, pnode, resources, declared_resources)
        if prim is not None:
            prims.append(prim)
    if not keys["primitives"].value:
        sub.sink.extend(keys["primitives"].fail("a mapping of at least one primitive").issues)
    params: dict[str, float] = {}
    if "params" in keys:
        pmap = _collect(sub.sink, keys["params"].mapping, optional=SKILL_PARAM_KEYS) or {}
        for k, v in pmap.items():
            value = _collect(sub.sink, v.number, positive=True)
            if value is not None:
                params[k] = value
    essential = _collect(sub.sink, keys["essential"].boolean) if "essential" in keys else True
    active = (
        _collect(sub.sink, keys["active"].choice, "events", "always")
        if "active" in keys
        else "events"
    )
    return SkillSpec(
        name=name,
        essential=bool(essential),
        primitives=tuple(sorted(prims, key=lambda p: p.name)),
        params=params,
        active=cast(Literal["events", "always"], active or "events"),
    )


def _primitive(
    name: str, node: _Node, resources: Mapping[str, ResourceSpec], declared_resources: Sequence[str]
) -> PrimitiveSpec | None:
    sink = node.sink
    mark = len(sink)
    pkeys = node.mapping(
        required=("severity", "extent", "occurrence"),
        optional=("chi_by_source", "inputs", "resources", "monitors", "feeds"),
    )
    severity = _collect(sink, _domain, pkeys["severity"], Severity)
    extent = _collect(sink, _domain, pkeys["extent"], Extent)
    occurrence = _collect(sink, _domain, pkeys["occurrence"], Occurrence)
    used: list[str] = []
    for rnode in (_collect(sink, pkeys["resources"].items) or []) if "resources" in pkeys else []:
        res = _collect(sink, rnode.string)
        if res is not None and res not in declared_resources:
            sink.extend(rnode.fail("a resource declared under resources").issues)
        elif res is not None:
            used.append(res)
    monitors: list[MonitorSpec] = []
    names: list[str] = []
    for mnode in (_collect(sink, pkeys["monitors"].items) or []) if "monitors" in pkeys else []:
        mon = _collect(sink, _monitor, mnode, resources, declared_resources)
        if mon is not None:
            monitors.append(mon)
        if isinstance(mnode.value, Mapping):
            given = mnode.value.get("name", mnode.value.get("rule"))
            names.append(given if isinstance(given, str) else repr(given))
    if len(set(names)) != len(names):
        sink.extend(pkeys["monitors"].fail("monitors with distinct names (set name:)").issues)
    feeds: tuple[str, ...] = ()
    if "feeds" in pkeys:
        items = _collect(sink, pkeys["feeds"].items) or []
        feeds = tuple(f for f in (_collect(sink, i.string) for i in items) if f is not None)
        if extent is not None and extent is not Extent.EXTERNAL:
            sink.extend(pkeys["feeds"].fail("absent on a primitive of isolated extent (1)").issues)
    chi: dict[FaultSource, Availability] = {}
    if "chi_by_source" in pkeys:
        cmap = _collect(sink, pkeys["chi_by_source"].free_mapping) or {}
        for src, cnode in cmap.items():
            if src not in {s.value for s in FaultSource}:
                sink.append(
                    ProfileIssue(
                        cnode.path,
                        f"unknown key {cnode.path} (allowed here: hardware, software, unknown)",
                    )
                )
                continue
            value = _collect(sink, _domain, cnode, Availability)
            if value is not None:
                chi[FaultSource(src)] = value
    inputs: tuple[str, ...] = ()
    if "inputs" in pkeys:
        items = _collect(sink, pkeys["inputs"].items) or []
        inputs = tuple(i for i in (_collect(sink, n.string) for n in items) if i is not None)
    if len(sink) > mark or severity is None or extent is None or occurrence is None:
        return None
    return PrimitiveSpec(
        name=name,
        severity=severity,
        extent=extent,
        occurrence=occurrence,
        chi_by_source=chi,
        inputs=inputs,
        resources=tuple(used),
        monitors=tuple(monitors),
        feeds=feeds,
    )


def _tasks(node: _Node, declared_skills: Sequence[str]) -> tuple[TaskSpec, ...]:
    out: list[TaskSpec] = []
    items = node.items()
    for item in items:
        task = _collect(node.sink, _task, item, declared_skills)
        if task is not None:
            out.append(task)
    if not items:
        raise node.fail("a list of at least one task")
    return tuple(out)


def _task(item: _Node, declared_skills: Sequence[str]) -> TaskSpec | None:
    mark = len(item.sink)
    keys = item.mapping(required=("name", "skills"))
    name = _collect(item.sink, keys["name"].string)
    names: list[str] = []
    for sk in _collect(item.sink, keys["skills"].items) or []:
        skill = _collect(item.sink, sk.string)
        if skill is not None and skill not in declared_skills:
            item.sink.append(
                ProfileIssue(sk.path, f"{sk.path} names skill {shorten(skill)}, not declared")
            )
        elif skill is not None:
            names.append(skill)
    if len(item.sink) > mark or name is None:
        return None
    return TaskSpec(name=name, skills=tuple(names))


def _cross_check(
    skills: Mapping[str, SkillSpec],
    signals: Mapping[str, SignalSpec] | None,
    declared_signals: Sequence[str],
    skills_node: _Node | None,
    sink: list[ProfileIssue],
) -> None:
    """What a primitive names elsewhere: signals (inputs, monitors) and skills (feeds)."""
    declared = _declared_primitives(skills_node)
    for skill in skills.values():
        for prim in skill.primitives:
            where = f"skills.{skill.name}.primitives.{prim.name}"
            for i, sig in enumerate(prim.inputs):
                if sig not in declared_signals and signals is not None:
                    path = f"{where}.inputs[{i}]"
                    msg = f"{path} names signal {shorten(sig)}, which signals does not declare"
                    sink.append(ProfileIssue(path, msg))
            for i, mon in enumerate(prim.monitors):
                if signals is not None:
                    sink.extend(
                        _check_refs(mon, signals, declared_signals, f"{where}.monitors[{i}]")
                    )
            for i, fed in enumerate(prim.feeds):
                fed_skill, dot, fed_prim = fed.partition(".")
                known = fed_skill in declared and fed_skill != skill.name
                if known and dot:
                    known = fed_prim in declared[fed_skill]
                if not known:
                    path = f"{where}.feeds[{i}]"
                    msg = (
                        f"{path} must name another declared skill, or one of its "
                        f"primitives as skill.primitive, got {shorten(fed)}"
                    )
                    sink.append(ProfileIssue(path, msg))


def _check_refs(
    mon: MonitorSpec, signals: Mapping[str, SignalSpec], declared: Sequence[str], where: str
) -> list[ProfileIssue]:
    """Every input of a monitor names a declared signal and one of its (derived) columns."""
    out: list[ProfileIssue] = []
    for role, (sig, column) in mon.refs.items():
        path = f"{where}.{role}"
        if sig not in declared:
            out.append(
                ProfileIssue(
                    path, f"{path} names signal {shorten(sig)}, which signals does not declare"
                )
            )
            continue
        if sig not in signals:
            continue  # declared, but invalid: reported where it is declared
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
                msg = f"{path}: signal {sig} has no column {shorten(column)} (it has {known})"
                out.append(ProfileIssue(path, msg))
        if mon.rule == "watchdog" and signals[sig].period_s is None:
            out.append(ProfileIssue(path, f"{path}: a watchdog needs signals.{sig}.period_s"))
        if not column and mon.rule == "distance_check":
            planar = {"lat_deg", "lon_deg"} <= set(fields) or {"x_m", "y_m"} <= set(fields)
            if not planar:
                msg = f"{path}: signal {sig} has neither lat_deg/lon_deg nor x_m/y_m"
                out.append(ProfileIssue(path, msg))
    return out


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

_RECONFIG_POLICIES = ("auto", "logged", "assume_success", "assume_failure", "score_drop")


def _supervisor(node: _Node | None) -> SupervisorParams | None:
    if node is None:
        return SupervisorParams()
    sink = node.sink
    mark = len(sink)
    keys = node.mapping(optional=_SUPERVISOR_KEYS)
    base = SupervisorParams()

    def num(key: str, default: float) -> float | None:
        return _collect(sink, keys[key].number, 0) if key in keys else default

    def pick(key: str, default: str, *options: str) -> str | None:
        return _collect(sink, keys[key].choice, *options) if key in keys else default

    ref = keys.get("percent_reference")
    zcrit, zzcrit, zmin = (
        num("zcrit", base.zcrit),
        num("zzcrit", base.zzcrit),
        num("zmin", base.zmin),
    )
    xcrit, ycrit = num("xcrit", base.xcrit), num("ycrit", base.ycrit)
    w = _collect(sink, keys["w"].integer) if "w" in keys else base.w
    abort = (
        _collect(sink, keys["abort_on_exhausted"].boolean)
        if "abort_on_exhausted" in keys
        else base.abort_on_exhausted
    )
    mode = pick("threshold_mode", base.threshold_mode, "absolute", "percent")
    reference = (
        _collect(sink, ref.number, positive=True)
        if ref is not None and ref.value is not None
        else None
    )
    policy = pick("reconfig_policy", base.reconfig_policy, *_RECONFIG_POLICIES)
    settle_s = (
        _collect(sink, keys["settle_s"].number, positive=True)
        if "settle_s" in keys
        else base.settle_s
    )
    unknown = pick("unknown_policy", base.unknown_policy, "hold", "worst")
    if len(sink) > mark:
        return None
    params = SupervisorParams(
        zcrit=_known(zcrit),
        zzcrit=_known(zzcrit),
        zmin=_known(zmin),
        xcrit=_known(xcrit),
        ycrit=_known(ycrit),
        w=_known(w),
        abort_on_exhausted=bool(abort),
        threshold_mode=cast(ThresholdMode, mode),
        percent_reference=reference,
        reconfig_policy=cast(ReconfigPolicy, policy),
        settle_s=_known(settle_s),
        unknown_policy=cast(UnknownPolicy, unknown),
    )
    errors: list[ProfileIssue] = []
    if params.ycrit > params.xcrit:
        msg = f"supervisor.ycrit ({params.ycrit:g}) must be <= xcrit ({params.xcrit:g}): hysteresis"
        errors.append(ProfileIssue("supervisor.ycrit", msg))
    if params.xcrit >= params.zzcrit:
        msg = f"supervisor.xcrit ({params.xcrit:g}) must be < zzcrit ({params.zzcrit:g})"
        errors.append(ProfileIssue("supervisor.xcrit", msg))
    if params.zmin >= params.zzcrit:
        msg = f"supervisor.zmin ({params.zmin:g}) must be < zzcrit ({params.zzcrit:g})"
        errors.append(ProfileIssue("supervisor.zmin", msg))
    if errors:
        raise _InvalidError(errors)
    return params


def _threshold_notes(params: SupervisorParams, tasks: tuple[TaskSpec, ...]) -> list[ProfileIssue]:
    """Thresholds that are legal but probably not meant (MODEL.md 4.7), as warnings."""
    notes: list[ProfileIssue] = []
    if params.zmin < params.xcrit:
        msg = (
            f"supervisor.zmin ({params.zmin:g}) < xcrit ({params.xcrit:g}): every Fault Mode "
            "entry reconfigures"
        )
        notes.append(ProfileIssue("supervisor.zmin", msg, "warning"))
    if params.ycrit > params.zmin:
        msg = (
            f"supervisor.ycrit ({params.ycrit:g}) > zmin ({params.zmin:g}): the supervisor "
            "returns to Normal above the reconfiguration threshold"
        )
        notes.append(ProfileIssue("supervisor.ycrit", msg, "warning"))
    if any(len(t.skills) == 1 for t in tasks) and params.zzcrit != params.zcrit:
        msg = (
            f"supervisor.zzcrit ({params.zzcrit:g}) != zcrit ({params.zcrit:g}) with a "
            "single-skill task: R and S are the same there, so the paper sets ZZcrit = Zcrit"
        )
        notes.append(ProfileIssue("supervisor.zzcrit", msg, "warning"))
    return notes


_MODEL_KEYS = (
    "cutpoints",
    "timeout_scope",
    "coefficients",
    "occurrence",
    "occurrence_rates_per_h",
    "dedupe_shared_faults",
)


def _model(node: _Node | None) -> ModelParams | None:
    if node is None:
        return ModelParams()
    sink = node.sink
    mark = len(sink)
    keys = node.mapping(optional=_MODEL_KEYS)
    base = ModelParams()
    cutpoints = base.cutpoints
    if "cutpoints" in keys:
        got = _collect(sink, _increasing, keys["cutpoints"], 4, "four strictly increasing numbers")
        if got is not None:
            cutpoints = (got[0], got[1], got[2], got[3])
    coefficients = dict(base.coefficients)
    if "coefficients" in keys:
        cmap = _collect(sink, keys["coefficients"].mapping, optional=tuple(base.coefficients))
        for k, v in (cmap or {}).items():
            value = _collect(sink, v.number, positive=True)
            if value is not None:
                coefficients[k] = value
    rates = base.occurrence_rates_per_h
    if "occurrence_rates_per_h" in keys:
        got = _collect(
            sink,
            _increasing,
            keys["occurrence_rates_per_h"],
            3,
            "three strictly increasing rates",
            positive=True,
        )
        if got is not None:
            rates = (got[0], got[1], got[2])
    timeout_scope = (
        _collect(sink, keys["timeout_scope"].choice, "all", "active_only")
        if "timeout_scope" in keys
        else base.timeout_scope
    )
    occurrence = (
        _collect(sink, keys["occurrence"].choice, "declared", "observed")
        if "occurrence" in keys
        else base.occurrence
    )
    dedupe = (
        _collect(sink, keys["dedupe_shared_faults"].boolean)
        if "dedupe_shared_faults" in keys
        else base.dedupe_shared_faults
    )
    if len(sink) > mark:
        return None
    return ModelParams(
        cutpoints=cutpoints,
        timeout_scope=cast(TimeoutScope, timeout_scope),
        coefficients=coefficients,
        occurrence=cast(Literal["declared", "observed"], occurrence),
        occurrence_rates_per_h=rates,
        dedupe_shared_faults=bool(dedupe),
    )


def _increasing(
    node: _Node, count: int, expected: str, *, positive: bool = False
) -> tuple[float, ...]:
    items = node.items()
    values = [i.number(positive=True) if positive else i.number(minimum=0) for i in items]
    if len(values) != count or any(b <= a for a, b in pairwise(values)):
        raise node.fail(expected)
    return tuple(values)


_DETECTOR_KEYS = (
    "distance_margin_m",
    "orientation_margin_deg",
    "thrust_tolerance",
    "thrust_min_s",
    "heal_s",
)


def _detectors(
    node: _Node | None, declared_skills: Sequence[str]
) -> dict[str, DetectorParams] | None:
    out = {name: DetectorParams() for name in declared_skills}
    if node is None:
        return out
    sink = node.sink
    mark = len(sink)
    for name, sub in node.mapping(optional=tuple(declared_skills)).items():
        keys = _collect(sink, sub.mapping, optional=_DETECTOR_KEYS) or {}
        values: dict[str, float] = {}
        for k, v in keys.items():
            value = (
                _collect(sink, v.number, 0)
                if k == "heal_s"
                else _collect(sink, v.number, positive=True)
            )
            if value is not None:
                values[k] = value
        out[name] = DetectorParams(**values)
    if len(sink) > mark:
        return None
    return out


# --- validation helpers -----------------------------------------------------------------------


class _InvalidError(ConfigError):
    """A value the parser cannot use, with the issues that say why (already in no sink)."""

    def __init__(self, issues: Sequence[ProfileIssue]) -> None:
        self.issues = list(issues)
        super().__init__("; ".join(i.message for i in issues) or "invalid profile")


_T = TypeVar("_T")
_P = ParamSpec("_P")


def _collect(
    sink: list[ProfileIssue], fn: Callable[_P, _T], *args: _P.args, **kwargs: _P.kwargs
) -> _T | None:
    """Call ``fn``; where it finds the value invalid, record why and return None."""
    try:
        return fn(*args, **kwargs)
    except _InvalidError as err:
        sink.extend(err.issues)
        return None


def _known(value: _T | None) -> _T:
    """A value parsed where no error was recorded, so never None."""
    if value is None:
        raise _InvalidError([ProfileIssue("", "internal error: a value was not parsed")])
    return value


def _declared(node: _Node | None) -> tuple[str, ...]:
    """The names a mapping section declares, in order, whether or not their values are valid."""
    if node is None or not isinstance(node.value, Mapping):
        return ()
    return tuple(k for k in node.value if isinstance(k, str))


def _declared_primitives(skills: _Node | None) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    if skills is None or not isinstance(skills.value, Mapping):
        return out
    for name, skill in skills.value.items():
        prims = skill.get("primitives") if isinstance(skill, Mapping) else None
        if isinstance(name, str):
            out[name] = (
                {p for p in prims if isinstance(p, str)} if isinstance(prims, Mapping) else set()
            )
    return out


class _Node:
    """A YAML value with its key path, so every error can say where it is."""

    __slots__ = ("path", "sink", "source", "value")

    def __init__(self, value: object, path: str, source: str, sink: list[ProfileIssue]) -> None:
        self.value = value
        self.path = path
        self.source = source
        self.sink = sink

    def fail(self, expected: str) -> _InvalidError:
        where = self.path or "the profile"
        return _InvalidError(
            [ProfileIssue(self.path, f"{where} must be {expected}, got {shorten(self.value)}")]
        )

    def child(self, key: str | int) -> _Node:
        sub = f"{self.path}[{key}]" if isinstance(key, int) else _join(self.path, key)
        if isinstance(self.value, Mapping):
            return _Node(self.value[key], sub, self.source, self.sink)
        if isinstance(self.value, list) and isinstance(key, int):
            return _Node(self.value[key], sub, self.source, self.sink)
        raise self.fail("a mapping")

    def mapping(
        self,
        required: tuple[str, ...] = (),
        optional: tuple[str, ...] = (),
        *,
        abort_on_missing: bool = True,
    ) -> dict[str, _Node]:
        """The known keys' values; unknown keys are recorded, a missing key stops here."""
        if not isinstance(self.value, Mapping):
            raise self.fail("a mapping")
        known = set(required) | set(optional)
        issues: list[ProfileIssue] = []
        for key in self.value:
            if not isinstance(key, str):
                issues.extend(
                    _Node(key, self.path, self.source, self.sink)
                    .fail("a mapping with string keys")
                    .issues
                )
            elif key not in known:
                where = _join(self.path, key)
                allowed = ", ".join(sorted(known))
                issues.append(ProfileIssue(where, f"unknown key {where} (allowed here: {allowed})"))
        missing = [
            ProfileIssue(_join(self.path, key), f"missing key {_join(self.path, key)}")
            for key in required
            if key not in self.value
        ]
        if missing and abort_on_missing:
            raise _InvalidError([*issues, *missing])
        self.sink.extend([*issues, *missing])
        return {key: self.child(key) for key in self.value if isinstance(key, str) and key in known}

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
        """A finite number (`yamlio.read_number`: NaN and infinities are refused)."""
        try:
            return read_number(self.value, self._where(), minimum=minimum, positive=positive)
        except ConfigError as err:
            raise _InvalidError([ProfileIssue(self.path, str(err))]) from None

    def integer(self, minimum: int = 0) -> int:
        """An integer of at most `yamlio.MAX_INT_DIGITS` digits."""
        try:
            return read_integer(self.value, self._where(), minimum=minimum)
        except ConfigError as err:
            raise _InvalidError([ProfileIssue(self.path, str(err))]) from None

    def _where(self) -> str:
        return self.path or "the profile"

    def boolean(self) -> bool:
        if not isinstance(self.value, bool):
            raise self.fail("true or false")
        return self.value

    def choice(self, *options: str) -> str:
        if self.value not in options:
            raise self.fail("one of " + ", ".join(options))
        return str(self.value)


def _join(path: str, key: str) -> str:
    """A key path one key deeper; a key too long to show is cut (messages only)."""
    key = clip(key, 80)
    return f"{path}.{key}" if path else key
