"""Indexed MCAP files scanned chunk by chunk with numpy, for the channels asked for only.

The ``mcap`` library's indexed reader (what the library path uses) reads every chunk whose
chunk index lists a wanted channel, validates its CRC, breaks it up record by record in Python
and yields the wanted channels' messages in (log time, chunk offset, position) order. This
scanner reads the same chunks and gives the same messages, without a Python step per message:
the chunk's message index records give every message record's offset, and numpy gathers their
lengths, channels and log times at once.

A message index is only trusted when it accounts for the whole chunk: the indexed message
records of all channels, and the records between them (schemas, channels, unknown records,
walked one by one), must tile the decompressed chunk exactly as the library's record-by-record
walk would. Anything else (a chunk without message indexes, an unindexed message, a bad CRC, a
failing decompression, a record that runs past its chunk, a log time past 2**63) raises
:class:`ScanError`, and the caller reads the file through the library, which handles damage.
"""

from __future__ import annotations

import struct
import sys
import threading
from collections import deque
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextvars import copy_context
from dataclasses import dataclass, field
from functools import lru_cache
from io import BytesIO
from typing import BinaryIO

import numpy as np
import numpy.typing as npt
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, ChunkIndex, Schema

from safety_audit.readers._crc import crc32
from safety_audit.readers._decode import (
    CorruptChunkError,
    decompress_bounded,
    decompress_into,
    decompression_limit,
)
from safety_audit.readers._fastcdr import gather_rows

__all__ = ["ChannelRows", "ChunkGroup", "ChunkScan", "ScanError", "scan_chunks"]

Int64Array = npt.NDArray[np.int64]
U8Array = npt.NDArray[np.uint8]

_OP_SCHEMA = 0x03
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_MESSAGE_INDEX = 0x07
_RECORD_HEAD = 9  # opcode and uint64 length
_MESSAGE_FIXED = 22  # channel id, sequence, log time, publish time
_GROUP_BYTES = 8 << 20
"""Decompressed bytes per group. Each group costs every wanted topic one vectorised decode:
8 MiB took the 1-hour benchmark mission's main thread from 0.54 s to 0.37 s of CPU (against
4 MiB), for 20 MB more peak memory (16 MiB: 0.30 s, for 35 MB more)."""
_READ_AHEAD = 4
"""Groups the worker may decompress before the caller asks for its first: it keeps working
while the caller builds its decoders (the first 30 ms of a one-hour audit). Early in the read,
when no signal is decoded yet, so the peak of memory is not raised by it."""
_AHEAD = 1
"""Groups the worker may have decompressed (or be decompressing) beyond the one the caller
decodes, once the caller has asked for its first: more in flight at the end of the read, when
the signals are decoded, made the 1-hour audit's peak 130 to 153 MB from run to run, for
nothing measurable in time."""
_EMPTY_RUN = 1024
"""Consecutive empty records past which a chunk is taken as damage (zeroed or forged data)."""
_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
_MESSAGE_HEAD = np.dtype(
    {
        "names": ["opcode", "length", "channel", "log_time"],
        "formats": ["u1", "<u8", "<u2", "<u8"],
        "offsets": [0, 1, 9, 15],
        "itemsize": _RECORD_HEAD + _MESSAGE_FIXED,
    }
)
"""A message record's opcode, length, channel id and log time, as one record is laid out."""


class ScanError(Exception):
    """The file cannot be scanned safely; read it through the library instead."""


@dataclass(slots=True)
class ChannelRows:
    """Where one channel's messages are in a group's buffer, in file order (chunk by chunk).

    Attributes:
        starts: Payload offsets in the group buffer.
        sizes: Payload sizes. [B]
        log_ns: Log times. [ns]
        chunk_offsets: File offset of each message's chunk (the library's tie-break).
        record_offsets: Offset of each message record inside its chunk (the next tie-break).
    """

    starts: Int64Array
    sizes: Int64Array
    log_ns: Int64Array
    chunk_offsets: Int64Array
    record_offsets: Int64Array


