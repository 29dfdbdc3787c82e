"""Decompression bombs and forged lengths: every one bounded by the memory budget, none fatal.

The generators below build, from scratch and in well under 2 MB each, every codec (zstd, lz4,
bz2) in every container (an MCAP chunk, read through its summary or in order; a ROS 1 chunk,
read through its index or record by record; a rosbag2 message compressed on its own) in every
shape:

- ``honest``: the chunk truthfully declares more than a gigabyte (lz4: 400 MB, its best ratio);
- ``nosize``: the same expansion from frames or streams that do not state their size (zstd
  frames without a content size, concatenated bz2 streams, concatenated lz4 frames);
- ``lying``: the chunk declares 1000 bytes, its data expands to gigabytes;
- ``zeros``: a chunk of zeros exactly as large as one decompressed unit may be, read as a run
  of empty opcode-0 (MCAP) or header-less (ROS 1) records;
- ``cut``: the compressed stream cut in half;
- ``block`` (lz4 only): an lz4 *block*, not a frame.

Each must end with the readable part of the recording read and an integrity record naming the
chunk, quickly, without materialising more than the decompression limit. Run as a script
(``python tests/hostile/test_hostile_bombs.py DIR``), it writes every bomb into ``DIR``.
"""

from __future__ import annotations

import bz2
import functools
import itertools
import os
import resource
import sqlite3
import struct
import subprocess
import sys
import time
import tracemalloc
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import lz4.block  # type: ignore[import-untyped]
import lz4.frame  # type: ignore[import-untyped]
import numpy as np
import pytest
import zstandard
from rosbags.rosbag2 import CompressionFormat, CompressionMode
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from safety_audit.batch import run_batch
from safety_audit.errors import LogReadError, SafetyAuditWarning
from safety_audit.profile import load_profile
from safety_audit.readers import IntegrityKind, extract_signals, open_log
from safety_audit.readers._decode import decompression_limit, memory_budget
from safety_audit.readers._ros1_recover import Ros1Reader

NS = 1_000_000_000
T0 = 1_700_000_000 * NS
TOPIC = "/zarco/imu/data"
IMU = "sensor_msgs/msg/Imu"
HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
NOETIC = get_typestore(Stores.ROS1_NOETIC)
GOOD = 50  # readable messages before the bomb, 10 ms apart
GiB = 1 << 30
MiB = 1 << 20
CODECS = ("zstd", "lz4", "bz2")
SHAPES = ("honest", "nosize", "lying", "zeros", "cut", "block")
CONTAINERS = ("mcap", "mcap-seq", "ros1", "ros1-noindex", "ros2-msg", "ros2-msg-nometa")
BUDGET = 32 * MiB  # in-process tests: one unit may take 4 MiB


# --- payloads -------------------------------------------------------------------------------------

_ZERO_PIECE = bytes(16 * MiB)


