"""The profile's JSON Schema (for editors) agrees with the parser that is the real check.

The parser checks more than a schema can say (references between sections, increasing lists,
threshold order), so agreement is one way for those; for keys, types and domains both must
accept and reject the same documents.
"""

from __future__ import annotations

import copy
import json
import re
import tomllib
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema  # type: ignore[import-untyped]
import pytest
import yaml

from safety_audit.errors import ConfigError
from safety_audit.profile import (
    MONITOR_RULES,
    parse_profile,
    read_profile_text,
    shipped_profiles,
    validate_profile_text,
)

ROOT = Path(__file__).resolve().parents[2]
Doc = dict[str, Any]


@pytest.fixture(scope="module")
def schema() -> Doc:
    text = (resources.files("safety_audit") / "profile.schema.json").read_text(encoding="utf-8")
    loaded: Doc = json.loads(text)
    return loaded


@pytest.fixture(scope="module")
def validator(schema: Doc) -> jsonschema.Draft202012Validator:
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def shipped(name: str) -> Doc:
    doc: Doc = yaml.safe_load(read_profile_text(name)[0])
    return doc


def test_the_schema_is_package_data() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "profile.schema.json" in config["tool"]["setuptools"]["package-data"]["safety_audit"]


@pytest.mark.parametrize("name", shipped_profiles())
def test_every_shipped_profile_validates_against_the_schema(
    name: str, validator: jsonschema.Draft202012Validator
) -> None:
    assert [e.message for e in validator.iter_errors(shipped(name))] == []


def parser_errors(doc: Doc) -> list[str]:
    return [i.message for i in validate_profile_text(yaml.safe_dump(doc)) if i.severity == "error"]


def _set(*keys: str | int, value: object) -> Callable[[Doc], None]:
    def mutate(doc: Doc) -> None:
        node: Any = doc
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value

    return mutate


def _drop(*keys: str | int) -> Callable[[Doc], None]:
    def mutate(doc: Doc) -> None:
        node: Any = doc
        for key in keys[:-1]:
            node = node[key]
        del node[keys[-1]]

    return mutate


GNSS = ("skills", "localization", "primitives", "gnss")
DRIVES_MON = ("skills", "energy", "primitives", "drives", "monitors", 0)

