"""Turn a simulated mission into ROS messages and write them as MCAP, ROS 2 bag or ROS 1 bag.

Messages are built once per ROS version from the rosbags typestores (ROS 2 Humble, ROS 1
Noetic): CDR for MCAP and ROS 2 bags, ROS 1 serialisation for ROS 1 bags, with the ROS 1 type
names, definitions and MD5 sums the Noetic typestore gives. The only field that differs is the
ROS 1 ``Header.seq``, which ROS 2 dropped; it counts the messages of each topic from 0, as
``rosbag record`` saw it. MCAP files use the ``ros2`` profile, ``ros2msg`` schemas and zstd
chunks; ROS 2 bags are rosbag2 version 9 with sqlite3 storage, optionally zstd-compressed per
file; ROS 1 bags are version 2.0, optionally with LZ4 chunks. Nothing depends on the wall
clock, so a seed always gives the same bytes.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

from safety_audit.sim import _pack
from safety_audit.sim._engine import DT_S, ODOM_LATENCY_STEPS, Trajectory
from safety_audit.sim._sensors import Measurements

__all__ = [
    "LOG_START_NS",
    "MODE_TOPIC",
    "STEP_NS",
    "TOPICS",
    "Message",
    "build_messages",
    "topics_of",
    "write_mcap",
    "write_ros1",
    "write_ros2",
]

LOG_START_NS: Final = 1_780_308_000 * 1_000_000_000
"""Log time of the first message: a fixed instant, never the wall clock. [ns]"""
STEP_NS: Final = round(DT_S * 1e9)
MCAP_LIBRARY: Final = "safety_audit.sim"

TOPICS: Final[dict[str, str]] = {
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
"""Every topic of a recording with its type; also the tie-break order at equal log times."""

MODE_TOPIC: Final = "/zarco/supervisor/mode"
"""The onboard supervisor's mode (std_msgs/msg/String), in scenarios that record it."""

_ALL_TOPICS: Final = {**TOPICS, MODE_TOPIC: "std_msgs/msg/String"}
_ORDER: Final = {topic: i for i, topic in enumerate(_ALL_TOPICS)}

STORES: Final = {2: get_typestore(Stores.ROS2_HUMBLE), 1: get_typestore(Stores.ROS1_NOETIC)}
TYPESTORE: Final = STORES[2]


def topics_of(with_mode: bool) -> dict[str, str]:
    """The topics and types of a recording, in channel order."""
    return dict(_ALL_TOPICS) if with_mode else dict(TOPICS)


@dataclass(frozen=True, slots=True)
class Message:
    """One serialised message to write.

    Attributes:
        log_time_ns: Log time. [ns]
        topic: Topic name.
        data: CDR payload (ROS 2) or ROS 1 serialisation.
    """

    log_time_ns: int
    topic: str
    data: bytes


def _t(step: int) -> int:
    return LOG_START_NS + step * STEP_NS


