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
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Collection, Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Protocol, cast

from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag2 import Reader as Ros2Reader

from safety_audit.readers._decode import (
    Decoder,
    DefinitionFormat,
    TypeRegistry,
    cdr_decoder,
    failing_decoder,
    ros1_decoder,
    store_by_distro,
)
from safety_audit.readers._source import (
    Format,
    LogSource,
    MessageDecodeError,
    one_line,
    read_error,
)
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, RawMessage

__all__ = ["BagSource"]

_NO_MESSAGES_START = 2**63 - 1

_DEFINITION_FORMATS: dict[MessageDefinitionFormat, DefinitionFormat] = {
    MessageDefinitionFormat.MSG: "msg",
    MessageDefinitionFormat.IDL: "idl",
    MessageDefinitionFormat.NONE: "none",
}


class _Storage(Protocol):
    """One storage file of a rosbag2 directory, as rosbags' storage plugins expose it."""

    connections: list[Connection]

    def messages(
        self,
        connections: Collection[Connection],
        start: int | None = None,
        stop: int | None = None,
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """Yield (connection, log time, payload) in log-time order."""


def _log_time(item: tuple[Connection, int, bytes]) -> int:
    return item[1]


class BagSource(LogSource):
    """An open ROS 1 bag or ROS 2 bag (directory, or a lone ``.db3`` storage file).

    Args:
        path: The bag.
        fmt: ``ros1`` or ``ros2``.

    Raises:
        LogReadError: rosbags cannot open the bag (damaged index, unsupported serialisation,
            unreadable metadata...).
    """

    def __init__(self, path: Path, fmt: Format) -> None:
        super().__init__(path, fmt)
        self._reader: Ros1Reader | Ros2Reader
        try:
            self._reader = Ros1Reader(path) if fmt == "ros1" else Ros2Reader(path)
            self._reader.open()
        except PermissionError:
            raise read_error(path, "permission denied") from None
        except Exception as err:  # rosbags raises assorted errors on damaged bags
            raise read_error(path, _explain(fmt, err)) from None
        try:
            self._connections: list[Connection] = list(self._reader.connections)
            distro = self._reader.ros_distro if isinstance(self._reader, Ros2Reader) else None
        except Exception as err:
            self._reader.close()
            raise read_error(path, _explain(fmt, err)) from None
        self._types = TypeRegistry(fallback=store_by_distro(distro) if fmt == "ros2" else None)
        topics: dict[str, tuple[str, int]] = {}
        for conn in self._connections:
            msgtype, count = topics.get(conn.topic, (conn.msgtype, 0))
            topics[conn.topic] = (msgtype, count + conn.msgcount)
        self._topics = dict(sorted(topics.items()))
        start, end = self._reader.start_time, self._reader.end_time
        if start != _NO_MESSAGES_START and end > start and any(n for _, n in topics.values()):
            self._start_ns, self._end_ns = start, end - 1  # rosbags' end is one past the last

    # --- iteration ----------------------------------------------------------------------------

    def _storages(self) -> list[_Storage] | None:
        """The storage files of a bag directory, when the bag can be read from them directly."""
        if not isinstance(self._reader, Ros2Reader):
            return None
        storage = self._reader.storage
        storages = getattr(storage, "storages", None)
        metadata = getattr(storage, "metadata", None)
        if (
            not isinstance(storages, list)
            or getattr(metadata, "compression_mode", None) == "message"
        ):
            return None  # a lone storage file, or per-message compression: rosbags' own path
        return cast("list[_Storage]", storages)

    def _raw_messages(
        self,
        topics: frozenset[str] | None,
        start_ns: int | None,
        stop_ns: int | None,
        stack: ExitStack,
    ) -> Iterator[tuple[Connection, int, bytes]]:
        storages = self._storages()
        if storages is not None:
            streams = []
            for storage in storages:
                conns = [c for c in storage.connections if topics is None or c.topic in topics]
                if conns:
                    streams.append(storage.messages(conns, start_ns, stop_ns))
            return heapq.merge(*streams, key=_log_time)
        conns = [c for c in self._connections if topics is None or c.topic in topics]
        if not conns:
            return iter(())
        if isinstance(self._reader, Ros1Reader) and len(conns) > 1 and self._chunks_overlap():
            return self._ros1_per_connection(conns, start_ns, stop_ns, stack)
        return self._reader.messages(connections=conns, start=start_ns, stop=stop_ns)

    def _chunks_overlap(self) -> bool:
        """Whether the ROS 1 bag's chunks overlap in time (bags merged after recording)."""
        assert isinstance(self._reader, Ros1Reader)
        infos = sorted(self._reader.chunk_infos, key=lambda c: c.start_time)
        return any(b.start_time < a.end_time for a, b in itertools.pairwise(infos))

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
            reader = stack.enter_context(Ros1Reader(self._path))
            own = [c for c in reader.connections if c.id == conn.id]
            streams.append(reader.messages(connections=own, start=start_ns, stop=stop_ns))
        return heapq.merge(*streams, key=_log_time)

    def _iter(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        last_ns = self._start_ns if start_ns is None else start_ns
        read = 0
        with ExitStack() as stack:
            try:
                for conn, log_ns, data in self._raw_messages(topics, start_ns, stop_ns, stack):
                    last_ns = log_ns
                    read += 1
                    yield RawMessage(conn.topic, conn.msgtype, log_ns, bytes(data))
            except Exception as err:  # rosbags raises assorted errors on damaged chunks
                detail = (
                    f"reading stopped after {read} messages ({one_line(err)}); "
                    "later messages are lost"
                )
                self._note(
                    IntegrityIssue(IntegrityKind.UNREADABLE, "", last_ns, self._end_ns, detail)
                )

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
        self._reader.close()


def _explain(fmt: Format, err: Exception) -> str:
    cause = one_line(err)
    if fmt == "ros1" and ("index" in cause.lower() or "reindex" in cause.lower()):
        return (
            f"ROS 1 bag index is missing or damaged, as in a truncated or unfinished "
            f"recording; `rosbag reindex` may recover it ({cause})"
        )
    label = "ROS 1 bag" if fmt == "ros1" else "ROS 2 bag"
    return f"cannot open the {label}: {cause}"
