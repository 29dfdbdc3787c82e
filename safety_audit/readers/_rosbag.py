"""ROS 1 bags and ROS 2 bags through rosbags' readers, with typestores built per connection.

rosbags' ``AnyReader`` is not used directly for three reasons, each seen on real recordings:
it picks ROS 1 or ROS 2 by the ``.bag`` suffix (this package detects the format from content),
it rejects the whole recording when one message definition does not parse (service-event
schemas), and it demands a default typestore for ROS 2 bags without stored definitions. The
readers underneath it (``rosbags.rosbag1.Reader`` and ``rosbags.rosbag2.Reader``) are used
instead, and :class:`~safety_audit.readers._decode.TypeRegistry` registers each connection's
definition on its own.

For a ROS 2 bag directory the messages of its storage files are merged by log time, matching
storage connections to the bag's topics by topic name and type only: rosbags also compares the
QoS strings of ``metadata.yaml`` with those inside the storage and silently yields nothing when
they differ.

A ROS 2 bag directory without ``metadata.yaml`` (its recorder was killed, or the file was lost)
is read from its storage files, as ``ros2 bag reindex`` would rebuild it: the ``.db3`` and
``.mcap`` files (and their zstd-compressed ``.zstd`` forms) in split order, ``name_0``,
``name_1``... Topics, types, counts and the time span come from the storage files themselves
(sqlite's ``topics`` and ``messages`` tables, the MCAP summary or a scan), message definitions
from the first storage that carries one, and per-message zstd compression, which only
``metadata.yaml`` declares, is recognised by the zstd frame that starts each payload (a CDR
payload starts with a zero byte). Nothing is written next to the bag; compressed storage files
are decompressed into a temporary directory, as rosbags does for a bag with metadata.

A ROS 1 bag's index (the connection and chunk-info records at its end, and the index records
after each chunk) is checked here before rosbags reads it: every length must fit in the file, so
a damaged length field cannot make rosbags allocate gigabytes. A bag whose index is missing (the
recorder was killed), cut off or damaged is read record by record from its start instead, as
``rosbag reindex`` would: the messages before the damage are kept and the loss is recorded.

A sound ROS 1 bag is not opened through rosbags until messages are read through it: its
connections, counts and time span come from :mod:`._ros1_scan`, which reads them as rosbags
does (what rosbags would read otherwise, it refuses, and the bag is opened through rosbags at
once, as before). rosbags' reader holds one Python tuple per message of the bag from its
opening on; the fast path of ``extract_signals`` reads the bag without it.
"""

from __future__ import annotations

import functools
import heapq
import io
import itertools
import os
import struct
from collections.abc import Callable, Collection, Generator, Iterable, Iterator, Mapping
from contextlib import ExitStack
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import TYPE_CHECKING, BinaryIO, NamedTuple

import zstandard
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag1,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
)
from rosbags.rosbag1 import Reader as _RosbagsRos1Reader
from rosbags.rosbag1.reader import Chunk as _Ros1Chunk
from rosbags.rosbag1.reader import Header as _Ros1Header
from rosbags.rosbag1.reader import RecordType as _Ros1RecordType
from rosbags.rosbag2 import Reader as Ros2Reader
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.rosbag2.metadata import ReaderMetadata
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
from rosbags.typesys.msg import normalize_msgtype

from safety_audit.errors import LogReadError, one_line
from safety_audit.readers._bag2_metadata import MetadataError, read_metadata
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
    CorruptChunkError,
    Decoder,
    DefinitionFormat,
    TypeRegistry,
    cdr_decoder,
    decompress_bounded,
    decompress_unit,
    decompression_limit,
    failing_decoder,
    limit_error,
    max_memory,
    ros1_decoder,
    store_by_distro,
)
from safety_audit.readers._mcap import McapSource
from safety_audit.readers._recording import storage_files
from safety_audit.readers._ros1_scan import Bag1, count_entries, open_bag1
from safety_audit.readers._source import (
    CAUSE_CHARS,
    Format,
    LogSource,
    MessageDecodeError,
    read_error,
)
from safety_audit.readers._sqlite_scan import sqlite_storage_problem
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, RawMessage

if TYPE_CHECKING:
    from rosbags.interfaces.typing import RPath
    from rosbags.rosbag2.reader import ReaderProtocol

__all__ = ["BagSource"]

_NO_MESSAGES_START = 2**63 - 1

_ROS1_COMPRESSIONS = ("none", "bz2", "lz4")
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<II")  # sec, nsec
_LZ4_MAGIC = b"\x04\x22\x4d\x18"
_LZ4_CONTENT_SIZE_FLAG = 0x08
_NS_PER_S = 1_000_000_000
_CHUNK_SLACK = 1 << 16  # a compressed stream's overhead over its data [bytes]
_PIECE_BYTES = 1 << 20

_DEFINITION_FORMATS: dict[MessageDefinitionFormat, DefinitionFormat] = {
    MessageDefinitionFormat.MSG: "msg",
    MessageDefinitionFormat.IDL: "idl",
    MessageDefinitionFormat.NONE: "none",
}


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


def _log_time(item: tuple[Connection, int, bytes]) -> int:
    return item[1]


