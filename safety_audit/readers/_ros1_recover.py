"""ROS 1 bags read bounded: rosbags' reader with bounded chunks, and recovery without the index.

A ROS 1 bag's index (the connection and chunk-info records at its end, and the index records
after each chunk) is checked here (:func:`ros1_index_problem`) before rosbags reads it: every
length must fit in the file, so a damaged length field cannot make rosbags allocate gigabytes.
A bag whose index is missing (the recorder was killed), cut off or damaged is read record by
record from its start instead (:class:`Ros1Scan`), as ``rosbag reindex`` would: the messages
before the damage are kept and the loss is recorded.

:class:`Ros1Reader` is rosbags' ROS 1 reader with every chunk decompressed through the bounded
decompressor, a chunk that cannot be decompressed skipped rather than ending the reading.
"""

from __future__ import annotations

import functools
import io
import os
import struct
from collections.abc import Callable, Collection, Generator, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, NamedTuple

from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag1,
    MessageDefinition,
    MessageDefinitionFormat,
)
from rosbags.rosbag1 import Reader as _RosbagsRos1Reader
from rosbags.rosbag1.reader import Chunk as _Ros1Chunk
from rosbags.rosbag1.reader import Header as _Ros1Header
from rosbags.rosbag1.reader import RecordType as _Ros1RecordType
from rosbags.typesys.msg import normalize_msgtype

from safety_audit.readers._bounded import (
    ROS1_MAGIC,
    CutError,
    Op,
    RecordError,
    field_int,
    header_fields,
    read_at,
)
from safety_audit.readers._decode import (
    CHUNK_SLACK,
    CorruptChunkError,
    decompress_bounded,
    decompression_limit,
    limit_error,
)
from safety_audit.readers._ros1_scan import ROS1_COMPRESSIONS
from safety_audit.readers._source import read_error
from safety_audit.readers._types import IntegrityIssue, IntegrityKind

if TYPE_CHECKING:
    from rosbags.interfaces.typing import RPath

__all__ = [
    "BagFile",
    "Ros1Reader",
    "Ros1Scan",
    "chunk_problem",
    "ros1_index_problem",
]

_U32 = struct.Struct("<I")
_TIME = struct.Struct("<II")  # sec, nsec
_LZ4_MAGIC = b"\x04\x22\x4d\x18"
_LZ4_CONTENT_SIZE_FLAG = 0x08
_NS_PER_S = 1_000_000_000


class Ros1Reader(_RosbagsRos1Reader):
    """rosbags' ROS 1 reader, decompressing each chunk through the bounded decompressor.

    rosbags decompresses a whole chunk with ``bz2.decompress`` or ``lz4.frame.decompress``,
    with no bound: a chunk of a few hundred kilobytes that expands to gigabytes would take the
    machine down. Here every chunk decompresses to exactly the size its record declares, never
    past :func:`~safety_audit.readers._decode.decompression_limit`, or fails with
    :class:`~safety_audit.readers._decode.CorruptChunkError`.

    Such a chunk is skipped, not the end of reading: its messages are left out, the reading goes
    on with the next chunk, and ``on_bad`` hears of it.

    Args:
        path: The bag.
        on_bad: Called with a skipped chunk's file offset, the cause, and the log time reading
            had reached (ns).
    """

    def __init__(
        self, path: str | RPath, on_bad: Callable[[int, str, int], None] | None = None
    ) -> None:
        super().__init__(path)
        self._on_bad = on_bad
        self._bad: set[int] = set()
        self._failed: int | None = None

    def messages(
        self,
        connections: Collection[Connection] = (),
        start: int | None = None,
        stop: int | None = None,
    ) -> Generator[tuple[Connection, int, bytes], None, None]:
        """Yield rosbags' messages, skipping the chunks that cannot be decompressed."""
        last: int | None = None
        at_last = 0  # messages yielded at the log time ``last``
        while True:
            skip = at_last
            try:
                for conn, t, data in super().messages(
                    connections, start if last is None else last, stop
                ):
                    if t == last and skip:
                        skip -= 1  # yielded before the chunk failed
                        continue
                    at_last = at_last + 1 if t == last else 1
                    last = t
                    yield conn, t, data
            except CorruptChunkError as err:
                pos, self._failed = self._failed, None
                if pos is None or pos in self._bad:
                    raise
                self._bad.add(pos)
                self.current_chunk = (-1, io.BytesIO())  # rosbags closed the one it held
                for index in self.indexes.values():
                    index[:] = [entry for entry in index if entry.chunk_pos != pos]
                if self._on_bad is not None:
                    self._on_bad(pos, str(err), last if last is not None else (start or 0))
                continue
            return

    def read_chunk(self) -> _Ros1Chunk:
        """Read a chunk record header; its decompressor is bounded by the size it declares."""
        assert self.bio is not None
        start = self.bio.tell()
        chunk: _Ros1Chunk = super().read_chunk()
        end = self.bio.tell()
        self.bio.seek(start)
        header = _Ros1Header.read(self.bio, _Ros1RecordType.CHUNK)
        self.bio.seek(end)
        method = header.get_string("compression")
        size = header.get_uint32("size")
        return chunk._replace(decompressor=functools.partial(self._chunk, start, method, size))

    def _chunk(self, pos: int, method: str, size: int, data: bytes) -> bytes:
        try:
            return decompress_bounded(method, data, size)
        except CorruptChunkError:
            self._failed = pos
            raise


