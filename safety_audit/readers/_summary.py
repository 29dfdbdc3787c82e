"""Every message's log time from a recording's index, without decompressing a message.

``info`` needs each topic's log times (its rate, its median period, its gaps). Where the
recording indexes them, they are read from the index alone:

- **MCAP** with an intact summary (the one :class:`~._mcap.McapSource` reads the file through:
  CRC checked, every chunk inside the data section): each chunk's *message index* records,
  one (log time, offset) pair per message and channel, 16 bytes each, read as numpy arrays.
  Every record is checked (opcode, channel, length, times inside its chunk's span), and each
  channel's pairs must add up to its count in the statistics.
- **ROS 1** bags with a sound index (the one :mod:`._ros1_scan` read at opening): the *index
  data* records after each chunk, one (time, offset) entry per message and connection, 12
  bytes each, which must add up to the counts the reader found at opening.
- **ROS 2** bag directories with ``metadata.yaml`` (read through the bounded reader of
  :mod:`._bag2_metadata`) and uncompressed storage: each ``.mcap`` file's message indexes as
  above, or each ``.db3`` file's ``timestamp`` column (no payload is read). The per-topic
  counts must equal the reader's.

Anything else, or anything that does not check out, gives None, and the caller reads every
message (a progress bar on a terminal). A missing or damaged index is never a finding here: the
reader's own integrity records say what is wrong with the file. What no check can see is an
index that lies consistently (no checksum covers MCAP message indexes or ROS 1 index records):
a time changed inside its chunk's span is taken as written, as ``mcap info`` takes it; the audit
reads the messages themselves.
"""

from __future__ import annotations

import itertools
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np
import numpy.typing as npt

from safety_audit.readers._bounded import CutError, FormatError, Op, read_at
from safety_audit.readers._mcap import McapSource
from safety_audit.readers._source import LogSource
from safety_audit.tables import distinct

if TYPE_CHECKING:  # the bag readers are imported when a bag is open (they are, by then)
    from safety_audit.readers._ros1_scan import Bag1
    from safety_audit.readers._rosbag import BagSource

__all__ = ["IndexedTimes", "indexed_times"]

Int64Array = npt.NDArray[np.int64]

_MESSAGE_INDEX_OP = 0x07
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel id, pairs' bytes
_PAIR = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])
_NS_PER_S = 1_000_000_000
_ROWS = 1 << 16


@dataclass(frozen=True, slots=True)
class IndexedTimes:
    """Log times of every message, per topic, read from the recording's index.

    Attributes:
        source: What they were read from, for people (``MCAP summary and message indexes``...).
        times: Topic to its messages' log times, sorted. [ns]
    """

    source: str
    times: Mapping[str, Int64Array]


class _NoIndexError(Exception):
    """The index is not there, or does not check out: read every message instead."""


def indexed_times(source: LogSource) -> IndexedTimes | None:
    """Every message's log time from the index of an open recording; None to scan instead."""
    try:
        if isinstance(source, McapSource):
            return _mcap(source)
        if source.format == "mcap":
            return None
        from safety_audit.readers._rosbag import BagSource  # noqa: PLC0415

        if isinstance(source, BagSource) and source.format == "ros1":
            return _ros1(source)
        if isinstance(source, BagSource) and source.path.is_dir():
            return _ros2(source)
    except (_NoIndexError, CutError, FormatError, OSError, ValueError, struct.error):
        return None
    except Exception:  # a hostile index raises anything: the scan reads (or reports) the file
        return None
    return None


def _sorted(times: Int64Array) -> Int64Array:
    """The times in order (chunk by chunk they mostly are: checking is cheaper than sorting)."""
    if len(times) < 2 or bool(np.all(times[1:] >= times[:-1])):
        return times
    return np.sort(times, kind="stable")


