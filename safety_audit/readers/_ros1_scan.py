"""Indexed ROS 1 bags scanned chunk by chunk with numpy, for the connections asked for only.

The library path reads an indexed bag through rosbags: at opening it parses every index entry
(time, chunk, offset) into Python objects, sorts each connection's entries by time, and while
iterating it decompresses each chunk, parses each message record's header and yields its data.
This scanner reads the same index records and chunks, but takes a chunk's entries as numpy
arrays and finds every message record at once: its header length, header bytes (which must
match, byte for byte outside the connection and time values, the first message record of that
header length in the chunk), connection id and time (which must equal the index entry's, as
rosbags asserts), and payload. A group of chunks is located at once (:func:`_locate_group`)
when every record in it has its first one's header but for the connection and time; else chunk
by chunk (:func:`_locate`), as before.

What it does not reproduce exactly (a chunk it cannot decompress, a record that is not where the
index says, a header of another shape, a payload that runs past its chunk) raises
:class:`Bag1Error`, and the caller reads the bag through the library, which handles damage.

:func:`open_bag1` and :func:`count_entries` also give what rosbags' reader computes when it
opens a bag (connections, per-connection message counts, each chunk's time span) without
holding its index: rosbags keeps one Python tuple per message (some 150 bytes each, 130 MB for
an hour of a mission at 230 messages a second). They accept only what rosbags would read, and
read it the same way; anything else raises :class:`Bag1Error`, and the caller opens the bag
through rosbags as before. A plain bag's index is read in one pass instead
(:mod:`._ros1_plain`), which also keeps each chunk's place (:class:`ChunkPlace`), so that the
scanner plans its reads without parsing the chunk headers and index records again.
"""

from __future__ import annotations

import functools
import os
import struct
from collections.abc import Generator, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import closing
from contextvars import copy_context
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np
import numpy.typing as npt
from rosbags.typesys.msg import normalize_msgtype

from safety_audit.readers._bounded import (
    ROS1_MAGIC,
    CutError,
    FormatError,
    Op,
    field_int,
    header_fields,
    read_at,
)
from safety_audit.readers._decode import (
    CHUNK_SLACK,
    CorruptChunkError,
    decompress_bounded,
    decompression_limit,
)
from safety_audit.readers._fastcdr import gather_rows
from safety_audit.tables import distinct

__all__ = [
    "NO_MESSAGES_START",
    "ROS1_COMPRESSIONS",
    "Bag1",
    "Bag1Error",
    "Connection1",
    "Group1",
    "count_entries",
    "iter_groups",
    "open_bag1",
]

Int64Array = npt.NDArray[np.int64]

ROS1_COMPRESSIONS = ("none", "bz2", "lz4")
"""The compressions a ROS 1 chunk may name."""

_PREADV = hasattr(os, "preadv")
_GROUP_BYTES = 4 << 20
"""Decompressed bytes per group: two groups in flight (one decoding, the next decompressing)
take what one 8 MiB group took before the worker thread."""
_NS_PER_S = 1_000_000_000
_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])
_U32 = np.dtype("<u4")
_INDEX_HEADER_BYTES = 47  # op, ver, conn and count: the only index record header rosbags reads
_INDEX_FIELDS = {"op": 1, "ver": 4, "conn": 4, "count": 4}
_INDEX_RECORD = 4 + _INDEX_HEADER_BYTES + 4  # an index record before its entries [bytes]
_INDEX_SECTION_LIMIT = 64 << 20  # the most of a bag's end read at once for its index [bytes]
_HEAD_WINDOW = 256  # bytes read at once for a record header (more when it is longer)

NO_MESSAGES_START = 2**63 - 1
"""rosbags' start time of a chunk (and of a bag) without messages."""


Bag1Error = FormatError
"""The bag cannot be scanned safely; read it through the library instead."""


@dataclass(frozen=True, slots=True)
class Connection1:
    """A connection record of the index section.

    Attributes:
        id: Connection id.
        topic: Topic name, normalised as rosbags normalises it.
        msgtype: Message type in ROS 2 spelling.
        definition: The message definition text.
        md5sum: The type's MD5 sum, as recorded.
        callerid: The publishing node, when recorded.
        latching: The latching flag, when recorded (and not empty).
    """

    id: int
    topic: str
    msgtype: str
    definition: str
    md5sum: str = ""
    callerid: str | None = None
    latching: int | None = None


