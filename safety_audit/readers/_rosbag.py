"""ROS 1 bags and ROS 2 bags through rosbags' readers, with typestores built per connection.

rosbags' ``AnyReader`` is not used directly for three reasons, each seen on real recordings:
it picks ROS 1 or ROS 2 by the ``.bag`` suffix (this package detects the format from content),
it rejects the whole recording when one message definition does not parse (service-event
schemas), and it demands a default typestore for ROS 2 bags without stored definitions. The
readers underneath it (``rosbags.rosbag1.Reader`` and ``rosbags.rosbag2.Reader``) are used
instead, and :class:`~safety_audit.readers._decode.TypeRegistry` registers each connection's
definition on its own.

This module is the adapter (:class:`BagSource`); the readers it drives live beside it. A ROS 2
bag directory, with or without ``metadata.yaml``, is read through :mod:`._ros2_dir`. A ROS 1
bag's index is checked before rosbags reads it, and a bag whose index is missing, cut off or
damaged is read record by record from its start, through :mod:`._ros1_recover`.

A sound ROS 1 bag is not opened through rosbags until messages are read through it: its
connections, counts and time span come from :mod:`._ros1_scan`, which reads them as rosbags
does (what rosbags would read otherwise, it refuses, and the bag is opened through rosbags at
once, as before); a plain bag's from :mod:`._ros1_plain`, in one pass over its index.
rosbags' reader holds one Python tuple per message of the bag from its opening on; the fast
path of ``extract_signals`` reads the bag without it. The ROS 2 readers (rosbags' rosbag2,
sqlite, :mod:`._ros2_dir`) are imported when a ROS 2 bag is opened: a ROS 1 audit never loads
them.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Iterator, Mapping
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag1,
    MessageDefinition,
    MessageDefinitionFormat,
)

from safety_audit.errors import LogReadError, one_line
from safety_audit.readers._decode import (
    Decoder,
    DefinitionFormat,
    TypeRegistry,
    cdr_decoder,
    failing_decoder,
    ros1_decoder,
    ros2_msgtype,
    store_by_distro,
)
from safety_audit.readers._ros1_plain import open_plain
from safety_audit.readers._ros1_recover import BagFile, Ros1Reader, Ros1Scan, ros1_index_problem
from safety_audit.readers._ros1_scan import Bag1, count_entries, open_bag1
from safety_audit.readers._source import (
    CAUSE_CHARS,
    NO_MESSAGES_START,
    Format,
    LogSource,
    MessageDecodeError,
    RowTally,
    log_time,
    read_error,
)
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, RawMessage
from safety_audit.readers._usertypes import UserTypes

if TYPE_CHECKING:
    from rosbags.rosbag2 import Reader as Ros2Reader

    from safety_audit.readers._ros2_dir import Directory

__all__ = ["BagSource"]

_DEFINITION_FORMATS: dict[MessageDefinitionFormat, DefinitionFormat] = {
    MessageDefinitionFormat.MSG: "msg",
    MessageDefinitionFormat.IDL: "idl",
    MessageDefinitionFormat.NONE: "none",
}


class BagSource(LogSource):
    """An open ROS 1 bag or ROS 2 bag (directory, or a lone ``.db3`` storage file).

    A ROS 2 bag directory without ``metadata.yaml`` is read from its storage files (see
    :attr:`storage_files`).

    Args:
        path: The bag.
        fmt: ``ros1`` or ``ros2``.
        types: The user's message definitions, for types the bag carries none of.

    Raises:
        LogReadError: The bag cannot be opened (an unreadable ROS 1 bag header, unsupported
            serialisation, unreadable metadata, an sqlite file sqlite refuses...).
    """

    def __init__(self, path: Path, fmt: Format, types: UserTypes | None = None) -> None:
        super().__init__(path, fmt, types)
        self._reader: Ros1Reader | Ros2Reader | None = None
        self._scan: Ros1Scan | None = None
        self._bad_chunks: set[int] = set()
        self._index: Bag1 | None = None
        self._connections: list[Connection] = []
        self._in_order = True
        self._tally = RowTally()
        if fmt == "ros1":
            self._open_ros1()
        else:
            self._open_ros2()
        self._types = TypeRegistry(
            fallback=store_by_distro(self._distro()) if fmt == "ros2" else None, user=types
        )
        topics: dict[str, tuple[str, int]] = {}
        for conn in self._connections:
            # Bags before Foxy spell types pkg/Type: kept in ROS 2 spelling, as profiles and the
            # type stores name them.
            msgtype, count = topics.get(conn.topic, (ros2_msgtype(conn.msgtype), 0))
            topics[conn.topic] = (msgtype, count + conn.msgcount)
        self._topics = dict(sorted(topics.items()))

    @property
    def type_registry(self) -> TypeRegistry:
        """The registry this source decodes with (the fast path compiles its layouts from it)."""
        return self._types

    @property
    def storage_files(self) -> tuple[Path, ...]:
        """The storage files a ROS 2 bag directory without ``metadata.yaml`` was read from.

        In split order; empty for any other bag (one with metadata, a lone storage file, ROS 1).
        """
        if self._format == "ros1":
            return ()
        from safety_audit.readers._ros2_dir import StorageDirectory  # noqa: PLC0415 - ROS 2 only

        storage = self._reader.storage if isinstance(self._reader, _ros2_reader()) else None
        return tuple(storage.paths) if isinstance(storage, StorageDirectory) else ()

    def _directory(self) -> Directory | None:
        """The bag directory's storage reader; None for a lone storage file and ROS 1."""
        if self._format == "ros1":
            return None
        from safety_audit.readers._ros2_dir import Directory  # noqa: PLC0415 - ROS 2 only

        storage = self._reader.storage if isinstance(self._reader, _ros2_reader()) else None
        return storage if isinstance(storage, Directory) else None

    @property
    def ros1_index(self) -> Bag1 | None:
        """The index of a sound ROS 1 bag, as :mod:`._ros1_scan` read it at opening.

        None for any other bag, and for a ROS 1 bag opened through rosbags or read without its
        index.
        """
        return self._index

    def _distro(self) -> str | None:
        if self._format == "ros1":
            return None
        return self._reader.ros_distro if isinstance(self._reader, _ros2_reader()) else None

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
            start != NO_MESSAGES_START
            and end > start
            and any(c.msgcount for c in self._connections)
        ):
            self._start_ns, self._end_ns = start, end - 1

    def _open_ros2(self) -> None:
        from safety_audit.readers._ros2_dir import (  # noqa: PLC0415 - ROS 2 only
            MetadataReader,
            StorageFilesReader,
            mcap_storage_damage,
            sqlite_shortfalls,
        )

        if self._path.is_dir():
            for storage in sorted(self._path.glob("*.mcap")):
                damage = mcap_storage_damage(storage)
                if damage is not None:
                    raise read_error(self._path, damage)
        try:
            if not self._path.is_dir():
                self._open_lone_storage()
            elif not (self._path / "metadata.yaml").is_file():
                self._open_rosbags(StorageFilesReader(self._path))
            else:
                self._open_rosbags(MetadataReader(self._path))
        except LogReadError:
            raise
        except Exception as err:  # rosbags raises assorted errors on damaged bags
            cut = sqlite_shortfalls(self._path)
            cause = _explain("ros2", err)
            if cut:
                why = one_line(err, CAUSE_CHARS)
                cause = f"{cut[0]}, and sqlite cannot open a cut database ({why})"
            raise read_error(self._path, cause) from None
        for shortfall in sqlite_shortfalls(self._path):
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
        from rosbags.rosbag2 import ReaderError as Ros2ReaderError  # noqa: PLC0415 - ROS 2 only
        from rosbags.rosbag2.storage_mcap import McapReader  # noqa: PLC0415
        from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader  # noqa: PLC0415

        from safety_audit.readers._ros2_dir import storage_span  # noqa: PLC0415
        from safety_audit.readers._sqlite_scan import sqlite_storage_problem  # noqa: PLC0415

        if self._path.suffix == ".db3":
            problem = sqlite_storage_problem(self._path)
            if problem is not None:
                msg = f"not readable rosbag2 storage: {problem}"
                raise Ros2ReaderError(msg)
        reader = _ros2_reader()(self._path)
        self._open_rosbags(reader)
        storage = reader.storage
        if isinstance(storage, (Sqlite3Reader, McapReader)):
            span = storage_span(storage)
            self._start_ns, self._end_ns = (0, 0) if span is None else (span[0], span[1] - 1)

    def _open_ros1(self) -> None:
        try:
            with self._path.open("rb") as file:
                index = _ros1_index(file)
                problem = None if index is not None else ros1_index_problem(BagFile(file))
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
            scan = Ros1Scan(BagFile(file), self._path, problem)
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

    def _count_scanned(self, scan: Ros1Scan) -> int:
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
        if self._format != "ros1" and isinstance(self._reader, _ros2_reader()):
            from safety_audit.readers._ros2_dir import checked  # noqa: PLC0415 - ROS 2 only

            stream = self._reader.messages(connections=conns, start=start_ns, stop=stop_ns)
            if self._directory() is not None:
                return stream  # checked row by row there
            return checked(stream, self._tally)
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
        return iter(sorted(selected, key=log_time))  # stable: file order breaks ties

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
        return heapq.merge(*streams, key=log_time)

    def _iter(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        last_ns = self._start_ns if start_ns is None else start_ns
        read = 0
        # Rows skipped by this pass: recorded once it has seen them all (an abandoned pass
        # would report a partial count beside the full one).
        tally = self._tally = RowTally()
        directory = self._directory()
        if directory is not None:
            directory.tally = tally
        with ExitStack() as stack:
            try:
                for conn, log_ns, data in self._raw_messages(topics, start_ns, stop_ns, stack):
                    last_ns = log_ns
                    read += 1
                    yield RawMessage(conn.topic, ros2_msgtype(conn.msgtype), log_ns, bytes(data))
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
        conn = next(
            (c for c in self._connections if (c.topic, ros2_msgtype(c.msgtype)) == key), None
        )
        if conn is None:
            return failing_decoder(f"no connection {topic!r} of type {msgtype!r} in this bag")
        fmt = _DEFINITION_FORMATS.get(conn.msgdef.format, "none")
        try:
            store = self._types.store_for(msgtype, fmt, conn.msgdef.data)
        except MessageDecodeError as err:
            self._definition_failed(key, err)
            return failing_decoder(str(err))
        self._note_conflicts(topic, self._types.conflicts(msgtype, fmt, conn.msgdef.data))
        make = ros1_decoder if self._format == "ros1" else cdr_decoder
        return make(store, msgtype)

    def _release(self) -> None:
        if self._reader is not None:
            self._reader.close()
        if self._scan is not None:
            self._scan.close()


def _ros2_reader() -> type[Ros2Reader]:
    """Rosbags' rosbag2 reader, imported when a ROS 2 bag needs it (a ROS 1 audit never does)."""
    from rosbags.rosbag2 import Reader  # noqa: PLC0415 - ROS 2 only

    return Reader


def _ros1_index(file: BinaryIO) -> tuple[Bag1, dict[int, int]] | None:
    """A sound ROS 1 bag's index and per-connection counts, read as rosbags reads them.

    A plain bag's in one pass (:func:`._ros1_plain.open_plain`); any other's only when
    :func:`ros1_index_problem` finds no problem in it. None when the index cannot be used or
    :mod:`._ros1_scan` does not read it exactly as rosbags would: rosbags opens it, or its
    records are scanned.
    """
    plain = open_plain(file)
    if plain is not None:
        return plain
    if ros1_index_problem(BagFile(file)) is not None:
        return None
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
