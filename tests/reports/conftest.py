"""Audit results built by hand for the report tests, and a checker for the result schema.

Each case goes through the real pipeline from fault records on: hand-made ``FaultRecord``s ->
``safety_audit.model.timeline.score`` -> ``safety_audit.supervisor.replay.replay`` ->
``safety_audit.pipeline.judge``, over small synthetic signal frames. Only the recording and the
detectors are skipped, so these tests do not depend on sample logs.
"""

from __future__ import annotations

import dataclasses
import json
import re
import sys
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from safety_audit.detectors._records import Detection, FaultRecord, SkillRun, Unknown
from safety_audit.domains import FaultSource, Persistence
from safety_audit.errors import SafetyAuditWarning
from safety_audit.model.timeline import score
from safety_audit.pipeline import AuditedRecording, AuditResult, judge
from safety_audit.profile import Profile, default_profile_path, load_profile, parse_profile
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, Signals
from safety_audit.supervisor.replay import replay
from safety_audit.tables import Table

# Helpers beside this file (chromium_layout); pytest runs in importlib mode, so put them on the
# path for the test modules here.
sys.path.insert(0, str(Path(__file__).resolve().parent))

START_NS = 1_700_000_000_123_456_789
"""A large, non-round recording start, so absolute times leaking into t_s would show."""

S = 1_000_000_000
"""One second. [ns]"""

HOSTILE = "</script><img src=x onerror=alert(1)>"
"""A topic name and an evidence string that must come out escaped."""


def at(seconds: float) -> int:
    """Return the log time ``seconds`` after the recording start. [ns]"""
    return START_NS + round(seconds * S)


