"""docs/profiles.md, the profile reference, stays true to the profile parser.

How the YAML blocks of docs/profiles.md are marked (every fenced block opened by three
backticks and ``yaml`` is checked):

- A block with no marker is a complete profile: ``parse_profile`` must accept it as it is,
  without a warning.
- A block whose fence is on the line right after an HTML comment ``<!-- fragment: KIND -->`` is
  a fragment. It must be valid once inserted into ``BASE``, a small profile that declares the
  signals and resources the fragments read:

  - ``monitor``: one monitor (a mapping) or a list of monitors; they become the monitors of
    ``skills.localization.primitives.probe``.
  - ``primitive``: a mapping from primitive names to primitives, added to (or replacing those of)
    ``skills.localization.primitives``.
  - ``section``: a mapping of top-level profile keys. A mapping value is merged into BASE's
    (its entries added, or replacing BASE's of the same name); any other value (``tasks``)
    replaces BASE's.

  A fragment too must parse without a warning.

Each check is a function that returns the problems it finds, and
``test_each_check_can_fail`` feeds every one a broken copy of the page, so that none of them
passes whatever the page says.
"""

from __future__ import annotations

import copy
import functools
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from safety_audit.errors import ConfigError
from safety_audit.profile import DERIVED_COLUMNS, MONITOR_RULES, parse_profile

DOC = Path(__file__).resolve().parent.parent / "docs" / "profiles.md"

Doc = dict[str, Any]


def _signal(topic: str, msgtype: str, fields: dict[str, str], period_s: float | None) -> Doc:
    spec: Doc = {"topic": topic, "type": msgtype, "fields": fields}
    if period_s is not None:
        spec["period_s"] = period_s
    return spec


_FIX = {
    "lat_deg": "latitude",
    "lon_deg": "longitude",
    "alt_m": "altitude",
    "status": "status.status",
}
_POSE = {
    "x_m": "pose.position.x",
    "y_m": "pose.position.y",
    "qz": "pose.orientation.z",
    "qw": "pose.orientation.w",
}
_PRIM: Doc = {"severity": 2, "extent": 2, "occurrence": 2}

BASE: Doc = {
    "name": "docs_base",
    "signals": {
        "odom": _signal(
            "/odom",
            "nav_msgs/msg/Odometry",
            {
                "x_m": "pose.pose.position.x",
                "y_m": "pose.pose.position.y",
                "qz": "pose.pose.orientation.z",
                "qw": "pose.pose.orientation.w",
                "vx_mps": "twist.twist.linear.x",
                "wz_radps": "twist.twist.angular.z",
            },
            0.02,
        ),
        "goal": _signal("/goal", "geometry_msgs/msg/PoseStamped", _POSE, None),
        "gps": _signal("/fix", "sensor_msgs/msg/NavSatFix", _FIX, 0.4),
        "gps1": _signal("/gps1/fix", "sensor_msgs/msg/NavSatFix", _FIX, 0.1),
        "gps2": _signal("/gps2/fix", "sensor_msgs/msg/NavSatFix", _FIX, 0.1),
        "imu": _signal(
            "/imu/data",
            "sensor_msgs/msg/Imu",
            {
                "qz": "orientation.z",
                "qw": "orientation.w",
                "ax_mps2": "linear_acceleration.x",
                "ay_mps2": "linear_acceleration.y",
                "wz_radps": "angular_velocity.z",
            },
            0.01,
        ),
        "compass": _signal("/compass", "std_msgs/msg/Float64", {"heading_deg": "data"}, 0.05),
        "battery": _signal(
            "/battery", "sensor_msgs/msg/BatteryState", {"voltage_v": "voltage"}, 1.0
        ),
        "thrust_cmd": _signal(
            "/thrusters/cmd",
            "std_msgs/msg/Float64MultiArray",
            {"left": "data[0]", "right": "data[1]"},
            0.05,
        ),
        "thrust_fb": _signal(
            "/thrusters/feedback",
            "std_msgs/msg/Float64MultiArray",
            {"left": "data[0]", "right": "data[1]"},
            0.05,
        ),
        "heartbeat": _signal("/heartbeat", "std_msgs/msg/Header", {"frame_id": "frame_id"}, 1.0),
        "dock": _signal("/dock/distance", "std_msgs/msg/Float64", {"distance_m": "data"}, 0.1),
        "events": _signal("/events", "std_msgs/msg/String", {"text": "data"}, None),
    },
    "resources": {
        "gnss": {"units": ["gps1", "gps2"]},
        "heading": {"units": ["compass", "imu"]},
        "drives": {"units": ["left", "right"], "need": 2},
        "yaw_rate": {"units": ["imu", "odom"]},
    },
    "tasks": [{"name": "mission", "skills": ["goto", "localization", "drive"]}],
    "skills": {
        "goto": {
            "params": {
                "tolerance_m": 1.0,
                "tolerance_deg": 5.0,
                "vn_mps": 1.0,
                "timeout_s": 120.0,
                "p1_s": 5.0,
                "p2_s": 2.0,
                "a_max_mps2": 0.5,
            },
            "primitives": {
                "line": {**_PRIM, "inputs": ["odom", "goal"]},
                "rotation": {**_PRIM, "inputs": ["odom", "goal"]},
                "acceleration_control": {**_PRIM, "inputs": ["imu"]},
            },
        },
        "localization": {"active": "always", "primitives": {"probe": dict(_PRIM)}},
        "drive": {"active": "always", "primitives": {"speed": dict(_PRIM)}},
    },
}
"""The profile fragments are inserted into; it declares every signal and resource they read."""

