"""Profile resources, monitors and the new model/skill keys: the shipped mission profile loads,
and every validation rule rejects a wrong profile with an error naming the key path."""

from __future__ import annotations

import copy
import re
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
import yaml

from safety_audit.domains import FaultSource
from safety_audit.errors import ConfigError
from safety_audit.profile import (
    MONITOR_RULES,
    MonitorSpec,
    Profile,
    ResourceSpec,
    load_profile,
    parse_profile,
)

MISSION = Path(str(resources.files("safety_audit") / "profiles" / "zarco_mission.yaml"))
MON = "skills.s.primitives.p.monitors[0]"

Doc = dict[str, Any]

BASE: Doc = {
    "name": "adhoc",
    "signals": {
        "odom": {
            "topic": "/odom",
            "type": "nav_msgs/msg/Odometry",
            "period_s": 0.02,
            "fields": {
                "x_m": "pose.pose.position.x",
                "y_m": "pose.pose.position.y",
                "qz": "pose.pose.orientation.z",
                "qw": "pose.pose.orientation.w",
                "vx_mps": "twist.twist.linear.x",
            },
        },
        "gps1": {
            "topic": "/gps1",
            "type": "sensor_msgs/msg/NavSatFix",
            "period_s": 0.1,
            "fields": {"lat_deg": "latitude", "lon_deg": "longitude", "status": "status.status"},
        },
        "gps2": {
            "topic": "/gps2",
            "type": "sensor_msgs/msg/NavSatFix",
            "period_s": 0.1,
            "fields": {"lat_deg": "latitude", "lon_deg": "longitude", "status": "status.status"},
        },
        "compass": {
            "topic": "/compass",
            "type": "std_msgs/msg/Float64",
            "period_s": 0.05,
            "fields": {"heading_deg": "data"},
        },
        "battery": {
            "topic": "/battery",
            "type": "sensor_msgs/msg/BatteryState",
            "fields": {"voltage_v": "voltage"},
        },
    },
    "resources": {"gnss": {"units": ["gps1", "gps2"], "need": 1}},
    "tasks": [{"name": "t", "skills": ["s"]}],
    "skills": {
        "s": {
            "primitives": {
                "p": {
                    "severity": 6,
                    "extent": 2,
                    "occurrence": 2,
                    "resources": ["gnss"],
                    "monitors": [{"rule": "limit", "x": "odom.vx_mps", "hi": 2.0}],
                }
            }
        }
    },
}


def build(**changes: Any) -> Doc:
    """A deep copy of BASE; ``monitor=`` replaces the primitive's only monitor,
    ``monitors=`` its list, ``prim=`` merges into the primitive, ``top=`` into the root."""
    doc = copy.deepcopy(BASE)
    prim = doc["skills"]["s"]["primitives"]["p"]
    if "monitor" in changes:
        prim["monitors"] = [changes["monitor"]]
    if "monitors" in changes:
        prim["monitors"] = changes["monitors"]
    prim.update(changes.get("prim", {}))
    doc.update(changes.get("top", {}))
    return doc


def parse(doc: Doc) -> Profile:
    return parse_profile(yaml.safe_dump(doc, sort_keys=False))


def only_monitor(profile: Profile) -> MonitorSpec:
    (mon,) = profile.skills["s"].primitive("p").monitors
    return mon


def rejects(doc: Doc, path: str, hint: str) -> None:
    """The profile is rejected; the message names ``path`` and says ``hint``."""
    with pytest.raises(ConfigError) as info:
        parse(doc)
    message = str(info.value)
    assert path in message, message
    assert re.search(hint, message), message


# --- the shipped mission profile -------------------------------------------------------------


def test_mission_profile_loads() -> None:
    profile = load_profile(MISSION)
    assert set(profile.skills) == {"goto", "localization", "communication", "energy"}
    assert profile.resources == {
        "gnss": ResourceSpec("gnss", ("gps1", "gps2"), 1),
        "heading": ResourceSpec("heading", ("compass", "imu"), 1),
        "drives": ResourceSpec("drives", ("left", "right"), 2),
    }
    assert profile.skills["goto"].active == "events"
    for name in ("localization", "communication", "energy"):
        assert profile.skills[name].active == "always"
    assert profile.tasks[0].skills == ("goto", "localization", "communication", "energy")