def _checked(
    times: dict[str, list[Int64Array]], counts: Mapping[str, int]
) -> dict[str, Int64Array]:
    """Sorted times per topic; they must number what the reader counted, topic by topic."""
    out = {topic: _sorted(np.concatenate(parts)) for topic, parts in times.items() if parts}
    if {t: len(v) for t, v in out.items() if len(v)} != {t: n for t, n in counts.items() if n}:
        raise _NoIndexError("the index does not count what the reader counted")
    return out


# --- MCAP -----------------------------------------------------------------------------------


def _mcap_times(source: McapSource) -> dict[str, list[Int64Array]]:
    summary = source.summary
    if summary is None or summary.statistics is None:
        raise _NoIndexError("no usable summary")
    expected = summary.statistics.channel_message_counts
    found: dict[int, int] = {}
    times: dict[str, list[Int64Array]] = {}
    with source.path.open("rb") as file:
        size = file.seek(0, 2)
        for chunk in summary.chunk_indexes:
            base = chunk.chunk_start_offset + chunk.chunk_length
            if not chunk.message_index_offsets:
                continue  # an empty chunk, or one without indexes: the counts below tell
            block = read_at(file, size, base, chunk.message_index_length)
            own = [
                (cid, _message_index(block, offset - base, cid))
                for cid, offset in chunk.message_index_offsets.items()
            ]
            every = np.concatenate([stamps for _, stamps in own])
            if chunk.message_end_time >= 2**63:
                raise _NoIndexError("a chunk ends past 2^63 ns")
            if len(every) and (
                int(every.min()) != chunk.message_start_time
                or int(every.max()) != chunk.message_end_time
            ):
                raise _NoIndexError("message index times that do not span their chunk's")
            for cid, stamps in own:
                found[cid] = found.get(cid, 0) + len(stamps)
                times.setdefault(summary.channels[cid].topic, []).append(stamps.view(np.int64))
    if {c: n for c, n in found.items() if n} != {c: n for c, n in expected.items() if n}:
        raise _NoIndexError("message indexes do not count what the statistics count")
    return times


