"""The robot profile: one YAML file, read once into frozen, validated dataclasses.

A profile says which topics and fields carry which signals, which tasks, skills and primitives
the mission has with the paper's static factors, the supervisor's parameters, and the detector
settings. A user audits another robot by writing another profile, not code.

Unknown keys are rejected rather than ignored (coverage.py only warns): for a safety tool a typo
must not silently disable a check. Every error names the key path, for example
``skills.goto.primitives.line.severity must be one of 0, 2, 6, got 3``, and one reading finds
them all (`validate_profile_text` returns them as `ProfileIssue` records).

The rooms: `spec` (the dataclasses and vocabularies), `load` (the shipped profiles, reading a
file or a text), `overrides` (values set by key path), `sections` (the parser of each section);
the YAML itself is read by `yamlio` (`load_yaml`, and `Node` for typed access by key path,
shared with the simulator's scenario files).
"""

from __future__ import annotations

from safety_audit.profile.load import (
    default_profile_path,
    load_profile,
    parse_profile,
    read_profile_text,
    shipped_profiles,
    validate_profile_text,
)
from safety_audit.profile.overrides import (
    apply_overrides,
    parse_override,
    read_overrides,
    resolve_override_path,
)
from safety_audit.profile.spec import (
    DERIVED_COLUMNS,
    MONITOR_RULES,
    OPTIONAL_ROLES,
    SKILL_PARAM_KEYS,
    DetectorParams,
    ModelParams,
    MonitorSpec,
    PrimitiveSpec,
    Profile,
    ProfileIssue,
    ResourceSpec,
    SignalSpec,
    SkillSpec,
    SupervisorParams,
    TaskSpec,
)

__all__ = [
    "DERIVED_COLUMNS",
    "MONITOR_RULES",
    "OPTIONAL_ROLES",
    "SKILL_PARAM_KEYS",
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
    "apply_overrides",
    "default_profile_path",
    "load_profile",
    "parse_override",
    "parse_profile",
    "read_overrides",
    "read_profile_text",
    "resolve_override_path",
    "shipped_profiles",
    "validate_profile_text",
]