def test_mission_profile_monitor_refs() -> None:
    profile = load_profile(MISSION)
    loc = profile.skills["localization"]
    gnss = {m.name: m for m in loc.primitive("gnss").monitors}
    assert loc.primitive("gnss").resources == ("gnss",)
    assert gnss["gps1_silent"].rule == "watchdog"
    assert gnss["gps1_silent"].refs == {"signal": ("gps1", "")}
    assert gnss["gps1_silent"].unit == "gnss.gps1"
    assert gnss["gps1_silent"].permanent_after_s == 30
    assert gnss["gps2_no_fix"].refs == {"x": ("gps2", "status")}
    assert gnss["gps2_no_fix"].params == {"lo": 0.0}
    assert (gnss["gps2_no_fix"].confirm_s, gnss["gps2_no_fix"].heal_s) == (1.0, 1.0)
    assert gnss["gps_disagree"].refs == {"a": ("gps1", ""), "b": ("gps2", "")}
    assert gnss["gps_disagree"].unit is None
    assert gnss["gps_disagree"].params == {"tolerance_m": 3.0, "max_age_s": 0.3}
    heading = {m.name: m for m in loc.primitive("heading").monitors}
    assert heading["compass_vs_imu"].refs == {
        "a": ("compass", "yaw_from_heading_rad"),
        "b": ("imu", "yaw_rad"),
    }
    link = profile.skills["communication"].primitive("link").monitors
    assert [(m.rule, m.refs, m.params) for m in link] == [
        ("watchdog", {"signal": ("heartbeat", "")}, {"factor": 3.0})
    ]
    drives = {m.name: m for m in profile.skills["energy"].primitive("drives").monitors}
    assert drives["left_departs"].refs == {
        "command": ("thrust_cmd", "left"),
        "feedback": ("thrust_fb", "left"),
    }
    assert drives["right_departs"].unit == "drives.right"
    battery = profile.skills["energy"].primitive("battery").monitors
    assert [(m.rule, m.refs["x"], m.params) for m in battery] == [
        ("floor", ("battery", "voltage_v"), {"minimum": 22.0})
    ]


def test_base_profile_is_valid() -> None:
    """The fixture every rejection below edits is itself accepted."""
    profile = parse(build())
    assert profile.resources["gnss"].units == ("gps1", "gps2")
    assert only_monitor(profile).params == {"hi": 2.0}


# --- defaults ---------------------------------------------------------------------------------


def test_monitor_defaults() -> None:
    mon = only_monitor(parse(build()))
    assert mon.rule == "limit"
    assert mon.name == "limit"
    assert mon.source is FaultSource.HARDWARE
    assert (mon.confirm_s, mon.heal_s) == (0.0, 0.0)
    assert mon.permanent_after_s is None
    assert mon.unit is None


def test_monitor_explicit_common_keys() -> None:
    monitor = {
        "rule": "floor",
        "name": "low_volts",
        "x": "battery.voltage_v",
        "minimum": -1.5,
        "source": "software",
        "unit": "gnss.gps2",
        "confirm_s": 0.5,
        "heal_s": 2,
        "permanent_after_s": 30,
    }
    mon = only_monitor(parse(build(monitor=monitor)))
    assert mon == MonitorSpec(
        rule="floor",
        name="low_volts",
        refs={"x": ("battery", "voltage_v")},
        params={"minimum": -1.5},
        source=FaultSource.SOFTWARE,
        unit="gnss.gps2",
        confirm_s=0.5,
        heal_s=2.0,
        permanent_after_s=30.0,
    )


def test_skill_and_model_defaults() -> None:
    profile = parse(build())
    assert profile.skills["s"].active == "events"
    assert profile.model.occurrence == "declared"
    assert profile.model.occurrence_rates_per_h == (0.5, 2.0, 10.0)
    assert profile.skills["s"].primitive("p").resources == ("gnss",)


def test_resource_need_defaults_to_one() -> None:
    profile = parse(build(top={"resources": {"r": {"units": ["a", "b"]}}}, prim={"resources": []}))
    assert profile.resources == {"r": ResourceSpec("r", ("a", "b"), 1)}


def test_active_always_and_observed_occurrence_accepted() -> None:
    doc = build(top={"model": {"occurrence": "observed", "occurrence_rates_per_h": [1, 3, 9]}})
    doc["skills"]["s"]["active"] = "always"
    profile = parse(doc)
    assert profile.skills["s"].active == "always"
    assert profile.model.occurrence == "observed"
    assert profile.model.occurrence_rates_per_h == (1.0, 3.0, 9.0)