@dataclass(slots=True)
class ChunkGroup:
    """Consecutive decompressed chunks in one buffer, and the wanted channels' rows in it."""

    buffer: U8Array
    rows: dict[int, ChannelRows] = field(default_factory=dict)


def _parse_chunk(
    raw: bytes, index: ChunkIndex, out: memoryview | None = None
) -> tuple[bytes | memoryview, int]:
    """Decompress the chunk record at the start of ``raw``; check its size and CRC.

    Only what every reader of the library path reads the same way is accepted: stored, zstd
    and lz4 chunks that decompress to exactly the size they declare. With ``out``, the chunk
    decompresses into the start of it (a group's buffer, which keeps a byte of room past the
    chunk: see `decompress_into`), and the part it filled is returned.
    """
    try:
        if raw[0] != _OP_CHUNK:
            raise ScanError("not a chunk record")
        (length,) = struct.unpack_from("<Q", raw, 1)
        if _RECORD_HEAD + length != index.chunk_length:
            raise ScanError("chunk length disagrees with its index")
        pos = _RECORD_HEAD + 24
        (crc, name_len) = struct.unpack_from("<II", raw, pos)
        pos += 8
        compression = raw[pos : pos + name_len].decode()
        pos += name_len
        (records_len,) = struct.unpack_from("<Q", raw, pos)
        pos += 8
        if pos + records_len != _RECORD_HEAD + length:
            raise ScanError("chunk records do not fill the chunk")
        (uncompressed,) = struct.unpack_from("<Q", raw, _RECORD_HEAD + 16)
        if uncompressed > decompression_limit():
            raise ScanError("chunk declares a size over the decompression limit")
        records = raw[pos : pos + records_len]
        if compression not in ("", "none", "zstd", "lz4"):
            raise ScanError(f"chunk compression {compression!r}")
        # Bounded: a damaged size (or a zstd frame without one) must not reserve memory.
        data: bytes | memoryview
        if out is None:
            data = decompress_bounded(compression, records, uncompressed)
        elif uncompressed >= len(out):  # the buffer keeps one byte past every chunk's end
            raise ScanError("chunk larger than its index says")
        else:
            data = decompress_into(compression, records, out, uncompressed)
    except ScanError:
        raise
    except CorruptChunkError as err:
        raise ScanError(f"chunk at {index.chunk_start_offset}: {err}") from None
    except Exception as err:  # struct, slicing and text errors of a damaged record
        raise ScanError(f"chunk at {index.chunk_start_offset}: {err}") from None
    if crc != 0 and crc32(data) != crc:
        raise ScanError("chunk CRC mismatch")
    return data, _RECORD_HEAD + length


