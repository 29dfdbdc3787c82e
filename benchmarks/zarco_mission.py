"""Hours-long synthetic Zarco missions for the benchmarks, written as MCAP, rosbag2 and ROS 1 bag.

The mission is a repeating sequence of GoTos around a 60 m x 30 m rectangle on the river: each
GoTo turns towards its goal (ROT1), drives the leg with a trapezoidal speed profile (LINE) and
turns to the goal's heading (ROT2), then idles a few seconds. The kinematics are computed for the
whole mission at once with numpy on a 100 Hz grid; the sensors sample it at their own rates with
noise. No closed-loop simulation is run: ``safety_audit.sim`` simulates one GoTo step by step and
would take far longer than the hours of data these benchmarks need.

Every message is built as a rosbags message object and serialised with the rosbags typestore
(ROS 2 Humble for CDR, ROS 1 Noetic for the ROS 1 bag). The recording convention (topics, types,
rates, frames, the JSON mission events) is the shipped Zarco profile's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

NS = 1_000_000_000
LOG_START_NS = 1_780_308_000 * NS
STEP_NS = 10_000_000  # the 100 Hz grid
HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
NOETIC = get_typestore(Stores.ROS1_NOETIC)

TOPICS: dict[str, str] = {
    "/zarco/mission/events": "std_msgs/msg/String",
    "/zarco/mission/goal": "geometry_msgs/msg/PoseStamped",
    "/zarco/thrusters/cmd": "std_msgs/msg/Float64MultiArray",
    "/zarco/thrusters/feedback": "std_msgs/msg/Float64MultiArray",
    "/zarco/odom": "nav_msgs/msg/Odometry",
    "/zarco/imu/data": "sensor_msgs/msg/Imu",
    "/zarco/gps1/fix": "sensor_msgs/msg/NavSatFix",
    "/zarco/gps2/fix": "sensor_msgs/msg/NavSatFix",
    "/zarco/compass/heading": "std_msgs/msg/Float64",
    "/zarco/battery": "sensor_msgs/msg/BatteryState",
    "/zarco/gcs/heartbeat": "std_msgs/msg/Header",
}
ORDER = {topic: i for i, topic in enumerate(TOPICS)}

# Sampling: topic -> (every how many 10 ms steps, header latency in steps).
RATES: dict[str, tuple[int, int]] = {
    "/zarco/imu/data": (1, 1),
    "/zarco/odom": (2, 2),
    "/zarco/gps1/fix": (10, 5),
    "/zarco/gps2/fix": (10, 5),
    "/zarco/compass/heading": (5, 2),
    "/zarco/thrusters/cmd": (5, 0),
    "/zarco/thrusters/feedback": (5, 1),
    "/zarco/battery": (100, 2),
    "/zarco/gcs/heartbeat": (100, 3),
}

PARAMS = {
    "tolerance_m": 1.0,
    "tolerance_deg": 5.0,
    "vn_mps": 1.0,
    "timeout_s": 120.0,
    "p1_s": 5.0,
    "p2_s": 2.0,
    "a_max_mps2": 0.5,
}
WAYPOINTS = ((60.0, 0.0), (60.0, 30.0), (0.0, 30.0), (0.0, 0.0))
ORIGIN_LAT_DEG = 41.1400
ORIGIN_LON_DEG = -8.6100
EARTH_R_M = 6_371_000.0
TURN_RATE = 0.35  # rad/s, peak of the smooth turn
CRUISE_MPS = 1.0
ACCEL_MPS2 = 0.2
IDLE_S = 3.0
THRUST_GAIN = 0.8


@dataclass(frozen=True)
class Mission:
    """The true state on the 100 Hz grid, and what the mission did when.

    Attributes:
        x, y: Position in ``map`` (ENU). [m]
        yaw: Heading, ENU, counter-clockwise from east. [rad]
        u: Surge speed. [m/s]
        du: Surge acceleration. [m/s^2]
        r: Yaw rate. [rad/s]
        events: (step, JSON text) of each mission event.
        goals: (step, x, y, theta) of each GoTo's goal.
    """

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    u: np.ndarray
    du: np.ndarray
    r: np.ndarray
    events: list[tuple[int, str]]
    goals: list[tuple[int, float, float, float]]

    @property
    def steps(self) -> int:
        """Samples of the 100 Hz grid."""
        return len(self.x)


def _smooth_turn(yaw0: float, dyaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Yaw and yaw rate of a smoothstep turn by ``dyaw`` (at least one step long)."""
    duration = max(abs(dyaw) * 1.5 / TURN_RATE, 0.5)
    n = max(round(duration * 100), 1)
    tau = np.arange(1, n + 1) / n
    yaw = yaw0 + dyaw * (3 * tau**2 - 2 * tau**3)
    rate = dyaw * (6 * tau - 6 * tau**2) / duration
    return yaw, rate