@dataclass(frozen=True, slots=True)
class _ChunkInfo:
    """A chunk info record.

    Attributes:
        pos: Where its chunk record starts.
        connections: The connection ids it lists, in record order.
        start_ns: Log time of its first message, ``NO_MESSAGES_START`` without messages. [ns]
        stop_ns: One past the log time of its last message, 0 without messages (rosbags'
            convention). [ns]
    """

    pos: int
    connections: tuple[int, ...]
    start_ns: int = NO_MESSAGES_START
    stop_ns: int = 0


@dataclass(frozen=True, slots=True)
class ChunkPlace:
    """Where a chunk's data and its index records lie, as :func:`open_plain` checked them.

    Attributes:
        data_at: Where its (compressed) data starts. [bytes]
        data_len: Its compressed data's length. [bytes]
        compression: ``none``, ``bz2`` or ``lz4``.
        size: Its decompressed size, as declared. [bytes]
        block_at: Where its index records start (just past its data). [bytes]
        heads: Every index record's first 55 bytes (header length, header, data length),
            one after the other: what a second read of them must find again.
        records: (connection, entry count, offset in the block) of each index record, in
            file order.
    """

    data_at: int
    data_len: int
    compression: str
    size: int
    block_at: int
    heads: bytes
    records: tuple[tuple[int, int, int], ...]

    @property
    def block_len(self) -> int:
        """The length of its index records, in bytes."""
        return sum(_INDEX_RECORD + 12 * count for _, count, _ in self.records)


@dataclass(frozen=True, slots=True)
class Layout:
    """Each chunk's place, in the order of the bag's chunk infos."""

    places: tuple[ChunkPlace, ...]


@dataclass(slots=True)
class Bag1:
    """The index of a ROS 1 bag: its connections and its chunks, in file-index order.

    As rosbags reads it: a bag without chunks lists no connections.
    """

    connections: list[Connection1] = field(default_factory=list)
    chunks: list[_ChunkInfo] = field(default_factory=list)
    layout: Layout | None = None
    """Where each chunk's data and index records lie, when :func:`open_plain` read the bag."""

    @property
    def start_ns(self) -> int:
        """Log time of the first message (``NO_MESSAGES_START`` without chunks), in ns."""
        return min((c.start_ns for c in self.chunks), default=NO_MESSAGES_START)

    @property
    def stop_ns(self) -> int:
        """One past the log time of the last message (0 without chunks), in ns."""
        return max((c.stop_ns for c in self.chunks), default=0)


@dataclass(slots=True)
class Group1:
    """Consecutive decompressed chunks in one buffer, and the wanted connections' rows in it.

    Attributes:
        buffer: The chunks' data, one after the other.
        rows: Connection id to (payload offsets, payload sizes, log times), in index order.
    """

    buffer: npt.NDArray[np.uint8]
    rows: dict[int, tuple[Int64Array, Int64Array, Int64Array]] = field(default_factory=dict)


class _File:
    def __init__(self, stream: BinaryIO) -> None:
        self.stream = stream
        stream.seek(0, 2)
        self.size = stream.tell()
        self.fd: int | None = None
        if hasattr(os, "pread"):
            try:
                self.fd = stream.fileno()
            except (OSError, ValueError, AttributeError):  # a stream of no file: read in place
                self.fd = None

    def read(self, pos: int, n: int) -> bytes:
        return read_at(self.stream, self.size, pos, n)

    def read_apart(self, pos: int, n: int) -> bytes:
        """`read` without the stream's position (``pread``): safe on a thread beside `read`.

        Raises:
            CutError: As `read_at` raises it.
        """
        if self.fd is None:
            return self.read(pos, n)
        if n < 0 or pos < 0 or pos + n > self.size:
            raise CutError(f"{n} bytes at byte {pos} run past the end of the file")
        parts: list[bytes] = []
        got = 0
        while got < n:
            part = os.pread(self.fd, n - got, pos + got)
            if not part:
                raise CutError(f"the file ends {n - got} bytes early at byte {pos + got}")
            parts.append(part)
            got += len(part)
        return parts[0] if len(parts) == 1 else b"".join(parts)

    def read_apart_into(self, pos: int, out: npt.NDArray[np.uint8]) -> None:
        """`read_apart` straight into ``out`` (``preadv``): no bytes object, no copy of it.

        Raises:
            CutError: As `read_at` raises it.
        """
        n = len(out)
        if self.fd is None or not _PREADV:
            out[:] = np.frombuffer(self.read_apart(pos, n), dtype=np.uint8)
            return
        if pos < 0 or pos + n > self.size:
            raise CutError(f"{n} bytes at byte {pos} run past the end of the file")
        view = out.data
        got = 0
        while got < n:
            part = os.preadv(self.fd, [view[got:]], pos + got)
            if not part:
                raise CutError(f"the file ends {n - got} bytes early at byte {pos + got}")
            got += part

    def record(self, pos: int, op: int) -> tuple[dict[str, bytes], int, int]:
        """(header fields, data offset, data length) of the record at ``pos``."""
        (header_len,) = struct.unpack("<I", self.read(pos, 4))
        fields = header_fields(self.read(pos + 4, header_len))
        if field_int(fields, "op", 1) != op:
            raise Bag1Error(f"expected record op {op:#x} at byte {pos}")
        data_at = pos + 8 + header_len
        (data_len,) = struct.unpack("<I", self.read(pos + 4 + header_len, 4))
        if data_at + data_len > self.size:
            raise Bag1Error("record data past the end of the file")
        return fields, data_at, data_len