class _Builder:
    """Message constructors over one typestore, with the zero arrays shared."""

    def __init__(self, ros_version: int) -> None:
        self.ros_version = ros_version
        self.store = STORES[ros_version]
        types = self.store.types
        self.time = types["builtin_interfaces/msg/Time"]
        self.header = types["std_msgs/msg/Header"]
        self.quat = types["geometry_msgs/msg/Quaternion"]
        self.vec3 = types["geometry_msgs/msg/Vector3"]
        self.point = types["geometry_msgs/msg/Point"]
        self.pose = types["geometry_msgs/msg/Pose"]
        self.twist = types["geometry_msgs/msg/Twist"]
        self.pose_cov = types["geometry_msgs/msg/PoseWithCovariance"]
        self.twist_cov = types["geometry_msgs/msg/TwistWithCovariance"]
        self.odometry = types["nav_msgs/msg/Odometry"]
        self.imu = types["sensor_msgs/msg/Imu"]
        self.navsat = types["sensor_msgs/msg/NavSatFix"]
        self.navsat_status = types["sensor_msgs/msg/NavSatStatus"]
        self.battery = types["sensor_msgs/msg/BatteryState"]
        self.float64 = types["std_msgs/msg/Float64"]
        self.string = types["std_msgs/msg/String"]
        self.f64_array = types["std_msgs/msg/Float64MultiArray"]
        self.layout = types["std_msgs/msg/MultiArrayLayout"]
        self.pose_stamped = types["geometry_msgs/msg/PoseStamped"]
        self.zeros9 = np.zeros(9, dtype=np.float64)
        self.zeros36 = np.zeros(36, dtype=np.float64)
        self.empty32 = np.zeros(0, dtype=np.float32)

    def stamp(self, stamp_ns: int, frame_id: str, seq: int) -> Any:
        """Return a Header; ``seq`` goes into the ROS 1 one only."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        time = self.time(sec=sec, nanosec=nanosec)
        if self.ros_version == 1:
            return self.header(seq=seq, stamp=time, frame_id=frame_id)
        return self.header(stamp=time, frame_id=frame_id)

    def serialize(self, msg: Any, topic: str) -> bytes:
        """Serialise for this ROS version."""
        if self.ros_version == 1:
            return bytes(self.store.serialize_ros1(msg, _ALL_TOPICS[topic]))
        return bytes(self.store.serialize_cdr(msg, _ALL_TOPICS[topic]))


def _stamps(steps: npt.NDArray[np.int64], latency_ns: int) -> dict[str, npt.NDArray[np.int64]]:
    stamp_ns = LOG_START_NS + steps * STEP_NS - latency_ns
    return {"sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000}


def _iter_messages(
    traj: Trajectory,
    meas: Measurements,
    modes: Sequence[tuple[int, str]],
    ros_version: int,
    fast: bool,
) -> Iterator[tuple[int, int, int, str, bytes]]:
    b = _Builder(ros_version)
    seq = 0
    per_topic: dict[str, int] = {}

    def out(step: int, topic: str, msg: Any) -> tuple[int, int, int, str, bytes]:
        nonlocal seq
        seq += 1
        return (_t(step), _ORDER[topic], seq, topic, b.serialize(msg, topic))

    def packed(
        topic: str, steps: npt.NDArray[np.int64], data: list[bytes]
    ) -> Iterator[tuple[int, int, int, str, bytes]]:
        nonlocal seq
        order = _ORDER[topic]
        for step, payload in zip(steps.tolist(), data, strict=True):
            seq += 1
            yield (_t(step), order, seq, topic, payload)

    def header(topic: str, stamp_ns: int, frame_id: str) -> Any:
        n = per_topic.get(topic, 0)
        per_topic[topic] = n + 1
        return b.stamp(stamp_ns, frame_id, n)

    for step, text in traj.events:
        yield out(step, "/zarco/mission/events", b.string(data=text))

    for step, waypoint in traj.goals:
        goal = waypoint.goal
        goal_pose = b.pose(
            position=b.point(x=goal.x_m, y=goal.y_m, z=0.0),
            orientation=b.quat(
                x=0.0, y=0.0, z=math.sin(goal.theta_rad / 2.0), w=math.cos(goal.theta_rad / 2.0)
            ),
        )
        topic = "/zarco/mission/goal"
        msg = b.pose_stamped(header=header(topic, _t(step), "map"), pose=goal_pose)
        yield out(step, topic, msg)

    layout = b.layout(dim=[], data_offset=0)
    pair = _pack.float64_pair(ros_version)
    for topic, steps, rows in (
        ("/zarco/thrusters/cmd", traj.cmd_steps, traj.cmd),
        ("/zarco/thrusters/feedback", meas.feedback_steps, meas.feedback),
    ):
        if fast:
            yield from packed(topic, steps, pair.pack({"a": rows[:, 0], "b": rows[:, 1]}))
            continue
        for step, row in zip(steps.tolist(), rows, strict=True):
            yield out(step, topic, b.f64_array(layout=layout, data=np.array(row, dtype=np.float64)))

    odom_latency_ns = ODOM_LATENCY_STEPS * STEP_NS
    topic = "/zarco/odom"
    if fast:
        o = traj.odom
        columns: dict[str, npt.ArrayLike] = {
            **_stamps(traj.odom_steps, odom_latency_ns),
            "seq": np.arange(len(o)),
            "px": o[:, 0],
            "py": o[:, 1],
            "pz": 0.0,
            "qx": 0.0,
            "qy": 0.0,
            "qz": o[:, 2],
            "qw": o[:, 3],
            "vx": o[:, 4],
            "vy": o[:, 5],
            "vz": 0.0,
            "wx": 0.0,
            "wy": 0.0,
            "wz": o[:, 6],
        }
        odom = _pack.odometry(ros_version, "map", "base_link")
        yield from packed(topic, traj.odom_steps, odom.pack(columns))
    else:
        odom_rows = zip(traj.odom_steps.tolist(), traj.odom.tolist(), strict=True)
        for step, (x, y, qz, qw, u, v, r) in odom_rows:
            msg = b.odometry(
                header=header(topic, _t(step) - odom_latency_ns, "map"),
                child_frame_id="base_link",
                pose=b.pose_cov(
                    pose=b.pose(
                        position=b.point(x=x, y=y, z=0.0),
                        orientation=b.quat(x=0.0, y=0.0, z=qz, w=qw),
                    ),
                    covariance=b.zeros36,
                ),
                twist=b.twist_cov(
                    twist=b.twist(
                        linear=b.vec3(x=u, y=v, z=0.0), angular=b.vec3(x=0.0, y=0.0, z=r)
                    ),
                    covariance=b.zeros36,
                ),
            )
            yield out(step, topic, msg)

    imu_latency_ns = round(meas.imu_latency_ms * 1e6)
    topic = "/zarco/imu/data"
    if fast:
        m = meas.imu
        columns = {
            **_stamps(meas.imu_steps, imu_latency_ns),
            "seq": np.arange(len(m)),
            "qx": 0.0,
            "qy": 0.0,
            "qz": m[:, 0],
            "qw": m[:, 1],
            "wx": m[:, 2],
            "wy": m[:, 3],
            "wz": m[:, 4],
            "ax": m[:, 5],
            "ay": m[:, 6],
            "az": m[:, 7],
        }
        imu = _pack.imu(ros_version, "imu_link")
        yield from packed(topic, meas.imu_steps, imu.pack(columns))
    else:
        for step, (qz, qw, wx, wy, wz, ax, ay, az) in zip(
            meas.imu_steps.tolist(), meas.imu.tolist(), strict=True
        ):
            msg = b.imu(
                header=header(topic, _t(step) - imu_latency_ns, "imu_link"),
                orientation=b.quat(x=0.0, y=0.0, z=qz, w=qw),
                orientation_covariance=b.zeros9,
                angular_velocity=b.vec3(x=wx, y=wy, z=wz),
                angular_velocity_covariance=b.zeros9,
                linear_acceleration=b.vec3(x=ax, y=ay, z=az),
                linear_acceleration_covariance=b.zeros9,
            )
            yield out(step, topic, msg)

    for index, fixes in enumerate(meas.gnss, start=1):
        topic = f"/zarco/gps{index}/fix"
        latency_ns = round(fixes.latency_ms * 1e6)
        if fast:
            columns = {
                **_stamps(fixes.steps, latency_ns),
                "seq": np.arange(len(fixes.steps)),
                "status": fixes.status,
                "latitude": fixes.lat_deg,
                "longitude": fixes.lon_deg,
                "altitude": fixes.alt_m,
            }
            fix_layout = _pack.navsat_fix(ros_version, f"gps{index}_link")
            yield from packed(topic, fixes.steps, fix_layout.pack(columns))
            continue
        for step, lat, lon, alt, status in zip(
            fixes.steps.tolist(),
            fixes.lat_deg.tolist(),
            fixes.lon_deg.tolist(),
            fixes.alt_m.tolist(),
            fixes.status.tolist(),
            strict=True,
        ):
            msg = b.navsat(
                header=header(topic, _t(step) - latency_ns, f"gps{index}_link"),
                status=b.navsat_status(status=status, service=1),
                latitude=lat,
                longitude=lon,
                altitude=alt,
                position_covariance=b.zeros9,
                position_covariance_type=0,
            )
            yield out(step, topic, msg)

    topic = "/zarco/compass/heading"
    if fast:
        heading = _pack.float64(ros_version).pack({"data": meas.heading_deg})
        yield from packed(topic, meas.compass_steps, heading)
    else:
        for step, value in zip(meas.compass_steps.tolist(), meas.heading_deg.tolist(), strict=True):
            yield out(step, topic, b.float64(data=value))

    capacity_ah = meas.capacity_ah
    battery_latency_ns = round(meas.battery_latency_ms * 1e6)
    topic = "/zarco/battery"
    for step, (voltage, current, fraction) in zip(
        meas.battery_steps.tolist(), meas.battery.tolist(), strict=True
    ):
        msg = b.battery(
            header=header(topic, _t(step) - battery_latency_ns, "battery"),
            voltage=voltage,
            temperature=19.5,
            current=current,
            charge=fraction * capacity_ah,
            capacity=capacity_ah,
            design_capacity=capacity_ah,
            percentage=fraction,
            power_supply_status=2,
            power_supply_health=1,
            power_supply_technology=0,
            present=True,
            cell_voltage=b.empty32,
            cell_temperature=b.empty32,
            location="hull",
            serial_number="",
        )
        yield out(step, topic, msg)

    heartbeat_latency_ns = round(meas.heartbeat_latency_ms * 1e6)
    topic = "/zarco/gcs/heartbeat"
    for step in meas.heartbeat_steps.tolist():
        yield out(step, topic, header(topic, _t(step) - heartbeat_latency_ns, "gcs"))

    for step, mode in modes:
        yield out(step, MODE_TOPIC, b.string(data=mode))


def build_messages(
    traj: Trajectory,
    meas: Measurements,
    modes: Sequence[tuple[int, str]] = (),
    ros_version: int = 2,
    *,
    fast: bool = True,
) -> list[Message]:
    """Serialise a simulated mission, in log-time order (ties in topic order).

    Args:
        traj: The closed-loop trajectory (odometry, commands, events, goals).
        meas: The other sensors.
        modes: (step, mode) of the onboard supervisor, when recorded.
        ros_version: 2 for CDR (MCAP, ROS 2 bags), 1 for ROS 1 bags.
        fast: Pack the high-rate topics with :mod:`~safety_audit.sim._pack`; False builds
            every message through the typestore (the reference the packed bytes must equal).

    Returns:
        The messages, sorted.
    """
    rows = sorted(_iter_messages(traj, meas, modes, ros_version, fast))
    return [Message(log_time_ns=t, topic=topic, data=data) for t, _, _, topic, data in rows]


def write_mcap(
    path: Path, messages: Sequence[Message], metadata: dict[str, str], topics: dict[str, str]
) -> None:
    """Write CDR messages as an MCAP file with the ros2 profile and zstd chunks.

    Args:
        path: Output file (overwritten).
        messages: Messages in log-time order.
        metadata: Written as one ``safety_audit.sim`` metadata record.
        topics: Topic name to type, in channel order.
    """
    with path.open("wb") as stream:
        writer = McapWriter(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=MCAP_LIBRARY)
        channels: dict[str, int] = {}
        for topic, typename in topics.items():
            msgdef, _ = TYPESTORE.generate_msgdef(typename, ros_version=2)
            schema_id = writer.register_schema(
                name=typename, encoding="ros2msg", data=msgdef.encode()
            )
            channels[topic] = writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schema_id
            )
        counts = dict.fromkeys(topics, 0)
        for msg in messages:
            writer.add_message(
                channels[msg.topic],
                log_time=msg.log_time_ns,
                data=msg.data,
                publish_time=msg.log_time_ns,
                sequence=counts[msg.topic],
            )
            counts[msg.topic] += 1
        writer.add_metadata("safety_audit.sim", metadata)
        writer.finish()  # type: ignore[no-untyped-call]


def write_ros2(
    path: Path, messages: Sequence[Message], topics: dict[str, str], *, compress: bool = False
) -> None:
    """Write CDR messages as a rosbag2 bag directory (version 9, sqlite3 storage).

    Args:
        path: Output directory; must not exist yet.
        messages: Messages in log-time order.
        topics: Topic name to type, in connection order.
        compress: Compress the storage file with zstd (``ros2 bag record
            --compression-mode file --compression-format zstd``).
    """
    bag = Ros2Writer(path, version=9)
    if compress:
        bag.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    with bag as writer:
        connections = {
            topic: writer.add_connection(topic, typename, typestore=TYPESTORE)
            for topic, typename in topics.items()
        }
        for msg in messages:
            writer.write(connections[msg.topic], msg.log_time_ns, msg.data)


def write_ros1(
    path: Path, messages: Sequence[Message], topics: dict[str, str], *, compress: bool = False
) -> None:
    """Write ROS 1 messages as a ROS 1 bag (version 2.0).

    Args:
        path: Output file; must not exist.
        messages: ROS 1 serialised messages in log-time order.
        topics: Topic name to type (ROS 2 spelling; written with the ROS 1 names), in
            connection order.
        compress: Compress the chunks with LZ4 (``rosbag record --lz4``).
    """
    bag = Ros1Writer(path)
    if compress:
        bag.set_compression(Ros1Writer.CompressionFormat.LZ4)
    with bag as writer:
        connections = {
            topic: writer.add_connection(topic, typename, typestore=STORES[1])
            for topic, typename in topics.items()
        }
        for msg in messages:
            writer.write(connections[msg.topic], msg.log_time_ns, msg.data)