def _line(distance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance along the leg, speed and acceleration of a trapezoidal profile."""
    ramp_s = CRUISE_MPS / ACCEL_MPS2
    ramp_m = 0.5 * ACCEL_MPS2 * ramp_s**2
    cruise_s = max((distance - 2 * ramp_m) / CRUISE_MPS, 0.0)
    duration = 2 * ramp_s + cruise_s
    n = max(round(duration * 100), 1)
    t = np.arange(1, n + 1) * (duration / n)
    acc = np.where(t < ramp_s, ACCEL_MPS2, np.where(t > ramp_s + cruise_s, -ACCEL_MPS2, 0.0))
    speed = np.minimum.reduce(
        [ACCEL_MPS2 * t, np.full_like(t, CRUISE_MPS), ACCEL_MPS2 * (duration - t)]
    )
    speed = np.maximum(speed, 0.0)
    along = np.cumsum(speed) * (duration / n)
    along *= distance / along[-1]
    return along, speed, acc


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _event(kind: str, **extra: object) -> str:
    body: dict[str, object] = {"event": kind, "task": "inspection"}
    if kind.startswith("skill_"):
        body["skill"] = "goto"
    body.update(extra)
    return json.dumps(body)


def plan_mission(duration_s: float) -> Mission:
    """Compute the kinematics of a mission of GoTos lasting ``duration_s`` seconds."""
    total = round(duration_s * 100)
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    yaws: list[np.ndarray] = []
    us: list[np.ndarray] = []
    dus: list[np.ndarray] = []
    rs: list[np.ndarray] = []
    events: list[tuple[int, str]] = []
    goals: list[tuple[int, float, float, float]] = []
    x, y, yaw = 0.0, 0.0, 0.0
    n = 0

    def hold(steps: int) -> None:
        nonlocal n
        xs.append(np.full(steps, x))
        ys.append(np.full(steps, y))
        yaws.append(np.full(steps, yaw))
        for parts in (us, dus, rs):
            parts.append(np.zeros(steps))
        n += steps

    hold(200)
    events.append((100, _event("mission_start")))
    leg = 0
    while True:
        gx, gy = WAYPOINTS[leg % len(WAYPOINTS)]
        nx, ny = WAYPOINTS[(leg + 1) % len(WAYPOINTS)]
        theta = math.atan2(ny - gy, nx - gx)
        bearing = math.atan2(gy - y, gx - x)
        distance = math.hypot(gx - x, gy - y)
        rot1 = _smooth_turn(yaw, _wrap(bearing - yaw))
        along, speed, acc = _line(distance)
        rot2 = _smooth_turn(bearing, _wrap(theta - bearing))
        length = len(rot1[0]) + len(along) + len(rot2[0])
        if n + length + round(IDLE_S * 100) + 200 > total:
            break
        events.append((n, _event("skill_start", params=PARAMS)))
        goals.append((n, gx, gy, theta))
        for turn in (rot1,):
            xs.append(np.full(len(turn[0]), x))
            ys.append(np.full(len(turn[0]), y))
            yaws.append(turn[0])
            us.append(np.zeros(len(turn[0])))
            dus.append(np.zeros(len(turn[0])))
            rs.append(turn[1])
        xs.append(x + math.cos(bearing) * along)
        ys.append(y + math.sin(bearing) * along)
        yaws.append(np.full(len(along), bearing))
        us.append(speed)
        dus.append(acc)
        rs.append(np.zeros(len(along)))
        xs.append(np.full(len(rot2[0]), gx))
        ys.append(np.full(len(rot2[0]), gy))
        yaws.append(rot2[0])
        us.append(np.zeros(len(rot2[0])))
        dus.append(np.zeros(len(rot2[0])))
        rs.append(rot2[1])
        n += length
        x, y, yaw = gx, gy, float(rot2[0][-1])
        events.append((n - 1, _event("skill_end", result="success")))
        hold(round(IDLE_S * 100))
        leg += 1
    hold(total - n)
    events.append((total - 50, _event("mission_end")))
    return Mission(
        x=np.concatenate(xs),
        y=np.concatenate(ys),
        yaw=np.concatenate(yaws),
        u=np.concatenate(us),
        du=np.concatenate(dus),
        r=np.concatenate(rs),
        events=events,
        goals=goals,
    )


class _Messages:
    """Message objects of one typestore (ROS 2 Humble or ROS 1 Noetic) from sampled values."""

    def __init__(self, ros1: bool) -> None:
        self.store = NOETIC if ros1 else HUMBLE
        self.ros1 = ros1
        types = self.store.types
        self.t = types
        self.zeros9 = np.zeros(9)
        self.zeros36 = np.zeros(36)
        self.empty32 = np.zeros(0, dtype=np.float32)
        self.layout = types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        self.seq: dict[str, int] = {}

    def header(self, topic: str, stamp_ns: int, frame: str) -> Any:
        sec, nsec = divmod(stamp_ns, NS)
        stamp = self.t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        if self.ros1:
            seq = self.seq.get(topic, 0)
            self.seq[topic] = seq + 1
            return self.t["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame)
        return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def serialize(self, message: Any, topic: str) -> bytes:
        if self.ros1:
            return bytes(self.store.serialize_ros1(message, TOPICS[topic]))
        return bytes(self.store.serialize_cdr(message, TOPICS[topic]))


def _geodetic(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lat = ORIGIN_LAT_DEG + np.degrees(y / EARTH_R_M)
    lon = ORIGIN_LON_DEG + np.degrees(x / (EARTH_R_M * math.cos(math.radians(ORIGIN_LAT_DEG))))
    return lat, lon


def iter_block(
    mission: Mission, first: int, stop: int, *, ros1: bool, seed: int = 0
) -> Iterator[tuple[int, str, bytes]]:
    """Yield (log time, topic, payload) of the steps ``[first, stop)``, in log-time order.

    The noise of each block comes from its own generator (seeded by the block's first step), so
    the payloads do not depend on how many processes write the formats.
    """
    rng = np.random.default_rng([seed, first])
    b = _Messages(ros1)
    T = b.t  # noqa: N806
    rows: list[tuple[int, int, int, str, Any]] = []
    serial = 0

    def emit(step: int, topic: str, message: Any) -> None:
        nonlocal serial
        serial += 1
        rows.append((LOG_START_NS + step * STEP_NS, ORDER[topic], serial, topic, message))

    for step, text in mission.events:
        if first <= step < stop:
            emit(step, "/zarco/mission/events", T["std_msgs/msg/String"](data=text))
    for step, gx, gy, theta in mission.goals:
        if first <= step < stop:
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=gx, y=gy, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2)
                ),
            )
            header = b.header("/zarco/mission/goal", LOG_START_NS + step * STEP_NS, "map")
            emit(
                step,
                "/zarco/mission/goal",
                T["geometry_msgs/msg/PoseStamped"](header=header, pose=pose),
            )

    def sample(topic: str) -> tuple[np.ndarray, np.ndarray]:
        every, latency = RATES[topic]
        start = -(-first // every) * every
        steps = np.arange(start, stop, every)
        src = np.maximum(steps - latency, 0)
        return steps, src

    m = mission
    steps, src = sample("/zarco/imu/data")
    n = len(steps)
    yaw = m.yaw[src] + rng.normal(0, 0.002, n)
    wz = m.r[src] + rng.normal(0, 0.003, n)
    ax = m.du[src] + rng.normal(0, 0.02, n)
    ay = m.u[src] * m.r[src] + rng.normal(0, 0.02, n)
    az = 9.80665 + rng.normal(0, 0.02, n)
    wx, wy = rng.normal(0, 0.002, (2, n))
    for k in range(n):
        step = int(steps[k])
        msg = T["sensor_msgs/msg/Imu"](
            header=b.header("/zarco/imu/data", LOG_START_NS + int(src[k]) * STEP_NS, "imu_link"),
            orientation=T["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=math.sin(yaw[k] / 2), w=math.cos(yaw[k] / 2)
            ),
            orientation_covariance=b.zeros9,
            angular_velocity=T["geometry_msgs/msg/Vector3"](x=wx[k], y=wy[k], z=wz[k]),
            angular_velocity_covariance=b.zeros9,
            linear_acceleration=T["geometry_msgs/msg/Vector3"](x=ax[k], y=ay[k], z=az[k]),
            linear_acceleration_covariance=b.zeros9,
        )
        emit(step, "/zarco/imu/data", msg)

    steps, src = sample("/zarco/odom")
    n = len(steps)
    ox = m.x[src] + rng.normal(0, 0.01, n)
    oy = m.y[src] + rng.normal(0, 0.01, n)
    oyaw = m.yaw[src] + rng.normal(0, 0.003, n)
    ou = m.u[src] + rng.normal(0, 0.01, n)
    orr = m.r[src] + rng.normal(0, 0.003, n)
    for k in range(n):
        step = int(steps[k])
        msg = T["nav_msgs/msg/Odometry"](
            header=b.header("/zarco/odom", LOG_START_NS + int(src[k]) * STEP_NS, "map"),
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=ox[k], y=oy[k], z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](
                        x=0.0, y=0.0, z=math.sin(oyaw[k] / 2), w=math.cos(oyaw[k] / 2)
                    ),
                ),
                covariance=b.zeros36,
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=ou[k], y=0.0, z=0.0),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=orr[k]),
                ),
                covariance=b.zeros36,
            ),
        )
        emit(step, "/zarco/odom", msg)

    status = T["sensor_msgs/msg/NavSatStatus"]
    for receiver in (1, 2):
        topic = f"/zarco/gps{receiver}/fix"
        steps, src = sample(topic)
        n = len(steps)
        lat, lon = _geodetic(m.x[src] + rng.normal(0, 0.02, n), m.y[src] + rng.normal(0, 0.02, n))
        alt = 57.2 + rng.normal(0, 0.05, n)
        for k in range(n):
            msg = T["sensor_msgs/msg/NavSatFix"](
                header=b.header(topic, LOG_START_NS + int(src[k]) * STEP_NS, f"gps{receiver}_link"),
                status=status(status=0, service=1),
                latitude=lat[k],
                longitude=lon[k],
                altitude=alt[k],
                position_covariance=b.zeros9,
                position_covariance_type=0,
            )
            emit(int(steps[k]), topic, msg)

    steps, src = sample("/zarco/compass/heading")
    heading = (90.0 - np.degrees(m.yaw[src]) + rng.normal(0, 0.5, len(steps))) % 360.0
    for step, value in zip(steps.tolist(), heading.tolist(), strict=True):
        emit(step, "/zarco/compass/heading", T["std_msgs/msg/Float64"](data=value))

    array = T["std_msgs/msg/Float64MultiArray"]
    steps, src = sample("/zarco/thrusters/cmd")
    left = np.clip(m.u[src] / CRUISE_MPS * 0.6 - THRUST_GAIN * m.r[src], -1.0, 1.0)
    right = np.clip(m.u[src] / CRUISE_MPS * 0.6 + THRUST_GAIN * m.r[src], -1.0, 1.0)
    for k, step in enumerate(steps.tolist()):
        data = np.array([left[k], right[k]])
        emit(step, "/zarco/thrusters/cmd", array(layout=b.layout, data=data))
    steps, src = sample("/zarco/thrusters/feedback")
    noise = rng.normal(0, 0.02, (len(steps), 2))
    for k, step in enumerate(steps.tolist()):
        data = np.array([left[k], right[k]]) + noise[k]
        emit(step, "/zarco/thrusters/feedback", array(layout=b.layout, data=data))

    steps, src = sample("/zarco/battery")
    fraction = 1.0 - 0.18 * src / max(m.steps, 1) * (m.steps / 360_000)
    fraction = np.clip(fraction, 0.05, 1.0)
    for k, step in enumerate(steps.tolist()):
        kwargs: dict[str, Any] = {
            "header": b.header("/zarco/battery", LOG_START_NS + int(src[k]) * STEP_NS, "battery"),
            "voltage": 22.0 + 3.2 * float(fraction[k]) + float(rng.normal(0, 0.02)),
            "current": -3.5 - 2.0 * abs(float(m.u[src[k]])) + float(rng.normal(0, 0.05)),
            "charge": float(fraction[k]) * 20.0,
            "capacity": 20.0,
            "design_capacity": 20.0,
            "percentage": float(fraction[k]),
            "power_supply_status": 2,
            "power_supply_health": 1,
            "power_supply_technology": 0,
            "present": True,
            "cell_voltage": b.empty32,
            "location": "hull",
            "serial_number": "",
            "temperature": 19.5,
            "cell_temperature": b.empty32,
        }
        emit(step, "/zarco/battery", T["sensor_msgs/msg/BatteryState"](**kwargs))

    steps, src = sample("/zarco/gcs/heartbeat")
    for k, step in enumerate(steps.tolist()):
        stamp_ns = LOG_START_NS + int(src[k]) * STEP_NS
        emit(step, "/zarco/gcs/heartbeat", b.header("/zarco/gcs/heartbeat", stamp_ns, "gcs"))

    rows.sort(key=lambda row: row[:3])
    for log_ns, _, _, topic, message in rows:
        yield log_ns, topic, b.serialize(message, topic)


BLOCK_STEPS = 60 * 100  # one minute of mission per block


def iter_mission(mission: Mission, *, ros1: bool) -> Iterator[tuple[int, str, bytes]]:
    """Every message of the mission, in log-time order."""
    for first in range(0, mission.steps, BLOCK_STEPS):
        yield from iter_block(mission, first, min(first + BLOCK_STEPS, mission.steps), ros1=ros1)


def write_cdr_formats(mission: Mission, mcap_path: Path, bag_path: Path) -> int:
    """Write the mission as an MCAP file (zstd chunks) and a rosbag2 sqlite3 bag at once."""
    count = 0
    with mcap_path.open("wb") as stream:
        writer = McapWriter(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="safety-audit benchmarks")
        channels: dict[str, int] = {}
        for topic, typename in TOPICS.items():
            text, _ = HUMBLE.generate_msgdef(typename, ros_version=2)
            schema = writer.register_schema(typename, "ros2msg", text.encode())
            channels[topic] = writer.register_channel(topic, "cdr", schema)
        sequence = dict.fromkeys(TOPICS, 0)
        with Ros2Writer(bag_path, version=9) as bag:
            conns = {
                topic: bag.add_connection(topic, typename, typestore=HUMBLE)
                for topic, typename in TOPICS.items()
            }
            for log_ns, topic, data in iter_mission(mission, ros1=False):
                writer.add_message(
                    channels[topic],
                    log_time=log_ns,
                    data=data,
                    publish_time=log_ns,
                    sequence=sequence[topic],
                )
                sequence[topic] += 1
                bag.write(conns[topic], log_ns, data)
                count += 1
        writer.finish()
    return count


def write_ros1(mission: Mission, path: Path) -> int:
    """Write the mission as a ROS 1 bag (uncompressed chunks, Noetic definitions)."""
    count = 0
    with Ros1Writer(path) as writer:
        conns = {
            topic: writer.add_connection(topic, typename, typestore=NOETIC)
            for topic, typename in TOPICS.items()
        }
        for log_ns, topic, data in iter_mission(mission, ros1=True):
            writer.write(conns[topic], log_ns, data)
            count += 1
    return count