def _message_indexes(raw: bytes, index: ChunkIndex) -> dict[int, npt.NDArray[np.void]]:
    """Every channel's message index entries of the chunk."""
    out: dict[int, npt.NDArray[np.void]] = {}
    for cid, absolute in index.message_index_offsets.items():
        at = absolute - index.chunk_start_offset
        if at < index.chunk_length or at + 15 > len(raw) or raw[at] != _OP_MESSAGE_INDEX:
            raise ScanError("message index record not where the chunk index says")
        (length, channel, size) = struct.unpack_from("<QHI", raw, at + 1)
        if channel != cid or size % 16 or size + 6 != length or at + 15 + size > len(raw):
            raise ScanError("malformed message index record")
        out[cid] = np.frombuffer(raw, dtype=_INDEX_ENTRY, count=size // 16, offset=at + 15)
    return out


@lru_cache(maxsize=256)
def _check_record(opcode: int, body: bytes) -> None:
    """Parse a schema or channel record of a chunk (the same bytes, once: chunks repeat them).

    Parsed the way readers that follow the fields and readers that follow the record's length
    both accept: the fields must fill the record exactly.

    Raises:
        ScanError: The library could not parse it, or it has bytes left over.
    """
    stream = ReadDataStream(BytesIO(body))
    try:
        if opcode == _OP_SCHEMA:
            Schema.read(stream)
        else:
            Channel.read(stream)
    except Exception as err:  # mcap raises assorted errors on bad records
        raise ScanError(f"unreadable record in a chunk: {err}") from None
    if stream.count != len(body):
        raise ScanError("a schema or channel record with bytes left over")


def _walk(data: bytes | memoryview, start: int, stop: int) -> None:
    """Walk the non-message records in ``data[start:stop]`` as the library's chunk walk would.

    Raises:
        ScanError: A message record (not in any message index), or records that do not end
            exactly at ``stop``, or a schema or channel record the library could not parse.
    """
    pos = start
    empty = 0
    while pos < stop:
        if pos + _RECORD_HEAD > len(data):
            raise ScanError("record header past the chunk")
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = pos + _RECORD_HEAD
        if opcode == _OP_MESSAGE:
            raise ScanError("a message record missing from the message index")
        if opcode == 0:
            raise ScanError("a record of reserved opcode 0x00 (zeroed data)")
        empty = empty + 1 if length == 0 else 0
        if empty > _EMPTY_RUN:
            raise ScanError("a run of empty records")
        if body + length > stop:
            raise ScanError("record runs past the next message")
        if opcode in (_OP_SCHEMA, _OP_CHANNEL):
            _check_record(opcode, bytes(data[body : body + length]))
        pos = body + length
    if pos != stop:
        raise ScanError("chunk records do not line up with the message index")


def _index_group(
    data: bytes | memoryview,
    chunks: Sequence[tuple[int, int, Mapping[int, npt.NDArray[np.void]]]],
    wanted: frozenset[int],
) -> dict[int, tuple[Int64Array, Int64Array, Int64Array, Int64Array, Int64Array]]:
    """Check that each chunk's message index tiles it; return the wanted channels' rows.

    Args:
        data: The chunks' records, back to back.
        chunks: Per chunk, in order: where it starts in ``data``, its length, and its
            channels' message index entries.
        wanted: The channels whose rows to return.

    Returns:
        Per wanted channel, its rows in the order the chunks and their indexes list them:
        (chunk numbers, record offsets in their chunk, payload offsets in ``data``, payload
        sizes, log times). Every chunk is checked as on its own, in one pass over the group.

    Raises:
        ScanError: An entry that is not a message record of its channel inside its chunk,
            records that overlap, a message record no entry lists, or other records the
            library's walk of a chunk would refuse.
    """
    u8 = np.frombuffer(data, dtype=np.uint8)
    spans: list[tuple[int, int, int]] = []  # chunk, channel, entries
    pieces: list[npt.NDArray[np.uint64]] = []
    for c, (_, _, entries) in enumerate(chunks):
        for cid, found in entries.items():
            if len(found):
                pieces.append(found["offset"])
                spans.append((c, cid, len(found)))
    if not pieces:
        for start, chunk_length, _ in chunks:
            _walk(data, start, start + chunk_length)
        return {}
    raw_offsets = np.concatenate(pieces) if len(pieces) > 1 else pieces[0]
    counts = [k for _, _, k in spans]
    chunk = np.repeat(np.array([c for c, _, _ in spans], dtype=np.int64), counts)
    lengths = np.array([chunk_length for _, chunk_length, _ in chunks], dtype=np.int64)
    bases = np.array([start for start, _, _ in chunks], dtype=np.int64)
    size = lengths[chunk]  # each entry's chunk length
    if int(raw_offsets.max()) >= 1 << 62:
        raise ScanError("message index offset past the chunk")
    rel = raw_offsets.astype(np.int64)
    if (rel > size - _RECORD_HEAD - _MESSAGE_FIXED).any():
        raise ScanError("message index offset past the chunk")
    off = rel + bases[chunk]
    head = gather_rows(u8, off, _RECORD_HEAD + _MESSAGE_FIXED).reshape(-1).view(_MESSAGE_HEAD)
    if (head["opcode"] != _OP_MESSAGE).any():
        raise ScanError("message index points at a non-message record")
    declared = head["length"]
    if int(declared.max()) >= 1 << 62 or (declared < _MESSAGE_FIXED).any():
        raise ScanError("message record of impossible length")
    length: Int64Array = declared.astype(np.int64)
    if (length > (size - _RECORD_HEAD) - rel).any():
        raise ScanError("message record of impossible length")
    # Each record's channel against the one its index entry lists, and the wanted channels'
    # log times, each in one pass over the group rather than one per chunk and channel.
    listed = np.repeat(np.array([cid for _, cid, _ in spans], dtype=np.int64), counts)
    if (head["channel"] != listed).any():
        raise ScanError("message record of another channel")
    kept = np.repeat(np.array([cid in wanted for _, cid, _ in spans], dtype=np.bool_), counts)
    log_raw = head["log_time"]
    if ((log_raw >= np.uint64(1 << 63)) & kept).any():
        raise ScanError("log time beyond int64")
    payload = off + (_RECORD_HEAD + _MESSAGE_FIXED)
    sizes = length - _MESSAGE_FIXED
    log_ns = log_raw.astype(np.int64)  # wrapped only on channels not kept, never returned
    rows = {}
    for cid in sorted({cid for _, cid, _ in spans} & wanted):
        at = np.flatnonzero(listed == cid)
        rows[cid] = (chunk[at], rel[at], payload[at], sizes[at], log_ns[at])
    # The records in the order of their starts: they are disjoint exactly when each ends at
    # most where the next starts (every length is positive, so a start listed twice overlaps).
    # A record ends inside its chunk, and the chunks lie in order, so one sort of the group
    # orders each chunk's records (none when the index lists them in file order).
    if len(off) > 1 and bool((off[1:] < off[:-1]).any()):
        order = np.argsort(off, kind="stable")
        every, within, ends = off[order], chunk[order], off[order] + _RECORD_HEAD + length[order]
    else:
        every, within, ends = off, chunk, off + _RECORD_HEAD + length
    if (ends[:-1] > every[1:]).any():
        raise ScanError("message records overlap")
    # The other records: before each chunk's first message, between messages, after its last.
    first = np.flatnonzero(np.concatenate([[True], within[1:] != within[:-1]]))
    last = np.concatenate([first[1:] - 1, [len(every) - 1]])
    runs = zip(first.tolist(), last.tolist(), strict=True)
    with_messages = dict(zip(within[first].tolist(), runs, strict=True))
    for c, (start, chunk_length, _) in enumerate(chunks):
        run = with_messages.get(c)
        if run is None:
            _walk(data, start, start + chunk_length)
            continue
        a, b = run
        _walk(data, start, int(every[a]))
        for i in (a + np.flatnonzero(ends[a:b] != every[a + 1 : b + 1])).tolist():
            _walk(data, int(ends[i]), int(every[i + 1]))
        _walk(data, int(ends[b]), start + chunk_length)
    return rows


def scan_chunks(
    stream: BinaryIO,
    chunk_indexes: Sequence[ChunkIndex],
    wanted: frozenset[int],
    group_bytes: int = _GROUP_BYTES,
) -> ChunkScan:
    """The wanted channels' messages, a group of decompressed chunks at a time.

    Reads the chunks whose index lists a wanted channel (the ones the library reads), in file
    order, so each channel's rows come out in file order too. The groups are decompressed and
    indexed on a second thread, ahead of the caller (see `ChunkScan`).

    Raises:
        ScanError: Some chunk cannot be scanned safely: a chunk index, here; a chunk, when
            its group is asked for (before it is given).
    """
    chosen: list[ChunkIndex] = []
    limit = decompression_limit()
    for index in chunk_indexes:
        if not index.message_index_offsets:
            raise ScanError("a chunk without message indexes")
        if wanted.intersection(index.message_index_offsets):
            if index.uncompressed_size > limit:
                raise ScanError("a chunk declares a size over the decompression limit")
            chosen.append(index)
    chosen.sort(key=lambda c: c.chunk_start_offset)
    groups: list[tuple[list[ChunkIndex], int]] = []
    planned: list[ChunkIndex] = []
    planned_bytes = 0
    for index in chosen:
        if index.uncompressed_size >= group_bytes and planned:
            groups.append((planned, planned_bytes))  # a big chunk is a group of its own
            planned, planned_bytes = [], 0
        planned.append(index)
        planned_bytes += index.uncompressed_size
        if planned_bytes >= group_bytes:
            groups.append((planned, planned_bytes))
            planned, planned_bytes = [], 0
    if planned:
        groups.append((planned, planned_bytes))
    return ChunkScan(stream, groups, wanted)


def _read_raw(stream: BinaryIO, index: ChunkIndex) -> bytes:
    """The chunk record and the message index records after it, as the file holds them."""
    stream.seek(index.chunk_start_offset)
    raw = stream.read(index.chunk_length + index.message_index_length)
    if len(raw) < index.chunk_length:
        raise ScanError("chunk past the end of the file")
    return raw


_SWITCH_INTERVAL_S = 0.0005
"""The interpreter's thread switch interval while a scan runs (Python's default is 5 ms). The
worker needs the GIL back after each decompression, CRC and numpy call, about 3,000 times over
a one-hour recording, and waits up to the interval each time the caller is running Python code
(building its decoders, decoding): 0.5 ms took the 1-hour audit from 0.436 to 0.423 s, and from
0.431 to 0.423 s (medians of 12 interleaved pairs); two other, smaller sweeps showed no
difference either way."""
_switching = threading.Lock()
_scans = 0  # scans running in this process
_interval_before = 0.0


def _faster_switching() -> None:
    """Set the scan's switch interval (the first of concurrent scans saves the one in force)."""
    global _scans, _interval_before  # noqa: PLW0603 - one process-wide setting
    with _switching:
        if _scans == 0:
            _interval_before = sys.getswitchinterval()
            sys.setswitchinterval(min(_interval_before, _SWITCH_INTERVAL_S))
        _scans += 1


def _usual_switching() -> None:
    """Put back the switch interval in force before the first scan, once the last one ends."""
    global _scans  # noqa: PLW0603
    with _switching:
        _scans -= 1
        if _scans == 0:
            sys.setswitchinterval(_interval_before)


class ChunkScan:
    """Groups of chunks read and decompressed in order, on a worker thread, ahead of the caller.

    An iterator of `ChunkGroup`, and a context manager: the worker starts at `start` (or on
    entering a ``with`` block, or at the first ``next``), so a caller can prepare its decoding
    while the first groups decompress, and it stops at `close` (on leaving the block, at the
    end, or at the first error).

    The file is read on the caller's thread. The decompression, the CRCs and the message-index
    checks of each group (:func:`_prepared`) run on one worker thread while the caller decodes
    the groups before it: zstd, lz4 and the CRC release the GIL, and numpy does in its larger
    operations (the checks take one pass over each group). The worker keeps up to
    ``_READ_AHEAD`` groups ahead until the caller asks for its first, ``_AHEAD`` after that, as
    long as those and the group the caller holds fit in one unit of
    :func:`decompression_limit` (it runs in a copy of the caller's context, where that budget
    is set); a group that does not fit beside the others is read once the caller is done with
    them. While it runs, the interpreter switches threads every ``_SWITCH_INTERVAL_S``.
    """

    def __init__(
        self,
        stream: BinaryIO,
        groups: Sequence[tuple[list[ChunkIndex], int]],
        wanted: frozenset[int],
    ) -> None:
        self._stream = stream
        self._groups = groups
        self._wanted = wanted
        self._pool: ThreadPoolExecutor | None = None
        self._pending: deque[tuple[Future[ChunkGroup], int]] = deque()
        self._next = 0  # the next group to submit
        self._held = 0  # bytes of the group the caller was last given
        self._asked = False  # whether the caller has asked for a group
        self._done = not groups

    def start(self) -> ChunkScan:
        """Start the worker on the first groups (again: nothing)."""
        if self._pool is None and not self._done:
            _faster_switching()
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-chunks")
            try:
                self._submit()
            except BaseException:  # a chunk past the end of the file: nothing is left running
                self.close()
                raise
        return self

    def __enter__(self) -> ChunkScan:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __iter__(self) -> ChunkScan:
        return self

    def __next__(self) -> ChunkGroup:
        self.start()
        self._asked = True
        self._held = 0  # the caller is done with the group it was given last
        if self._pool is not None:
            self._submit()  # a group that waited for room
        if not self._pending:
            self.close()
            raise StopIteration
        future, size = self._pending.popleft()
        try:
            group = future.result()
            self._held = size
            self._submit()
        except BaseException:
            self.close()
            raise
        return group

    def close(self) -> None:
        """Stop the worker: groups not started are dropped, the one it is on is waited for."""
        self._done = True
        for future, _ in self._pending:
            future.cancel()
        self._pending.clear()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
            _usual_switching()

    def _submit(self) -> None:
        """Read and hand the worker the next groups, as far ahead as they may go."""
        assert self._pool is not None
        limit = decompression_limit()
        ahead = _AHEAD if self._asked else _READ_AHEAD
        while self._next < len(self._groups) and len(self._pending) < ahead:
            indexes, size = self._groups[self._next]
            in_flight = self._held + sum(z for _, z in self._pending)
            if in_flight and in_flight + size > limit:
                break  # after the caller is done with what it holds
            raws = [_read_raw(self._stream, index) for index in indexes]
            work = copy_context().run
            future = self._pool.submit(work, _prepared, raws, indexes, size, self._wanted)
            self._pending.append((future, size))
            self._next += 1


def _prepared(
    raws: list[bytes], indexes: list[ChunkIndex], size: int, wanted: frozenset[int]
) -> ChunkGroup:
    """A group decompressed, and its wanted channels' messages found (on the worker).

    Raises:
        ScanError: As `_decompress_group` and `_read_group` raise it, but raised afresh: the
            error is kept in the worker's future, and a traceback through the frames that
            held the group's buffer would keep that buffer (up to a whole decompression unit)
            alive while the library path reads the file again.
    """
    try:  # no name here holds the buffer: it is gone with the frames of the first error
        return _read_group(indexes, raws, *_decompress_group(raws, indexes, size), wanted)
    except ScanError as err:
        why = str(err)
    raise ScanError(why)


def _decompress_group(
    raws: list[bytes], indexes: list[ChunkIndex], size: int
) -> tuple[U8Array, list[int]]:
    """Decompress the chunks one after the other into one buffer of ``size`` bytes.

    The buffer keeps one byte of room past them, which `decompress_into` needs. A group of
    one chunk is that chunk's own bytes, not copied: a chunk as large as the decompression
    limit takes that much memory once.
    """
    if len(raws) == 1:
        data, _ = _parse_chunk(raws[0], indexes[0])
        if len(data) > size:
            raise ScanError("chunk larger than its index says")
        return np.frombuffer(data, dtype=np.uint8), [len(data)]
    buffer = np.empty(size + 1, dtype=np.uint8)  # room for the byte past the last chunk
    view = buffer.data
    lengths: list[int] = []
    base = 0
    for raw, index in zip(raws, indexes, strict=True):
        data, _ = _parse_chunk(raw, index, view[base:])
        lengths.append(len(data))
        base += len(data)
    return buffer[:base], lengths


def _read_group(
    indexes: list[ChunkIndex],
    raws: list[bytes],
    buffer: U8Array,
    lengths: list[int],
    wanted: frozenset[int],
) -> ChunkGroup:
    """Find the wanted channels' messages in a group's decompressed chunks."""
    chunks = []
    base = 0
    for index, raw, length in zip(indexes, raws, lengths, strict=True):
        chunks.append((base, length, _message_indexes(raw, index)))
        base += length
    starts = np.array([index.chunk_start_offset for index in indexes], dtype=np.int64)
    group = ChunkGroup(buffer)
    for cid, (chunk, rel, payload, sizes, log_ns) in _index_group(
        buffer.data, chunks, wanted
    ).items():
        group.rows[cid] = ChannelRows(payload, sizes, log_ns, starts[chunk], rel)
    return group
