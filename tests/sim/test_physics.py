"""Physical sanity of the simulated missions: the truth and the recorded sensors agree with physics.

Nominal missions reach every waypoint within tolerance, stay within Zarco's speed and
acceleration limits, their GNSS fixes and odometry agree within the configured noise, and the
lead-acid pack drains as the current says and sags under load.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from simkit import Full

from safety_audit.sim._sensors import enu_to_geodetic

NOMINAL = ["nominal", "bridge_inspection", "bridge_windy"]
TOP_SPEED_MPS = 1.5
"""Both thrusters at full: Zarco's top speed through the water. [m/s]"""
MAX_THRUST_ACCEL_MPS2 = 2 * 24.375 / 55.0
"""Both thrusters' force over the surge mass: no surge acceleration can be larger. [m/s^2]"""


def _smoothed(values: np.ndarray, n: int = 20) -> np.ndarray:
    return np.convolve(values, np.ones(n) / n)[: len(values)]


@pytest.mark.parametrize("name", NOMINAL)
def test_nominal_missions_reach_every_waypoint(name: str, full_run: Callable[[str], Full]) -> None:
    result = full_run(name).result
    assert result.mission_result == "success"
    assert len(result.gotos) == len(result.scenario.mission.gotos)
    for goto in result.gotos:
        assert goto.result == "success"
        assert goto.end_ns < goto.timeout_at_ns
        # The controller switches on the odometry (centimetres from the truth) every 20 ms.
        assert goto.arrival_error_m is not None
        assert goto.arrival_error_m <= goto.params["tolerance_m"] + 0.1, goto.waypoint
        assert abs(goto.heading_error_deg) <= goto.params["tolerance_deg"] + 1.0, goto.waypoint
        assert [p.phase for p in goto.phases] == ["rot1", "line", "rot2"]


@pytest.mark.parametrize("name", NOMINAL)
def test_speeds_and_accelerations_stay_within_limits(
    name: str, full_run: Callable[[str], Full]
) -> None:
    result = full_run(name).result
    track = result.track
    params = result.gotos[0].params
    env = result.scenario.environment
    drift_mps = math.hypot(env.current_east_mps, env.current_north_mps)
    if env.wind is not None:
        drift_mps += 0.02 * (env.wind.speed_mps + 4 * env.wind.gust_std_mps)
    # Gusts from behind push the boat past vn until the speed loop throttles back.
    overshoot_mps = 0.2 if env.wind is not None else 0.1
    assert np.abs(track.u_mps).max() <= min(TOP_SPEED_MPS, params["vn_mps"] + overshoot_mps)
    assert track.sog_mps.max() <= params["vn_mps"] + overshoot_mps + drift_mps
    assert np.abs(track.r_radps).max() < 0.4
    assert np.abs(track.du_mps2).max() <= MAX_THRUST_ACCEL_MPS2
    horizontal = _smoothed(np.hypot(track.du_mps2, track.centripetal_mps2))
    assert horizontal.max() < params["a_max_mps2"]
    assert np.abs(track.thrust_left).max() <= 1.0
    assert np.abs(track.thrust_right).max() <= 1.0
    assert not track.undervoltage.any()


def _fixes_against_odometry(full: Full) -> dict[str, np.ndarray]:
    """Distance of every fix from the odometry, from the signals the audit extracted."""
    frames = full.audit.signals.frames
    odom = frames["odom"]
    odom_t = odom.t_ns
    errors = {}
    for name in ("gps1", "gps2"):
        fixes = frames[name]
        t = fixes.t_ns
        # Both describe the past: the odometry 20 ms, a fix 50 ms; compare like with like.
        x = np.interp(t - 30_000_000, odom_t, odom["x_m"])
        y = np.interp(t - 30_000_000, odom_t, odom["y_m"])
        lat_o, lon_o = enu_to_geodetic(x, y)
        m_per_deg_lat = 111_034.0
        m_per_deg_lon = 111_319.0 * math.cos(math.radians(41.14))
        d_north = (fixes["lat_deg"] - lat_o) * m_per_deg_lat
        d_east = (fixes["lon_deg"] - lon_o) * m_per_deg_lon
        errors[name] = np.hypot(d_north, d_east)
    return errors