FRAGMENT_KINDS = ("monitor", "primitive", "section")
_MARKER = re.compile(r"<!--\s*fragment:\s*(\S+)\s*-->")
_FENCE = re.compile(r"```(ya?ml)\s*$")


@dataclass(frozen=True)
class Block:
    """One YAML block of the page: where it starts, its marker's kind (None: none), its text."""

    line: int
    kind: str | None
    body: str


def yaml_blocks(text: str) -> tuple[list[Block], list[str]]:
    """The page's YAML blocks, and the problems of the markup itself."""
    lines = text.split("\n")
    blocks: list[Block] = []
    problems: list[str] = []
    i = 0
    while i < len(lines):
        marker = _MARKER.fullmatch(lines[i].strip())
        if marker and not (i + 1 < len(lines) and _FENCE.fullmatch(lines[i + 1].strip())):
            problems.append(f"line {i + 1}: fragment marker not right before a yaml block")
        if _FENCE.fullmatch(lines[i].strip()):
            before = _MARKER.fullmatch(lines[i - 1].strip()) if i else None
            end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"), None)
            if end is None:
                problems.append(f"line {i + 1}: yaml block never closed")
                break
            kind = before.group(1) if before else None
            blocks.append(Block(i + 1, kind, "\n".join(lines[i + 1 : end])))
            i = end
        i += 1
    return blocks, problems


def _parse(doc: Doc, where: str) -> list[str]:
    """Problems of one profile document: a ConfigError, or any warning."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            parse_profile(yaml.safe_dump(doc, sort_keys=False), source=where)
        except ConfigError as err:
            return [str(err)]
    return [f"{where}: warning: {w.message}" for w in caught]


def _with_fragment(kind: str, fragment: object) -> Doc:
    doc = copy.deepcopy(BASE)
    local = doc["skills"]["localization"]["primitives"]
    if kind == "monitor":
        local["probe"]["monitors"] = fragment if isinstance(fragment, list) else [fragment]
    elif kind == "primitive":
        assert isinstance(fragment, dict), "a primitive fragment is a mapping of primitives"
        local.update(fragment)
    else:
        assert isinstance(fragment, dict), "a section fragment is a mapping of profile keys"
        for key, value in fragment.items():
            if isinstance(value, dict) and isinstance(doc.get(key), dict):
                doc[key].update(value)
            else:
                doc[key] = value
    return doc


def block_problems(text: str) -> list[str]:
    """Check (1): every complete profile parses, every fragment is valid inside BASE."""
    blocks, problems = yaml_blocks(text)
    for block in blocks:
        where = f"docs/profiles.md line {block.line}"
        if block.kind is None:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    parse_profile(block.body, source=where)
                except ConfigError as err:
                    problems.append(f"{err} (a complete profile, or a fragment without marker?)")
            problems.extend(f"{where}: warning: {w.message}" for w in caught)
            continue
        if block.kind not in FRAGMENT_KINDS:
            problems.append(f"{where}: unknown fragment kind {block.kind!r}")
            continue
        try:
            fragment = yaml.safe_load(block.body)
            doc = _with_fragment(block.kind, fragment)
        except (yaml.YAMLError, AssertionError) as err:
            problems.append(f"{where}: {err}")
            continue
        problems.extend(_parse(doc, f"{where} ({block.kind} fragment)"))
    return problems


def accepted_monitor_keys(rule: str) -> set[str]:
    """Every key parse_profile accepts in a monitor of ``rule``, from its own error message."""
    probe = "zz_not_a_key"
    doc = _with_fragment("monitor", {"rule": rule, probe: 1})
    with pytest.raises(ConfigError) as caught:
        parse_profile(yaml.safe_dump(doc))
    message = str(caught.value)
    assert f"unknown key skills.localization.primitives.probe.monitors[0].{probe}" in message
    found = re.search(r"allowed here: ([^)]*)\)", message)
    assert found is not None, message
    return set(found.group(1).split(", "))


def _section(text: str, heading: str) -> str | None:
    """The text under a ``### heading`` up to the next heading of level 2 or 3."""
    found = re.search(rf"^### {re.escape(heading)}\s*$(.*?)(?=^##[# ]|\Z)", text, re.M | re.S)
    return found.group(1) if found else None