@pytest.mark.parametrize("rule", sorted(MONITOR_RULES))
def test_every_rule_accepted_with_its_required_keys(rule: str) -> None:
    """A minimal monitor of each rule parses: the fixture for the rejections is not too strict."""
    minimal: dict[str, Doc] = {
        "limit": {"x": "odom.vx_mps", "lo": -1},
        "floor": {"x": "battery.voltage_v", "minimum": 22},
        "rate": {"x": "odom.vx_mps", "max_rate": 1, "wrap": 6.28},
        "trend": {"x": "battery.voltage_v", "window_s": 10, "margin": 0.1},
        "watchdog": {"signal": "gps1", "factor": 2},
        "cross_check": {"a": "odom.yaw_rad", "b": "compass.yaw_from_heading_rad", "tolerance": 1},
        "distance_check": {"a": "gps1", "b": "odom", "tolerance_m": 3},
        "tracking": {"command": "odom.vx_mps", "feedback": "odom.x_m", "tolerance": 0.2},
        "frozen": {
            "x": "gps1.east_m",
            "reference": "odom.vx_mps",
            "window_s": 5,
            "tolerance": 0.5,
            "min_motion": 0.3,
        },
    }
    mon = only_monitor(parse(build(monitor={"rule": rule, **minimal[rule]})))
    roles, _, _ = MONITOR_RULES[rule]
    assert mon.rule == rule
    assert set(mon.refs) == set(roles)


# --- rejections: every message names the key path -------------------------------------------


def test_unknown_rule() -> None:
    rejects(build(monitor={"rule": "limt", "x": "odom.vx_mps"}), f"{MON}.rule", "must be one of")


def test_monitor_without_rule() -> None:
    rejects(build(monitor={"x": "odom.vx_mps", "hi": 1}), MON, "a mapping with a rule")


def test_unknown_key_in_monitor() -> None:
    monitor = {"rule": "limit", "x": "odom.vx_mps", "hi": 1, "minimum": 0}
    rejects(build(monitor=monitor), f"unknown key {MON}.minimum", "allowed here")


def test_missing_required_param() -> None:
    rejects(build(monitor={"rule": "floor", "x": "battery.voltage_v"}), f"{MON}.minimum", "missing")


def test_missing_required_role() -> None:
    rejects(build(monitor={"rule": "floor", "minimum": 1}), f"{MON}.x", "missing")


@pytest.mark.parametrize("ref", ["odom", "odom.", ".vx_mps", "."])
def test_column_ref_malformed(ref: str) -> None:
    rejects(build(monitor={"rule": "limit", "x": ref, "hi": 1}), f"{MON}.x", "signal.column")


def test_signal_ref_with_column_rejected() -> None:
    monitor = {"rule": "watchdog", "signal": "gps1.status"}
    rejects(build(monitor=monitor), f"{MON}.signal", "a signal name")


@pytest.mark.parametrize(
    ("monitor", "role"),
    [
        ({"rule": "limit", "x": "lidar.range_m", "hi": 1}, "x"),
        ({"rule": "watchdog", "signal": "lidar"}, "signal"),
        ({"rule": "distance_check", "a": "gps1", "b": "gps3", "tolerance_m": 3}, "b"),
        (
            {"rule": "tracking", "command": "cmd.left", "feedback": "odom.x_m", "tolerance": 1},
            "command",
        ),
    ],
)
def test_unknown_signal(monitor: Doc, role: str) -> None:
    rejects(build(monitor=monitor), f"{MON}.{role}", "which signals does not declare")


def test_unknown_column() -> None:
    monitor = {"rule": "limit", "x": "odom.z_m", "hi": 1}
    rejects(build(monitor=monitor), f"{MON}.x", "signal odom has no column 'z_m'")


def test_derived_yaw_accepted_where_quaternion_exists() -> None:
    mon = only_monitor(parse(build(monitor={"rule": "rate", "x": "odom.yaw_rad", "max_rate": 1})))
    assert mon.refs == {"x": ("odom", "yaw_rad")}


def test_derived_yaw_rejected_without_quaternion() -> None:
    monitor = {"rule": "rate", "x": "gps1.yaw_rad", "max_rate": 1}
    rejects(build(monitor=monitor), f"{MON}.x", "signal gps1 has no column 'yaw_rad'")