# --- ROS 1 bags, record by record -----------------------------------------------------------------


class _BagRecord(NamedTuple):
    """One ROS 1 record: its header fields and where its data lies."""

    fields: dict[str, bytes]
    op: int
    data_at: int
    data_length: int

    @property
    def end(self) -> int:
        """Offset just past the record (past the file's end for a record cut short)."""
        return self.data_at + self.data_length


def _field_time(fields: dict[str, bytes], name: str) -> int:
    value = fields.get(name)
    if value is None or len(value) != 8:
        raise RecordError(f"no time field {name!r}")
    sec, nsec = _TIME.unpack(value)
    return int(sec) * _NS_PER_S + int(nsec)


def _field_text(fields: dict[str, bytes], name: str) -> str:
    value = fields.get(name)
    if value is None:
        raise RecordError(f"no field {name!r}")
    return value.decode("utf-8", "replace")


def _record_in(data: bytes, pos: int) -> tuple[_BagRecord, bytes]:
    """Parse the record at ``pos`` of an in-memory buffer (a chunk); return it and its data.

    Raises:
        CutError: The record runs past the end of ``data``.
        RecordError: It is malformed.
    """
    if pos + 4 > len(data):
        raise CutError("a record's header length runs past the chunk")
    (header_length,) = _U32.unpack_from(data, pos)
    at = pos + 4 + header_length
    if at + 4 > len(data):
        raise CutError(f"a record header of {header_length} bytes runs past the chunk")
    fields = header_fields(data[pos + 4 : at])
    (data_length,) = _U32.unpack_from(data, at)
    if at + 4 + data_length > len(data):
        raise CutError(f"a record's {data_length} data bytes run past the chunk")
    record = _BagRecord(fields, field_int(fields, "op", 1), at + 4, data_length)
    return record, data[at + 4 : at + 4 + data_length]


class BagFile:
    """Bounded reads of a ROS 1 bag: nothing is read or allocated past the end of the file."""

    def __init__(self, file: BinaryIO) -> None:
        self.file = file
        self.size = os.fstat(file.fileno()).st_size

    def read(self, pos: int, n: int) -> bytes:
        """Read ``n`` bytes at ``pos``.

        Raises:
            CutError: The file is shorter.
        """
        return read_at(self.file, self.size, pos, n)

    def record(self, pos: int) -> _BagRecord:
        """The record at ``pos``; its data may run past the end of the file (check ``end``).

        Raises:
            CutError: Its header runs past the end of the file.
            RecordError: Its header is malformed.
        """
        (header_length,) = _U32.unpack(self.read(pos, 4))
        if header_length > self.size - pos - 8:
            raise CutError(
                f"a record header of {header_length} bytes at byte {pos} runs past the end"
            )
        fields = header_fields(self.read(pos + 4, header_length))
        (data_length,) = _U32.unpack(self.read(pos + 4 + header_length, 4))
        return _BagRecord(fields, field_int(fields, "op", 1), pos + 8 + header_length, data_length)

    def whole(self, pos: int, op: int, limit: int | None = None) -> _BagRecord:
        """The record at ``pos``, which must be an ``op`` record ending by ``limit``.

        Raises:
            CutError: It runs past ``limit`` (the end of the file by default).
            RecordError: It is malformed or another kind of record.
        """
        record = self.record(pos)
        if record.op != op:
            raise RecordError(
                f"expected a record of op {op:#04x} at byte {pos}, found {record.op:#04x}"
            )
        if record.end > (self.size if limit is None else limit):
            raise CutError(f"the record at byte {pos} runs past byte {limit or self.size}")
        return record


