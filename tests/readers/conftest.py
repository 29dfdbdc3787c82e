"""Synthetic Zarco recordings written into tmp_path with the mcap and rosbags writers.

A recording is a list of :class:`Rec` (topic, type, log time, field values); the same list can be
written as MCAP, as a rosbag2 directory (sqlite3 or mcap storage) or as a ROS 1 bag, so tests
can compare what the readers make of identical content.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Nodetype
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from safety_audit.profile import Profile, load_profile

NS = 1_000_000_000
T0_NS = 1_700_000_000 * NS
HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
NOETIC = get_typestore(Stores.ROS1_NOETIC)
ZARCO = load_profile()


@dataclass(frozen=True)
class Rec:
    """One message to write: field values by dotted path, the rest left at defaults."""

    topic: str
    msgtype: str
    log_ns: int
    values: Mapping[str, object] = field(default_factory=dict)


def _default(store: Typestore, desc: tuple[object, object]) -> object:
    node, detail = desc
    if node == Nodetype.NAME:
        assert isinstance(detail, str)
        return build(store, detail, {})
    if node == Nodetype.BASE:
        assert isinstance(detail, tuple)
        typ = detail[0]
        if typ == "string":
            return ""
        if typ == "bool":
            return False
        return 0.0 if typ.startswith("float") else 0
    assert isinstance(detail, tuple)
    sub, length = detail
    if sub[0] == Nodetype.BASE and sub[1][0] not in ("string", "bool"):
        dtype = np.dtype(sub[1][0]) if sub[1][0] not in ("byte", "char") else np.uint8
        return np.zeros(length if node == Nodetype.ARRAY else 0, dtype=dtype)
    return [_default(store, sub) for _ in range(length if node == Nodetype.ARRAY else 0)]


def build(store: Typestore, msgtype: str, values: Mapping[str, object]) -> object:
    """A message of ``msgtype`` with ``values`` (``{"pose.position.x": 1.0}``) set."""
    _, fields = store.fielddefs[msgtype]
    kwargs: dict[str, object] = {}
    for name, desc in fields:
        if name in values:
            kwargs[name] = values[name]
        elif desc[0] == Nodetype.NAME:
            prefix = name + "."
            sub = {k[len(prefix) :]: v for k, v in values.items() if k.startswith(prefix)}
            kwargs[name] = build(store, str(desc[1]), sub)
        else:
            kwargs[name] = _default(store, desc)
    return store.types[msgtype](**kwargs)


def stamp(t_ns: int) -> dict[str, object]:
    """Header stamp values for a log time."""
    return {"header.stamp.sec": t_ns // NS, "header.stamp.nanosec": t_ns % NS}


def _zarco_values(name: str, k: int, t_ns: int) -> dict[str, object]:
    x = 0.1 * k
    if name in ("gps1", "gps2"):
        return {
            **stamp(t_ns),
            "latitude": 41.1 + 1e-6 * k,
            "longitude": -8.6 - 1e-6 * k,
            "altitude": 2.0,
            "status.status": 0,
        }
    if name == "imu":
        return {
            **stamp(t_ns),
            "linear_acceleration.x": math.sin(x),
            "linear_acceleration.y": 0.01 * k,
            "linear_acceleration.z": 9.81,
            "angular_velocity.z": -0.5,
        }
    if name == "compass":
        return {"data": (3.0 * k) % 360.0}
    if name == "odom":
        return {
            **stamp(t_ns),
            "pose.pose.position.x": x,
            "pose.pose.position.y": -x,
            "pose.pose.orientation.z": 0.0,
            "pose.pose.orientation.w": 1.0,
            "twist.twist.linear.x": 1.0,
            "twist.twist.angular.z": 0.01,
        }
    if name in ("thrust_cmd", "thrust_fb"):
        return {"data": np.array([0.5 + 0.001 * k, 0.4], dtype=np.float64)}
    if name == "battery":
        return {**stamp(t_ns), "voltage": 24.0 - 0.01 * k, "current": 3.5, "percentage": 0.9}
    if name == "goal":
        return {
            **stamp(t_ns),
            "pose.position.x": 10.0,
            "pose.position.y": 5.0,
            "pose.orientation.w": 1.0,
        }
    if name == "events":
        return {"data": f'{{"event": "note", "k": {k}}}'}
    if name == "supervisor_mode":
        return {"data": "NORMAL"}
    if name == "heartbeat":
        return {"stamp.sec": t_ns // NS, "stamp.nanosec": t_ns % NS, "frame_id": f"gcs-{k}"}
    raise AssertionError(name)


def zarco_recs(
    duration_s: float = 2.0,
    *,
    profile: Profile = ZARCO,
    skip: Iterable[str] = (),
    silent: Mapping[str, tuple[float, float]] | None = None,
) -> list[Rec]:
    """Messages on every Zarco topic at its period (events every 0.5 s), sorted by log time.

    Args:
        duration_s: Length of the recording. [s]
        profile: Where the topics and periods come from.
        skip: Signal names left out entirely.
        silent: Signal name to a (start, end) window, seconds after the start, with no messages.
    """
    silent = silent or {}
    recs: list[Rec] = []
    for name, spec in profile.signals.items():
        if name in skip:
            continue
        period_s = spec.period_s or 0.5
        quiet = silent.get(name)
        for k in range(round(duration_s / period_s) + 1):
            t_s = k * period_s
            if t_s > duration_s + 1e-9 or (quiet and quiet[0] <= t_s < quiet[1]):
                continue
            t_ns = T0_NS + round(t_s * NS)
            recs.append(Rec(spec.topic, spec.msgtype, t_ns, _zarco_values(name, k, t_ns)))
    recs.sort(key=lambda r: r.log_ns)
    return recs


def cdr(rec: Rec) -> bytes:
    """The message serialised as CDR with the Humble typestore."""
    return bytes(HUMBLE.serialize_cdr(build(HUMBLE, rec.msgtype, rec.values), rec.msgtype))


def write_mcap(
    path: Path,
    recs: Iterable[Rec],
    *,
    chunk_size: int = 1024 * 1024,
    compression: CompressionType = CompressionType.ZSTD,
    payload: Callable[[Rec], bytes] = cdr,
    **options: bool,
) -> Path:
    """Write a ROS 2 profile MCAP file (ros2msg schemas, cdr messages).

    ``options`` go to ``mcap.writer.Writer`` (``use_statistics=False``...).
    """
    with path.open("wb") as stream:
        writer = McapWriter(stream, chunk_size=chunk_size, compression=compression, **options)
        writer.start(profile="ros2", library="safety-audit tests")
        channels: dict[tuple[str, str], int] = {}
        schemas: dict[str, int] = {}
        for rec in recs:
            key = (rec.topic, rec.msgtype)
            if key not in channels:
                if rec.msgtype not in schemas:
                    text, _ = HUMBLE.generate_msgdef(rec.msgtype, ros_version=2)
                    schemas[rec.msgtype] = writer.register_schema(
                        rec.msgtype, "ros2msg", text.encode()
                    )
                channels[key] = writer.register_channel(rec.topic, "cdr", schemas[rec.msgtype])
            writer.add_message(channels[key], rec.log_ns, payload(rec), rec.log_ns)
        writer.finish()
    return path


def write_ros2(
    path: Path,
    recs: Iterable[Rec],
    storage: StoragePlugin = StoragePlugin.SQLITE3,
    compression: CompressionMode | None = None,
) -> Path:
    """Write a rosbag2 directory (version 9), optionally zstd-compressed per file or message."""
    writer = Ros2Writer(path, version=9, storage_plugin=storage)
    if compression is not None:
        writer.set_compression(compression, CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for rec in recs:
            if rec.topic not in conns:
                conns[rec.topic] = writer.add_connection(rec.topic, rec.msgtype, typestore=HUMBLE)
            writer.write(conns[rec.topic], rec.log_ns, cdr(rec))
    return path


def write_ros1(
    path: Path,
    recs: Iterable[Rec],
    *,
    chunk_bytes: int | None = None,
    compression: Ros1Writer.CompressionFormat | None = None,
) -> Path:
    """Write a ROS 1 bag with Noetic definitions (headers carry ``seq``).

    ``chunk_bytes`` starts a new chunk once one holds that many bytes (rosbags: 1 MiB);
    ``compression`` compresses the chunks (bz2 or lz4).
    """
    writer = Ros1Writer(path)
    if chunk_bytes is not None:
        writer.chunk_threshold = chunk_bytes
    if compression is not None:
        writer.set_compression(compression)
    with writer:
        conns = {}
        for rec in recs:
            if rec.topic not in conns:
                conns[rec.topic] = writer.add_connection(rec.topic, rec.msgtype, typestore=NOETIC)
            msg = build(NOETIC, rec.msgtype, rec.values)
            writer.write(
                conns[rec.topic], rec.log_ns, bytes(NOETIC.serialize_ros1(msg, rec.msgtype))
            )
    return path


@dataclass(frozen=True)
class Recorder:
    """The writers above, bound to one test's tmp_path."""

    root: Path
    t0_ns = T0_NS
    message = Rec
    zarco = staticmethod(zarco_recs)
    cdr = staticmethod(cdr)

    def mcap(self, recs: Iterable[Rec], name: str = "rec.mcap", **kwargs: object) -> Path:
        return write_mcap(self.root / name, recs, **kwargs)  # type: ignore[arg-type]

    def ros2(
        self,
        recs: Iterable[Rec],
        name: str = "bag",
        storage: StoragePlugin = StoragePlugin.SQLITE3,
        compression: CompressionMode | None = None,
    ) -> Path:
        return write_ros2(self.root / name, recs, storage, compression)

    def ros1(
        self,
        recs: Iterable[Rec],
        name: str = "rec.bag",
        chunk_bytes: int | None = None,
        compression: Ros1Writer.CompressionFormat | None = None,
    ) -> Path:
        return write_ros1(self.root / name, recs, chunk_bytes=chunk_bytes, compression=compression)


@pytest.fixture
def rec(tmp_path: Path) -> Recorder:
    """Writers of synthetic recordings into this test's tmp_path."""
    return Recorder(tmp_path)


REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"


@pytest.fixture
def realdata() -> Path:
    """The shared third-party recordings, read in place; the test is skipped without them."""
    if not (REALDATA / "SOURCES.md").is_file():
        pytest.skip(f"real recordings not available at {REALDATA}")
    return REALDATA