@pytest.mark.parametrize("name", ["bridge_inspection", "bridge_windy"])
def test_gnss_and_odometry_agree_within_the_noise(
    name: str, full_run: Callable[[str], Full]
) -> None:
    full = full_run(name)
    sensors = full.result.scenario.sensors
    for topic, errors in _fixes_against_odometry(full).items():
        spec = sensors.gps1 if topic == "gps1" else sensors.gps2
        bias_m = math.hypot(spec.bias_east_m, spec.bias_north_m)
        # Fix noise per axis, the receiver's bias, the odometry's slow drift (8 mm) and 10 ms of
        # motion between the interpolated odometry and the fix.
        allowed_m = bias_m + 4.0 * spec.noise_m * math.sqrt(2.0) + 4 * 0.008 + 0.015
        assert np.percentile(errors, 99) < allowed_m, topic
        assert np.median(errors) < bias_m + 2.0 * spec.noise_m + 0.01, topic


def _battery(full: Full) -> np.ndarray:
    battery = full.audit.signals.frames["battery"]
    t_s = battery.t_ns / 1e9
    columns = [
        np.asarray(battery[c], dtype=np.float64) for c in ("voltage_v", "current_a", "percentage")
    ]
    return np.column_stack([t_s, *columns])


@pytest.mark.parametrize("name", ["bridge_inspection", "bridge_windy"])
def test_battery_drains_as_the_current_says(name: str, full_run: Callable[[str], Full]) -> None:
    full = full_run(name)
    spec = full.result.scenario.sensors.battery
    t_s, volts, amps, soc = _battery(full).T
    assert np.all(np.diff(soc) <= 0.0)
    assert soc[0] == pytest.approx(spec.start_soc, abs=1e-3)
    # Coulomb counting: the SoC drop is the integral of the (negative) current over capacity.
    used_ah = -np.sum(amps[1:] * np.diff(t_s)) / 3600.0
    # The monitor reports the SoC in steps of 2^-10.
    assert soc[0] - soc[-1] == pytest.approx(used_ah / spec.capacity_ah, rel=0.05, abs=2.0**-10)
    assert np.all(amps <= -spec.hotel_a + 0.01)
    assert np.all(amps >= -(spec.hotel_a + 2 * spec.full_thrust_a))
    # A 24 V lead-acid pack near 86 % charge: about 25.4 V at rest, a little less under load.
    assert np.all((volts > 24.5) & (volts < 25.8))
    rest = spec.ocv_empty_v + spec.ocv_span_v * soc
    sag = rest - volts
    expected = -amps * spec.resistance_ohm
    assert np.abs(sag - expected).max() < 5 * spec.noise_v + 2.0**-9
    assert np.corrcoef(volts, amps)[0, 1] > 0.5  # more current drawn (more negative), lower V


def test_a_failing_cell_cuts_the_drives_out(full_run: Callable[[str], Full]) -> None:
    full = full_run("battery_sag")
    result = full.result
    t_s, volts, _, _ = _battery(full).T
    (sag,) = result.faults
    start_s = sag.start_ns / 1e9
    assert volts[t_s < start_s].min() > 24.5
    assert volts[t_s > start_s + 2].min() < result.scenario.sensors.battery.cutoff_v + 0.5
    assert result.track.undervoltage.mean() > 0.1
    # While cut out, the thrusters deliver nothing, whatever they were commanded.
    cut = result.track.undervoltage
    settled = np.convolve(cut, np.ones(31), "full")[: len(cut)] == 31  # cut for 0.3 s
    assert np.abs(result.track.thrust_left[settled]).max() < 0.05
    assert np.abs(result.track.thrust_right[settled]).max() < 0.05
