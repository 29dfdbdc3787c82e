"""Scenario files: the shipped set, and strict validation that names the key path."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest
import yaml

from safety_audit.errors import ConfigError
from safety_audit.sim import (
    SCENARIOS,
    list_scenarios,
    load_scenario,
    parse_scenario,
    run_scenario,
    scenario_names,
)
from safety_audit.sim._scenarios import PRIMITIVES

PACKAGE = Path(__file__).resolve().parents[2] / "safety_audit" / "sim" / "scenarios"

MINIMAL = """\
name: tiny
description: One short GoTo.
mission:
  start: {x_m: 0, y_m: 0, yaw_deg: 0}
  waypoints:
    - {x_m: 5, y_m: 0, theta_deg: 0}
"""


def test_the_shipped_set() -> None:
    assert scenario_names() == SCENARIOS
    assert {"nominal", "thruster_intermittent", "bridge_inspection"} <= set(SCENARIOS)
    faulty = [n for n in SCENARIOS if load_scenario(n).faults]
    assert len(faulty) >= 10
    assert len([n for n in SCENARIOS if not load_scenario(n).faults]) >= 3
    assert [p.stem for p in sorted(PACKAGE.glob("*.yaml"))] == list(SCENARIOS)


@pytest.mark.parametrize("name", scenario_names())
def test_every_shipped_scenario_is_well_formed(name: str) -> None:
    scenario = load_scenario(name)
    assert scenario.name == name
    assert scenario.source == f"package:{name}.yaml"
    assert scenario.description
    assert "\n" not in scenario.description
    assert len(scenario.description) <= 120
    assert scenario.summary
    for fault in scenario.faults:
        assert set(fault.affects) <= set(PRIMITIVES)
        assert fault.note or fault.affects


def test_list_gives_names_and_one_line_descriptions() -> None:
    listing = list_scenarios()
    assert [name for name, _ in listing] == list(SCENARIOS)
    assert all(description.strip() for _, description in listing)


def test_bridge_inspection_has_four_to_six_waypoints() -> None:
    mission = load_scenario("bridge_inspection").mission
    assert 4 <= len(mission.waypoints) <= 6
    assert all(w.name for w in mission.waypoints)


def test_a_file_path_is_a_scenario(tmp_path: Path) -> None:
    path = tmp_path / "tiny.yaml"
    path.write_text(MINIMAL, encoding="utf-8")
    scenario = load_scenario(path)
    assert scenario.name == "tiny"
    assert load_scenario(str(path)).sha256 == scenario.sha256
    (goto,) = scenario.mission.waypoints
    assert goto.params.timeout_s == 120.0  # the profile's defaults


def test_unknown_name_lists_the_choices() -> None:
    with pytest.raises(ConfigError, match=r"kraken.*nominal"):
        load_scenario("kraken")
    with pytest.raises(ConfigError, match="no such scenario file"):
        load_scenario("missing.yaml")


def _bad(extra: str, base: str = MINIMAL) -> str:
    return base + textwrap.dedent(extra)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (_bad("colour: red\n"), "unknown key colour"),
        (MINIMAL.replace("description: One short GoTo.\n", ""), "missing key description"),
        (_bad("seed: -1\n"), r"seed must be an integer >= 0, got -1"),
        (
            MINIMAL.replace("{x_m: 5, y_m: 0, theta_deg: 0}", "{x_m: 5, y_m: 0}"),
            r"missing key mission\.waypoints\[0\]\.theta_deg",
        ),
        (
            _bad("sensors:\n  imu: {rate_hz: 30}\n"),
            r"sensors\.imu\.rate_hz must be 100 Hz divided by a whole number",
        ),
        (
            _bad("sensors:\n  gps1: {latency_ms: 15}\n"),
            r"sensors\.gps1\.latency_ms must be a multiple of 10 ms",
        ),
        (
            _bad("sensors:\n  compass: {bias: 3}\n"),
            r"unknown key sensors\.compass\.bias \(allowed here: .*bias_deg",
        ),
        (
            _bad("environment:\n  current_mps: {east: 5}\n"),
            r"environment\.current_mps\.east must be a number <= 2",
        ),
        (
            _bad("faults:\n  - {target: thruster.middle, mode: cutout, start_s: 1}\n"),
            r"faults\[0\]\.target must be one of thruster\.left",
        ),
        (
            _bad("faults:\n  - {target: compass, mode: cutout, start_s: 1}\n"),
            r"faults\[0\]\.mode must be one of bias, stuck, noise",
        ),
        (
            _bad("faults:\n  - {target: compass, mode: bias, start_s: 1}\n"),
            r"missing key faults\[0\]\.params\.bias_deg",
        ),
        (
            _bad("faults:\n  - {target: imu, mode: dropout, start_s: 1, goto: 2}\n"),
            r"faults\[0\]\.goto must be at most the mission's 1 GoTo",
        ),
        (
            _bad("faults:\n  - {target: imu, mode: dropout, start_s: 1, duration_s: 0}\n"),
            r"faults\[0\]\.duration_s must be a number > 0",
        ),
        (
            _bad(
                "faults:\n  - {target: link, mode: loss, start_s: 1, duration_s: 3,"
                " repeat: {count: 3, every_s: 2}}\n"
            ),
            r"faults\[0\]\.repeat\.every_s must be more than duration_s",
        ),
        (
            _bad(
                "faults:\n  - {target: link, mode: loss, start_s: 1,"
                " repeat: {count: 2, every_s: 9}}\n"
            ),
            r"faults\[0\]\.repeat\.count cannot repeat a fault that lasts to the end",
        ),
        (
            _bad(
                "faults:\n  - {target: link, mode: loss, start_s: 1,"
                " expect: {affects: [steering]}}\n"
            ),
            r"faults\[0\]\.expect\.affects\[0\] must be one of line, rotation",
        ),
        (
            _bad(
                "faults:\n  - {id: A, target: link, mode: loss, start_s: 1}\n"
                "  - {id: A, target: imu, mode: dropout, start_s: 1}\n"
            ),
            "faults has duplicate ids: A",
        ),
        (
            _bad(
                "faults:\n  - {target: thruster.left, mode: gain, start_s: 1, params: {gain: 3}}\n"
            ),
            "gain must be within 0 and 2",
        ),
        (
            _bad("onboard:\n  supervisor: {xcrit: high}\n"),
            r"onboard\.supervisor\.xcrit must be a number",
        ),
        ("name: [unclosed\n", "not valid YAML"),
        ("- a list\n", "the scenario must be a mapping"),
    ],
)
def test_invalid_scenarios_say_where(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_scenario(text, source="bad.yaml")


def test_a_shipped_file_must_carry_its_name() -> None:
    with pytest.raises(ConfigError, match="the file's name 'other'"):
        parse_scenario(MINIMAL, source="package:other.yaml", name="other")


def test_yaml_is_read_safely() -> None:
    with pytest.raises(ConfigError, match="not valid YAML"):
        parse_scenario(MINIMAL + "x: !!python/object/apply:os.system ['true']\n")


def test_parameters_reach_the_simulation() -> None:
    text = _bad(
        """\
        sensors:
          gps1: {rate_hz: 5, latency_ms: 100}
          heartbeat: {rate_hz: 2}
        mission:
          start: {x_m: 0, y_m: 0, yaw_deg: 0}
          goto: {timeout_s: 30, vn_mps: 0.6}
          waypoints:
            - {name: a, x_m: 5, y_m: 0, theta_deg: 0}
            - {name: b, x_m: 5, y_m: 5, theta_deg: 90, goto: {tolerance_m: 0.5}}
        """,
        base=MINIMAL.split("mission:", maxsplit=1)[0],
    )
    scenario = parse_scenario(text)
    first, second = scenario.mission.waypoints
    assert (first.params.timeout_s, first.params.vn_mps, first.params.tolerance_m) == (
        30.0,
        0.6,
        1.0,
    )
    assert (second.params.timeout_s, second.params.tolerance_m) == (30.0, 0.5)
    assert second.goal.theta_rad == pytest.approx(math.pi / 2)
    sim = run_scenario(scenario)
    steps = sim.measurements.gnss[0].steps
    assert {int(v) for v in (steps[1:] - steps[:-1])} == {20}
    assert sim.measurements.gnss[0].latency_ms == 100.0
    beats = sim.measurements.heartbeat_steps
    assert {int(v) for v in (beats[1:] - beats[:-1])} == {50}
    events = [text for _, text in sim.trajectory.events]
    starts = [yaml.safe_load(e) for e in events if '"skill_start"' in e]
    assert [s["waypoint"] for s in starts] == ["a", "b"]
    assert [s["params"]["tolerance_m"] for s in starts] == [1.0, 0.5]