def _normalize_topic(name: str) -> str:
    """The topic name as rosbags spells it: repeated and trailing slashes dropped."""
    if not name:
        raise Bag1Error("empty topic name")  # rosbags fails on it
    parts = [part for part in name.split("/") if part]
    return ("/" if name.startswith("/") else "") + "/".join(parts)


def _time(fields: dict[str, bytes], name: str) -> int:
    value = fields.get(name)
    if value is None or len(value) != 8:
        raise Bag1Error(f"header field {name!r} missing or malformed")
    sec, nsec = struct.unpack("<II", value)
    return int(sec) * _NS_PER_S + int(nsec)


def _connection(fields: dict[str, bytes], data: bytes) -> Connection1:
    """A connection record, read as rosbags reads it (strict UTF-8, an integer latching)."""
    inner = header_fields(data)
    callerid = inner.get("callerid")
    latching = inner.get("latching")
    latched = None if latching is None else latching.decode()
    return Connection1(
        id=field_int(fields, "conn", 4),
        topic=_normalize_topic(fields["topic"].decode()),
        msgtype=normalize_msgtype(inner["type"].decode()),
        definition=inner["message_definition"].decode(),
        md5sum=inner["md5sum"].decode(),
        callerid=None if callerid is None else callerid.decode(),
        latching=int(latched) if latched else None,
    )


def open_bag1(stream: BinaryIO) -> Bag1:
    """Read a bag's header, connection records and chunk infos.

    Every field rosbags' reader reads must be there and read the same way (UTF-8 text, an
    integer latching, a time span for a chunk with messages); numeric fields must have exactly
    their size.

    Raises:
        Bag1Error: Anything unexpected; the library path reads (or reports) the bag.
    """
    try:
        file = _File(stream)
        if file.read(0, len(ROS1_MAGIC)) != ROS1_MAGIC:
            raise Bag1Error("not a ROS 1 bag v2.0")
        header, _, _ = file.record(len(ROS1_MAGIC), Op.BAG_HEADER)
        if header.get("encryptor"):
            raise Bag1Error("encrypted bag")
        pos = field_int(header, "index_pos", 8)
        conn_count = field_int(header, "conn_count", 4)
        chunk_count = field_int(header, "chunk_count", 4)
        if pos == 0:
            raise Bag1Error("bag without index")
        bag = Bag1()
        if chunk_count == 0:
            return bag  # rosbags reads no connection record then
        for _ in range(conn_count):
            fields, data_at, data_len = file.record(pos, Op.CONNECTION)
            bag.connections.append(_connection(fields, file.read(data_at, data_len)))
            pos = data_at + data_len
        for _ in range(chunk_count):
            fields, data_at, data_len = file.record(pos, Op.CHUNK_INFO)
            count = field_int(fields, "count", 4)
            if field_int(fields, "ver", 4) != 1 or data_len != 8 * count:
                raise Bag1Error("malformed chunk info")
            pairs = np.frombuffer(file.read(data_at, data_len), dtype=_U32).reshape(-1, 2)
            chunk_pos = field_int(fields, "chunk_pos", 8)
            conns = tuple(pairs[:, 0].tolist())
            if count:
                start, stop = _time(fields, "start_time"), _time(fields, "end_time") + 1
                bag.chunks.append(_ChunkInfo(chunk_pos, conns, start, stop))
            else:
                bag.chunks.append(_ChunkInfo(chunk_pos, conns))
            pos = data_at + data_len
    except Bag1Error:
        raise
    except (KeyError, UnicodeDecodeError, ValueError, struct.error, OSError) as err:
        raise Bag1Error(str(err)) from None
    return bag