def ros1_index_problem(bag: BagFile) -> tuple[IntegrityKind, str] | None:
    """Why the bag's index cannot be handed to rosbags, or None when every length in it fits.

    The kind says whether the bag looks cut short (TRUNCATED) or damaged (UNREADABLE).
    """
    try:
        header = bag.whole(len(ROS1_MAGIC), Op.BAG_HEADER)
        index_pos = field_int(header.fields, "index_pos", 8)
        conn_count = field_int(header.fields, "conn_count", 4)
        chunk_count = field_int(header.fields, "chunk_count", 4)
    except (CutError, RecordError) as err:
        return IntegrityKind.UNREADABLE, f"its bag header is unreadable ({err})"
    if index_pos == 0:
        return IntegrityKind.TRUNCATED, "it has no index: its recorder did not close it"
    if index_pos > bag.size:
        return (
            IntegrityKind.TRUNCATED,
            f"its index should start at byte {index_pos}, past the end of the file",
        )
    if index_pos < header.end:
        return IntegrityKind.UNREADABLE, f"its index position {index_pos} points into its header"
    try:
        pos = index_pos
        for _ in range(conn_count):
            record = bag.whole(pos, Op.CONNECTION)
            header_fields(bag.read(record.data_at, record.data_length))
            pos = record.end
        chunks: list[tuple[int, int]] = []
        for _ in range(chunk_count):
            record = bag.whole(pos, Op.CHUNK_INFO)
            count = field_int(record.fields, "count", 4)
            if field_int(record.fields, "ver", 4) != 1 or record.data_length != 8 * count:
                raise RecordError(f"the chunk info record at byte {pos} is malformed")
            chunks.append((field_int(record.fields, "chunk_pos", 8), count))
            pos = record.end
        for chunk_pos, count in chunks:
            pos = _check_chunk(bag, chunk_pos, index_pos)
            for _ in range(count):
                record = bag.whole(pos, Op.INDEX, index_pos)
                entries = field_int(record.fields, "count", 4)
                if field_int(record.fields, "ver", 4) != 1 or record.data_length != 12 * entries:
                    raise RecordError(f"the index record at byte {pos} is malformed")
                pos = record.end
    except CutError as err:
        return IntegrityKind.TRUNCATED, f"its index is cut short ({err})"
    except RecordError as err:
        return IntegrityKind.UNREADABLE, f"its index is damaged ({err})"
    return None


def _check_chunk(bag: BagFile, pos: int, limit: int) -> int:
    """Check the chunk record at ``pos`` as the index lists it; return where it ends."""
    record = bag.whole(pos, Op.CHUNK, limit)
    compression = _field_text(record.fields, "compression")
    size = field_int(record.fields, "size", 4)
    problem = chunk_problem(
        pos, compression, size, record.data_length, lambda n: bag.read(record.data_at, n)
    )
    if problem is not None:
        raise RecordError(problem)
    return record.end


