"""Sensor models: what the GNSS receivers, IMU, compass, thruster drivers and battery report.

Every model samples the true trajectory at its own rate and latency, adds its bias and seeded
noise, then applies the scenario's faults on it. Measurements are rounded to a binary resolution
finer than their noise (as a sensor's counts would be), which keeps the recordings small once
compressed.

Faults as the sensors show them:

* GNSS ``dropout``: no fix messages; ``no_fix``: messages with status -1 (STATUS_NO_FIX) and
  NaN latitude, longitude and altitude (undefined, as NavSatFix documents); ``jump``: the fixes
  are offset by the given east and north metres;
* compass ``bias``, ``stuck``, ``noise``: the heading reading the onboard fusion also saw;
* IMU ``dropout``: no IMU messages; ``bias``: accelerometer and gyro offsets; ``spikes``:
  horizontal acceleration spikes of ``spike_mps2`` in random directions at ``spike_rate_hz``
  on average (the IMU's own orientation, from its internal filter, is not affected);
* battery ``sag``: the open-circuit voltage drops and the internal resistance grows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from safety_audit.sim._engine import FaultOccurrence, Trajectory
from safety_audit.sim._scenarios import GnssSpec, SensorSpecs

__all__ = [
    "ANTENNA_HEIGHT_M",
    "GNSS_ORIGIN_ALT_M",
    "GNSS_ORIGIN_LAT_DEG",
    "GNSS_ORIGIN_LON_DEG",
    "GnssFixes",
    "Measurements",
    "enu_to_geodetic",
    "measure",
    "quantize",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

GNSS_ORIGIN_LAT_DEG = 41.1400
"""Latitude of the ``map`` origin: the Douro at Porto. [deg]"""
GNSS_ORIGIN_LON_DEG = -8.6100
"""Longitude of the ``map`` origin. [deg]"""
GNSS_ORIGIN_ALT_M = 56.0
"""Ellipsoidal height of the water surface at the origin. [m]"""
ANTENNA_HEIGHT_M = 0.5
"""Height of both GNSS antennas above the water. [m]"""
GRAVITY_MPS2 = 9.80665

_WGS84_A_M = 6_378_137.0
_WGS84_F = 1.0 / 298.257223563

# Resolutions, as powers of two so the rounded values have short mantissas.
_RES_ACCEL = 2.0**-11
_RES_GYRO = 2.0**-15
_RES_QUAT = 2.0**-20
_RES_DEG = 2.0**-32
_RES_ALT = 2.0**-10
_RES_HEADING = 2.0**-8
_RES_THRUST = 2.0**-12
_RES_BATTERY = 2.0**-10


def quantize(values: FloatArray, resolution: float) -> FloatArray:
    """Round to a multiple of ``resolution``."""
    return np.asarray(np.round(values / resolution) * resolution, dtype=np.float64)


def enu_to_geodetic(x_m: FloatArray, y_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Latitude and longitude of local ENU points around the ``map`` origin.

    Uses the WGS 84 meridian and prime-vertical radii at the origin, which is exact to well
    under a millimetre over the few hundred metres of a mission.

    Args:
        x_m: East. [m]
        y_m: North. [m]

    Returns:
        Latitude and longitude. [deg]
    """
    e2 = _WGS84_F * (2.0 - _WGS84_F)
    lat0 = math.radians(GNSS_ORIGIN_LAT_DEG)
    s2 = math.sin(lat0) ** 2
    r_meridian_m = _WGS84_A_M * (1.0 - e2) / (1.0 - e2 * s2) ** 1.5
    r_normal_m = _WGS84_A_M / math.sqrt(1.0 - e2 * s2)
    lat_deg = GNSS_ORIGIN_LAT_DEG + np.degrees(y_m / r_meridian_m)
    lon_deg = GNSS_ORIGIN_LON_DEG + np.degrees(x_m / (r_normal_m * math.cos(lat0)))
    return np.asarray(lat_deg, dtype=np.float64), np.asarray(lon_deg, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class GnssFixes:
    """One receiver's fixes.

    Attributes:
        steps: Log-time steps.
        lat_deg: Latitude (NaN without a fix). [deg]
        lon_deg: Longitude. [deg]
        alt_m: Ellipsoidal height. [m]
        status: NavSatStatus status (0 fix, -1 no fix).
        latency_ms: Age of a fix when logged. [ms]
    """

    steps: IntArray
    lat_deg: FloatArray
    lon_deg: FloatArray
    alt_m: FloatArray
    status: IntArray
    latency_ms: float


@dataclass(frozen=True, slots=True)
class Measurements:
    """Everything the sensors published, by topic, with the steps they were logged at.

    Attributes:
        imu_steps: IMU steps.
        imu: Columns qz, qw, wx, wy, wz, ax, ay, az (rad/s, m/s^2, body frame).
        imu_latency_ms: Age of an IMU sample when logged. [ms]
        gnss: gps1 and gps2.
        compass_steps: Compass steps.
        heading_deg: Magnetic heading, 0 north, clockwise, in [0, 360). [deg]
        feedback_steps: Thruster feedback steps (the command steps).
        feedback: Measured thrust, columns left, right. [1]
        battery_steps: Battery steps.
        battery: Columns voltage (V), current (A, negative discharging), percentage (0-1).
        battery_latency_ms: Age of a battery reading when logged. [ms]
        capacity_ah: Pack capacity. [A h]
        heartbeat_steps: Ground-station heartbeat steps.
        heartbeat_latency_ms: Age of a heartbeat when logged. [ms]
    """

    imu_steps: IntArray
    imu: FloatArray
    imu_latency_ms: float
    gnss: tuple[GnssFixes, GnssFixes]
    compass_steps: IntArray
    heading_deg: FloatArray
    feedback_steps: IntArray
    feedback: FloatArray
    battery_steps: IntArray
    battery: FloatArray
    battery_latency_ms: float
    capacity_ah: float
    heartbeat_steps: IntArray
    heartbeat_latency_ms: float


def _every(rate_hz: float) -> int:
    return round(100.0 / rate_hz)


def _lag(latency_ms: float) -> int:
    return round(latency_ms / 10.0)


def _steps(n_steps: int, every: int) -> IntArray:
    return np.arange(0, n_steps, every, dtype=np.int64)


def _source(steps: IntArray, latency_steps: int) -> IntArray:
    return np.maximum(steps - latency_steps, 0)


def _during(steps: IntArray, occurrences: list[FaultOccurrence]) -> BoolArray:
    """Per step, whether any of the occurrences is active."""
    mask = np.zeros(len(steps), dtype=bool)
    for occ in occurrences:
        end = occ.end_step if occ.end_step is not None else np.iinfo(np.int64).max
        mask |= (steps >= occ.start_step) & (steps < end)
    return mask


def _of(traj: Trajectory, targets: tuple[str, ...], mode: str) -> list[FaultOccurrence]:
    return [o for o in traj.occurrences if o.fault.target in targets and o.fault.mode == mode]


def _imu(
    traj: Trajectory, sensors: SensorSpecs, rng: np.random.Generator, rng_fault: np.random.Generator
) -> tuple[IntArray, FloatArray]:
    spec = sensors.imu
    steps = _steps(traj.n_steps, _every(spec.rate_hz))
    src = _source(steps, _lag(spec.latency_ms))
    n = len(steps)
    noise = rng.standard_normal((n, 7))
    yaw = traj.yaw_rad[src] + math.radians(spec.yaw_noise_deg) * noise[:, 0]
    qz, qw = np.sin(yaw / 2.0), np.cos(yaw / 2.0)
    flip = qw < 0.0
    qz[flip], qw[flip] = -qz[flip], -qw[flip]
    wx = spec.gyro_noise_radps * noise[:, 1]
    wy = spec.gyro_noise_radps * noise[:, 2]
    wz = traj.r_radps[src] + spec.gyro_bias_z_radps + spec.gyro_noise_radps * noise[:, 3]
    # Body-frame kinematic acceleration; with no sway, x is du/dt and y the centripetal u r.
    ax = traj.du_mps2[src] + spec.accel_bias_x_mps2 + spec.accel_noise_mps2 * noise[:, 4]
    ay = (
        traj.u_mps[src] * traj.r_radps[src]
        + spec.accel_bias_y_mps2
        + spec.accel_noise_mps2 * noise[:, 5]
    )
    az = GRAVITY_MPS2 + spec.accel_bias_z_mps2 + spec.accel_noise_mps2 * noise[:, 6]
    for occ in _of(traj, ("imu",), "bias"):
        inside = _during(steps, [occ])
        ax[inside] += occ.fault.params["accel_bias_x_mps2"]
        ay[inside] += occ.fault.params["accel_bias_y_mps2"]
        wz[inside] += occ.fault.params["gyro_bias_z_radps"]
    for occ in _of(traj, ("imu",), "spikes"):
        candidates = np.flatnonzero(_during(steps, [occ]))
        chance = occ.fault.params["spike_rate_hz"] / spec.rate_hz
        hit = candidates[rng_fault.random(len(candidates)) < chance]
        angle = rng_fault.uniform(-math.pi, math.pi, len(hit))
        ax[hit] += occ.fault.params["spike_mps2"] * np.cos(angle)
        ay[hit] += occ.fault.params["spike_mps2"] * np.sin(angle)
    data = np.column_stack(
        [
            quantize(qz, _RES_QUAT),
            quantize(qw, _RES_QUAT),
            quantize(wx, _RES_GYRO),
            quantize(wy, _RES_GYRO),
            quantize(wz, _RES_GYRO),
            quantize(ax, _RES_ACCEL),
            quantize(ay, _RES_ACCEL),
            quantize(az, _RES_ACCEL),
        ]
    )
    keep = ~_during(steps, _of(traj, ("imu",), "dropout"))
    return steps[keep], data[keep]


def _gnss(traj: Trajectory, spec: GnssSpec, rng: np.random.Generator, name: str) -> GnssFixes:
    steps = _steps(traj.n_steps, _every(spec.rate_hz))
    src = _source(steps, _lag(spec.latency_ms))
    noise = rng.standard_normal((len(steps), 3))
    east = traj.x_m[src] + spec.bias_east_m + spec.noise_m * noise[:, 0]
    north = traj.y_m[src] + spec.bias_north_m + spec.noise_m * noise[:, 1]
    targets = (name, "gps")
    for occ in _of(traj, targets, "jump"):
        inside = _during(steps, [occ])
        east[inside] += occ.fault.params["offset_east_m"]
        north[inside] += occ.fault.params["offset_north_m"]
    lat, lon = enu_to_geodetic(east, north)
    alt = GNSS_ORIGIN_ALT_M + ANTENNA_HEIGHT_M + spec.alt_noise_m * noise[:, 2]
    lat, lon, alt = quantize(lat, _RES_DEG), quantize(lon, _RES_DEG), quantize(alt, _RES_ALT)
    status = np.zeros(len(steps), dtype=np.int64)
    no_fix = _during(steps, _of(traj, targets, "no_fix"))
    status[no_fix] = -1
    lat[no_fix] = lon[no_fix] = alt[no_fix] = math.nan
    keep = ~_during(steps, _of(traj, targets, "dropout"))
    return GnssFixes(
        steps=steps[keep],
        lat_deg=lat[keep],
        lon_deg=lon[keep],
        alt_m=alt[keep],
        status=status[keep],
        latency_ms=spec.latency_ms,
    )


def _compass(
    traj: Trajectory, sensors: SensorSpecs, rng: np.random.Generator
) -> tuple[IntArray, FloatArray]:
    spec = sensors.compass
    steps = _steps(traj.n_steps, _every(spec.rate_hz))
    src = _source(steps, _lag(spec.latency_ms))
    true_deg = 90.0 - np.degrees(traj.yaw_rad[src])
    magnetic = true_deg - spec.declination_deg + spec.noise_deg * rng.standard_normal(len(steps))
    if spec.bias_deg:
        magnetic = magnetic + spec.bias_deg
    fault = traj.compass_fault_deg[steps]
    if np.any(fault):
        magnetic = magnetic + fault
    return steps, np.mod(quantize(magnetic, _RES_HEADING), 360.0)


def _feedback(
    traj: Trajectory, sensors: SensorSpecs, rng: np.random.Generator
) -> tuple[IntArray, FloatArray]:
    steps = traj.cmd_steps
    noise = sensors.odometry.feedback_noise * rng.standard_normal((len(steps), 2))
    data = np.column_stack(
        [traj.thrust_left[steps] + noise[:, 0], traj.thrust_right[steps] + noise[:, 1]]
    )
    return steps, quantize(data, _RES_THRUST)


def _battery(
    traj: Trajectory, sensors: SensorSpecs, rng: np.random.Generator
) -> tuple[IntArray, FloatArray]:
    spec = sensors.battery
    every = _every(spec.rate_hz)
    steps = _steps(traj.n_steps, every)
    load = np.abs(traj.thrust_left) ** 1.5 + np.abs(traj.thrust_right) ** 1.5
    current_a = spec.hotel_a + spec.full_thrust_a * load
    dt_h = 0.01 / 3600.0
    soc = spec.start_soc - np.concatenate([[0.0], np.cumsum(current_a[:-1])]) * dt_h / (
        spec.capacity_ah
    )
    window = np.array([current_a[max(0, k - every + 1) : k + 1].mean() for k in steps])
    resistance = spec.resistance_ohm * traj.battery_r_factor[steps]
    voltage = (
        spec.ocv_empty_v
        + spec.ocv_span_v * soc[steps]
        - resistance * window
        + spec.noise_v * rng.standard_normal(len(steps))
    )
    drop = traj.battery_ocv_drop_v[steps]
    if np.any(drop):
        voltage = voltage - drop
    data = np.column_stack([voltage, -window, soc[steps]])
    return steps, quantize(data, _RES_BATTERY)


def measure(
    traj: Trajectory, sensors: SensorSpecs, seed_seq: np.random.SeedSequence
) -> Measurements:
    """Sample every sensor but the odometry (which the loop publishes) from a trajectory.

    Args:
        traj: The closed-loop trajectory.
        sensors: Rates, latencies, noise and biases.
        seed_seq: Seed of the sensors' noise; each sensor draws from its own child stream.

    Returns:
        The measurements.
    """
    rng_imu, rng_g1, rng_g2, rng_compass, rng_fb, rng_batt, rng_imu_fault = (
        np.random.default_rng(s) for s in seed_seq.spawn(7)
    )
    imu_steps, imu = _imu(traj, sensors, rng_imu, rng_imu_fault)
    compass_steps, heading = _compass(traj, sensors, rng_compass)
    fb_steps, fb = _feedback(traj, sensors, rng_fb)
    batt_steps, batt = _battery(traj, sensors, rng_batt)
    return Measurements(
        imu_steps=imu_steps,
        imu=imu,
        imu_latency_ms=sensors.imu.latency_ms,
        gnss=(
            _gnss(traj, sensors.gps1, rng_g1, "gps1"),
            _gnss(traj, sensors.gps2, rng_g2, "gps2"),
        ),
        compass_steps=compass_steps,
        heading_deg=heading,
        feedback_steps=fb_steps,
        feedback=fb,
        battery_steps=batt_steps,
        battery=batt,
        battery_latency_ms=sensors.battery.latency_ms,
        capacity_ah=sensors.battery.capacity_ah,
        heartbeat_steps=traj.heartbeat_steps,
        heartbeat_latency_ms=sensors.heartbeat.latency_ms,
    )
