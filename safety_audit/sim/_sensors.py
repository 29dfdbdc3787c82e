"""Sensor models: what the GNSS receivers, IMU, compass, thruster drivers and battery report.

Every model samples the true trajectory at its own rate and latency and adds seeded noise.
Measurements are rounded to a binary resolution finer than their noise (as a sensor's counts
would be), which keeps the recordings small once compressed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from safety_audit.sim._engine import Trajectory

__all__ = [
    "GNSS_ORIGIN_ALT_M",
    "GNSS_ORIGIN_LAT_DEG",
    "GNSS_ORIGIN_LON_DEG",
    "MAGNETIC_DECLINATION_DEG",
    "GnssFixes",
    "Measurements",
    "enu_to_geodetic",
    "measure",
    "quantize",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

GNSS_ORIGIN_LAT_DEG = 41.1400
"""Latitude of the ``map`` origin: the Douro at Porto. [deg]"""
GNSS_ORIGIN_LON_DEG = -8.6100
"""Longitude of the ``map`` origin. [deg]"""
GNSS_ORIGIN_ALT_M = 56.0
"""Ellipsoidal height of the water surface at the origin. [m]"""
ANTENNA_HEIGHT_M = 0.5
"""Height of both GNSS antennas above the water. [m]"""
MAGNETIC_DECLINATION_DEG = -1.2
"""Magnetic declination at the origin (west is negative). [deg]"""

_WGS84_A_M = 6_378_137.0
_WGS84_F = 1.0 / 298.257223563

IMU_EVERY = 1
IMU_LATENCY_STEPS = 1
GNSS_EVERY = 10
GNSS_LATENCY_STEPS = 5
COMPASS_EVERY = 5
COMPASS_LATENCY_STEPS = 2
BATTERY_EVERY = 100
HEARTBEAT_EVERY = 100

GNSS_NOISE_M = 0.01
GNSS_ALT_NOISE_M = 0.02
GNSS_BIAS_M = ((0.012, -0.008), (-0.010, 0.015))
"""East and north bias of gps1 and gps2. [m]"""
ACCEL_NOISE_MPS2 = 0.03
ACCEL_BIAS_MPS2 = (0.004, -0.003, 0.01)
GYRO_NOISE_RADPS = 0.003
GYRO_BIAS_Z_RADPS = 0.0005
IMU_YAW_NOISE_RAD = math.radians(0.3)
COMPASS_NOISE_DEG = 0.4
THRUST_FEEDBACK_NOISE = 0.01
BATTERY_CAPACITY_AH = 40.0
BATTERY_START_SOC = 0.86
BATTERY_HOTEL_A = 1.8
BATTERY_FULL_THRUST_A = 9.0
BATTERY_R_OHM = 0.035
BATTERY_NOISE_V = 0.01
GRAVITY_MPS2 = 9.80665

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
        lat_deg: Latitude. [deg]
        lon_deg: Longitude. [deg]
        alt_m: Ellipsoidal height. [m]
        status: NavSatStatus status (0 fix, -1 no fix).
    """

    steps: IntArray
    lat_deg: FloatArray
    lon_deg: FloatArray
    alt_m: FloatArray
    status: IntArray


@dataclass(frozen=True, slots=True)
class Measurements:
    """Everything the sensors published, by topic, with the steps they were logged at.

    Attributes:
        imu_steps: IMU steps.
        imu: Columns qz, qw, wx, wy, wz, ax, ay, az (rad/s, m/s^2, body frame).
        gnss: gps1 and gps2.
        compass_steps: Compass steps.
        heading_deg: Magnetic heading, 0 north, clockwise, in [0, 360). [deg]
        feedback_steps: Thruster feedback steps (the command steps).
        feedback: Measured thrust, columns left, right. [1]
        battery_steps: Battery steps.
        battery: Columns voltage (V), current (A, negative discharging), percentage (0-1).
        heartbeat_steps: Ground-station heartbeat steps.
    """

    imu_steps: IntArray
    imu: FloatArray
    gnss: tuple[GnssFixes, GnssFixes]
    compass_steps: IntArray
    heading_deg: FloatArray
    feedback_steps: IntArray
    feedback: FloatArray
    battery_steps: IntArray
    battery: FloatArray
    heartbeat_steps: IntArray


def _steps(n_steps: int, every: int) -> IntArray:
    return np.arange(0, n_steps, every, dtype=np.int64)


def _source(steps: IntArray, latency_steps: int) -> IntArray:
    return np.maximum(steps - latency_steps, 0)