def chunk_problem(
    pos: int, compression: str, size: int, data_length: int, head: Callable[[int], bytes]
) -> str | None:
    """What is wrong with a chunk record's fields, as every ROS 1 reader here checks them.

    Args:
        pos: Where the record is in the file (for the message). [bytes]
        compression: Its ``compression`` field.
        size: Its ``size`` field, the decompressed size it declares. [bytes]
        data_length: The length of its data. [bytes]
        head: Reads the first ``n`` bytes of its data (an lz4 frame's declared size).

    Returns:
        One line, or None when the chunk may be read.
    """
    if compression not in ROS1_COMPRESSIONS:
        return f"the chunk at byte {pos} has unknown compression {compression!r}"
    if size > decompression_limit():
        return f"the chunk at byte {pos} {limit_error(size, declared=True)}"
    if data_length > decompression_limit() + CHUNK_SLACK:
        what = limit_error(data_length, declared=True)
        return f"the chunk at byte {pos} (its compressed data) {what}"
    if compression == "none" and size != data_length:
        return f"the uncompressed chunk at byte {pos} declares {size} bytes but holds {data_length}"
    if compression == "lz4" and data_length >= 14:
        frame = head(14)
        if frame[:4] == _LZ4_MAGIC and frame[4] & _LZ4_CONTENT_SIZE_FLAG:
            declared = int.from_bytes(frame[6:14], "little")
            if declared != size:
                return f"the lz4 chunk at byte {pos} declares {declared} bytes, its record {size}"
    return None


def _ros1_topic(name: str) -> str:
    """A topic name with empty path segments dropped (``//a//b`` becomes ``/a/b``)."""
    lead = "/" if name.startswith("/") else ""
    return lead + "/".join(part for part in name.split("/") if part)


