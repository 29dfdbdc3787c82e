"""rosbag2 bag directories read on untrusted input, with or without ``metadata.yaml``.

The messages of a ROS 2 bag directory's storage files are merged by log time, matching storage
connections to the bag's topics by topic name and type only: rosbags also compares the QoS
strings of ``metadata.yaml`` with those inside the storage and silently yields nothing when
they differ. Every row is checked (:func:`checked`): one of a type rosbag2 does not write is
skipped and counted (:class:`RowTally`).

A directory with ``metadata.yaml`` has it type-checked (:class:`MetadataDirectory`, read
through :class:`MetadataReader`). A ROS 2 bag directory without ``metadata.yaml`` (its recorder
was killed, or the file was lost) is read from its storage files (:class:`StorageDirectory`,
through :class:`StorageFilesReader`), as ``ros2 bag reindex`` would rebuild it: the ``.db3``
and ``.mcap`` files (and their zstd-compressed ``.zstd`` forms) in split order, ``name_0``,
``name_1``... Topics, types, counts and the time span come from the storage files themselves
(sqlite's ``topics`` and ``messages`` tables, the MCAP summary or a scan), message definitions
from the first storage that carries one, and per-message zstd compression, which only
``metadata.yaml`` declares, is recognised by the zstd frame that starts each payload (a CDR
payload starts with a zero byte). Nothing is written next to the bag; compressed storage files
are decompressed, bounded (:func:`file_decompression_limit`), into a temporary directory, as
rosbags does for a bag with metadata.
"""

from __future__ import annotations

import heapq
import os
import struct
from collections.abc import Collection, Generator, Iterable, Iterator, Mapping
from contextlib import ExitStack
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import TYPE_CHECKING

import apsw
import zstandard
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
)
from rosbags.rosbag2 import Reader as Ros2Reader
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.rosbag2.metadata import ReaderMetadata
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

from safety_audit.errors import LogReadError, one_line
from safety_audit.readers._bag2_metadata import MetadataError, read_metadata
from safety_audit.readers._decode import (
    CorruptChunkError,
    decompress_unit,
    decompression_limit,
    max_memory,
)
from safety_audit.readers._mcap import McapSource
from safety_audit.readers._recording import storage_files
from safety_audit.readers._source import CAUSE_CHARS, NO_MESSAGES_START, RowTally, log_time
from safety_audit.readers._sqlite_scan import (
    CountingSqlite3Reader,
    count_foreign_rows,
    sqlite_storage_problem,
)

if TYPE_CHECKING:
    from rosbags.interfaces.typing import RPath
    from rosbags.rosbag2.reader import ReaderProtocol

__all__ = [
    "Directory",
    "MetadataReader",
    "StorageDirectory",
    "StorageFilesReader",
    "checked",
    "file_decompression_limit",
    "mcap_storage_damage",
    "sqlite_shortfalls",
    "storage_span",
]

_PIECE_BYTES = 1 << 20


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