class BagSource(LogSource):
    """An open ROS 1 bag or ROS 2 bag (directory, or a lone ``.db3`` storage file).

    A ROS 2 bag directory without ``metadata.yaml`` is read from its storage files (see
    :attr:`storage_files`).

    Args:
        path: The bag.
        fmt: ``ros1`` or ``ros2``.

    Raises:
        LogReadError: The bag cannot be opened (an unreadable ROS 1 bag header, unsupported
            serialisation, unreadable metadata, an sqlite file sqlite refuses...).
    """

    def __init__(self, path: Path, fmt: Format) -> None:
        super().__init__(path, fmt)
        self._reader: Ros1Reader | Ros2Reader | None = None
        self._scan: _Ros1Scan | None = None
        self._bad_chunks: set[int] = set()
        self._index: Bag1 | None = None
        self._connections: list[Connection] = []
        self._in_order = True
        self._tally = _RowTally()
        if fmt == "ros1":
            self._open_ros1()
        else:
            self._open_ros2()
        self._types = TypeRegistry(
            fallback=store_by_distro(self._distro()) if fmt == "ros2" else None
        )
        topics: dict[str, tuple[str, int]] = {}
        for conn in self._connections:
            msgtype, count = topics.get(conn.topic, (conn.msgtype, 0))
            topics[conn.topic] = (msgtype, count + conn.msgcount)
        self._topics = dict(sorted(topics.items()))

    @property
    def storage_files(self) -> tuple[Path, ...]:
        """The storage files a ROS 2 bag directory without ``metadata.yaml`` was read from.

        In split order; empty for any other bag (one with metadata, a lone storage file, ROS 1).
        """
        storage = self._reader.storage if isinstance(self._reader, Ros2Reader) else None
        return tuple(storage.paths) if isinstance(storage, _StorageDirectory) else ()

    def _directory(self) -> _Directory | None:
        """The bag directory's storage reader; None for a lone storage file and ROS 1."""
        storage = self._reader.storage if isinstance(self._reader, Ros2Reader) else None
        return storage if isinstance(storage, _Directory) else None

    @property
    def ros1_index(self) -> Bag1 | None:
        """The index of a sound ROS 1 bag, as :mod:`._ros1_scan` read it at opening.

        None for any other bag, and for a ROS 1 bag opened through rosbags or read without its
        index.
        """
        return self._index

    def _distro(self) -> str | None:
        return self._reader.ros_distro if isinstance(self._reader, Ros2Reader) else None

    # --- opening ------------------------------------------------------------------------------

    def _open_rosbags(self, reader: Ros1Reader | Ros2Reader) -> None:
        """Open a rosbags reader and take its connections and time span."""
        try:
            reader.open()
        except PermissionError:
            raise read_error(self._path, "permission denied") from None
        try:
            self._connections = list(reader.connections)
            start, end = reader.start_time, reader.end_time
        except BaseException:
            reader.close()
            raise
        self._reader = reader
        self._take_span(start, end)

    def _take_span(self, start: int, end: int) -> None:
        """Take rosbags' time span: ``end`` is one past the last message."""
        if (
            start != _NO_MESSAGES_START
            and end > start
            and any(c.msgcount for c in self._connections)
        ):
            self._start_ns, self._end_ns = start, end - 1

    def _open_ros2(self) -> None:
        if self._path.is_dir():
            for storage in sorted(self._path.glob("*.mcap")):
                damage = _mcap_storage_damage(storage)
                if damage is not None:
                    raise read_error(self._path, damage)
        try:
            if not self._path.is_dir():
                self._open_lone_storage()
            elif not (self._path / "metadata.yaml").is_file():
                self._open_rosbags(_StorageFilesReader(self._path))
            else:
                self._open_rosbags(_MetadataReader(self._path))
        except LogReadError:
            raise
        except Exception as err:  # rosbags raises assorted errors on damaged bags
            cut = _sqlite_shortfalls(self._path)
            cause = _explain("ros2", err)
            if cut:
                why = one_line(err, CAUSE_CHARS)
                cause = f"{cut[0]}, and sqlite cannot open a cut database ({why})"
            raise read_error(self._path, cause) from None
        for shortfall in _sqlite_shortfalls(self._path):
            detail = f"{shortfall}; only what sqlite could still read is kept"
            self._note(
                IntegrityIssue(IntegrityKind.TRUNCATED, "", self._end_ns, self._end_ns, detail)
            )
        directory = self._directory()
        for note in directory.notes if directory is not None else ():
            self._note(
                IntegrityIssue(IntegrityKind.UNREADABLE, "", self._start_ns, self._end_ns, note)
            )

    def _open_lone_storage(self) -> None:
        """Open a lone ``.db3`` storage file, its schema checked first."""
        if self._path.suffix == ".db3":
            problem = sqlite_storage_problem(self._path)
            if problem is not None:
                msg = f"not readable rosbag2 storage: {problem}"
                raise Ros2ReaderError(msg)
        reader = Ros2Reader(self._path)
        self._open_rosbags(reader)
        storage = reader.storage
        if isinstance(storage, (Sqlite3Reader, McapReader)):
            span = _storage_span(storage)
            self._start_ns, self._end_ns = (0, 0) if span is None else (span[0], span[1] - 1)

    def _open_ros1(self) -> None:
        try:
            with self._path.open("rb") as file:
                problem = _ros1_index_problem(_BagFile(file))
                index = _ros1_index(file) if problem is None else None
        except PermissionError:
            raise read_error(self._path, "permission denied") from None
        if index is not None:
            self._open_indexed(*index)
            return
        if problem is None:
            try:
                self._open_rosbags(Ros1Reader(self._path, self._bad_chunk))
                return
            except LogReadError:
                raise
            except Exception as err:  # rosbags raises assorted errors on damaged bags
                problem = (IntegrityKind.UNREADABLE, _explain("ros1", err))
        self._recover(*problem)

    def _open_indexed(self, bag: Bag1, counts: Mapping[int, int]) -> None:
        """Take a sound ROS 1 bag's connections and span from its index, as rosbags would."""
        self._index = bag
        self._connections = [
            Connection(
                c.id,
                c.topic,
                c.msgtype,
                MessageDefinition(MessageDefinitionFormat.MSG, c.definition),
                c.md5sum,
                counts.get(c.id, 0),
                ConnectionExtRosbag1(c.callerid, c.latching),
                None,
            )
            for c in bag.connections
        ]
        self._take_span(bag.start_ns, bag.stop_ns)

    def _bad_chunk(self, pos: int, why: str, at_ns: int) -> None:
        """Note a ROS 1 chunk that rosbags' reader skipped (once, however many readers)."""
        if pos in self._bad_chunks:
            return
        self._bad_chunks.add(pos)
        detail = f"a chunk at byte {pos} cannot be read ({why}); its messages are skipped"
        self._note(IntegrityIssue(IntegrityKind.UNREADABLE, "", at_ns, at_ns, detail))

    def _ros1_reader(self) -> Ros1Reader:
        """The rosbags reader of a sound ROS 1 bag, opened on first use."""
        if self._reader is None:
            reader = Ros1Reader(self._path, self._bad_chunk)
            reader.open()
            self._reader = reader
        assert isinstance(self._reader, Ros1Reader)
        return self._reader

    def _recover(self, kind: IntegrityKind, problem: str) -> None:
        """Read a ROS 1 bag whose index cannot be used by scanning its records in order."""
        file = self._path.open("rb")
        try:
            scan = _Ros1Scan(_BagFile(file), self._path, problem)
            read = self._count_scanned(scan)
            if scan.orphans and scan.connections:
                # A connection record found late (in the index section, after the chunks)
                # makes the earlier messages on it readable: count again, knowing it.
                read = self._count_scanned(scan)
        except BaseException:
            file.close()
            raise
        self._scan = scan
        for issue in scan.issues(kind, read, self._end_ns):
            self._note(issue)

    def _count_scanned(self, scan: _Ros1Scan) -> int:
        """One pass over a scanned bag: connections with counts, time span, order."""
        counts: dict[int, int] = {}
        first: int | None = None
        last: int | None = None
        previous = -1
        read = 0
        self._in_order = True
        for cid, t, _ in scan.messages():
            counts[cid] = counts.get(cid, 0) + 1
            read += 1
            if t < previous:
                self._in_order = False
            previous = t
            first = t if first is None or t < first else first
            last = t if last is None or t > last else last
        if first is not None and last is not None:
            self._start_ns, self._end_ns = first, last
        self._connections = [c._replace(msgcount=counts.get(c.id, 0)) for c in scan.connections]
        return read

    # --- iteration ----------------------------------------------------------------------------

    def _raw_messages(
        self,
        topics: frozenset[str] | None,
        start_ns: int | None,
        stop_ns: int | None,
        stack: ExitStack,
    ) -> Iterator[tuple[Connection, int, bytes]]:
        if self._scan is not None:
            return self._scanned(topics, start_ns, stop_ns)
        conns = [c for c in self._connections if topics is None or c.topic in topics]
        if not conns:
            return iter(())
        if isinstance(self._reader, Ros2Reader):
            stream = self._reader.messages(connections=conns, start=start_ns, stop=stop_ns)
            if self._directory() is not None:
                return stream  # checked row by row there
            return _checked(stream, self._tally)
        if self._index is not None:
            if len(conns) > 1 and self._chunks_overlap():
                return self._ros1_per_connection(conns, start_ns, stop_ns, stack)
            reader = self._ros1_reader()
            return reader.messages(connections=conns, start=start_ns, stop=stop_ns)
        if self._reader is None:
            return iter(())
        if isinstance(self._reader, Ros1Reader) and len(conns) > 1 and self._chunks_overlap():
            return self._ros1_per_connection(conns, start_ns, stop_ns, stack)
        return self._reader.messages(connections=conns, start=start_ns, stop=stop_ns)

    def _scanned(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """Messages of a bag read without its index, in log-time order."""
        assert self._scan is not None
        by_id = {c.id: c for c in self._connections}
        selected = (
            (by_id[cid], t, data)
            for cid, t, data in self._scan.messages()
            if (topics is None or by_id[cid].topic in topics)
            and (start_ns is None or t >= start_ns)
            and (stop_ns is None or t < stop_ns)
        )
        if self._in_order:
            return selected
        return iter(sorted(selected, key=_log_time))  # stable: file order breaks ties

    def _chunks_overlap(self) -> bool:
        """Whether the ROS 1 bag's chunks overlap in time (bags merged after recording)."""
        if self._index is not None:
            spans = [(c.start_ns, c.stop_ns) for c in self._index.chunks]
        else:
            assert isinstance(self._reader, Ros1Reader)
            spans = [(c.start_time, c.end_time) for c in self._reader.chunk_infos]
        spans.sort(key=lambda span: span[0])
        return any(b[0] < a[1] for a, b in itertools.pairwise(spans))

    def _ros1_per_connection(
        self,
        conns: list[Connection],
        start_ns: int | None,
        stop_ns: int | None,
        stack: ExitStack,
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """Merge one reader per connection.

        rosbags keeps one decompressed chunk per reader; in log-time order over overlapping
        chunks it would decompress a chunk again each time the next message lives in another
        one. One reader per connection reads each connection's chunks in sequence.
        """
        streams = []
        for conn in conns:
            reader = stack.enter_context(Ros1Reader(self._path, self._bad_chunk))
            own = [c for c in reader.connections if c.id == conn.id]
            streams.append(reader.messages(connections=own, start=start_ns, stop=stop_ns))
        return heapq.merge(*streams, key=_log_time)

    def _iter(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        last_ns = self._start_ns if start_ns is None else start_ns
        read = 0
        # Rows skipped by this pass: recorded once it has seen them all (an abandoned pass
        # would report a partial count beside the full one).
        tally = self._tally = _RowTally()
        directory = self._directory()
        if directory is not None:
            directory.tally = tally
        with ExitStack() as stack:
            try:
                for conn, log_ns, data in self._raw_messages(topics, start_ns, stop_ns, stack):
                    last_ns = log_ns
                    read += 1
                    yield RawMessage(conn.topic, conn.msgtype, log_ns, bytes(data))
            except Exception as err:  # rosbags raises assorted errors on damaged chunks
                detail = (
                    f"reading stopped after {read} messages ({one_line(err, CAUSE_CHARS)}); "
                    "later messages are lost"
                )
                self._note(
                    IntegrityIssue(IntegrityKind.UNREADABLE, "", last_ns, self._end_ns, detail)
                )
            for issue in tally.issues(self._start_ns, self._end_ns):
                self._note(issue)

    # --- decoding -----------------------------------------------------------------------------

    def _make_decoder(self, key: tuple[str, str]) -> Decoder:
        topic, msgtype = key
        conn = next((c for c in self._connections if (c.topic, c.msgtype) == key), None)
        if conn is None:
            return failing_decoder(f"no connection {topic!r} of type {msgtype!r} in this bag")
        fmt = _DEFINITION_FORMATS.get(conn.msgdef.format, "none")
        try:
            store = self._types.store_for(msgtype, fmt, conn.msgdef.data)
        except MessageDecodeError as err:
            return failing_decoder(str(err))
        make = ros1_decoder if self._format == "ros1" else cdr_decoder
        return make(store, msgtype)

    def _release(self) -> None:
        if self._reader is not None:
            self._reader.close()
        if self._scan is not None:
            self._scan.close()


def _ros1_index(file: BinaryIO) -> tuple[Bag1, dict[int, int]] | None:
    """A sound ROS 1 bag's index and per-connection counts, read as rosbags reads them.

    None when :mod:`._ros1_scan` does not read it exactly as rosbags would: rosbags opens it.
    """
    try:
        bag = open_bag1(file)
        return bag, count_entries(file, bag)
    except Exception:  # Bag1Error, or anything else: never fail where rosbags might succeed
        return None


def _explain(fmt: Format, err: Exception) -> str:
    cause = one_line(err, CAUSE_CHARS)
    if fmt == "ros1" and ("index" in cause.lower() or "reindex" in cause.lower()):
        return (
            f"ROS 1 bag index is missing or damaged, as in a truncated or unfinished "
            f"recording; `rosbag reindex` may recover it ({cause})"
        )
    label = "ROS 1 bag" if fmt == "ros1" else "ROS 2 bag"
    return f"cannot open the {label}: {cause}"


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


class _BagFile:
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


def _ros1_index_problem(bag: _BagFile) -> tuple[IntegrityKind, str] | None:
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


def _check_chunk(bag: _BagFile, pos: int, limit: int) -> int:
    """Check the chunk record at ``pos`` as the index lists it; return where it ends."""
    record = bag.whole(pos, Op.CHUNK, limit)
    compression = _field_text(record.fields, "compression")
    size = field_int(record.fields, "size", 4)
    if compression not in _ROS1_COMPRESSIONS:
        raise RecordError(f"the chunk at byte {pos} has unknown compression {compression!r}")
    if size > decompression_limit():
        raise RecordError(f"the chunk at byte {pos} {limit_error(size, declared=True)}")
    if record.data_length > decompression_limit() + _CHUNK_SLACK:
        what = limit_error(record.data_length, declared=True)
        raise RecordError(f"the chunk at byte {pos} (its compressed data) {what}")
    if compression == "none" and size != record.data_length:
        raise RecordError(
            f"the uncompressed chunk at byte {pos} declares {size} bytes but holds "
            f"{record.data_length}"
        )
    if compression == "lz4" and record.data_length >= 14:
        frame = bag.read(record.data_at, 14)
        if frame[:4] == _LZ4_MAGIC and frame[4] & _LZ4_CONTENT_SIZE_FLAG:
            declared = int.from_bytes(frame[6:14], "little")
            if declared != size:
                raise RecordError(
                    f"the lz4 chunk at byte {pos} declares {declared} bytes, its record {size}"
                )
    return record.end


def _ros1_topic(name: str) -> str:
    """A topic name with empty path segments dropped (``//a//b`` becomes ``/a/b``)."""
    lead = "/" if name.startswith("/") else ""
    return lead + "/".join(part for part in name.split("/") if part)


class _Ros1Scan:
    """A ROS 1 bag read record by record from its start, without its index.

    Args:
        bag: The open file.
        path: The bag, for error messages.
        problem: Why its index is not used.

    Raises:
        LogReadError: Not even the bag header record can be read.
    """

    def __init__(self, bag: _BagFile, path: Path, problem: str) -> None:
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
            if record.data_length > decompression_limit() + _CHUNK_SLACK:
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


# --- rosbag2 storage files ------------------------------------------------------------------------

_ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
_FILE_RATIO = 100
"""A compressed storage file may expand to 100 times its size (real sqlite bags: 3 to 15)."""

_FILE_CAP_SHARE = 64
"""... and never past 64 times the memory budget (64 GiB under the default 1 GiB)."""

_INT64_MAX = 2**63 - 1


def file_decompression_limit(compressed_bytes: int) -> int:
    """Return the most bytes one file-compressed storage file may decompress to on disk.

    A storage file is decompressed into a temporary file, not into memory, so the bound is on
    disk use and time: ``_FILE_RATIO`` times its compressed size, at least one decompressed
    unit of the memory budget (:func:`~._decode.decompression_limit`, 128 MiB under the
    default), at most ``_FILE_CAP_SHARE`` times the budget (64 GiB under the default). A
    zstd bomb (a few MB expanding to gigabytes) stops at the first bound it passes, in well
    under a second; ``--max-memory`` raises both the floor and the cap.

    Args:
        compressed_bytes: Size of the compressed file. [bytes]
    """
    ceiling = _FILE_CAP_SHARE * max_memory()
    return min(ceiling, max(decompression_limit(), _FILE_RATIO * compressed_bytes))


def _unzstd_file(source: Path, target: Path) -> None:
    """Decompress a file-compressed storage file (one or more zstd frames), bounded.

    Streamed piece by piece into ``target``, which must not exist; decompression stops as soon
    as the output passes :func:`file_decompression_limit`. The caller removes ``target``'s
    folder, on error too.

    Raises:
        rosbags.rosbag2.ReaderError: The file is not zstd, is corrupt, or expands past the bound.
        OSError: It cannot be read, or the output cannot be written (a full disk).
    """
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    with source.open("rb") as packed, os.fdopen(fd, "wb") as unpacked:
        limit = file_decompression_limit(os.fstat(packed.fileno()).st_size)
        written = 0
        decompressor = zstandard.ZstdDecompressor()
        try:
            with decompressor.stream_reader(packed, read_across_frames=True) as reader:
                while piece := reader.read(_PIECE_BYTES):
                    written += len(piece)
                    if written > limit:
                        msg = (
                            f"storage file {source.name} decompresses to more than {limit} bytes "
                            f"({_FILE_RATIO} times its size, or the --max-memory bound): "
                            "a zstd bomb or damage, not a recording"
                        )
                        raise Ros2ReaderError(msg)
                    unpacked.write(piece)
        except zstandard.ZstdError as err:
            msg = f"storage file {source.name} is not readable zstd ({one_line(err, CAUSE_CHARS)})"
            raise Ros2ReaderError(msg) from None


class _MessageTooLargeError(Exception):
    """A per-message-compressed payload that cannot be decompressed within the bound."""


def _unzstd_message(data: bytes) -> bytes:
    """Decompress one per-message-compressed payload, never past ``decompression_limit()``.

    Raises:
        _MessageTooLargeError: It expands past the bound, or is not readable zstd.
    """
    try:
        return decompress_unit("zstd", data)
    except CorruptChunkError as err:
        raise _MessageTooLargeError(f"a compressed message: {err}") from None


class _RowTally:
    """Messages skipped while reading, by topic and cause, to become integrity records.

    rosbag2 writes an INTEGER log time and a BLOB payload in every row; a row holding anything
    else (text, a real number, NULL, an integer payload) is skipped, as is a negative log time
    and a compressed payload that cannot be decompressed within the bound.
    """

    def __init__(self) -> None:
        self.skipped: dict[tuple[str, str], int] = {}

    def add(self, topic: str, why: str) -> None:
        """Count one skipped message of ``topic``."""
        self.skipped[(topic, why)] = self.skipped.get((topic, why), 0) + 1

    def issues(self, start_ns: int, end_ns: int) -> list[IntegrityIssue]:
        """One record per topic and cause counted so far, dated by the bag's span."""
        return [
            IntegrityIssue(
                IntegrityKind.UNREADABLE,
                topic,
                start_ns,
                end_ns,
                f"{count} message{'s' if count != 1 else ''} skipped: {why}",
            )
            for (topic, why), count in sorted(self.skipped.items())
        ]


def _checked(
    messages: Iterable[tuple[Connection, object, object]],
    tally: _RowTally,
    *,
    own: Mapping[int, Connection] | None = None,
    compressed: bool = False,
) -> Iterator[tuple[Connection, int, bytes]]:
    """Storage rows with a log time and payload of the types rosbag2 writes; others skipped.

    Args:
        messages: (storage connection, log time, payload) as the storage reader yields them.
        tally: Where skipped rows are counted.
        own: Storage connection id to the bag's connection each row is yielded on.
        compressed: The payloads are zstd frames (per-message compression).
    """
    for conn, t, data in messages:
        label = conn if own is None else own[conn.id]
        if type(t) is int and type(data) is bytes and 0 <= t <= _INT64_MAX and not compressed:
            yield label, t, data  # every row of a sound bag
            continue
        if type(t) is not int:
            tally.add(label.topic, f"its log time is {_sql_kind(t)}, not an integer")
            continue
        if not 0 <= t <= _INT64_MAX:
            tally.add(label.topic, f"its log time is {'negative' if t < 0 else 'past 2^63-1 ns'}")
            continue
        if not isinstance(data, (bytes, bytearray, memoryview)):
            tally.add(label.topic, f"its payload is {_sql_kind(data)}, not binary data")
            continue
        if not compressed:
            yield label, t, bytes(data)
            continue
        try:
            unpacked = _unzstd_message(bytes(data))
        except _MessageTooLargeError as err:
            tally.add(label.topic, str(err))
            continue
        yield label, t, unpacked


def _sql_kind(value: object) -> str:
    kinds = {type(None): "NULL", int: "an integer", float: "a real number", str: "text"}
    return kinds.get(type(value), "binary data" if isinstance(value, bytes) else "unknown")


def _first_payload(storage: Sqlite3Reader | McapReader) -> bytes:
    """The first payload of a storage file (b"" if none, or if it is not binary data)."""
    if isinstance(storage, Sqlite3Reader):
        assert storage.dbconn is not None
        row = storage.dbconn.execute("SELECT data FROM messages LIMIT 1").fetchone()
        first = row[0] if row else b""
        return bytes(first[:4]) if isinstance(first, bytes) else b""
    stream = storage.messages(storage.connections)
    try:
        item = next(stream, None)
    finally:
        stream.close()
    return b"" if item is None else bytes(item[2][:4])


def _compressed_messages(storage: Sqlite3Reader | McapReader) -> bool:
    """Whether the storage's payloads are zstd frames (per-message compression), not CDR."""
    if not any(c.msgcount for c in storage.connections):
        return False
    return _first_payload(storage).startswith(_ZSTD_MAGIC)


def _storage_span(storage: Sqlite3Reader | McapReader) -> tuple[int, int, int] | None:
    """(first log time, one past the last, message count) of a storage file; None if empty.

    rosbags takes an sqlite file's span as ``MIN(timestamp)`` and ``MAX(timestamp) + 1``, which
    a text or out-of-range timestamp turns into nonsense (sqlite orders text after numbers and
    makes an overflowing sum a real number): here only integer log times from 0 to 2^63-1
    count, looked up through the timestamp index.
    """
    if isinstance(storage, Sqlite3Reader):
        assert storage.dbconn is not None
        ends = []
        for order in ("ASC", "DESC"):
            row = storage.dbconn.execute(
                "SELECT timestamp FROM messages WHERE timestamp BETWEEN 0 AND ? "
                f"AND typeof(timestamp) = 'integer' ORDER BY timestamp {order} LIMIT 1",
                (_INT64_MAX,),
            ).fetchone()
            if row is None:
                return None
            ends.append(int(row[0]))
        count = storage.metadata.message_count
        return ends[0], ends[1] + 1, count if type(count) is int else 0
    meta = storage.metadata
    if not meta.message_count:
        return None
    if not (0 <= meta.start_time <= _INT64_MAX and 0 <= meta.end_time - 1 <= _INT64_MAX):
        return None
    return meta.start_time, meta.end_time, meta.message_count


class _Directory:
    """A rosbag2 bag directory as rosbags' directory reader would see it, on untrusted input.

    It implements the storage protocol of ``rosbags.rosbag2.Reader`` (``connections``,
    ``metadata``, ``open``, ``close``, ``messages``) and lists its open storage readers in
    ``storages``. Messages of every storage file are merged by log time and matched to the
    bag's connections by topic and type only; each row is checked (:func:`_checked`), skipped
    rows counted in ``tally``. File-compressed storage files are decompressed, bounded, into a
    private temporary directory that closing (or a failed opening) removes.

    Args:
        path: The bag directory.
    """

    def __init__(self, path: RPath) -> None:
        self.path = Path(str(path))
        self.paths: list[Path] = []
        self.connections: list[Connection] = []
        self.metadata = ReaderMetadata(0, _NO_MESSAGES_START, 0, 0, None, None, None, None)
        self.storages: list[Sqlite3Reader | McapReader] = []
        self.notes: list[str] = []
        self.tally = _RowTally()
        self._compressed: list[bool] = []
        self._stack: ExitStack | None = None
        self._unpacked: Path | None = None

    def open(self) -> None:
        """Open every storage file and derive the bag's connections and time span.

        Raises:
            rosbags.rosbag2.ReaderError: No storage file, a storage that cannot be opened, or
                metadata that cannot be read.
        """
        stack = ExitStack()
        try:
            self._open(stack)
        except BaseException:
            self.storages = []
            self._compressed = []
            self._unpacked = None
            stack.close()
            raise
        self._stack = stack

    def _open(self, stack: ExitStack) -> None:
        raise NotImplementedError

    def _open_storage(
        self, file: Path, stack: ExitStack, *, compressed: bool
    ) -> Sqlite3Reader | McapReader:
        """Open one storage file (decompressing it first when ``compressed``)."""
        path = file
        if compressed:
            if self._unpacked is None:
                self._unpacked = Path(
                    stack.enter_context(TemporaryDirectory(prefix="safety-audit-"))
                )
            path = self._unpacked / file.stem
            if path.exists():
                path = self._unpacked / f"{len(self.storages)}-{file.stem}"
            _unzstd_file(file, path)
            if path.suffix == ".mcap":  # checked as the uncompressed ones are, before rosbags
                damage = _mcap_storage_damage(path)
                if damage is not None:
                    raise Ros2ReaderError(damage.replace(path.name, file.name))
        if path.suffix == ".db3":
            problem = sqlite_storage_problem(path)
            if problem is not None:
                msg = f"storage file {file.name}: {problem}"
                raise Ros2ReaderError(msg)
        storage = Sqlite3Reader(path) if path.suffix == ".db3" else McapReader(path)
        storage.open()
        stack.callback(storage.close)
        self.storages.append(storage)
        return storage

    def _storage_metadata(
        self, count: int | None = None, span: tuple[int, int] | None = None
    ) -> tuple[int, int, int, int]:
        """(duration, start, end, count) of the storage files, or from ``span`` if given."""
        spans = [s for s in map(_storage_span, self.storages) if s is not None]
        total = sum(s[2] for s in spans)
        if span is not None:
            start, end = span
        else:
            start = min((s[0] for s in spans), default=_NO_MESSAGES_START)
            end = max((s[1] for s in spans), default=0)
        total = total if count is None else count
        if not total or end <= start:
            return 0, _NO_MESSAGES_START, 0, total
        return end - start, start, end, total

    def close(self) -> None:
        """Close every storage file (and remove the decompressed ones)."""
        stack, self._stack = self._stack, None
        self.connections = []
        self.storages = []
        self._compressed = []
        self._unpacked = None
        self.metadata = ReaderMetadata(0, _NO_MESSAGES_START, 0, 0, None, None, None, None)
        if stack is not None:
            stack.close()

    def messages(
        self,
        connections: Collection[Connection],
        start: int | None = None,
        stop: int | None = None,
    ) -> Generator[tuple[Connection, int, bytes], None, None]:
        """Yield (connection, log time, payload) of these connections, merged by log time."""
        wanted: dict[tuple[str, str], Connection] = {}
        for conn in connections:
            wanted.setdefault((conn.topic, conn.msgtype), conn)
        streams = []
        for storage, compressed in zip(self.storages, self._compressed, strict=True):
            own = {
                c.id: wanted[(c.topic, c.msgtype)]
                for c in storage.connections
                if (c.topic, c.msgtype) in wanted
            }
            if own:
                conns = [c for c in storage.connections if c.id in own]
                stream = storage.messages(conns, start, stop)
                streams.append(_checked(stream, self.tally, own=own, compressed=compressed))
        yield from heapq.merge(*streams, key=_log_time)

    def _check_cdr(self) -> None:
        formats = {
            c.ext.serialization_format
            for c in self.connections
            if isinstance(c.ext, ConnectionExtRosbag2)
        }
        if noncdr := formats - {"cdr"}:
            msg = f"Serialization format {noncdr!r} is not supported."
            raise Ros2ReaderError(msg)


class _MetadataDirectory(_Directory):
    """A rosbag2 directory with ``metadata.yaml``, its metadata type-checked.

    Connections come from ``metadata.yaml`` (one per topic entry, numbered in order), each with
    the message definition of the first storage file that carries one for its type, as
    rosbags' own directory reader makes them; a descriptive field of the metadata that is wrong
    (see :mod:`._bag2_metadata`) is replaced by what the storage files say, with a note.
    """

    def _open(self, stack: ExitStack) -> None:
        try:
            meta = read_metadata(self.path)
        except MetadataError as err:
            raise Ros2ReaderError(str(err)) from None
        self.notes = list(meta.notes)
        self.paths = [self.path / name for name in meta.relative_file_paths]
        if missing := [p.name for p in self.paths if not p.is_file()]:
            shown = ", ".join(repr(name) for name in missing[:5]) + (
                f" and {len(missing) - 5} more" if len(missing) > 5 else ""
            )
            msg = f"storage files listed in metadata.yaml are missing: {shown}"
            raise Ros2ReaderError(msg)
        for file in self.paths:
            storage = self._open_storage(file, stack, compressed=meta.compression_mode == "file")
            self._compressed.append(meta.compression_mode == "message")
            if meta.storage_identifier == "sqlite3" and not isinstance(storage, Sqlite3Reader):
                msg = f"storage file {file.name} is not sqlite3, as metadata.yaml says"
                raise Ros2ReaderError(msg)
        definitions: dict[str, MessageDefinition] = {}
        stored: dict[tuple[str, str], int] = {}
        for storage in self.storages:
            for conn in storage.connections:
                if conn.msgdef.format != MessageDefinitionFormat.NONE:
                    definitions.setdefault(conn.msgtype, conn.msgdef)
                key = (conn.topic, conn.msgtype)
                stored[key] = stored.get(key, 0) + conn.msgcount
        self.connections = [
            Connection(
                id=i + 1,
                topic=topic.name,
                msgtype=topic.msgtype,
                msgdef=definitions.get(
                    topic.msgtype, MessageDefinition(MessageDefinitionFormat.NONE, "")
                ),
                digest=topic.digest,
                msgcount=(
                    topic.message_count
                    if topic.message_count is not None
                    else stored.get((topic.name, topic.msgtype), 0)
                ),
                ext=ConnectionExtRosbag2(topic.serialization_format, []),
                owner=self,
            )
            for i, topic in enumerate(meta.topics)
        ]
        self._check_cdr()
        duration, start, end, count = self._storage_metadata(meta.message_count)
        if start == _NO_MESSAGES_START and meta.start_ns is not None and meta.duration_ns:
            # rosbags takes the span from metadata.yaml, which may disagree with the messages
            # (rosbag2's own split-bag fixtures do; a hostile one could stretch the audited
            # mission to years): the messages' own span wins, metadata.yaml's only without one.
            claimed = (meta.start_ns, meta.start_ns + meta.duration_ns + 1)
            duration, start, end, count = self._storage_metadata(count, claimed)
        self.metadata = ReaderMetadata(
            duration=duration,
            start_time=start,
            end_time=end,
            message_count=count,
            compression_format=meta.compression_format,
            compression_mode=meta.compression_mode,
            ros_distro=meta.ros_distro,
            custom=None,
        )
        self._foreign_rows()

    def _foreign_rows(self) -> None:
        """Note sqlite rows whose topic id names no topic: rosbags' join drops them unseen."""
        for path, storage in zip(self.paths, self.storages, strict=True):
            if not isinstance(storage, Sqlite3Reader) or storage.dbconn is None:
                continue
            joined = sum(c.msgcount for c in storage.connections)
            total = storage.metadata.message_count
            if type(total) is not int or total <= joined:
                continue  # the usual case, known without another pass over the table
            row = storage.dbconn.execute(
                "SELECT count(*) FROM messages WHERE topic_id NOT IN (SELECT id FROM topics) "
                "OR topic_id IS NULL"
            ).fetchone()
            foreign = int(row[0]) if row else 0
            if foreign:
                rows = "message names" if foreign == 1 else "messages name"
                self.notes.append(
                    f"storage file {path.name}: {foreign} {rows} a topic id its topics table "
                    "does not hold; skipped"
                )


class _StorageDirectory(_Directory):
    """A rosbag2 directory without ``metadata.yaml``, read from its storage files.

    What ``metadata.yaml`` would say is taken from the storage files: one connection per
    (topic, type), in order of first appearance, with the message counts of every file summed
    and the message definition of the first storage that carries one for the type; the time
    span and count of all files. No ``ros_distro`` is taken (``metadata.yaml`` before version 8
    has none either): a type without a stored definition decodes with the default type store.
    """

    def _open(self, stack: ExitStack) -> None:
        self.paths = storage_files(self.path)
        if not self.paths:
            msg = "no metadata.yaml and no rosbag2 storage file (.db3, .mcap)"
            raise Ros2ReaderError(msg)
        for file in self.paths:
            storage = self._open_storage(file, stack, compressed=file.suffix == ".zstd")
            self._compressed.append(_compressed_messages(storage))
        merged: dict[tuple[str, str], Connection] = {}
        definitions: dict[str, MessageDefinition] = {}
        for storage in self.storages:
            for conn in storage.connections:
                if conn.msgdef.format != MessageDefinitionFormat.NONE:
                    definitions.setdefault(conn.msgtype, conn.msgdef)
                key = (conn.topic, conn.msgtype)
                known = merged.get(key)
                if known is None:
                    merged[key] = conn._replace(id=len(merged) + 1, owner=self)
                else:
                    merged[key] = known._replace(msgcount=known.msgcount + conn.msgcount)
        self.connections = [
            c._replace(msgdef=definitions.get(c.msgtype, c.msgdef)) for c in merged.values()
        ]
        self._check_cdr()
        duration, start, end, count = self._storage_metadata()
        mode = (
            "message" if any(self._compressed) else "file" if self._unpacked is not None else None
        )
        self.metadata = ReaderMetadata(
            duration=duration,
            start_time=start,
            end_time=end,
            message_count=count,
            compression_format="zstd" if mode else None,
            compression_mode=mode,
            ros_distro=None,
            custom=None,
        )


class _MetadataReader(Ros2Reader):
    """rosbags' rosbag2 reader, over a directory whose ``metadata.yaml`` is type-checked."""

    STORAGE_PLUGINS: Mapping[str, type[ReaderProtocol]] = {
        **Ros2Reader.STORAGE_PLUGINS,
        "dir": _MetadataDirectory,
    }


class _StorageFilesReader(Ros2Reader):
    """rosbags' rosbag2 reader, over the storage files of a directory without metadata.yaml."""

    STORAGE_PLUGINS: Mapping[str, type[ReaderProtocol]] = {
        **Ros2Reader.STORAGE_PLUGINS,
        "dir": _StorageDirectory,
    }


def _mcap_storage_damage(path: Path) -> str | None:
    """Why an MCAP storage file must not be handed to rosbags, or None when it is sound.

    rosbags' MCAP storage reader trusts the lengths it reads (a damaged one makes it allocate
    gigabytes), so each storage file is first read through :class:`McapSource`, which checks
    every length against the file. A damaged or cut one is refused; opened on its own, as an
    MCAP file, it yields what precedes the damage.
    """
    try:
        with McapSource(path) as source:
            found = source.integrity[0].detail if source.integrity else source.summary_damage
    except LogReadError as err:
        found = str(err)
    if found is None:
        return None
    return (
        f"its MCAP storage file {path.name} is damaged or cut ({found}); "
        "open that file on its own to read what it holds"
    )


_SQLITE_MAGIC = b"SQLite format 3\x00"
_SQLITE_HEADER = 100


def _sqlite_shortfalls(path: Path) -> list[str]:
    """Say which sqlite storage files of a bag are shorter than their own header declares."""
    files = [path] if path.is_file() else sorted(path.glob("*.db3"))
    out: list[str] = []
    for file in files:
        try:
            with file.open("rb") as stream:
                head = stream.read(_SQLITE_HEADER)
                size = os.fstat(stream.fileno()).st_size
        except OSError:
            continue
        if len(head) < _SQLITE_HEADER:
            if head.startswith(_SQLITE_MAGIC[: len(head)]) and head:
                out.append(f"sqlite file {file.name} is cut short: {size} bytes, not even a header")
            continue
        if not head.startswith(_SQLITE_MAGIC):
            continue
        (page_size,) = struct.unpack_from(">H", head, 16)
        page_size = 65536 if page_size == 1 else page_size
        (changes, pages) = struct.unpack_from(">II", head, 24)
        (valid_for,) = struct.unpack_from(">I", head, 92)
        expected = pages * page_size
        if valid_for == changes and pages and size < expected:
            out.append(f"sqlite file {file.name} is cut short: {size} of its {expected} bytes")
    return out