def test_derived_yaw_rejected_with_only_half_the_quaternion() -> None:
    doc = build(monitor={"rule": "rate", "x": "odom.yaw_rad", "max_rate": 1})
    del doc["signals"]["odom"]["fields"]["qw"]
    rejects(doc, f"{MON}.x", "signal odom has no column 'yaw_rad'")


def test_derived_heading_yaw_needs_heading_deg() -> None:
    ok = build(monitor={"rule": "rate", "x": "compass.yaw_from_heading_rad", "max_rate": 1})
    assert only_monitor(parse(ok)).refs == {"x": ("compass", "yaw_from_heading_rad")}
    bad = build(monitor={"rule": "rate", "x": "odom.yaw_from_heading_rad", "max_rate": 1})
    rejects(bad, f"{MON}.x", "no column 'yaw_from_heading_rad'")


def test_watchdog_needs_period() -> None:
    monitor = {"rule": "watchdog", "signal": "battery"}
    rejects(build(monitor=monitor), f"{MON}.signal", r"needs signals\.battery\.period_s")


@pytest.mark.parametrize(("a", "b", "role"), [("compass", "gps1", "a"), ("gps1", "battery", "b")])
def test_distance_check_needs_planar_signals(a: str, b: str, role: str) -> None:
    monitor = {"rule": "distance_check", "a": a, "b": b, "tolerance_m": 3}
    rejects(build(monitor=monitor), f"{MON}.{role}", "neither lat_deg/lon_deg nor x_m/y_m")


def test_distance_check_needs_both_lat_and_lon() -> None:
    doc = build(monitor={"rule": "distance_check", "a": "gps1", "b": "gps2", "tolerance_m": 3})
    del doc["signals"]["gps2"]["fields"]["lon_deg"]
    rejects(doc, f"{MON}.b", "neither lat_deg/lon_deg nor x_m/y_m")


@pytest.mark.parametrize("unit", ["gnss.gps3", "imu.gps1", "gps1", "gnss.", "gnss.gps1.x"])
def test_unit_must_name_a_declared_unit(unit: str) -> None:
    monitor = {"rule": "limit", "x": "odom.vx_mps", "hi": 1, "unit": unit}
    rejects(build(monitor=monitor), f"{MON}.unit", "resource.unit naming a unit")


def test_need_larger_than_unit_count() -> None:
    doc = build(top={"resources": {"gnss": {"units": ["gps1", "gps2"], "need": 3}}})
    rejects(doc, "resources.gnss.need", r"at most the number of units \(2\)")


def test_need_zero_rejected() -> None:
    doc = build(top={"resources": {"gnss": {"units": ["gps1", "gps2"], "need": 0}}})
    rejects(doc, "resources.gnss.need", "an integer >= 1")


@pytest.mark.parametrize("units", [["gps1", "gps1"], []])
def test_units_distinct_and_nonempty(units: list[str]) -> None:
    doc = build(top={"resources": {"gnss": {"units": units}}})
    rejects(doc, "resources.gnss.units", "a list of distinct unit names")


def test_unknown_key_in_resource() -> None:
    doc = build(top={"resources": {"gnss": {"units": ["gps1"], "needs": 1}}})
    rejects(doc, "unknown key resources.gnss.needs", "allowed here")


def test_duplicate_monitor_names() -> None:
    monitors = [
        {"rule": "limit", "x": "odom.vx_mps", "hi": 1},
        {"rule": "limit", "x": "odom.x_m", "lo": 0},
    ]
    rejects(build(monitors=monitors), "skills.s.primitives.p.monitors ", "distinct names")


def test_duplicate_explicit_monitor_names() -> None:
    monitors = [
        {"rule": "limit", "name": "m", "x": "odom.vx_mps", "hi": 1},
        {"rule": "floor", "name": "m", "x": "battery.voltage_v", "minimum": 1},
    ]
    rejects(build(monitors=monitors), "skills.s.primitives.p.monitors ", "distinct names")


def test_same_rule_twice_with_distinct_names_accepted() -> None:
    monitors = [
        {"rule": "limit", "name": "a", "x": "odom.vx_mps", "hi": 1},
        {"rule": "limit", "name": "b", "x": "odom.x_m", "lo": 0},
    ]
    profile = parse(build(monitors=monitors))
    assert [m.name for m in profile.skills["s"].primitive("p").monitors] == ["a", "b"]


def test_primitive_resources_must_be_declared() -> None:
    rejects(
        build(prim={"resources": ["gnss", "motors"]}),
        "skills.s.primitives.p.resources[1]",
        "a resource declared under resources",
    )