def _imu(traj: Trajectory, rng: np.random.Generator) -> tuple[IntArray, FloatArray]:
    steps = _steps(traj.n_steps, IMU_EVERY)
    src = _source(steps, IMU_LATENCY_STEPS)
    n = len(steps)
    noise = rng.standard_normal((n, 7))
    yaw = traj.yaw_rad[src] + IMU_YAW_NOISE_RAD * noise[:, 0]
    qz, qw = np.sin(yaw / 2.0), np.cos(yaw / 2.0)
    flip = qw < 0.0
    qz[flip], qw[flip] = -qz[flip], -qw[flip]
    wx = GYRO_NOISE_RADPS * noise[:, 1]
    wy = GYRO_NOISE_RADPS * noise[:, 2]
    wz = traj.r_radps[src] + GYRO_BIAS_Z_RADPS + GYRO_NOISE_RADPS * noise[:, 3]
    # Body-frame kinematic acceleration; with no sway, x is du/dt and y the centripetal u r.
    ax = traj.du_mps2[src] + ACCEL_BIAS_MPS2[0] + ACCEL_NOISE_MPS2 * noise[:, 4]
    ay = traj.u_mps[src] * traj.r_radps[src] + ACCEL_BIAS_MPS2[1] + ACCEL_NOISE_MPS2 * noise[:, 5]
    az = GRAVITY_MPS2 + ACCEL_BIAS_MPS2[2] + ACCEL_NOISE_MPS2 * noise[:, 6]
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
    return steps, data


def _gnss(traj: Trajectory, rng: np.random.Generator, receiver: int) -> GnssFixes:
    steps = _steps(traj.n_steps, GNSS_EVERY)
    src = _source(steps, GNSS_LATENCY_STEPS)
    noise = rng.standard_normal((len(steps), 3))
    bias_e, bias_n = GNSS_BIAS_M[receiver]
    lat, lon = enu_to_geodetic(
        traj.x_m[src] + bias_e + GNSS_NOISE_M * noise[:, 0],
        traj.y_m[src] + bias_n + GNSS_NOISE_M * noise[:, 1],
    )
    alt = GNSS_ORIGIN_ALT_M + ANTENNA_HEIGHT_M + GNSS_ALT_NOISE_M * noise[:, 2]
    return GnssFixes(
        steps=steps,
        lat_deg=quantize(lat, _RES_DEG),
        lon_deg=quantize(lon, _RES_DEG),
        alt_m=quantize(alt, _RES_ALT),
        status=np.zeros(len(steps), dtype=np.int64),
    )


def _compass(traj: Trajectory, rng: np.random.Generator) -> tuple[IntArray, FloatArray]:
    steps = _steps(traj.n_steps, COMPASS_EVERY)
    src = _source(steps, COMPASS_LATENCY_STEPS)
    true_deg = 90.0 - np.degrees(traj.yaw_rad[src])
    magnetic = (
        true_deg - MAGNETIC_DECLINATION_DEG + COMPASS_NOISE_DEG * rng.standard_normal(len(steps))
    )
    return steps, np.mod(quantize(magnetic, _RES_HEADING), 360.0)


def _feedback(traj: Trajectory, rng: np.random.Generator) -> tuple[IntArray, FloatArray]:
    steps = traj.cmd_steps
    noise = THRUST_FEEDBACK_NOISE * rng.standard_normal((len(steps), 2))
    data = np.column_stack(
        [traj.thrust_left[steps] + noise[:, 0], traj.thrust_right[steps] + noise[:, 1]]
    )
    return steps, quantize(data, _RES_THRUST)


def _battery(traj: Trajectory, rng: np.random.Generator) -> tuple[IntArray, FloatArray]:
    steps = _steps(traj.n_steps, BATTERY_EVERY)
    load = np.abs(traj.thrust_left) ** 1.5 + np.abs(traj.thrust_right) ** 1.5
    current_a = BATTERY_HOTEL_A + BATTERY_FULL_THRUST_A * load
    dt_h = 0.01 / 3600.0
    soc = BATTERY_START_SOC - np.concatenate([[0.0], np.cumsum(current_a[:-1])]) * dt_h / (
        BATTERY_CAPACITY_AH
    )
    window = np.array([current_a[max(0, k - BATTERY_EVERY + 1) : k + 1].mean() for k in steps])
    voltage = (
        24.0
        + 1.7 * soc[steps]
        - BATTERY_R_OHM * window
        + BATTERY_NOISE_V * rng.standard_normal(len(steps))
    )
    data = np.column_stack([voltage, -window, soc[steps]])
    return steps, quantize(data, _RES_BATTERY)


def measure(traj: Trajectory, seed_seq: np.random.SeedSequence) -> Measurements:
    """Sample every sensor but the odometry (which the loop publishes) from a trajectory.

    Args:
        traj: The closed-loop trajectory.
        seed_seq: Seed of the sensors' noise; each sensor draws from its own child stream.

    Returns:
        The measurements.
    """
    rng_imu, rng_g1, rng_g2, rng_compass, rng_fb, rng_batt = (
        np.random.default_rng(s) for s in seed_seq.spawn(6)
    )
    imu_steps, imu = _imu(traj, rng_imu)
    compass_steps, heading = _compass(traj, rng_compass)
    fb_steps, fb = _feedback(traj, rng_fb)
    batt_steps, batt = _battery(traj, rng_batt)
    return Measurements(
        imu_steps=imu_steps,
        imu=imu,
        gnss=(_gnss(traj, rng_g1, 0), _gnss(traj, rng_g2, 1)),
        compass_steps=compass_steps,
        heading_deg=heading,
        feedback_steps=fb_steps,
        feedback=fb,
        battery_steps=batt_steps,
        battery=batt,
        heartbeat_steps=_steps(traj.n_steps, HEARTBEAT_EVERY),
    )
