"""Recordings with known clock defects, made from a shipped sample by rewriting its bytes.

The header stamp of a message whose first field is ``std_msgs/Header`` sits at a fixed place:
after the 4-byte CDR encapsulation header (``sec`` int32, ``nanosec`` uint32), or after the ROS 1
``seq`` (``sec``, ``nsec`` uint32). :func:`inject` shifts those stamps, and the log times, the way
each :class:`Defect` says, and :func:`write` writes the result as MCAP, rosbag2 (sqlite3) or ROS 1
bag with the mcap and rosbags writers, in the order given (file order is kept: log times that
step back stay where they are in the file).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

NS = 1_000_000_000
SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
NOETIC = get_typestore(Stores.ROS1_NOETIC)


@dataclass(frozen=True, slots=True)
class Msg:
    topic: str
    msgtype: str
    log_ns: int
    data: bytes


@dataclass(frozen=True, slots=True)
class Defect:
    """What to do to one topic's clocks.

    Attributes:
        topic: The topic.
        offset_s: Added to every header stamp (negative: the stamps lag log time). [s]
        drift_s_per_h: Added to the header stamps, growing linearly from the first message. [s/h]
        jump_s: Added to the header stamps from message ``jump_at`` (a fraction of the topic's
            messages) on. [s]
        jump_at: See ``jump_s``.
        zero: This many messages (spread evenly) get a zero header stamp; with ``epoch`` they
            get a stamp ``epoch`` seconds after 1970 instead.
        epoch: See ``zero``. [s]
        back: This many messages (spread evenly) get a log time ``back_ms`` earlier than the
            message before them in the file (the largest is ``back_ms``, the others smaller).
        back_ms: See ``back``. [ms]
    """

    topic: str
    offset_s: float = 0.0
    drift_s_per_h: float = 0.0
    jump_s: float = 0.0
    jump_at: float = 0.75
    zero: int = 0
    epoch: float = 0.0
    back: int = 0
    back_ms: float = 0.0


def read_mcap(path: Path) -> list[Msg]:
    with path.open("rb") as stream:
        reader = make_reader(stream)
        return [
            Msg(channel.topic, schema.name if schema else "", message.log_time, message.data)
            for schema, channel, message in reader.iter_messages(log_time_order=True)
        ]


def read_ros1(path: Path) -> list[Msg]:
    with Ros1Reader(path) as reader:
        return [
            Msg(conn.topic, conn.msgtype, t, bytes(data)) for conn, t, data in reader.messages()
        ]


def _has_header(msgtype: str) -> bool:
    """Whether the stamp is at byte 4 (a Header first, or a bare Header)."""
    if msgtype == "std_msgs/msg/Header":
        return True
    fields = HUMBLE.fielddefs[msgtype][1]
    return bool(fields) and fields[0][0] == "header"


def inject(messages: Sequence[Msg], defects: Sequence[Defect], *, ros1: bool) -> list[Msg]:
    """The messages with the defects applied (file order kept)."""
    out = list(messages)
    at = 4  # after the CDR encapsulation header, or after the ROS 1 seq
    fmt = "<II" if ros1 else "<iI"
    for defect in defects:
        rows = [i for i, m in enumerate(out) if m.topic == defect.topic]
        if not rows:
            raise ValueError(f"no topic {defect.topic}")
        first_ns = out[rows[0]].log_ns
        zero_rows = set(np.linspace(0, len(rows) - 1, defect.zero + 2)[1:-1].round().astype(int))
        for k, i in enumerate(rows):
            m = out[i]
            if not _has_header(m.msgtype):
                raise ValueError(f"{m.msgtype} has no header")
            sec, nsec = struct.unpack_from(fmt, m.data, at)
            stamp = sec * NS + nsec
            shift = defect.offset_s + defect.drift_s_per_h * (m.log_ns - first_ns) / NS / 3600
            if k >= round(len(rows) * defect.jump_at):
                shift += defect.jump_s
            stamp += round(shift * NS)
            if k in zero_rows:
                stamp = round(defect.epoch * NS) + k * 1000 if defect.epoch else 0
            data = bytearray(m.data)
            struct.pack_into(fmt, data, at, *divmod(stamp, NS))
            out[i] = Msg(m.topic, m.msgtype, m.log_ns, bytes(data))
        if defect.back:
            picks = np.linspace(0, len(rows) - 1, defect.back + 2)[1:-1].round().astype(int)
            sizes = np.linspace(defect.back_ms / 4, defect.back_ms, defect.back)
            for pick, size_ms in zip(picks.tolist(), sizes.tolist(), strict=True):
                i, before = rows[pick], rows[pick - 1]
                m = out[i]
                log_ns = out[before].log_ns - round(size_ms * 1e6)
                out[i] = Msg(m.topic, m.msgtype, log_ns, m.data)
    return out


def _types(messages: Sequence[Msg]) -> dict[str, str]:
    topics: dict[str, str] = {}
    for m in messages:
        topics.setdefault(m.topic, m.msgtype)
    return topics


def write(path: Path, messages: Sequence[Msg], fmt: str) -> Path:
    """Write ``messages`` in their order as ``mcap``, ``ros2`` or ``ros1``; return the path."""
    topics = _types(messages)
    if fmt == "mcap":
        with path.open("wb") as stream:
            writer = McapWriter(stream, compression=CompressionType.ZSTD, chunk_size=64 * 1024)
            writer.start(profile="ros2", library="tests")
            channels: dict[str, int] = {}
            for topic, typename in topics.items():
                text, _ = HUMBLE.generate_msgdef(typename, ros_version=2)
                schema = writer.register_schema(typename, "ros2msg", text.encode())
                channels[topic] = writer.register_channel(topic, "cdr", schema)
            for m in messages:
                writer.add_message(channels[m.topic], m.log_ns, m.data, m.log_ns)
            writer.finish()
    elif fmt == "ros2":
        with Ros2Writer(path, version=9) as bag:
            conns = {t: bag.add_connection(t, n, typestore=HUMBLE) for t, n in topics.items()}
            for m in messages:
                bag.write(conns[m.topic], m.log_ns, m.data)
    else:
        with Ros1Writer(path) as bag:
            conns = {t: bag.add_connection(t, n, typestore=NOETIC) for t, n in topics.items()}
            for m in messages:
                bag.write(conns[m.topic], m.log_ns, m.data)
    return path


def base(fmt: str) -> list[Msg]:
    """A shipped sample's messages: CDR for MCAP and rosbag2, ROS 1 for ROS 1 bags."""
    if fmt == "ros1":
        return read_ros1(SAMPLES / "zarco_gps_jumps_ros1.bag")
    return read_mcap(SAMPLES / "zarco_nominal.mcap")


def make(tmp: Path, fmt: str, defects: Sequence[Defect], name: str = "clock") -> Path:
    """A sample recording in ``fmt`` with ``defects``."""
    suffix = {"mcap": ".mcap", "ros2": "", "ros1": ".bag"}[fmt]
    messages = inject(base(fmt), defects, ros1=fmt == "ros1")
    return write(tmp / f"{name}_{fmt}{suffix}", messages, fmt)


def iter_topics(messages: Sequence[Msg]) -> Iterator[str]:
    yield from _types(messages)