def _message_index(block: bytes, at: int, cid: int) -> npt.NDArray[np.uint64]:
    """The log times of one message index record at ``at`` of a chunk's index block."""
    if at < 0 or at + _MESSAGE_INDEX_HEAD.size > len(block):
        raise _NoIndexError("a message index offset outside its chunk's index block")
    opcode, length, channel, pairs = _MESSAGE_INDEX_HEAD.unpack_from(block, at)
    body = at + _MESSAGE_INDEX_HEAD.size
    if opcode != _MESSAGE_INDEX_OP or channel != cid or length != 6 + pairs or pairs % 16:
        raise _NoIndexError("a malformed message index record")
    if body + pairs > len(block):
        raise _NoIndexError("a message index record past its chunk's index block")
    # Unsigned: the chunk's span (checked by the caller, under 2^63) bounds every time.
    return np.frombuffer(block, dtype=_PAIR, count=pairs // 16, offset=body)["log_time"]


def _mcap(source: McapSource) -> IndexedTimes:
    counts = {topic: n for topic, (_, n) in source.topics.items()}
    return IndexedTimes("MCAP summary and message indexes", _checked(_mcap_times(source), counts))


# --- ROS 1 ----------------------------------------------------------------------------------


def _ros1(source: BagSource) -> IndexedTimes:
    bag = source.ros1_index
    if bag is None:
        raise _NoIndexError("no sound index")
    with source.path.open("rb") as stream:
        times = _ros1_times(stream, bag)
    counts = {topic: n for topic, (_, n) in source.topics.items()}
    return IndexedTimes("ROS 1 bag index", _checked(times, counts))


def _ros1_times(stream: BinaryIO, bag: Bag1) -> dict[str, list[Int64Array]]:
    """Each connection's index entries, after each chunk, as :func:`count_entries` walks them."""
    from safety_audit.readers._ros1_scan import _File, _index_record  # noqa: PLC0415

    file = _File(stream)
    topic_of = {c.id: c.topic for c in bag.connections}
    times: dict[str, list[Int64Array]] = {}
    for info in bag.chunks:
        _, data_at, data_len = file.record(info.pos, Op.CHUNK)
        pos = data_at + data_len
        for _ in range(len(set(info.connections))):
            _, conn, count, entries_len = _index_record(file, pos)
            if conn not in topic_of or conn not in info.connections:
                raise _NoIndexError("an index record of a connection the chunk does not list")
            at = pos + 8 + 47  # past the header length, the 47-byte header and the data length
            entries = np.frombuffer(file.read(at, entries_len), dtype=_ENTRY, count=count)
            stamps = entries["sec"].astype(np.int64) * _NS_PER_S + entries["nsec"]
            if count and (int(stamps.min()) < info.start_ns or int(stamps.max()) >= info.stop_ns):
                raise _NoIndexError("an index entry outside its chunk's span")
            times.setdefault(topic_of[conn], []).append(stamps)
            pos = at + entries_len
    return times


# --- ROS 2 ----------------------------------------------------------------------------------


def _ros2(source: BagSource) -> IndexedTimes:
    import apsw  # noqa: PLC0415

    from safety_audit.readers._bag2_metadata import MetadataError, read_metadata  # noqa: PLC0415
    from safety_audit.readers._sqlite_scan import Bag2Error, open_bag2  # noqa: PLC0415

    folder = source.path
    if not (folder / "metadata.yaml").is_file():
        raise _NoIndexError("no metadata.yaml")
    try:
        meta = read_metadata(folder)
    except MetadataError:
        raise _NoIndexError("unreadable metadata.yaml") from None
    if meta.compression_mode:
        raise _NoIndexError("compressed storage")
    counts = {topic: n for topic, (_, n) in source.topics.items()}
    files = [folder / name for name in meta.relative_file_paths]
    times: dict[str, list[Int64Array]] = {}
    if meta.storage_identifier == "mcap" and all(p.suffix == ".mcap" for p in files):
        for file in files:
            with McapSource(file) as part:
                for topic, parts in _mcap_times(part).items():
                    times.setdefault(topic, []).extend(parts)
        return IndexedTimes("rosbag2 metadata and MCAP message indexes", _checked(times, counts))
    if meta.storage_identifier == "sqlite3":
        try:
            bag = open_bag2(folder)
            for db3 in bag.storages:
                for topic, parts in _sqlite_times(db3.path, db3.topics).items():
                    times.setdefault(topic, []).extend(parts)
        except (Bag2Error, apsw.Error):
            raise _NoIndexError("sqlite storage not read") from None
        return IndexedTimes("rosbag2 metadata and sqlite timestamps", _checked(times, counts))
    raise _NoIndexError("other storage")


def _sqlite_times(path: Path, topics: Mapping[int, tuple[str, str]]) -> dict[str, list[Int64Array]]:
    """Each topic's ``timestamp`` column, no payload read (the same connection flags as rows)."""
    import apsw  # noqa: PLC0415

    connection = apsw.Connection(
        f"file:{path}?immutable=1", flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI
    )
    times: dict[str, list[Int64Array]] = {}
    try:
        cursor = connection.execute("SELECT topic_id, timestamp FROM messages")
        while rows := list(itertools.islice(cursor, _ROWS)):
            ids, stamps = zip(*rows, strict=True)
            if set(map(type, ids)) | set(map(type, stamps)) != {int}:
                raise _NoIndexError("a row of another type")
            tid = np.fromiter(ids, dtype=np.int64, count=len(ids))
            log_ns = np.fromiter(stamps, dtype=np.int64, count=len(stamps))
            if log_ns.min() < 0:
                raise _NoIndexError("a negative log time")
            for topic_id in distinct(tid).tolist():
                if topic_id not in topics:
                    raise _NoIndexError("a row of no topic")  # the reader skips and records it
                times.setdefault(topics[topic_id][0], []).append(log_ns[tid == topic_id])
    finally:
        connection.close()
    return times