def monitor_key_problems(text: str) -> list[str]:
    """Check (2): every rule has its subsection, and every monitor key is in the text."""
    problems: list[str] = []
    accepted = {rule: accepted_monitor_keys(rule) for rule in MONITOR_RULES}
    common = set.intersection(*accepted.values())
    assert "rule" in common  # the probe read the message right
    assert "confirm_s" in common
    for key in sorted(common):
        if f"`{key}`" not in text:
            problems.append(f"common monitor key `{key}` is not in the doc")
    for rule, keys in accepted.items():
        roles, required, optional = MONITOR_RULES[rule]
        assert {*roles, *required, *optional} <= keys
        section = _section(text, f"`{rule}`")
        if section is None:
            problems.append(f"no subsection ### `{rule}`")
            continue
        for key in sorted(keys - common):
            if f"`{key}`" not in section:
                problems.append(f"`{key}` of rule {rule} is not in its subsection")
        blocks, _ = yaml_blocks(section)
        examples = [
            m
            for b in blocks
            if b.kind == "monitor"
            for m in _as_list(yaml.safe_load(b.body))
            if isinstance(m, dict) and m.get("rule") == rule
        ]
        if not examples:
            problems.append(f"subsection `{rule}` has no monitor example of its rule")
    return problems


def _as_list(value: object) -> list[object]:
    return value if isinstance(value, list) else [value]


def derived_column_problems(text: str) -> list[str]:
    """Check (3): each derived column has a table row: its name, then exactly what it needs."""
    rows = [
        [cell.strip() for cell in line.strip().strip("|").split("|")]
        for line in text.split("\n")
        if line.startswith("|")
    ]
    problems: list[str] = []
    for column, needs in DERIVED_COLUMNS.items():
        if not any(
            len(cells) > 1
            and cells[0] == f"`{column}`"
            and set(re.findall(r"`([^`]+)`", cells[1])) == set(needs)
            for cells in rows
        ):
            problems.append(f"derived column `{column}` (from {', '.join(needs)}) has no row")
    return problems


@pytest.fixture(scope="module")
def text() -> str:
    return DOC.read_text(encoding="utf-8")


def test_every_yaml_block_is_a_valid_profile_or_fragment(text: str) -> None:
    blocks, _ = yaml_blocks(text)
    kinds = {b.kind for b in blocks}
    assert None in kinds, "the page shows no complete profile"
    assert set(FRAGMENT_KINDS) <= kinds, "some fragment kind is never used"
    assert block_problems(text) == []


def test_every_rule_and_monitor_key_is_documented(text: str) -> None:
    assert monitor_key_problems(text) == []


def test_every_derived_column_is_documented(text: str) -> None:
    assert derived_column_problems(text) == []


def _first(pattern: str, replacement: str) -> Callable[[str], str]:
    def mutate(page: str) -> str:
        assert pattern in page, pattern
        return page.replace(pattern, replacement, 1)

    return mutate


def _everywhere(pattern: str, replacement: str) -> Callable[[str], str]:
    def mutate(page: str) -> str:
        assert pattern in page, pattern
        return page.replace(pattern, replacement)

    return mutate


BROKEN = {
    "complete profile with an out-of-domain factor": (
        _first("severity: 6        # a dead battery", "severity: 3        # a dead battery"),
        block_problems,
    ),
    "fragment without its marker": (_first("<!-- fragment: monitor -->\n", ""), block_problems),
    "unknown fragment kind": (
        _first("<!-- fragment: section -->", "<!-- fragment: signals -->"),
        block_problems,
    ),
    "monitor reading a column nobody maps": (
        _first("x: battery.voltage_v, minimum: 22.0, heal_s: 10.0", "x: battery.volts, minimum: 1"),
        block_problems,
    ),
    "orphan marker": (
        _first("## `tasks`", "<!-- fragment: section -->\n\n## `tasks`"),
        block_problems,
    ),
    "common key missing": (
        _everywhere("`permanent_after_s`", "permanent_after_s"),
        monitor_key_problems,
    ),
    "rule key missing from its subsection": (
        _everywhere("`max_age_s`", "max_age_s"),
        monitor_key_problems,
    ),
    "rule subsection missing": (_first("### `tracking`", "### Tracking"), monitor_key_problems),
    "rule without an example": (
        _first("- {rule: trend, name: dock_stalled", "- {rule: floor, name: dock_stalled"),
        monitor_key_problems,
    ),
    "derived column missing": (_everywhere("`accel_mps2`", "accel"), derived_column_problems),
    "derived column without its source": (
        _first("| `yaw_rad` | `qz`, `qw` |", "| `yaw_rad` | quaternion |"),
        derived_column_problems,
    ),
}


@functools.cache
def _clean(check: Callable[[str], list[str]]) -> tuple[str, ...]:
    """What a check finds on the page as it is (nothing, when the tests above pass)."""
    return tuple(check(DOC.read_text(encoding="utf-8")))


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_each_check_can_fail(text: str, case: str) -> None:
    mutate, check = BROKEN[case]
    assert _clean(check) == ()
    assert check(mutate(text)) != []