def count_entries(stream: BinaryIO, bag: Bag1) -> dict[int, int]:
    """Count each connection's index entries, as rosbags counts its messages at opening.

    Like rosbags, it reads each chunk info's chunk record header and then one index record per
    distinct connection the chunk info lists. rosbags finds the connection id and entry count
    of every index record at the offsets of the first one it reads, so each must have the
    47-byte header of exactly ``op``, ``ver``, ``conn`` and ``count``, in the first one's order.

    Raises:
        Bag1Error: Anything rosbags would not read, or would read otherwise.
    """
    file = _File(stream)
    counts: dict[int, int] = {}
    layout: list[str] | None = None
    try:
        for info in bag.chunks:
            fields, data_at, data_len = file.record(info.pos, Op.CHUNK)
            if fields["compression"].decode() not in ROS1_COMPRESSIONS:
                raise Bag1Error("unknown chunk compression")
            pos = data_at + data_len
            for _ in range(len(set(info.connections))):
                order, conn, count, entries_len = _index_record(file, pos)
                if layout is None:
                    layout = order
                elif order != layout:
                    raise Bag1Error("index record headers of different layouts")
                counts[conn] = counts.get(conn, 0) + count
                pos += 8 + _INDEX_HEADER_BYTES + entries_len
    except Bag1Error:
        raise
    except (KeyError, UnicodeDecodeError, ValueError, struct.error, OSError) as err:
        raise Bag1Error(str(err)) from None
    return counts


def _index_record(file: _File, pos: int) -> tuple[list[str], int, int, int]:
    """(header field order, connection, entry count, entries' bytes) of an index record."""
    head = file.read(pos, 4 + _INDEX_HEADER_BYTES + 4)
    (header_len,) = struct.unpack_from("<I", head, 0)
    if header_len != _INDEX_HEADER_BYTES:
        raise Bag1Error("index record header of another size")
    raw = head[4 : 4 + _INDEX_HEADER_BYTES]
    order: list[str] = []
    at = 0
    while at < len(raw):
        (size,) = struct.unpack_from("<I", raw, at)
        name, sep, value = raw[at + 4 : at + 4 + size].partition(b"=")
        key = name.decode()
        if not sep or key in order or _INDEX_FIELDS.get(key) != len(value):
            raise Bag1Error("index record header of another shape")
        order.append(key)
        at += 4 + size
    fields = header_fields(raw)
    if field_int(fields, "op", 1) != Op.INDEX or field_int(fields, "ver", 4) != 1:
        raise Bag1Error("malformed index record")
    count = field_int(fields, "count", 4)
    (entries_len,) = struct.unpack_from("<I", head, 4 + _INDEX_HEADER_BYTES)
    if entries_len != 12 * count or pos + 8 + _INDEX_HEADER_BYTES + entries_len > file.size:
        raise Bag1Error("malformed index record")
    return order, field_int(fields, "conn", 4), count, entries_len


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """A chunk's data, decompressed through the bounded decompressor to exactly ``size``."""
    if compression not in ROS1_COMPRESSIONS:
        raise Bag1Error(f"chunk compression {compression!r}")
    try:
        return decompress_bounded(compression, data, size)
    except CorruptChunkError as err:
        raise Bag1Error(f"chunk: {err}") from None


def _u32(u8: npt.NDArray[np.uint8], positions: Int64Array) -> Int64Array:
    raw = np.ascontiguousarray(gather_rows(u8, positions, 4))
    return raw.view(_U32).reshape(-1).astype(np.int64)