# (mutation of zarco_mission, whether the result is a valid profile)
CASES: dict[str, tuple[Callable[[Doc], None], bool]] = {
    "unknown top-level key": (_set("extras", value=1), False),
    "missing required top-level key": (_drop("tasks"), False),
    "unknown primitive key": (_set(*GNSS, "severty", value=6), False),
    "severity outside its domain": (_set(*GNSS, "severity", value=3), False),
    "severity as a name": (_set(*GNSS, "severity", value="minor"), False),
    "chi of an unknown source": (_set(*GNSS, "chi_by_source", "power", value=2), False),
    "chi of the unknown source": (_set(*GNSS, "chi_by_source", "unknown", value=1), True),
    "unknown monitor key": (_set(*DRIVES_MON, "tolerence", value=0.2), False),
    "a key of another rule": (_set(*DRIVES_MON, "minimum", value=0.2), False),
    "negative tolerance": (_set(*DRIVES_MON, "tolerance", value=-0.2), False),
    "monitor without its rule": (_drop(*DRIVES_MON, "rule"), False),
    "rule that does not exist": (_set(*DRIVES_MON, "rule", value="median"), False),
    "optional monitor key": (_set(*DRIVES_MON, "permanent_after_s", value=5), True),
    "watchdog with confirm_s": (
        _set("skills", "localization", "primitives", "gnss", "monitors", 0, "confirm_s", value=1),
        False,
    ),
    "a whole resource as unit": (_set(*DRIVES_MON, "unit", value="drives"), True),
    "a unit without its name": (_set(*DRIVES_MON, "unit", value="drives."), False),
    "monitor source": (_set(*DRIVES_MON, "source", value="software"), True),
    "bad monitor source": (_set(*DRIVES_MON, "source", value="firmware"), False),
    "period as text": (_set("signals", "imu", "period_s", value="fast"), False),
    "header stamps": (_set("signals", "imu", "stamp", value="header"), True),
    "signal without fields": (_set("signals", "imu", "fields", value={}), False),
    "boolean as a count": (_set("resources", "gnss", "need", value=True), False),
    "repeated units": (_set("resources", "gnss", "units", value=["gps1", "gps1"]), False),
    "skill not essential": (_set("skills", "energy", "essential", value=False), True),
    "skill activity": (_set("skills", "energy", "active", value="sometimes"), False),
    "unknown skill parameter": (_set("skills", "goto", "params", "speed", value=1), False),
    "percent thresholds": (_set("supervisor", "threshold_mode", value="percent"), True),
    "percent reference": (_set("supervisor", "percent_reference", value=240), True),
    "percent reference null": (_set("supervisor", "percent_reference", value=None), True),
    "integer w as a float": (_set("supervisor", "w", value=1.5), False),
    "unknown supervisor key": (_set("supervisor", "zcrt", value=61), False),
    "dedupe": (_set("model", "dedupe_shared_faults", value=True), True),
    "three cut points": (_set("model", "cutpoints", value=[5, 20, 42]), False),
    "unknown coefficient": (_set("model", "coefficients", value={"chi": 2}), False),
    "zero heal": (_set("detectors", "goto", "heal_s", value=0), True),
    "zero margin": (_set("detectors", "goto", "distance_margin_m", value=0), False),
    "empty name": (_set("name", value=""), False),
    "no tasks": (_set("tasks", value=[]), False),
    "task key": (_set("tasks", 0, "priority", value=1), False),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_schema_and_parser_agree(case: str, validator: jsonschema.Draft202012Validator) -> None:
    mutate, valid = CASES[case]
    doc = copy.deepcopy(shipped("zarco_mission"))
    mutate(doc)
    schema_errors = [e.message for e in validator.iter_errors(doc)]
    assert (parser_errors(doc) == []) is valid, parser_errors(doc)
    assert (schema_errors == []) is valid, schema_errors


def allowed_by_parser(doc: Doc, *where: str | int) -> set[str]:
    """The keys the parser accepts at a place, read from its unknown-key message."""
    probe = copy.deepcopy(doc)
    _set(*where, "zz_not_a_key", value=1)(probe)
    with pytest.raises(ConfigError) as caught:
        parse_profile(yaml.safe_dump(probe))
    found = re.search(r"zz_not_a_key \(allowed here: ([^)]*)\)", str(caught.value))
    assert found is not None, str(caught.value)
    return set(found.group(1).split(", "))


def _resolve(schema: Doc, node: Doc) -> Doc:
    ref = node.get("$ref")
    if ref is None:
        return node
    resolved: Doc = schema
    for part in ref.removeprefix("#/").split("/"):
        resolved = resolved[part]
    return resolved


PLACES: dict[str, tuple[tuple[str | int, ...], Callable[[Doc], Doc]]] = {
    "top level": ((), lambda s: s),
    "signal": (("signals", "imu"), lambda s: s["$defs"]["signal"]),
    "resource": (
        ("resources", "gnss"),
        lambda s: s["properties"]["resources"]["additionalProperties"],
    ),
    "task": (("tasks", 0), lambda s: s["properties"]["tasks"]["items"]),
    "skill": (("skills", "goto"), lambda s: s["$defs"]["skill"]),
    "skill params": (
        ("skills", "goto", "params"),
        lambda s: s["$defs"]["skill"]["properties"]["params"],
    ),
    "primitive": (GNSS, lambda s: s["$defs"]["primitive"]),
    "supervisor": (("supervisor",), lambda s: s["properties"]["supervisor"]),
    "model": (("model",), lambda s: s["properties"]["model"]),
    "coefficients": (
        ("model", "coefficients"),
        lambda s: s["properties"]["model"]["properties"]["coefficients"],
    ),
    "detector": (
        ("detectors", "goto"),
        lambda s: s["properties"]["detectors"]["additionalProperties"],
    ),
}


@pytest.mark.parametrize("place", sorted(PLACES))
def test_schema_lists_exactly_the_keys_the_parser_allows(schema: Doc, place: str) -> None:
    where, pick = PLACES[place]
    doc = shipped("zarco_mission")
    if place == "coefficients":
        doc["model"]["coefficients"] = {"severity": 1.0}
    assert set(_resolve(schema, pick(schema))["properties"]) == allowed_by_parser(doc, *where)


@pytest.mark.parametrize("rule", sorted(MONITOR_RULES))
def test_each_rule_branch_lists_exactly_the_keys_the_parser_allows(schema: Doc, rule: str) -> None:
    branches = schema["$defs"]["monitor"]["allOf"]
    branch = next(b for b in branches if b["if"]["properties"]["rule"]["const"] == rule)
    roles, required, _ = MONITOR_RULES[rule]
    doc = shipped("zarco_mission")
    # A monitor of this rule in the primitive that reads every kind of signal needed.
    example = {
        "limit": {"rule": "limit", "x": "battery.voltage_v", "lo": 20},
        "floor": {"rule": "floor", "x": "battery.voltage_v", "minimum": 20},
        "rate": {"rule": "rate", "x": "gps1.east_m", "max_rate": 5},
        "trend": {"rule": "trend", "x": "battery.voltage_v", "window_s": 5, "margin": 0.1},
        "watchdog": {"rule": "watchdog", "signal": "gps1"},
        "cross_check": {
            "rule": "cross_check",
            "a": "imu.ax_mps2",
            "b": "odom.accel_mps2",
            "tolerance": 0.5,
        },
        "distance_check": {"rule": "distance_check", "a": "gps1", "b": "gps2", "tolerance_m": 3},
        "tracking": {
            "rule": "tracking",
            "command": "thrust_cmd.left",
            "feedback": "thrust_fb.left",
            "tolerance": 0.2,
        },
        "frozen": {
            "rule": "frozen",
            "x": "gps1.east_m",
            "y": "gps1.north_m",
            "reference": "odom.vx_mps",
            "window_s": 5,
            "tolerance": 0.5,
            "min_motion": 0.3,
        },
    }[rule]
    doc["skills"]["energy"]["primitives"]["drives"]["monitors"] = [example]
    assert parser_errors(doc) == []
    allowed = allowed_by_parser(doc, *DRIVES_MON)
    if rule == "watchdog":
        # The parser names them, then rejects them on a watchdog (its factor sets when it
        # raises); the schema leaves them out (see CASES).
        allowed -= {"confirm_s", "heal_s"}
    assert set(branch["then"]["properties"]) == allowed
    assert set(branch["then"]["required"]) == {"rule", *roles, *required}