def _imu(t_ns: int, *, ros1: bool) -> bytes:
    """One serialised IMU message at ``t_ns``."""
    store = NOETIC if ros1 else HUMBLE
    name = "sensor_msgs/msg/Imu"
    t = store.types
    header_type = t["std_msgs/msg/Header"]
    stamp = t["builtin_interfaces/msg/Time"](sec=t_ns // NS, nanosec=t_ns % NS)
    header = header_type(seq=0, stamp=stamp, frame_id="imu") if ros1 else header_type(stamp, "imu")
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t[name](
        header=header,
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.zeros(9),
        angular_velocity=vec(x=0.0, y=0.0, z=-0.5),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(x=0.1, y=0.0, z=9.81),
        linear_acceleration_covariance=np.zeros(9),
    )
    if ros1:
        return bytes(store.serialize_ros1(msg, name))
    return bytes(store.serialize_cdr(msg, name))


@functools.cache
def _zstd_frame(total: int, *, size: bool) -> bytes:
    """Zeros, zstd-compressed: one frame with its content size, or 64 MiB frames without."""
    if size:
        comp = zstandard.ZstdCompressor(level=1).compressobj(size=total)
        parts = [comp.compress(_ZERO_PIECE) for _ in range(total // len(_ZERO_PIECE))]
        return b"".join(parts) + comp.compress(bytes(total % len(_ZERO_PIECE))) + comp.flush()
    frame = zstandard.ZstdCompressor(level=1, write_content_size=False).compress(bytes(64 * MiB))
    return frame * (total // (64 * MiB))


@functools.cache
def _lz4_frame(total: int, *, size: bool) -> bytes:
    """Zeros as one lz4 frame (stating its size, or not) of 4 MiB blocks."""
    comp = lz4.frame.LZ4FrameCompressor(block_size=lz4.frame.BLOCKSIZE_MAX4MB)
    head = comp.begin(source_size=total if size else 0)
    parts = [comp.compress(_ZERO_PIECE) for _ in range(total // len(_ZERO_PIECE))]
    rest = comp.compress(bytes(total % len(_ZERO_PIECE))) if total % len(_ZERO_PIECE) else b""
    return head + b"".join(parts) + rest + comp.flush()


@functools.cache
def _bz2_streams(total: int) -> bytes:
    """Zeros as concatenated bz2 streams of 32 MiB each (one stream when smaller)."""
    piece = min(total, 32 * MiB)
    stream = bz2.compress(bytes(piece), 1)
    tail = bz2.compress(bytes(total % piece), 1) if total % piece else b""
    return stream * (total // piece) + tail


def compressed_zeros(codec: str, total: int, *, size: bool = True) -> bytes:
    """``total`` zero bytes compressed with ``codec`` (frames stating their size or not)."""
    if codec == "zstd":
        return _zstd_frame(total, size=size)
    if codec == "lz4":
        return _lz4_frame(total, size=size)
    return _bz2_streams(total)


def _huge(codec: str) -> int:
    return 400 * 1000 * 1000 if codec == "lz4" else 3 * GiB // 2


def compress(codec: str, data: bytes) -> bytes:
    """``data`` compressed as a chunk of ``codec`` holds it."""
    if codec == "zstd":
        return zstandard.ZstdCompressor().compress(data)
    if codec == "lz4":
        return bytes(lz4.frame.compress(data))
    return bz2.compress(data)


def bomb_payload(codec: str, shape: str, records: bytes, limit: int) -> tuple[bytes, int]:
    """(compressed data, declared size) of a bomb chunk; ``records`` is what a good one holds."""
    if shape == "honest":
        return compressed_zeros(codec, _huge(codec)), _huge(codec)
    if shape == "nosize":
        return compressed_zeros(codec, _huge(codec), size=False), _huge(codec)
    if shape == "lying":
        return compressed_zeros(codec, _huge(codec)), 1000
    if shape == "zeros":
        return compressed_zeros(codec, limit), limit
    if shape == "cut":
        data = compress(codec, records + os.urandom(256 * 1024))
        return data[: len(data) // 2], len(records) + 256 * 1024
    assert shape == "block"
    return bytes(lz4.block.compress(records, store_size=False)), len(records)


# --- MCAP -----------------------------------------------------------------------------------------

MCAP_MAGIC = b"\x89MCAP0\r\n"


def _s(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw


def _rec(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _mcap_schema() -> bytes:
    text, _ = HUMBLE.generate_msgdef(IMU, ros_version=2)
    raw = text.encode()
    return _rec(
        0x03, struct.pack("<H", 1) + _s(IMU) + _s("ros2msg") + struct.pack("<I", len(raw)) + raw
    )


def _mcap_channel() -> bytes:
    return _rec(0x04, struct.pack("<HH", 1, 1) + _s(TOPIC) + _s("cdr") + struct.pack("<I", 0))


def _mcap_messages(start: int, n: int) -> tuple[bytes, list[tuple[int, int]]]:
    """Message records (n of them) and their (log time, offset) index entries."""
    out = bytearray()
    entries = []
    for k in range(n):
        t = start + k * 10_000_000
        entries.append((t, len(out)))
        out += _rec(0x05, struct.pack("<HIQQ", 1, k, t, t) + _imu(t, ros1=False))
    return bytes(out), entries


def _mcap_chunk(start: int, end: int, size: int, compression: str, data: bytes) -> bytes:
    body = struct.pack("<QQQI", start, end, size, 0) + _s(compression)
    return _rec(0x06, body + struct.pack("<Q", len(data)) + data)


def _mcap_index(entries: list[tuple[int, int]]) -> bytes:
    pairs = b"".join(struct.pack("<QQ", t, o) for t, o in entries)
    return _rec(0x07, struct.pack("<HI", 1, len(pairs)) + pairs)


def mcap_file(
    chunks: list[tuple[str, bytes, int, list[tuple[int, int]]]],
    *,
    summary: bool = True,
    extra: bytes = b"",
    index_patch: Callable[[dict[str, int]], None] | None = None,
) -> bytes:
    """An MCAP file of IMU messages in ``chunks``: (compression, data, declared size, entries).

    ``extra`` records go after the chunks; ``index_patch`` may change a chunk index's fields.
    """
    out = bytearray(MCAP_MAGIC)
    out += _rec(0x01, _s("") + _s("bombs"))
    out += _mcap_schema() + _mcap_channel()
    indexes = []
    count = 0
    for compression, data, size, entries in chunks:
        start = entries[0][0] if entries else 0
        end = entries[-1][0] if entries else 0
        at = len(out)
        out += _mcap_chunk(start, end, size, compression, data)
        length = len(out) - at
        index_at = len(out)
        out += _mcap_index(entries)
        fields = {
            "start": start,
            "end": end,
            "at": at,
            "length": length,
            "index_at": index_at,
            "index_length": len(out) - index_at,
            "compressed": len(data),
            "size": size,
        }
        if index_patch is not None:
            index_patch(fields)
        indexes.append((fields, compression))
        count += len(entries)
    out += extra
    out += _rec(0x0F, struct.pack("<I", 0))
    summary_at = len(out)
    if summary:
        out += _mcap_schema() + _mcap_channel()
        first = min((f["start"] for f, _ in indexes), default=0)
        last = max((f["end"] for f, _ in indexes), default=0)
        counts = struct.pack("<HQ", 1, count)
        stats = struct.pack("<QHIIIIQQ", count, 1, 1, 0, 0, len(indexes), first, last)
        out += _rec(0x0B, stats + struct.pack("<I", len(counts)) + counts)
        for f, compression in indexes:
            offsets = struct.pack("<HQ", 1, f["index_at"])
            body = struct.pack("<QQQQ", f["start"], f["end"], f["at"], f["length"])
            body += struct.pack("<I", len(offsets)) + offsets + struct.pack("<Q", f["index_length"])
            body += _s(compression) + struct.pack("<QQ", f["compressed"], f["size"])
            out += _rec(0x08, body)
    footer_start = summary_at if summary else 0
    out += _rec(0x02, struct.pack("<QQI", footer_start, 0, 0))
    out += MCAP_MAGIC
    return bytes(out)


def mcap_bomb(codec: str, shape: str, *, summary: bool, limit: int) -> bytes:
    """A good zstd chunk of ``GOOD`` IMU messages, then the bomb chunk."""
    good, entries = _mcap_messages(T0, GOOD)
    later, later_entries = _mcap_messages(T0 + GOOD * 10_000_000, GOOD)
    data, size = bomb_payload(codec, shape, later, limit)
    chunks = [("zstd", compress("zstd", good), len(good), entries)]
    chunks.append((codec, data, size, later_entries))
    return mcap_file(chunks, summary=summary)


# --- ROS 1 ----------------------------------------------------------------------------------------

ROS1_MAGIC = b"#ROSBAG V2.0\n"


def _field(name: str, value: bytes) -> bytes:
    raw = name.encode() + b"=" + value
    return struct.pack("<I", len(raw)) + raw


def _r1(fields: list[tuple[str, bytes]], data: bytes) -> bytes:
    header = b"".join(_field(n, v) for n, v in fields)
    return struct.pack("<I", len(header)) + header + struct.pack("<I", len(data)) + data


def _time(t_ns: int) -> bytes:
    return struct.pack("<II", t_ns // NS, t_ns % NS)


def _r1_connection() -> bytes:
    text, md5 = NOETIC.generate_msgdef(IMU, ros_version=1)
    data = b"".join(
        [
            _field("topic", TOPIC.encode()),
            _field("type", b"sensor_msgs/Imu"),
            _field("md5sum", md5.encode()),
            _field("message_definition", text.encode()),
        ]
    )
    fields = [("op", b"\x07"), ("conn", struct.pack("<I", 0)), ("topic", TOPIC.encode())]
    return _r1(fields, data)


def _r1_messages(start: int, n: int, offset: int) -> tuple[bytes, list[tuple[int, int]]]:
    out = bytearray()
    entries = []
    for k in range(n):
        t = start + k * 10_000_000
        entries.append((t, offset + len(out)))
        fields = [("op", b"\x02"), ("conn", struct.pack("<I", 0)), ("time", _time(t))]
        out += _r1(fields, _imu(t, ros1=True))
    return bytes(out), entries


def _r1_end(data: bytes | bytearray, at: int) -> int:
    """Where the ROS 1 record at ``at`` ends."""
    (header_len,) = struct.unpack_from("<I", data, at)
    (data_len,) = struct.unpack_from("<I", data, at + 4 + header_len)
    return at + 8 + header_len + data_len


def ros1_bag(chunks: list[tuple[str, bytes, int, list[tuple[int, int]]]], *, index: bool) -> bytes:
    """A ROS 1 bag of IMU messages in ``chunks``: (compression, data, declared size, entries)."""
    body = bytearray()
    infos = []
    head_len = 4096
    for compression, data, size, entries in chunks:
        at = len(ROS1_MAGIC) + head_len + len(body)
        fields = [("op", b"\x05"), ("compression", compression.encode())]
        body += _r1([*fields, ("size", struct.pack("<I", size))], data)
        pairs = b"".join(_time(t) + struct.pack("<I", o) for t, o in entries)
        index_fields = [
            ("op", b"\x04"),
            ("ver", struct.pack("<I", 1)),
            ("conn", struct.pack("<I", 0)),
            ("count", struct.pack("<I", len(entries))),
        ]
        body += _r1(index_fields, pairs)
        infos.append((at, entries))
    index_pos = len(ROS1_MAGIC) + head_len + len(body)
    body += _r1_connection()
    for at, entries in infos:
        fields = [
            ("op", b"\x06"),
            ("ver", struct.pack("<I", 1)),
            ("chunk_pos", struct.pack("<Q", at)),
            ("start_time", _time(entries[0][0])),
            ("end_time", _time(entries[-1][0])),
            ("count", struct.pack("<I", 1)),
        ]
        body += _r1(fields, struct.pack("<II", 0, len(entries)))
    header_fields = [
        ("op", b"\x03"),
        ("index_pos", struct.pack("<Q", index_pos if index else 0)),
        ("conn_count", struct.pack("<I", 1)),
        ("chunk_count", struct.pack("<I", len(chunks))),
    ]
    header = b"".join(_field(n, v) for n, v in header_fields)
    pad = head_len - 8 - len(header)
    bag_header = struct.pack("<I", len(header)) + header + struct.pack("<I", pad) + b" " * pad
    return ROS1_MAGIC + bag_header + bytes(body)


def ros1_bomb(codec: str, shape: str, *, index: bool, limit: int) -> bytes:
    """A good bz2 chunk (its connection and ``GOOD`` IMU messages), then the bomb chunk."""
    conn = _r1_connection()
    good, entries = _r1_messages(T0, GOOD, len(conn))
    later, later_entries = _r1_messages(T0 + GOOD * 10_000_000, GOOD, 0)
    data, size = bomb_payload(codec, shape, later, limit)
    chunks = [("bz2", bz2.compress(conn + good), len(conn) + len(good), entries)]
    chunks.append((codec, data, size, later_entries))
    return ros1_bag(chunks, index=index)


# --- rosbag2, one message compressed on its own ---------------------------------------------------


def ros2_message_bomb(folder: Path, codec: str, shape: str, *, metadata: bool) -> Path:
    """A rosbag2 sqlite bag compressing each message: ``GOOD`` good ones, then the bomb."""
    writer = Ros2Writer(folder, version=8)
    writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        conn = writer.add_connection(TOPIC, IMU, typestore=HUMBLE)
        for k in range(GOOD + 1):
            t = T0 + k * 10_000_000
            writer.write(conn, t, _imu(t, ros1=False))
    db = next(folder.glob("*.db3"))
    if shape in ("honest", "zeros"):
        bomb = compressed_zeros("zstd", _huge("zstd")) if codec == "zstd" else b""
    elif shape == "nosize":
        bomb = compressed_zeros("zstd", _huge("zstd"), size=False)
    elif shape == "lying":  # a first frame of 1000 bytes, then gigabytes of frames
        bomb = zstandard.ZstdCompressor().compress(bytes(1000)) + compressed_zeros(
            "zstd", _huge("zstd"), size=False
        )
    else:
        data = zstandard.ZstdCompressor().compress(os.urandom(64 * 1024))
        bomb = data[: len(data) // 2]
    if codec != "zstd":  # rosbag2 compresses messages with zstd only: declare another format
        bomb = compressed_zeros(codec, _huge(codec)) if shape != "block" else b"\x00" * 64
        meta = folder / "metadata.yaml"
        meta.write_text(meta.read_text().replace("zstd", codec))
    with sqlite3.connect(db) as con:
        last = con.execute("SELECT max(id) FROM messages").fetchone()[0]
        con.execute("UPDATE messages SET data = ? WHERE id = ?", (bomb, last))
    if not metadata:
        (folder / "metadata.yaml").unlink()
    return folder


# --- every bomb -----------------------------------------------------------------------------------


def cases() -> Iterator[tuple[str, str, str]]:
    """Every (codec, container, shape) that exists (an lz4 block only for lz4)."""
    for codec, container, shape in itertools.product(CODECS, CONTAINERS, SHAPES):
        if shape == "block" and codec != "lz4":
            continue
        if container.startswith("ros2-msg") and shape == "zeros":
            continue  # no container of records around a message: nothing to walk
        yield codec, container, shape


def write_bomb(where: Path, codec: str, container: str, shape: str, limit: int) -> Path:
    """Write one bomb into the folder ``where``; return its path (a file or a bag folder)."""
    name = f"{codec}-{container}-{shape}"
    if container.startswith("mcap"):
        path = where / f"{name}.mcap"
        path.write_bytes(mcap_bomb(codec, shape, summary=container == "mcap", limit=limit))
    elif container.startswith("ros1"):
        path = where / f"{name}.bag"
        path.write_bytes(ros1_bomb(codec, shape, index=container == "ros1", limit=limit))
    else:
        path = ros2_message_bomb(where / name, codec, shape, metadata=container == "ros2-msg")
    return path


def _issues(path: Path) -> tuple[int, list[tuple[IntegrityKind, str]]]:
    """(IMU samples read, integrity findings) of a recording, through ``extract_signals``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)  # no metadata.yaml: said elsewhere
        signals = extract_signals(path, load_profile(), progress=False)
    frame = signals.frames.get("imu")
    return (0 if frame is None else len(frame)), [(i.kind, i.detail) for i in signals.integrity]


def _raw(path: Path) -> tuple[int, list[tuple[IntegrityKind, str]]]:
    """(messages read, integrity findings) through the library path (``open_log``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)
        source = open_log(path)
    with source:
        read = sum(1 for _ in source.iter_messages())
        return read, [(i.kind, i.detail) for i in source.integrity]


_LOSSY = (IntegrityKind.UNREADABLE, IntegrityKind.TRUNCATED, IntegrityKind.DECODE_ERROR)


@pytest.mark.parametrize(("codec", "container", "shape"), list(cases()))
def test_bomb_is_bounded_and_reported(
    tmp_path: Path, codec: str, container: str, shape: str
) -> None:
    """The good part is read, the bomb is an integrity finding; little memory, little time."""
    with memory_budget(BUDGET):
        limit = decompression_limit()
        path = write_bomb(tmp_path, codec, container, shape, limit)
        assert sum(p.stat().st_size for p in [path, *path.rglob("*")] if p.is_file()) < 2 * MiB
        if container == "ros2-msg" and codec != "zstd":
            # rosbag2 compresses messages with zstd only: another format is not assessable.
            with pytest.raises(LogReadError, match=r"compression_format must be .zstd."):
                _raw(path)
            return
        tracemalloc.start()
        began = time.process_time()
        try:
            for read_with in (_issues, _raw):
                read, issues = read_with(path)
                assert read >= GOOD, (read_with.__name__, issues)
                assert any(kind in _LOSSY for kind, _ in issues), (read_with.__name__, issues)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert time.process_time() - began < 10
        assert peak < 4 * limit + 16 * MiB, peak


def test_a_bomb_chunk_names_its_offset_and_the_budget(tmp_path: Path) -> None:
    """The integrity record says which chunk (its byte offset) and why (the limit)."""
    data = mcap_bomb("zstd", "honest", summary=True, limit=0)
    path = tmp_path / "b.mcap"
    path.write_bytes(data)
    _, issues = _raw(path)
    (detail,) = [d for k, d in issues if k is IntegrityKind.UNREADABLE]
    at = data.index(
        struct.pack("<QQQ", T0 + GOOD * 10_000_000, T0 + (2 * GOOD - 1) * 10_000_000, _huge("zstd"))
    )
    assert f"byte {at - 9}" in detail
    assert "--max-memory" in detail


def test_zeroed_chunk_is_refused_in_constant_work(tmp_path: Path) -> None:
    """128 MiB of zeros in a chunk is refused at its first record, not walked 9 bytes at a time."""
    path = tmp_path / "z.mcap"
    path.write_bytes(mcap_bomb("zstd", "zeros", summary=False, limit=decompression_limit()))
    began = time.process_time()
    read, issues = _raw(path)
    assert time.process_time() - began < 3
    assert read == GOOD
    assert any("opcode 0x00" in d for _, d in issues), issues


def test_empty_unknown_records_in_a_run_are_refused(tmp_path: Path) -> None:
    """Records of an unknown opcode and no body, by the million, are damage too."""
    good, entries = _mcap_messages(T0, GOOD)
    junk = struct.pack("<BQ", 0x80, 0) * 1_000_000
    chunks = [("zstd", compress("zstd", good), len(good), entries)]
    later, later_entries = _mcap_messages(T0 + GOOD * 10_000_000, 1)
    chunks.append(("zstd", compress("zstd", junk + later), len(junk) + len(later), later_entries))
    path = tmp_path / "e.mcap"
    path.write_bytes(mcap_file(chunks, summary=False))
    began = time.process_time()
    read, issues = _raw(path)
    assert time.process_time() - began < 3
    assert read == GOOD
    assert any("empty records" in d for _, d in issues), issues


def test_zeroed_tail_of_a_file_stops_reading_there(tmp_path: Path) -> None:
    """A file whose tail is zeros (a crash can leave one so) keeps what came before it."""
    good, entries = _mcap_messages(T0, GOOD)
    data = mcap_file([("zstd", compress("zstd", good), len(good), entries)], summary=False)
    path = tmp_path / "t.mcap"
    path.write_bytes(
        data[: data.index(struct.pack("<B", 0x0F) + struct.pack("<Q", 4))] + bytes(2 * MiB)
    )
    read, issues = _raw(path)
    assert read == GOOD
    assert any("opcode 0x00" in d for _, d in issues), issues


@pytest.mark.parametrize(
    "patch",
    [
        {"size": 1 << 62},
        {"length": 1 << 62},
        {"index_length": 1 << 62},
        {"compressed": 1 << 62},
    ],
    ids=["uncompressed", "chunk_length", "message_index_length", "compressed_size"],
)
def test_chunk_index_declaring_absurd_sizes(tmp_path: Path, patch: dict[str, int]) -> None:
    """A summary whose chunk index declares absurd sizes: nothing allocated from them."""
    good, entries = _mcap_messages(T0, GOOD)
    chunks = [("zstd", compress("zstd", good), len(good), entries)]
    path = tmp_path / "s.mcap"
    path.write_bytes(mcap_file(chunks, index_patch=lambda f: f.update(patch)))
    with memory_budget(BUDGET):
        tracemalloc.start()
        try:
            read, _ = _raw(path)
            samples, _ = _issues(path)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
    assert read == GOOD
    assert samples == GOOD
    assert peak < 32 * MiB


@pytest.mark.parametrize(
    "op", [0x09, 0x0C, 0x03, 0x04], ids=["attachment", "metadata", "schema", "channel"]
)
def test_record_declaring_a_huge_length(tmp_path: Path, op: int) -> None:
    """An attachment, metadata, schema or channel record declaring 2**62 bytes: damage, no read."""
    good, entries = _mcap_messages(T0, GOOD)
    chunks = [("zstd", compress("zstd", good), len(good), entries)]
    extra = struct.pack("<BQ", op, 1 << 62) + bytes(64)
    path = tmp_path / "a.mcap"
    path.write_bytes(mcap_file(chunks, summary=False, extra=extra))
    tracemalloc.start()
    try:
        read, issues = _raw(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert read == GOOD
    assert any(k is IntegrityKind.UNREADABLE for k, _ in issues), issues
    assert peak < 32 * MiB


@pytest.mark.parametrize("which", ["index", "connection"])
def test_ros1_index_record_with_a_huge_data_len(tmp_path: Path, which: str) -> None:
    """A ROS 1 index or connection record declaring 4 GiB of data: read by scanning, bounded."""
    conn = _r1_connection()
    good, entries = _r1_messages(T0, GOOD, len(conn))
    data = bytearray(ros1_bag([("none", conn + good, len(conn) + len(good), entries)], index=True))
    chunk_at = len(ROS1_MAGIC) + 4096
    if which == "index":  # the index record right after the chunk record
        at = _r1_end(data, chunk_at)
    else:  # the connection record that starts the index section
        at = struct.unpack_from("<Q", data, data.index(b"index_pos=") + 10)[0]
    (header_len,) = struct.unpack_from("<I", data, at)
    struct.pack_into("<I", data, at + 4 + header_len, 0xFFFFFFF0)
    path = tmp_path / "i.bag"
    path.write_bytes(bytes(data))
    tracemalloc.start()
    try:
        read, issues = _raw(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert read == GOOD
    assert issues
    assert peak < 32 * MiB


def test_ros1_rosbags_fallback_is_bounded(tmp_path: Path) -> None:
    """A sound index over a lying chunk: rosbags' own reader decompresses through our bound."""
    path = tmp_path / "l.bag"
    path.write_bytes(ros1_bomb("bz2", "lying", index=True, limit=0))
    bad: list[tuple[int, str, int]] = []
    with memory_budget(BUDGET), Ros1Reader(path, lambda *a: bad.append(a)) as reader:
        tracemalloc.start()
        try:
            got = [t for _, t, _ in reader.messages()]
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
    assert len(got) == GOOD
    ((pos, why, _),) = bad
    assert pos > len(ROS1_MAGIC) + 4096  # the second chunk, not the good first one
    assert "not the 1000" in why or "more than 1000" in why
    assert peak < 32 * MiB


@pytest.mark.parametrize("codec", CODECS)
@pytest.mark.parametrize("container", ["mcap", "mcap-seq", "ros1", "ros1-noindex"])
def test_good_chunks_after_a_bomb_are_still_read(
    tmp_path: Path, codec: str, container: str
) -> None:
    """A bomb between two good chunks costs its own messages only."""
    step = 10_000_000
    if container.startswith("mcap"):
        first, first_entries = _mcap_messages(T0, GOOD)
        middle, middle_entries = _mcap_messages(T0 + GOOD * step, GOOD)
        last, last_entries = _mcap_messages(T0 + 2 * GOOD * step, GOOD)
        data, size = bomb_payload(codec, "lying", middle, 0)
        chunks = [
            ("zstd", compress("zstd", first), len(first), first_entries),
            (codec, data, size, middle_entries),
            ("zstd", compress("zstd", last), len(last), last_entries),
        ]
        path = tmp_path / "b.mcap"
        path.write_bytes(mcap_file(chunks, summary=container == "mcap"))
    else:
        conn = _r1_connection()
        first, first_entries = _r1_messages(T0, GOOD, len(conn))
        middle, middle_entries = _r1_messages(T0 + GOOD * step, GOOD, 0)
        last, last_entries = _r1_messages(T0 + 2 * GOOD * step, GOOD, 0)
        data, size = bomb_payload(codec, "lying", middle, 0)
        chunks = [
            ("bz2", bz2.compress(conn + first), len(conn) + len(first), first_entries),
            (codec, data, size, middle_entries),
            ("lz4", compress("lz4", last), len(last), last_entries),
        ]
        path = tmp_path / "b.bag"
        path.write_bytes(ros1_bag(chunks, index=container == "ros1"))
    with memory_budget(BUDGET):
        for read_with in (_issues, _raw):
            read, issues = read_with(path)
            assert read == 2 * GOOD, (read_with.__name__, issues)
            bad = [d for k, d in issues if k is IntegrityKind.UNREADABLE and "chunk" in d]
            assert bad, issues


# --- end to end, with the default budget, as a user would run it ----------------------------------

_CLI_CASES = [
    ("bz2", "ros1", "honest"),
    ("bz2", "ros1", "lying"),
    ("lz4", "ros1-noindex", "lying"),
    ("zstd", "mcap", "zeros"),
    ("bz2", "mcap-seq", "zeros"),
    ("zstd", "ros2-msg", "honest"),
]


def run_audit(path: Path, out: Path, *args: str) -> tuple[int, str, float, float, float]:
    """(exit code, stderr, seconds, peak RSS in MB, CPU seconds) of ``safety-audit audit``."""
    script = (
        "import resource, subprocess, sys, time\n"
        "t = time.monotonic()\n"
        "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
        "dt = time.monotonic() - t\n"
        "use = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
        "cpu = use.ru_utime + use.ru_stime\n"
        "print(p.returncode, round(dt, 2), round(use.ru_maxrss / 1024, 1), round(cpu, 2))\n"
        "sys.stderr.write(p.stderr)\n"
    )
    cli = [sys.executable, "-m", "safety_audit", "audit", str(path), "--json", str(out), *args]
    env = {**os.environ, "TMPDIR": str(out.parent / "tmp")}
    (out.parent / "tmp").mkdir(exist_ok=True)
    done = subprocess.run(
        [sys.executable, "-c", script, *cli], capture_output=True, text=True, env=env, check=True
    )
    code, seconds, mb, cpu = done.stdout.split()
    return int(code), done.stderr, float(seconds), float(mb), float(cpu)


@pytest.mark.parametrize(("codec", "container", "shape"), _CLI_CASES)
def test_audit_of_a_bomb_end_to_end(tmp_path: Path, codec: str, container: str, shape: str) -> None:
    """Under the default budget: well under 10 s and 300 MB, no traceback, $TMPDIR left empty."""
    bombs = tmp_path / "bombs"
    bombs.mkdir()
    path = write_bomb(bombs, codec, container, shape, decompression_limit())
    code, err, _, mb, cpu = run_audit(path, tmp_path / "r.json")
    assert "Traceback" not in err
    assert code in (0, 1, 3), err
    assert len(err.strip().splitlines()) <= 1 or code == 0, err
    assert cpu < 10  # CPU, not wall-clock, seconds: a loaded CI machine must not fail it
    assert mb < 300
    assert not any((tmp_path / "tmp").iterdir())


def test_max_memory_option_shrinks_the_unit(tmp_path: Path) -> None:
    """``--max-memory 64M`` makes a 32 MiB chunk a bomb; a bad size is a usage error."""
    good, entries = _mcap_messages(T0, GOOD)
    data = compressed_zeros("zstd", 32 * MiB)
    chunks = [
        ("zstd", compress("zstd", good), len(good), entries),
        ("zstd", data, 32 * MiB, [(T0 + GOOD * 10_000_000, 0)]),
    ]
    path = tmp_path / "m.mcap"
    path.write_bytes(mcap_file(chunks))
    code, *_ = run_audit(path, tmp_path / "r.json", "--max-memory", "64M")
    assert code in (0, 1, 3)  # 3: an IMU alone assesses nothing
    assert "limit" in (tmp_path / "r.json").read_text()
    code, err, *_ = run_audit(path, tmp_path / "r2.json", "--max-memory", "lots")
    assert code == 2, err
    assert "Traceback" not in err
    assert "'--max-memory': 'lots' is not a size" in err


def test_batch_passes_the_budget_to_its_workers(tmp_path: Path) -> None:
    """A contextvar does not cross processes: ``run_batch`` hands the budget to each worker."""
    good, entries = _mcap_messages(T0, GOOD)
    chunks = [
        ("zstd", compress("zstd", good), len(good), entries),
        ("zstd", compressed_zeros("zstd", 32 * MiB), 32 * MiB, [(T0 + GOOD * 10_000_000, 0)]),
    ]
    path = tmp_path / "m.mcap"
    path.write_bytes(mcap_file(chunks))
    result = run_batch([path], tmp_path / "out", load_profile(), jobs=1, max_memory_bytes=64 * MiB)
    (row,) = result.rows
    assert "8388608-byte limit" in str(row.error), row


def _main(where: Path) -> None:
    """Write every bomb (default budget) into ``where`` and audit each, printing a table."""
    where.mkdir(parents=True, exist_ok=True)
    limit = decompression_limit()
    rows = []
    for codec, container, shape in cases():
        path = write_bomb(where, codec, container, shape, limit)
        size = sum(p.stat().st_size for p in [path, *path.rglob("*")] if p.is_file())
        out = where / "out" / f"{path.name}.json"
        out.parent.mkdir(exist_ok=True)
        code, err, seconds, mb, cpu = run_audit(path, out)
        lines = len(err.strip().splitlines())
        tmp_left = len(list((out.parent / "tmp").iterdir()))
        trace = "Traceback" in err
        rows.append((path.name, size, code, seconds, mb, lines, trace, tmp_left, cpu))
        print(
            f"| {path.name} | {size / 1e6:.2f} | {code} | {seconds:.2f} | {cpu:.2f} | {mb:.0f} "
            f"| {lines} "
            f"| {trace} | {tmp_left} |",
            flush=True,
        )
    print("max seconds", max(r[3] for r in rows), "max MB", max(r[4] for r in rows))


if __name__ == "__main__":
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    _main(Path(sys.argv[1]))