def _locate(
    data: bytes | memoryview, indexed: list[tuple[int, npt.NDArray[np.void]]]
) -> dict[int, tuple[Int64Array, Int64Array, Int64Array]]:
    """(payload offsets, sizes, log times) of each connection's entries in one chunk."""
    u8 = np.frombuffer(data, dtype=np.uint8)
    size = len(data)
    entries = np.concatenate([e for _, e in indexed]) if len(indexed) > 1 else indexed[0][1]
    expected = np.concatenate([np.full(len(e), conn, dtype=np.uint32) for conn, e in indexed])
    off = entries["offset"].astype(np.int64)
    log_ns = entries["sec"].astype(np.int64) * _NS_PER_S + entries["nsec"].astype(np.int64)
    if bool((off + 4 > size).any()):
        raise Bag1Error("index offset past its chunk")
    header_len = _u32(u8, off)
    if bool((off + 8 + header_len > size).any()):
        raise Bag1Error("message header past its chunk")
    lengths = distinct(header_len).tolist()
    for length in lengths:
        chosen = np.flatnonzero(header_len == length) if len(lengths) > 1 else None
        first = int(off[0] if chosen is None else off[chosen[0]])
        fields = header_fields(bytes(data[first + 4 : first + 4 + length]))
        if field_int(fields, "op", 1) != Op.MESSAGE:
            raise Bag1Error("index entry not at a message record")
        if len(fields.get("conn", b"")) != 4 or len(fields.get("time", b"")) != 8:
            raise Bag1Error("malformed message header")
        conn_at = _value_at(data, first, length, "conn")
        time_at = _value_at(data, first, length, "time")
        heads = gather_rows(u8, (off if chosen is None else off[chosen]) + 4, length)
        fixed = np.ones(length, dtype=bool)
        fixed[conn_at : conn_at + 4] = False
        fixed[time_at : time_at + 8] = False
        if bool((heads[:, fixed] != heads[0, fixed]).any()):
            raise Bag1Error("message headers of different shapes")
        conns = np.ascontiguousarray(heads[:, conn_at : conn_at + 4]).view(_U32).reshape(-1)
        times = np.ascontiguousarray(heads[:, time_at : time_at + 8]).view(_U32).reshape(-1, 2)
        want = expected if chosen is None else expected[chosen]
        if bool((conns != want).any()):
            raise Bag1Error("message record of another connection")
        stamped = times[:, 0].astype(np.int64) * _NS_PER_S + times[:, 1].astype(np.int64)
        if bool((stamped != (log_ns if chosen is None else log_ns[chosen])).any()):
            raise Bag1Error("message time differs from its index entry")
    data_len = _u32(u8, off + 4 + header_len)
    start = off + 8 + header_len
    if bool((start + data_len > size).any()):
        raise Bag1Error("message data past its chunk")
    out: dict[int, tuple[Int64Array, Int64Array, Int64Array]] = {}
    at = 0
    for conn, e in indexed:
        stop = at + len(e)
        out[conn] = (start[at:stop], data_len[at:stop], log_ns[at:stop])
        at = stop
    return out


def _value_at(data: bytes | memoryview, record: int, length: int, name: str) -> int:
    """Offset, inside a record's header, of field ``name``'s value."""
    pos = record + 4
    end = pos + length
    key = name.encode() + b"="
    found = -1
    while pos < end:
        (size,) = struct.unpack_from("<I", data, pos)
        if data[pos + 4 : pos + 4 + len(key)] == key:
            found = pos + 4 + len(key) - (record + 4)  # the last one counts, as in rosbags
        pos += 4 + size
    if found < 0:
        raise Bag1Error(f"message header without {name!r}")
    return found


@dataclass(slots=True)
class _Planned:
    """A chunk to read: where its data is, how it is compressed, its wanted index entries."""

    data_at: int
    data_len: int
    compression: str
    size: int
    entries: list[tuple[int, npt.NDArray[np.void]]]


def _plan(file: _File, info: _ChunkInfo, wanted: frozenset[int]) -> _Planned | None:
    """Read a chunk's record header and index records; None when it holds nothing wanted."""
    fields, data_at, data_len = file.record(info.pos, Op.CHUNK)
    pos = data_at + data_len
    entries: list[tuple[int, npt.NDArray[np.void]]] = []
    for _ in info.connections:
        index_fields, entries_at, entries_len = file.record(pos, Op.INDEX)
        count = field_int(index_fields, "count", 4)
        conn = field_int(index_fields, "conn", 4)
        if field_int(index_fields, "ver", 4) != 1 or entries_len != 12 * count:
            raise Bag1Error("malformed index record")
        if conn in wanted and count:
            if any(c == conn for c, _ in entries):
                raise Bag1Error("two index records of one connection in a chunk")
            raw = file.read(entries_at, entries_len)
            entries.append((conn, np.frombuffer(raw, dtype=_ENTRY)))
        pos = entries_at + entries_len
    if not entries:
        return None
    size = field_int(fields, "size", 4)
    if size > decompression_limit() or data_len > decompression_limit() + CHUNK_SLACK:
        raise Bag1Error("chunk declares a size over the decompression limit")
    return _Planned(data_at, data_len, fields["compression"].decode(), size, entries)