class Ros1Scan:
    """A ROS 1 bag read record by record from its start, without its index.

    Args:
        bag: The open file.
        path: The bag, for error messages.
        problem: Why its index is not used.

    Raises:
        LogReadError: Not even the bag header record can be read.
    """

    def __init__(self, bag: BagFile, path: Path, problem: str) -> None:
        self._bag = bag
        self._problem = problem
        self._by_id: dict[int, Connection] = {}
        self._bad_chunks: list[tuple[int, str, int | None]] = []
        self._first_ns: int | None = None
        self._orphans = 0
        self._stop: tuple[bool, int, str] | None = None
        try:
            header = bag.whole(len(ROS1_MAGIC), Op.BAG_HEADER)
        except (CutError, RecordError) as err:
            hint = (
                "a ROS 1 bag header is unreadable, as in a truncated or damaged recording "
                f"({err}); `rosbag reindex` may recover it"
            )
            raise read_error(path, hint) from None
        self._first = header.end

    @property
    def connections(self) -> list[Connection]:
        """The connections found so far, by id."""
        return [self._by_id[cid] for cid in sorted(self._by_id)]

    @property
    def orphans(self) -> int:
        """Messages of the last pass whose connection was not known when they were read."""
        return self._orphans

    def close(self) -> None:
        """Close the file."""
        self._bag.file.close()

    def messages(self) -> Iterator[tuple[int, int, bytes]]:
        """Yield (connection id, log time, payload) in file order, up to the first damage."""
        self._bad_chunks = []
        self._orphans = 0
        self._stop = None
        self._first_ns = None
        last_ns: int | None = None
        pos = self._first
        size = self._bag.size
        while pos < size:
            try:
                record = self._bag.record(pos)
            except CutError as err:
                self._stop = (True, pos, str(err))
                break
            except RecordError as err:
                self._stop = (False, pos, f"unrecognisable bytes: {err}")
                break
            cut = record.end > size
            if record.op == Op.CHUNK:
                for cid, t, data in self._chunk(pos, record, cut=cut, last_ns=last_ns):
                    if self._first_ns is None:
                        self._first_ns = t
                    last_ns = t
                    yield cid, t, data
            elif record.op == Op.CONNECTION and not cut:
                self._connection(record.fields, self._bag.read(record.data_at, record.data_length))
            elif record.op == Op.MESSAGE and not cut:
                message = self._message(
                    record.fields, self._bag.read(record.data_at, record.data_length)
                )
                if message is not None:
                    if self._first_ns is None:
                        self._first_ns = message[1]
                    last_ns = message[1]
                    yield message
            elif record.op not in (Op.INDEX, Op.CHUNK_INFO, Op.BAG_HEADER, Op.CHUNK):
                self._stop = (False, pos, f"a record of unknown op {record.op:#04x}")
                break
            if cut:
                self._stop = (
                    True,
                    pos,
                    f"a record of {record.data_length} data bytes is cut short",
                )
                break
            pos = record.end

    def _chunk(
        self, pos: int, record: _BagRecord, *, cut: bool, last_ns: int | None
    ) -> Iterator[tuple[int, int, bytes]]:
        """The messages of one chunk (of its first part, when the file ends inside it)."""
        size = self._bag.size
        try:
            compression = _field_text(record.fields, "compression")
            declared = field_int(record.fields, "size", 4)
            if record.data_length > decompression_limit() + CHUNK_SLACK:
                raise CorruptChunkError(
                    f"its compressed data {limit_error(record.data_length, declared=True)}"
                )
            raw = self._bag.read(record.data_at, min(record.data_length, size - record.data_at))
            data = decompress_bounded(compression, raw, declared, partial=cut)
        except (RecordError, CorruptChunkError) as err:
            if not cut:
                self._bad_chunks.append((pos, str(err), last_ns))
            return
        at = 0
        while at < len(data):
            try:
                inner, payload = _record_in(data, at)
            except CutError as err:
                if not cut:
                    self._bad_chunks.append((pos, str(err), last_ns))
                return
            except RecordError as err:
                self._bad_chunks.append((pos, str(err), last_ns))
                return
            if inner.op == Op.CONNECTION:
                self._connection(inner.fields, payload)
            elif inner.op == Op.MESSAGE:
                message = self._message(inner.fields, payload)
                if message is not None:
                    last_ns = message[1]
                    yield message
            at = inner.end

    def _connection(self, fields: dict[str, bytes], data: bytes) -> None:
        try:
            cid = field_int(fields, "conn", 4)
            if cid in self._by_id:
                return
            described = header_fields(data)
            topic = _ros1_topic(_field_text(fields, "topic"))
            msgtype = normalize_msgtype(_field_text(described, "type"))
            definition = described.get("message_definition", b"").decode("utf-8", "replace")
            digest = described.get("md5sum", b"").decode("ascii", "replace")
            callerid = described.get("callerid")
            latching = described.get("latching", b"").decode("ascii", "replace")
        except RecordError:
            return  # its messages count as orphans
        self._by_id[cid] = Connection(
            cid,
            topic,
            msgtype,
            MessageDefinition(MessageDefinitionFormat.MSG, definition),
            digest,
            0,
            ConnectionExtRosbag1(
                None if callerid is None else callerid.decode("utf-8", "replace"),
                int(latching) if latching.isdigit() else None,
            ),
            None,
        )

    def _message(self, fields: dict[str, bytes], data: bytes) -> tuple[int, int, bytes] | None:
        try:
            cid = field_int(fields, "conn", 4)
            t = _field_time(fields, "time")
        except RecordError:
            self._orphans += 1
            return None
        if cid not in self._by_id:
            self._orphans += 1
            return None
        return cid, t, data

    def issues(self, kind: IntegrityKind, read: int, last_ns: int) -> list[IntegrityIssue]:
        """The findings of the last full pass of :meth:`messages`."""
        size = self._bag.size
        out: list[IntegrityIssue] = []
        if self._stop is not None and self._stop[0]:
            kind = IntegrityKind.TRUNCATED
        if self._stop is None:
            where = "to the end of the file"
        else:
            cut, pos, why = self._stop
            what = "ends early" if cut else "is damaged"
            where = f"up to where the file {what}, near byte {pos} of {size} ({why})"
        detail = (
            f"the bag's index cannot be used: {self._problem}; {read} messages were read "
            f"record by record {where}; the rest is lost, and `rosbag reindex` may recover more"
        )
        out.append(IntegrityIssue(kind, "", last_ns, last_ns, detail))
        first_ns = self._first_ns or 0
        for pos, why, t in self._bad_chunks:
            at = first_ns if t is None else t  # damage before the first message: dated by it
            detail = f"a chunk at byte {pos} cannot be read ({why}); its messages are skipped"
            out.append(IntegrityIssue(IntegrityKind.UNREADABLE, "", at, at, detail))
        if self._orphans:
            detail = (
                f"{self._orphans} messages whose connection record is missing or damaged "
                "are skipped"
            )
            out.append(IntegrityIssue(IntegrityKind.UNREADABLE, "", last_ns, last_ns, detail))
        return out