def test_primitive_resources_without_top_level_resources() -> None:
    doc = build()
    del doc["resources"]
    rejects(doc, "skills.s.primitives.p.resources[0]", "a resource declared under resources")


def test_limit_without_bounds() -> None:
    rejects(build(monitor={"rule": "limit", "x": "odom.vx_mps"}), MON, "lo, hi or both")


@pytest.mark.parametrize(("lo", "hi"), [(1, 1), (2, 1), (0, -0.5)])
def test_limit_lo_not_below_hi(lo: float, hi: float) -> None:
    monitor = {"rule": "limit", "x": "odom.vx_mps", "lo": lo, "hi": hi}
    rejects(build(monitor=monitor), f"{MON}.hi", "a number > lo")


def test_limit_with_only_negative_lo_accepted() -> None:
    mon = only_monitor(parse(build(monitor={"rule": "limit", "x": "odom.vx_mps", "lo": -3})))
    assert mon.params == {"lo": -3.0}


@pytest.mark.parametrize("key", ["confirm_s", "heal_s"])
def test_negative_timing(key: str) -> None:
    monitor = {"rule": "limit", "x": "odom.vx_mps", "hi": 1, key: -0.1}
    rejects(build(monitor=monitor), f"{MON}.{key}", "a number >= 0")


def test_permanent_after_must_be_positive() -> None:
    monitor = {"rule": "limit", "x": "odom.vx_mps", "hi": 1, "permanent_after_s": 0}
    rejects(build(monitor=monitor), f"{MON}.permanent_after_s", "a number > 0")


def test_unsigned_param_must_be_positive() -> None:
    monitor = {"rule": "cross_check", "a": "odom.x_m", "b": "odom.y_m", "tolerance": 0}
    rejects(build(monitor=monitor), f"{MON}.tolerance", "a number > 0")


def test_unknown_source() -> None:
    monitor = {"rule": "limit", "x": "odom.vx_mps", "hi": 1, "source": "firmware"}
    rejects(build(monitor=monitor), f"{MON}.source", "hardware, software, unknown")


@pytest.mark.parametrize("active", ["sometimes", True, "Always"])
def test_active_must_be_events_or_always(active: object) -> None:
    doc = build()
    doc["skills"]["s"]["active"] = active
    rejects(doc, "skills.s.active", "one of events, always")


@pytest.mark.parametrize("rates", [[1, 1, 2], [3, 2, 1], [1, 2], [1, 2, 3, 4], [0, 1, 2]])
def test_occurrence_rates_invalid(rates: list[float]) -> None:
    doc = build(top={"model": {"occurrence_rates_per_h": rates}})
    rejects(doc, "model.occurrence_rates_per_h", "three strictly increasing rates|> 0")


@pytest.mark.parametrize("occurrence", ["measured", 2, None])
def test_model_occurrence_invalid(occurrence: object) -> None:
    doc = build(top={"model": {"occurrence": occurrence}})
    rejects(doc, "model.occurrence", "one of declared, observed")


# --- feeds: which skills a primitive's faults propagate into ---------------------------------


def _two_skills(**prim: Any) -> Doc:
    doc = build(prim=prim)
    doc["skills"]["nav"] = {"primitives": {"line": {"severity": 6, "extent": 2, "occurrence": 1}}}
    doc["tasks"] = [{"name": "t", "skills": ["s", "nav"]}]
    return doc


def test_feeds_names_the_skills_a_primitive_propagates_into() -> None:
    profile = parse(_two_skills(feeds=["nav"]))
    assert profile.skills["s"].primitive("p").feeds == ("nav",)
    assert parse(build()).skills["s"].primitive("p").feeds == ()


@pytest.mark.parametrize("fed", ["nope", "s"])
def test_feeds_must_name_another_declared_skill(fed: str) -> None:
    rejects(_two_skills(feeds=[fed]), "skills.s.primitives.p.feeds[0]", "another declared skill")


def test_an_isolated_primitive_feeds_nothing() -> None:
    rejects(_two_skills(feeds=["nav"], extent=1), "skills.s.primitives.p.feeds", "isolated")


@pytest.mark.parametrize("key", ["confirm_s", "heal_s"])
def test_a_watchdog_takes_its_timing_from_its_factor(key: str) -> None:
    watchdog = {"rule": "watchdog", "signal": "odom", key: 1.0}
    rejects(build(monitor=watchdog), f"{MON}.{key}", "absent on a watchdog")