def _plan_at(file: _File, place: ChunkPlace, wanted: frozenset[int]) -> _Planned | None:
    """`_plan` from a chunk's place: its index records read again at once, found unchanged."""
    chosen = [(conn, count, at) for conn, count, at in place.records if conn in wanted and count]
    if not chosen:
        return None
    limit = decompression_limit()
    if place.size > limit or place.data_len > limit + CHUNK_SLACK:
        raise Bag1Error("chunk declares a size over the decompression limit")
    block = file.read(place.block_at, place.block_len)
    width = _INDEX_RECORD
    for k, (_, _, at) in enumerate(place.records):
        if block[at : at + width] != place.heads[k * width : (k + 1) * width]:
            raise Bag1Error("an index record changed since the bag was opened")
    entries = [
        (conn, np.frombuffer(block, dtype=_ENTRY, count=count, offset=at + width))
        for conn, count, at in chosen
    ]
    return _Planned(place.data_at, place.data_len, place.compression, place.size, entries)


def iter_groups(
    stream: BinaryIO, bag: Bag1, wanted: frozenset[int], group_bytes: int = _GROUP_BYTES
) -> Iterator[Group1]:
    """Yield the wanted connections' messages, a group of decompressed chunks at a time.

    Chunks come in the order of the bag's chunk infos, and each chunk's entries in the order
    of its index records: the order in which rosbags collects them. The next group
    decompresses on a second thread while this one is located (see :func:`_loaded`).

    Raises:
        Bag1Error: Some chunk cannot be scanned safely (raised before its group is yielded).
    """
    file = _File(stream)
    try:
        with closing(_loaded(file, _groups(file, bag, wanted, group_bytes))) as loaded:
            for chunks, buffer, lengths in loaded:
                yield _read_group(chunks, buffer, lengths)
    except (KeyError, UnicodeDecodeError, ValueError, struct.error, OSError) as err:
        raise Bag1Error(str(err)) from None


def _groups(
    file: _File, bag: Bag1, wanted: frozenset[int], group_bytes: int
) -> Iterator[tuple[list[_Planned], int]]:
    """The chunks holding wanted messages, planned a group of about ``group_bytes`` at a time."""
    planned: list[_Planned] = []
    planned_bytes = 0
    places = bag.layout.places if bag.layout is not None else None
    for k, info in enumerate(bag.chunks):
        chunk = _plan(file, info, wanted) if places is None else _plan_at(file, places[k], wanted)
        if chunk is None:
            continue
        if chunk.size >= group_bytes and planned:
            yield planned, planned_bytes  # a big chunk is a group of its own
            planned, planned_bytes = [], 0
        planned.append(chunk)
        planned_bytes += chunk.size
        if planned_bytes >= group_bytes:
            yield planned, planned_bytes
            planned, planned_bytes = [], 0
    if planned:
        yield planned, planned_bytes


_Loaded = tuple[list[_Planned], npt.NDArray[np.uint8], list[int]]
"""A group's chunks, its decompressed buffer, and each chunk's size in it."""


def _loaded(
    file: _File, groups: Iterator[tuple[list[_Planned], int]]
) -> Generator[_Loaded, None, None]:
    """Each group of chunks read and decompressed, in order, one group ahead.

    The next group is read (``pread``, apart from the caller's reads of the index records; on
    the caller's thread when the stream has no file descriptor) and decompressed (bz2 and lz4
    release the GIL) on one worker thread while the caller locates the messages
    of this one, as long as both groups together fit in one unit of
    :func:`decompression_limit` (the worker runs in a copy of the caller's context, where that
    budget is set); larger groups are read one after the other, as without the worker.
    """
    first = next(groups, None)
    if first is None:
        return
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="bag1-chunks") as pool:

        def start(
            group: tuple[list[_Planned], int],
        ) -> tuple[list[_Planned], int, Future[tuple[npt.NDArray[np.uint8], list[int]]]]:
            chunks, size = group
            if file.fd is None:  # no file descriptor to read apart from the caller: read here
                raws = [file.read(chunk.data_at, chunk.data_len) for chunk in chunks]
                job = pool.submit(copy_context().run, _decompress_group, chunks, raws, size)
            else:
                job = pool.submit(copy_context().run, _read_and_decompress, file, chunks, size)
            return chunks, size, job

        limit = decompression_limit()
        pending = start(first)
        try:
            while True:
                chunks, size, job = pending
                buffer, lengths = job.result()
                following = next(groups, None)
                ahead = following is not None and size + following[1] <= limit
                if following is not None and ahead:
                    pending = start(following)
                yield chunks, buffer, lengths
                del buffer
                if following is None:
                    return
                if not ahead:
                    pending = start(following)
        finally:
            pending[2].cancel()