def checked(
    messages: Iterable[tuple[Connection, object, object]],
    tally: RowTally,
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


def storage_span(storage: Sqlite3Reader | McapReader) -> tuple[int, int, int] | None:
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


class Directory:
    """A rosbag2 bag directory as rosbags' directory reader would see it, on untrusted input.

    It implements the storage protocol of ``rosbags.rosbag2.Reader`` (``connections``,
    ``metadata``, ``open``, ``close``, ``messages``) and lists its open storage readers in
    ``storages``. Messages of every storage file are merged by log time and matched to the
    bag's connections by topic and type only; each row is checked (:func:`checked`), skipped
    rows counted in ``tally``. File-compressed storage files are decompressed, bounded, into a
    private temporary directory that closing (or a failed opening) removes.

    Args:
        path: The bag directory.
    """

    def __init__(self, path: RPath) -> None:
        self.path = Path(str(path))
        self.paths: list[Path] = []
        self.connections: list[Connection] = []
        self.metadata = ReaderMetadata(0, NO_MESSAGES_START, 0, 0, None, None, None, None)
        self.storages: list[Sqlite3Reader | McapReader] = []
        self.notes: list[str] = []
        self.tally = RowTally()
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
        self, file: Path, stack: ExitStack, *, compressed: bool, per_topic: bool = True
    ) -> Sqlite3Reader | McapReader:
        """Open one storage file (decompressing it first when ``compressed``).

        An sqlite file's messages are counted per topic only when ``per_topic`` (see
        :class:`~._sqlite_scan.CountingSqlite3Reader`).
        """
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
                damage = mcap_storage_damage(path)
                if damage is not None:
                    raise Ros2ReaderError(damage.replace(path.name, file.name))
        if path.suffix == ".db3":
            problem = sqlite_storage_problem(path)
            if problem is not None:
                msg = f"storage file {file.name}: {problem}"
                raise Ros2ReaderError(msg)
        storage: Sqlite3Reader | McapReader = (
            CountingSqlite3Reader(path, per_topic=per_topic)
            if path.suffix == ".db3"
            else McapReader(path)
        )
        storage.open()
        stack.callback(storage.close)
        self.storages.append(storage)
        return storage

    def _storage_metadata(
        self, count: int | None = None, span: tuple[int, int] | None = None
    ) -> tuple[int, int, int, int]:
        """(duration, start, end, count) of the storage files, or from ``span`` if given."""
        spans = [s for s in map(storage_span, self.storages) if s is not None]
        total = sum(s[2] for s in spans)
        if span is not None:
            start, end = span
        else:
            start = min((s[0] for s in spans), default=NO_MESSAGES_START)
            end = max((s[1] for s in spans), default=0)
        total = total if count is None else count
        if not total or end <= start:
            return 0, NO_MESSAGES_START, 0, total
        return end - start, start, end, total

    def close(self) -> None:
        """Close every storage file (and remove the decompressed ones)."""
        stack, self._stack = self._stack, None
        self.connections = []
        self.storages = []
        self._compressed = []
        self._unpacked = None
        self.metadata = ReaderMetadata(0, NO_MESSAGES_START, 0, 0, None, None, None, None)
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
                streams.append(checked(stream, self.tally, own=own, compressed=compressed))
        yield from heapq.merge(*streams, key=log_time)

    def _check_cdr(self) -> None:
        formats = {
            c.ext.serialization_format
            for c in self.connections
            if isinstance(c.ext, ConnectionExtRosbag2)
        }
        if noncdr := formats - {"cdr"}:
            msg = f"Serialization format {noncdr!r} is not supported."
            raise Ros2ReaderError(msg)


class _MetadataDirectory(Directory):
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
        # Each topic's count in metadata.yaml is the one used (and checked against what is read),
        # so sqlite counts them only for a topic without one (a pass over every message).
        per_topic = any(topic.message_count is None for topic in meta.topics)
        for file in self.paths:
            storage = self._open_storage(
                file, stack, compressed=meta.compression_mode == "file", per_topic=per_topic
            )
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
        if start == NO_MESSAGES_START and meta.start_ns is not None and meta.duration_ns:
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
            total = storage.metadata.message_count
            if type(total) is not int or not total:
                continue
            counted = not isinstance(storage, CountingSqlite3Reader) or storage.counted
            if counted and total <= sum(c.msgcount for c in storage.connections):
                continue  # the usual case, known without another pass over the table
            try:
                foreign = count_foreign_rows(Path(str(storage.path)))
            except apsw.Error as err:  # as counting the rows at opening would have failed
                msg = f"Cannot open database {storage.path}: {err}"
                raise Ros2ReaderError(msg) from err
            if foreign:
                rows = "message names" if foreign == 1 else "messages name"
                self.notes.append(
                    f"storage file {path.name}: {foreign} {rows} a topic id its topics table "
                    "does not hold; skipped"
                )


class StorageDirectory(Directory):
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


class MetadataReader(Ros2Reader):
    """rosbags' rosbag2 reader, over a directory whose ``metadata.yaml`` is type-checked."""

    STORAGE_PLUGINS: Mapping[str, type[ReaderProtocol]] = {
        **Ros2Reader.STORAGE_PLUGINS,
        "dir": _MetadataDirectory,
    }


class StorageFilesReader(Ros2Reader):
    """rosbags' rosbag2 reader, over the storage files of a directory without metadata.yaml."""

    STORAGE_PLUGINS: Mapping[str, type[ReaderProtocol]] = {
        **Ros2Reader.STORAGE_PLUGINS,
        "dir": StorageDirectory,
    }


def mcap_storage_damage(path: Path) -> str | None:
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


def sqlite_shortfalls(path: Path) -> list[str]:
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