def _frames(duration_s: float) -> dict[str, Table]:
    t = np.arange(START_NS, at(duration_s), S // 10, dtype=np.int64)
    odom = Table(t, {"x_m": np.linspace(0.0, 30.0, len(t)), "vx_mps": np.full(len(t), 0.5)})
    imu = Table(t, {"ax_mps2": np.zeros(len(t))})
    return {"odom": odom, "imu": imu}


def make_result(
    *,
    faults: Iterable[FaultRecord] = (),
    unknown: Iterable[Unknown] = (),
    integrity: Iterable[IntegrityIssue] = (),
    runs: Iterable[SkillRun] | None = None,
    duration_s: float = 60.0,
    profile: Profile | None = None,
    topics: Mapping[str, tuple[str, int]] | None = None,
) -> AuditResult:
    """Build an audit result through the real scoring, replay and verdict."""
    profile = profile if profile is not None else load_profile()
    end_ns = at(duration_s)
    if runs is None:
        params = dict(profile.skills["goto"].params)
        runs = (SkillRun("goto", "inspection", 0, at(2.0), at(55.0), params, "success"),)
    detection = Detection(
        faults=tuple(faults), unknown=tuple(unknown), runs=tuple(runs), reconfig_outcomes=()
    )
    signals = Signals(
        path=Path("mission.mcap"),
        format="mcap",
        start_ns=START_NS,
        end_ns=end_ns,
        frames=_frames(duration_s),
        integrity=tuple(integrity),
        topics=dict(topics)
        if topics is not None
        else {"/zarco/odom": ("nav_msgs/msg/Odometry", 3000), "/zarco/imu/data": ("x", 6000)},
    )
    timeline = score(detection, profile, START_NS, end_ns)
    supervised = replay(timeline, profile, detection)
    return AuditResult(
        recording=AuditedRecording(
            path=Path("mission.mcap"),
            sha256="ab" * 32,
            format="mcap",
            start_ns=START_NS,
            end_ns=end_ns,
            size_bytes=12345,
        ),
        profile=profile,
        signals=signals,
        detection=detection,
        scores=timeline,
        replay=supervised,
        verdict=judge(signals, detection, timeline, supervised, profile),
        tool_version="0.1.0",
    )


def thruster_faults(
    evidence_text: str = "thruster feedback departs from its command",
) -> list[FaultRecord]:
    """The paper's narrative: an intermittent thruster fault, then /timeout makes it permanent.

    GoTo = 60 at 10 s (Line 36, Rotation 16, AccCtrl 60); 96 from 40 s, which aborts.
    """
    prims = ("acceleration_control", "line", "rotation")
    out: list[FaultRecord] = []
    for n, prim in enumerate(prims):
        out.append(
            FaultRecord(
                id=f"F00{n + 1}",
                skill="goto",
                primitive=prim,
                rule="p1_distance" if prim != "acceleration_control" else "p2_acceleration",
                persistence=Persistence.INTERMITTENT,
                source=FaultSource.HARDWARE,
                raised_ns=at(10.0),
                cleared_ns=at(40.0),
                evidence={"thrust_error": 0.4375, "why": evidence_text, "samples": 12},
            )
        )
    for n, prim in enumerate(prims):
        out.append(
            FaultRecord(
                id=f"F00{n + 4}",
                skill="goto",
                primitive=prim,
                rule="timeout",
                persistence=Persistence.PERMANENT,
                source=FaultSource.HARDWARE,
                raised_ns=at(40.0),
                cleared_ns=None,
                evidence={"elapsed_s": 38.0, "timeout_s": 38.0},
            )
        )
    return out


@pytest.fixture(scope="session")
def abort_result() -> AuditResult:
    """Thruster fault, reconfiguration (score_drop: fails), /timeout, abort at 40 s."""
    return make_result(
        faults=thruster_faults(),
        integrity=[
            IntegrityIssue(IntegrityKind.GAP, "/zarco/gps2/fix", at(20.0), at(21.5), "1.5 s gap"),
        ],
        runs=(
            SkillRun(
                "goto",
                "inspection",
                0,
                at(2.0),
                None,
                dict(load_profile().skills["goto"].params),
                None,
            ),
        ),
    )


@pytest.fixture(scope="session")
def unknown_result() -> AuditResult:
    """No fault, but the IMU is missing for 10 s: AccelerationControl is UNKNOWN there."""
    return make_result(
        unknown=[Unknown("goto", "acceleration_control", at(5.0), at(15.0), "imu stale")],
        integrity=[
            IntegrityIssue(IntegrityKind.GAP, "/zarco/imu/data", at(5.0), at(15.0), "10 s gap")
        ],
    )


@pytest.fixture(scope="session")
def ok_result() -> AuditResult:
    """A clean mission: no fault, no integrity issue."""
    return make_result()


@pytest.fixture(scope="session")
def hostile_result() -> AuditResult:
    """Recorded text that tries to break out of the page."""
    return make_result(
        faults=thruster_faults(evidence_text=HOSTILE),
        integrity=[IntegrityIssue(IntegrityKind.GAP, HOSTILE, at(1.0), at(2.0), HOSTILE)],
        topics={HOSTILE: ("std_msgs/msg/String", 1)},
    )


@dataclass(frozen=True, slots=True)
class Cases:
    """The case builders, for test modules (which cannot import this conftest by name)."""

    start_ns: int
    hostile: str
    at: Callable[[float], int]
    make_result: Callable[..., AuditResult]
    thruster_faults: Callable[..., list[FaultRecord]]
    multi_skill_profile: Callable[[], Profile]


@pytest.fixture(scope="session")
def cases() -> Cases:
    """The case builders of this module."""
    return Cases(START_NS, HOSTILE, at, make_result, thruster_faults, multi_skill_profile)


# --- a checker for the subset of JSON Schema (draft 2020-12) that result.schema.json uses ---

_ANNOTATIONS = {"$schema", "$id", "$comment", "title", "description", "$defs"}
_KEYWORDS = {
    "$ref",
    "type",
    "enum",
    "const",
    "properties",
    "required",
    "additionalProperties",
    "items",
    "minItems",
    "maxItems",
    "minimum",
    "pattern",
    "if",
    "then",
}


def _is_type(value: object, name: str) -> bool:
    if name == "null":
        return value is None
    if name == "boolean":
        return isinstance(value, bool)
    if name == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if name == "number":
        return isinstance(value, int | float) and not isinstance(value, bool)
    if name == "string":
        return isinstance(value, str)
    if name == "array":
        return isinstance(value, list)
    if name == "object":
        return isinstance(value, dict)
    msg = f"unsupported type {name!r}"
    raise ValueError(msg)


def _same(a: object, b: object) -> bool:
    """JSON equality: true is not 1."""
    return isinstance(a, bool) == isinstance(b, bool) and a == b


def schema_errors(
    instance: object, schema: Mapping[str, object], root: Mapping[str, object], where: str = "$"
) -> list[str]:
    """Return every violation of ``schema`` by ``instance``; unknown keywords raise."""
    unknown = set(schema) - _KEYWORDS - _ANNOTATIONS
    if unknown:
        msg = f"schema at {where} uses keywords this checker does not know: {sorted(unknown)}"
        raise ValueError(msg)
    errors: list[str] = []
    ref = schema.get("$ref")
    if isinstance(ref, str):
        target: object = root
        for part in ref.removeprefix("#/").split("/"):
            assert isinstance(target, dict)
            target = target[part]
        assert isinstance(target, dict)
        errors += schema_errors(instance, target, root, where)
    kinds = schema.get("type")
    if kinds is not None:
        names = [kinds] if isinstance(kinds, str) else list(kinds)  # type: ignore[call-overload]
        if not any(_is_type(instance, str(n)) for n in names):
            errors.append(f"{where}: {instance!r} is not of type {names}")
            return errors
    if "enum" in schema:
        options = schema["enum"]
        assert isinstance(options, list)
        if not any(_same(instance, o) for o in options):
            errors.append(f"{where}: {instance!r} not in {options}")
    if "const" in schema and not _same(instance, schema["const"]):
        errors.append(f"{where}: {instance!r} != {schema['const']!r}")
    condition = schema.get("if")
    if isinstance(condition, dict) and not schema_errors(instance, condition, root, where):
        then = schema.get("then")
        if isinstance(then, dict):
            errors += schema_errors(instance, then, root, where)
    if isinstance(instance, dict):
        props = schema.get("properties", {})
        assert isinstance(props, dict)
        required = schema.get("required", [])
        assert isinstance(required, list)
        errors += [f"{where}: missing {key!r}" for key in required if key not in instance]
        extra = schema.get("additionalProperties", True)
        for key, value in instance.items():
            if key in props:
                errors += schema_errors(value, props[key], root, f"{where}.{key}")
            elif extra is False:
                errors.append(f"{where}: undeclared key {key!r}")
            elif isinstance(extra, dict):
                errors += schema_errors(value, extra, root, f"{where}.{key}")
    if isinstance(instance, list):
        items = schema.get("items")
        if isinstance(items, dict):
            for n, item in enumerate(instance):
                errors += schema_errors(item, items, root, f"{where}[{n}]")
        low, high = schema.get("minItems"), schema.get("maxItems")
        if isinstance(low, int) and len(instance) < low:
            errors.append(f"{where}: fewer than {low} items")
        if isinstance(high, int) and len(instance) > high:
            errors.append(f"{where}: more than {high} items")
    minimum = schema.get("minimum")
    if isinstance(minimum, int | float) and _is_type(instance, "number"):
        assert isinstance(instance, int | float)
        if instance < minimum:
            errors.append(f"{where}: {instance} < {minimum}")
    pattern = schema.get("pattern")
    if isinstance(pattern, str) and isinstance(instance, str) and not re.search(pattern, instance):
        errors.append(f"{where}: {instance!r} does not match {pattern!r}")
    return errors


@pytest.fixture(scope="session")
def result_schema() -> dict[str, object]:
    """The shipped result schema."""
    text = (resources.files("safety_audit.reports") / "result.schema.json").read_text("utf-8")
    schema = json.loads(text)
    assert isinstance(schema, dict)
    return schema


@pytest.fixture(scope="session")
def validate(result_schema: dict[str, object]) -> Callable[[object], list[str]]:
    """A function returning the violations of the result schema by a document."""

    def check(instance: object) -> list[str]:
        return schema_errors(instance, result_schema, result_schema)

    return check


def multi_skill_profile() -> Profile:
    """The Zarco profile with three skills in two tasks, one of them not essential."""
    yaml_text = default_profile_path().read_text(encoding="utf-8")
    goto = yaml_text[yaml_text.index("  goto:\n    essential") : yaml_text.index("\nsupervisor:")]
    survey = goto.replace("  goto:\n", "  survey:\n", 1)
    dock = goto.replace("  goto:\n    essential: true", "  dock:\n    essential: false", 1)
    yaml_text = yaml_text.replace(goto, goto + survey + dock)
    yaml_text = yaml_text.replace(
        "  - name: inspection\n    skills: [goto]",
        "  - name: inspection\n    skills: [goto, survey]\n  - name: docking\n    skills: [dock]",
    )
    yaml_text = yaml_text.replace("  zzcrit: 61\n", "  zzcrit: 100\n")
    with warnings.catch_warnings():
        # One of its tasks has a single skill with ZZcrit != Zcrit: warned about, on purpose.
        warnings.simplefilter("ignore", SafetyAuditWarning)
        return parse_profile(yaml_text, source="multi-skill test profile")


@pytest.fixture(scope="session")
def multi_result() -> AuditResult:
    """Two tasks, three skills: goto and survey add up in S, dock is not essential."""
    profile = multi_skill_profile()
    faults = [
        dataclasses.replace(f, skill=skill, id=f"{f.id}{skill[0]}")
        for f in thruster_faults()[:3]
        for skill in ("goto", "survey")
    ]
    runs = tuple(
        SkillRun(skill, task, 0, at(2.0), at(55.0), dict(profile.skills[skill].params), "success")
        for skill, task in (("goto", "inspection"), ("survey", "inspection"), ("dock", "docking"))
    )
    return make_result(faults=faults, runs=runs, profile=profile)