def _read_and_decompress(
    file: _File, chunks: list[_Planned], size: int
) -> tuple[npt.NDArray[np.uint8], list[int]]:
    """Read a group's chunks with `_File.read_apart` (on the worker), then decompress them.

    A group of stored chunks (compression ``none``, exactly their declared size, within the
    limit) is read straight into its buffer instead: what decompressing them would give.
    """
    limit = decompression_limit()
    if file.fd is not None and _PREADV and all(_stored(chunk, limit) for chunk in chunks):
        buffer = np.empty(size, dtype=np.uint8)
        base = 0
        for chunk in chunks:
            file.read_apart_into(chunk.data_at, buffer[base : base + chunk.size])
            base += chunk.size
        return buffer[:base], [chunk.size for chunk in chunks]
    raws = [file.read_apart(chunk.data_at, chunk.data_len) for chunk in chunks]
    return _decompress_group(chunks, raws, size)


def _stored(chunk: _Planned, limit: int) -> bool:
    """Whether a chunk's data is its decompressed data: stored, of its size, within ``limit``."""
    return chunk.compression == "none" and chunk.data_len == chunk.size <= limit


def _decompress_group(
    chunks: list[_Planned], raws: list[bytes], size: int
) -> tuple[npt.NDArray[np.uint8], list[int]]:
    """Decompress the chunks one after the other into one buffer of ``size`` bytes.

    A group of one chunk is that chunk's own bytes, not copied: a chunk as large as the
    decompression limit takes that much memory once.
    """
    if len(chunks) == 1:
        data = _decompress(chunks[0].compression, raws[0], chunks[0].size)
        return np.frombuffer(data, dtype=np.uint8), [len(data)]
    buffer = np.empty(size, dtype=np.uint8)
    lengths: list[int] = []
    base = 0
    for chunk, raw in zip(chunks, raws, strict=True):
        data = _decompress(chunk.compression, raw, chunk.size)
        buffer[base : base + len(data)] = np.frombuffer(data, dtype=np.uint8)
        lengths.append(len(data))
        base += len(data)
    return buffer[:base], lengths


def _read_group(
    chunks: list[_Planned], buffer: npt.NDArray[np.uint8], lengths: list[int]
) -> Group1:
    """Find the wanted messages in a group's decompressed chunks.

    At once over the whole group (:func:`_locate_group`) when every message record in it has
    the same header but for its connection and time; else chunk by chunk (:func:`_locate`).
    """
    located = _locate_group(buffer, chunks, lengths)
    if located is not None:
        group = Group1(buffer)
        group.rows.update(located)
        return group
    view = buffer.data
    parts: dict[int, list[tuple[Int64Array, Int64Array, Int64Array]]] = {}
    base = 0
    for chunk, length in zip(chunks, lengths, strict=True):
        found = _locate(view[base : base + length], chunk.entries)
        for conn, (start, size, log_ns) in found.items():
            parts.setdefault(conn, []).append((start + base, size, log_ns))
        base += length
    group = Group1(buffer)
    for conn, pieces in parts.items():
        starts, sizes, times = zip(*pieces, strict=True)
        group.rows[conn] = (np.concatenate(starts), np.concatenate(sizes), np.concatenate(times))
    return group


def _locate_group(
    buffer: npt.NDArray[np.uint8], chunks: list[_Planned], lengths: list[int]
) -> dict[int, tuple[Int64Array, Int64Array, Int64Array]] | None:
    """:func:`_locate` of every chunk of a group at once; None where it cannot be done at once.

    Every entry's message record must have the header of the group's first one (the header
    length field included) but for its connection and time, and those must be the entry's
    (the connection its index record names, the time its entry holds, second and nanosecond
    alike): so each chunk's records are what :func:`_locate` accepts, located the same way.
    Anything else (a record that is not so, a header that does not parse) gives None, and the
    group is located chunk by chunk, which accepts or refuses it as before.
    """
    pieces: list[tuple[int, npt.NDArray[np.void], int, int]] = []
    base = 0
    for chunk, length in zip(chunks, lengths, strict=True):
        pieces.extend((conn, e, base, base + length) for conn, e in chunk.entries)
        base += length
    if not pieces:
        return {}
    sizes = np.array([len(e) for _, e, _, _ in pieces], dtype=np.int64)
    words = np.concatenate([np.ascontiguousarray(e).view(_U32) for _, e, _, _ in pieces])
    entries = words.view(_ENTRY_WORDS)  # (time, offset): the 8 time bytes as one word
    off = words[2::3].astype(np.int64) + np.repeat([b for _, _, b, _ in pieces], sizes)
    limit = np.repeat([end for _, _, _, end in pieces], sizes)
    first = int(off[0])
    if first + 4 > limit[0]:
        return None
    (length,) = struct.unpack_from("<I", buffer.data, first)
    width = 8 + length
    if bool((off + width > limit).any()):
        return None
    try:
        fields = header_fields(buffer[first + 4 : first + 4 + length].tobytes())
        if field_int(fields, "op", 1) != Op.MESSAGE:
            return None
        if len(fields.get("conn", b"")) != 4 or len(fields.get("time", b"")) != 8:
            return None
        conn_at = 4 + _value_at(buffer.data, first, length, "conn")
        time_at = 4 + _value_at(buffer.data, first, length, "time")
    except (Bag1Error, struct.error):
        return None
    rows = np.ascontiguousarray(gather_rows(buffer, off, width))
    records = rows.reshape(-1).view(_header_dtype(width, conn_at, time_at))
    head = records[0]
    for name in records.dtype.names or ():
        if name.startswith("fixed") and bool((records[name] != head[name]).any()):
            return None
    conns = np.repeat(np.array([conn for conn, _, _, _ in pieces], dtype=np.uint32), sizes)
    if bool((records["conn"] != conns).any()) or bool((records["time"] != entries["time"]).any()):
        return None
    data_len = records["data_len"].astype(np.int64)
    start = off + width
    if bool((start + data_len > limit).any()):
        return None
    log_ns = words[0::3].astype(np.int64) * _NS_PER_S + words[1::3].astype(np.int64)
    return _by_connection(pieces, sizes.tolist(), start, data_len, log_ns)


def _by_connection(
    pieces: list[tuple[int, npt.NDArray[np.void], int, int]],
    sizes: list[int],
    start: Int64Array,
    data_len: Int64Array,
    log_ns: Int64Array,
) -> dict[int, tuple[Int64Array, Int64Array, Int64Array]]:
    """Each connection's rows, chunk after chunk: the pieces' rows brought together at once."""
    spans: dict[int, list[tuple[int, int]]] = {}
    at = 0
    for (conn, _, _, _), n in zip(pieces, sizes, strict=True):
        spans.setdefault(conn, []).append((at, at + n))
        at += n
    if len(spans) == len(pieces):  # one piece each: slices, no copy
        return {c: (start[a:b], data_len[a:b], log_ns[a:b]) for c, ((a, b),) in spans.items()}
    order = np.concatenate([np.arange(a, b) for parts in spans.values() for a, b in parts])
    start, data_len, log_ns = start[order], data_len[order], log_ns[order]
    out: dict[int, tuple[Int64Array, Int64Array, Int64Array]] = {}
    at = 0
    for conn, parts in spans.items():
        n = sum(b - a for a, b in parts)
        out[conn] = (start[at : at + n], data_len[at : at + n], log_ns[at : at + n])
        at += n
    return out


_ENTRY_WORDS = np.dtype({"names": ["time", "offset"], "formats": ["<u8", "<u4"], "offsets": [0, 8]})
"""An index entry with its second and nanosecond as one 8-byte word."""

_WORDS = ((8, "<u8"), (4, "<u4"), (2, "<u2"), (1, "u1"))


@functools.lru_cache(maxsize=64)
def _header_dtype(width: int, conn_at: int, time_at: int) -> np.dtype[np.void]:
    """A message record's first ``width`` bytes: its connection, time, data length, the rest.

    The rest (``fixed*``) as words of 8, 4, 2 and 1 bytes, compared as numbers.
    """
    named = sorted([(conn_at, "conn", "<u4", 4), (time_at, "time", "<u8", 8)])
    named.append((width - 4, "data_len", "<u4", 4))
    names: list[str] = []
    formats: list[str] = []
    offsets: list[int] = []
    at = 0
    for where, name, kind, size in named:
        while at < where:
            step, word = next((n, k) for n, k in _WORDS if n <= where - at)
            names.append(f"fixed{len(names)}")
            formats.append(word)
            offsets.append(at)
            at += step
        names.append(name)
        formats.append(kind)
        offsets.append(where)
        at = where + size
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": width})
