"""The fast path of ``extract_signals``: the mapped fields of whole topics, decoded with numpy.

For each mapped topic it can handle, the fast path finds the topic's messages in the file
without a Python step per message (MCAP chunks through their message indexes, rosbag2 sqlite3
rows, ROS 1 chunks through their index records), decodes the mapped fields with a compiled
:class:`~._fastcdr.MessageLayout`, and orders the rows the way the library path's iterator
yields them. It gives, topic by topic, exactly what the library path would put in its buffers;
or nothing for that topic, which is then read through the library:

- a topic whose type, encoding or mapped paths the layout does not handle, or whose signals
  expect another type than it carries, or whose channels disagree on the definition;
- a topic where any message would fail to deserialise (the library reports the failure);
- a topic whose order the fast path cannot reproduce (equal log times where the library's
  order among them is not known);
- a topic where a few sample messages, decoded by the library's own decoder and read by the
  library's field getters, do not give the same values (a last guard against any difference
  in how the type was resolved).

Anything wrong with the file itself (a damaged or unindexed chunk, an index that does not
account for every message, a truncated file) makes the fast path give up on the whole file, so
the library path, which handles damage, reads it and reports it. So does a rosbag2 directory
without ``metadata.yaml``: the library path reads it from its storage files.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from mcap.records import Channel, Schema

from safety_audit.readers._decode import (
    DefinitionFormat,
    TypeRegistry,
    ros2_msgtype,
)
from safety_audit.readers._fastcdr import Encoding, MessageLayout, gather_rows
from safety_audit.readers._fields import compile_path, header_stamp_ns, leaf
from safety_audit.readers._mcap import McapSource
from safety_audit.readers._mcap_scan import ChannelRows, ChunkGroup, ScanError, scan_chunks
from safety_audit.readers._progress import Progress
from safety_audit.readers._source import LogSource, MessageDecodeError
from safety_audit.readers._types import IntegrityKind, RawMessage

if TYPE_CHECKING:  # the bag readers (rosbags.rosbag2, apsw, the ROS 1 scan) load only for a bag
    from safety_audit.readers._rosbag import BagSource

__all__ = ["Request", "TopicRows", "file_log_times", "read_fast"]

Int64Array = npt.NDArray[np.int64]
Column = npt.NDArray[Any]
"""float64 values, or an object array of ``str``."""

_SAMPLED_BATCHES = frozenset(2**i for i in range(64)) | {0}
"""Batches whose first and last messages are checked against the library (0, 1, 2, 4, 8...):
the layout is one per topic, so a few samples over the whole recording check it as well as
two a batch did, at a fiftieth of the library decodes on an hour."""
_SMALL_BATCH = 256
"""Batches of fewer messages than this are set aside and decoded together with the next ones."""
_SET_ASIDE_BYTES = 256 << 10
"""...and so are batches of messages all of one size, up to this many bytes (copied out in one
numpy pass): a topic of small fixed-size messages (a heading, thruster commands) is decoded
once every 256 KiB instead of once a group, and each decode costs about 0.2 ms however few
messages it holds."""
_SMALL_BATCH_BYTES = 256 << 10
"""Batches set aside are decoded once they hold more than this many bytes (and at the end):
at most this much more memory per topic."""


@dataclass(frozen=True, slots=True)
class Request:
    """What the extraction needs from one topic.

    Attributes:
        msgtypes: The message types its signals expect.
        paths: The mapped field paths of all its signals, each once.
        stamp: Whether some signal is stamped by the header.
        clock: Also gather the header stamp when the type has one (for the reconciliation of
            the clocks); a type without one is read all the same, without stamps.
    """

    msgtypes: frozenset[str]
    paths: tuple[str, ...]
    stamp: bool
    clock: bool = False


@dataclass(frozen=True, slots=True)
class TopicRows:
    """One topic's messages as the library path would have buffered them, in its order.

    Attributes:
        log_ns: Log times. [ns]
        stamp_ns: Header stamps when requested (and, for ``clock``, when the type has them).
            [ns]
        columns: Field path to values (float64, or object arrays of ``str``).
        file_rows: The rows in file order (``log_ns[file_rows]`` are the log times as the file
            holds them); None when that is the rows' own order, or when ``file_known`` is not.
        file_known: Whether the file order is known (not for rosbag2 sqlite3, whose rows are
            read by log time, nor for a ROS 1 topic on several connections).
    """

    log_ns: Int64Array
    stamp_ns: Int64Array | None
    columns: Mapping[str, Column]
    file_rows: Int64Array | None = None
    file_known: bool = True

    @property
    def read(self) -> int:
        """Messages read."""
        return len(self.log_ns)


@dataclass(slots=True)
class _Sample:
    row: int
    log_ns: int
    data: bytes


class _Topic:
    """The fast decoding of one topic, batch by batch, into arrays sized from its count.

    Batches must come in the order in which the library yields messages of equal log times
    (file order, query order), so that a stable sort by log time reproduces its order; with
    ``ranked``, each batch carries the rank of its source (connection) among the topic's, and
    equal log times go by rank first.
    """

    def __init__(
        self,
        topic: str,
        msgtype: str,
        request: Request,
        layout: MessageLayout,
        expected: int,
        *,
        ranked: bool = False,
        file_known: bool = True,
    ) -> None:
        self.topic = topic
        self.msgtype = msgtype
        self.request = request
        self.layout = layout
        self.capacity = max(expected, 16)
        self.log_ns = np.empty(self.capacity, dtype=np.int64)
        self.stamp_ns = np.empty(self.capacity, dtype=np.int64) if layout.stamps else None
        self.ranks = np.empty(self.capacity, dtype=np.int64) if ranked else None
        self.columns: list[Column | None] = [None] * len(request.paths)
        self.samples: list[_Sample] = []
        self.last: _Sample | None = None
        self.batches = 0
        self.rows = 0
        self.pending: list[tuple[npt.NDArray[np.uint8], Int64Array, Int64Array, int]] = []
        self.pending_bytes = 0
        self.failed = False
        self.file_known = file_known and not ranked

    def add(
        self,
        buf: npt.NDArray[np.uint8],
        starts: Int64Array,
        sizes: Int64Array,
        log_ns: Int64Array,
        rank: int = 0,
    ) -> int:
        """Decode one batch; return how many messages it held (0 once the topic failed).

        ``rank`` orders the batches of several sources (connections) of one topic: at equal log
        times the library yields the lower rank first. A small batch (few messages of a topic in
        this group, or few bytes of messages all of one size) is copied aside and decoded with
        the next ones, in the same order: one numpy pass for many small batches instead of one
        each.
        """
        n = len(starts)
        if self.failed or n == 0:
            return 0
        total = int(sizes.sum())
        few = n < _SMALL_BATCH
        if total <= _SMALL_BATCH_BYTES and (few or total <= _SET_ASIDE_BYTES):
            if few:
                spans = zip(starts.tolist(), sizes.tolist(), strict=True)
                payload = np.concatenate([buf[a : a + z] for a, z in spans])
            elif bool((sizes == sizes[0]).all()):
                payload = gather_rows(buf, starts, int(sizes[0])).reshape(-1)
            else:
                payload = None
            if payload is not None:
                self.pending.append((payload, sizes, log_ns, rank))
                self.pending_bytes += total
                if self.pending_bytes > _SMALL_BATCH_BYTES:
                    self._flush()
                return 0 if self.failed else n
        self._flush()
        return self._decode(buf, starts, sizes, log_ns, rank)

    def _flush(self) -> None:
        """Decode the small batches set aside, as one batch."""
        if not self.pending:
            return
        pieces, self.pending = self.pending, []
        self.pending_bytes = 0
        buf = np.concatenate([p[0] for p in pieces])
        sizes = np.concatenate([p[1] for p in pieces]).astype(np.int64)
        starts = np.zeros(len(sizes), dtype=np.int64)
        np.cumsum(sizes[:-1], out=starts[1:])
        log_ns = np.concatenate([p[2] for p in pieces])
        ranks = np.concatenate([np.full(len(p[1]), p[3], dtype=np.int64) for p in pieces])
        self._decode(buf, starts, sizes, log_ns, ranks)

    def _decode(
        self,
        buf: npt.NDArray[np.uint8],
        starts: Int64Array,
        sizes: Int64Array,
        log_ns: Int64Array,
        rank: int | Int64Array,
    ) -> int:
        if self.failed:
            return 0
        n = len(starts)
        decoded = self.layout.decode(buf, starts, sizes)
        if decoded is None:
            self.fail()
            return 0
        at = self.rows
        if at + n > self.capacity:
            self._grow(at + n)
        self.log_ns[at : at + n] = log_ns
        if self.ranks is not None:
            self.ranks[at : at + n] = rank
        if self.stamp_ns is not None:
            assert decoded.stamp_ns is not None
            self.stamp_ns[at : at + n] = decoded.stamp_ns
        for j, values in enumerate(decoded.columns):
            column = self.columns[j]
            if column is None:
                column = np.empty(self.capacity, dtype=values.dtype)
                self.columns[j] = column
            column[at : at + n] = values
        chosen = sorted({0, n - 1}) if self.batches in _SAMPLED_BATCHES else [n - 1]
        for i in chosen:
            s, size = int(starts[i]), int(sizes[i])
            sample = _Sample(at + i, int(log_ns[i]), buf[s : s + size].tobytes())
            if self.batches in _SAMPLED_BATCHES:
                self.samples.append(sample)
            else:
                self.last = sample  # the topic's last message is checked too
        self.batches += 1
        self.rows = at + n
        return n

    def _grow(self, needed: int) -> None:
        capacity = max(needed, 2 * self.capacity)

        def grown(array: npt.NDArray[Any]) -> npt.NDArray[Any]:
            out = np.empty(capacity, dtype=array.dtype)
            out[: self.rows] = array[: self.rows]
            return out

        self.log_ns = grown(self.log_ns)
        if self.ranks is not None:
            self.ranks = grown(self.ranks)
        if self.stamp_ns is not None:
            self.stamp_ns = grown(self.stamp_ns)
        self.columns = [None if c is None else grown(c) for c in self.columns]
        self.capacity = capacity

    def fail(self) -> None:
        self.failed = True
        self.columns = []
        self.samples.clear()
        self.last = None
        self.pending.clear()

    def finish(self, source: LogSource) -> TopicRows | None:
        """The rows in the library's order, after checking the samples; None to fall back."""
        self._flush()
        if self.failed:
            return None
        n = self.rows
        log_ns = self.log_ns[:n]
        permutation: Int64Array | None = None
        if n > 1 and self.ranks is not None:
            step = np.diff(log_ns)
            if bool((step <= 0).any()):
                ranks = self.ranks[:n]
                permutation = np.lexsort((np.arange(n), ranks, log_ns)).astype(np.int64)
        elif n > 1 and bool((np.diff(log_ns) < 0).any()):
            permutation = np.argsort(log_ns, kind="stable").astype(np.int64)

        def arrange(array: npt.NDArray[Any]) -> npt.NDArray[Any]:
            return array[:n] if permutation is None else array[:n][permutation]

        stamp_ns = arrange(self.stamp_ns) if self.stamp_ns is not None else None
        columns: dict[str, Column] = {}
        for path, column in zip(self.request.paths, self.columns, strict=True):
            columns[path] = np.empty(0, dtype=np.float64) if column is None else arrange(column)
        if permutation is None:
            where: Int64Array | None = None
        else:
            where = np.empty(n, dtype=np.int64)
            where[permutation] = np.arange(n)
        file_rows = where if self.file_known else None
        rows = TopicRows(arrange(self.log_ns), stamp_ns, columns, file_rows, self.file_known)
        if not self._samples_agree(source, rows, where):
            return None
        return rows

    def _samples_agree(self, source: LogSource, rows: TopicRows, where: Int64Array | None) -> bool:
        """Decode the samples with the library; compare with the fast rows."""
        getters = [compile_path(p) for p in self.request.paths]
        samples = self.samples if self.last is None else [*self.samples, self.last]
        for sample in samples:
            row = sample.row if where is None else int(where[sample.row])
            if int(rows.log_ns[row]) != sample.log_ns:
                return False
            raw = RawMessage(self.topic, self.msgtype, sample.log_ns, sample.data)
            try:
                message = source.deserialize(raw)
                for path, get in zip(self.request.paths, getters, strict=True):
                    if not _same(leaf(get(message)), rows.columns[path][row]):
                        return False
                if rows.stamp_ns is not None and header_stamp_ns(message) != int(
                    rows.stamp_ns[row]
                ):
                    return False
            except Exception:
                return False
        return True


def _row_limit(path: Path) -> int:
    """A bound on the rows to preallocate for a recording (grown past it when needed).

    The counts that size the arrays come from the file's own index or metadata; a damaged one
    must not make the reader allocate more than the file could hold.
    """
    try:
        files = [path] if path.is_file() else [p for p in path.iterdir() if p.is_file()]
        return sum(p.stat().st_size for p in files) // 8
    except OSError:
        return 0


def _same(expected: float | str, got: object) -> bool:
    if type(expected) is str:
        return type(got) is str and got == expected
    if not isinstance(got, float | np.floating):
        return False
    return struct.pack("<d", expected) == struct.pack("<d", float(got))


def read_fast(
    source: LogSource, requests: Mapping[str, Request], progress: Progress
) -> dict[str, TopicRows]:
    """Read what the fast path can of the requested topics.

    Args:
        source: The open recording.
        requests: Topic to what its signals need (topics present in the recording).
        progress: Advanced by the messages decoded here.

    Returns:
        The topics read, each exactly as the library path would have read it; the others are
        left to the library path.
    """
    if any(i.kind is not IntegrityKind.TYPE_CONFLICT for i in source.integrity):
        return {}  # damage found on opening: the library path reads and reports it
    if isinstance(source, McapSource):
        return _read_mcap(source, requests, progress)
    bag = _bag_source(source)
    if bag is not None and bag.format == "ros2":
        return _read_ros2(bag, requests, progress)
    if bag is not None and bag.format == "ros1":
        return _read_ros1(bag, requests, progress)
    return {}


def _bag_source(source: LogSource) -> BagSource | None:
    """``source`` as a ROS bag's, or None; an MCAP file never loads the bag readers."""
    if isinstance(source, McapSource):
        return None
    from safety_audit.readers._rosbag import BagSource  # noqa: PLC0415

    return source if isinstance(source, BagSource) else None


def file_log_times(source: LogSource, topics: Collection[str]) -> dict[str, Int64Array]:
    """Per topic, its log times in file order, as the fast path would see them.

    For the library path, whose messages come by log time: read from the same scans as the fast
    path (MCAP chunks through their message indexes, ROS 1 chunks through their index records),
    on the same conditions (an undamaged, indexed file; a ROS 1 topic on one connection), so
    that both paths know the same file order. Topics whose order cannot be known this way (and
    every topic of a rosbag2 sqlite3 bag, read by log time) are left out.
    """
    if source.integrity or not topics:
        return {}
    wanted_topics = frozenset(topics)
    if isinstance(source, McapSource):
        try:
            return _mcap_file_order(source, wanted_topics)
        except (ScanError, OSError):
            return {}
    bag = _bag_source(source)
    if bag is not None and bag.format == "ros1":
        return _ros1_file_order(bag, wanted_topics)
    return {}


def _mcap_file_order(source: McapSource, topics: frozenset[str]) -> dict[str, Int64Array]:
    if not source.indexed:
        return {}
    summary = source.summary
    if summary is None or not summary.chunk_indexes:
        return {}
    with source.path.open("rb") as stream:
        by_topic: dict[str, list[int]] = {}
        for cid in sorted(summary.channels):
            if summary.channels[cid].topic in topics:
                by_topic.setdefault(summary.channels[cid].topic, []).append(cid)
        parts: dict[str, list[Int64Array]] = {topic: [] for topic in by_topic}
        wanted = frozenset(cid for cids in by_topic.values() for cid in cids)
        with scan_chunks(stream, summary.chunk_indexes, wanted) as groups:
            _file_order_of(groups, by_topic, parts)
    return {t: np.concatenate(p) if p else np.empty(0, np.int64) for t, p in parts.items()}


def _file_order_of(
    groups: Iterable[ChunkGroup],
    by_topic: Mapping[str, list[int]],
    parts: Mapping[str, list[Int64Array]],
) -> None:
    """Each topic's log times of each group, in file order."""
    for group in groups:
        for topic, cids in by_topic.items():
            rows = _in_file_order(group, cids)
            if rows is not None:
                parts[topic].append(rows.log_ns)


def _in_file_order(group: ChunkGroup, cids: Iterable[int]) -> ChannelRows | None:
    """The rows of a topic's channels in a group, in file order (None: none in it).

    One channel's are in file order already; several channels' are merged back into it, by
    chunk and then by record offset (the library's order of equal log times).
    """
    found = [group.rows[cid] for cid in cids if cid in group.rows]
    if len(found) < 2:
        return found[0] if found else None
    starts, sizes, log_ns, chunks, records = (
        np.concatenate([getattr(r, a) for r in found])
        for a in ("starts", "sizes", "log_ns", "chunk_offsets", "record_offsets")
    )
    order = np.lexsort((records, chunks))
    return ChannelRows(*(a[order] for a in (starts, sizes, log_ns, chunks, records)))


def _ros1_file_order(source: BagSource, topics: frozenset[str]) -> dict[str, Int64Array]:
    from safety_audit.readers._ros1_scan import Bag1Error, iter_groups, open_bag1  # noqa: PLC0415

    try:
        with source.path.open("rb") as stream:
            bag = source.ros1_index
            if bag is None:
                bag = open_bag1(stream)
            by_topic: dict[str, list[int]] = {}
            for conn in bag.connections:
                if conn.topic in topics:
                    by_topic.setdefault(conn.topic, []).append(conn.id)
            single = {topic: cids[0] for topic, cids in by_topic.items() if len(cids) == 1}
            parts: dict[str, list[Int64Array]] = {topic: [] for topic in single}
            for group in iter_groups(stream, bag, frozenset(single.values())):
                for topic, cid in single.items():
                    found = group.rows.get(cid)
                    if found is not None:
                        parts[topic].append(found[2])
    except (Bag1Error, OSError):
        return {}
    return {t: np.concatenate(p) if p else np.empty(0, np.int64) for t, p in parts.items()}


# --- MCAP ---------------------------------------------------------------------------------------


def _schema_format(
    schema: Schema | None, message_encoding: str
) -> tuple[Encoding, DefinitionFormat] | None:
    if schema is None:
        return None
    if message_encoding == "cdr" and schema.encoding == "ros2msg":
        return "cdr", "msg"
    if message_encoding == "cdr" and schema.encoding == "ros2idl":
        return "cdr", "idl"
    if message_encoding == "ros1" and schema.encoding == "ros1msg":
        return "ros1", "msg"
    return None


def _layout(
    registry: TypeRegistry,
    msgtype: str,
    fmt: DefinitionFormat,
    text: str,
    request: Request,
    encoding: Encoding,
) -> MessageLayout | None:
    if request.msgtypes != {msgtype}:
        return None  # some signal expects another type: the library reports it
    try:
        store = registry.store_for(msgtype, fmt, text)
    except MessageDecodeError:
        return None
    stamp = request.stamp or request.clock
    try:
        layout = MessageLayout.compile(
            store, msgtype, request.paths, stamp=stamp, encoding=encoding
        )
        if layout is None and stamp and not request.stamp:
            # No header stamp to reconcile (or one the layout does not gather): the fields only.
            layout = MessageLayout.compile(
                store, msgtype, request.paths, stamp=False, encoding=encoding
            )
    except RecursionError:  # a definition that contains itself: the library reports it
        return None
    return layout


def _mcap_topic(
    registry: TypeRegistry,
    topic: str,
    channels: list[Channel],
    schemas: Mapping[int, Schema],
    request: Request,
    expected: int,
) -> _Topic | None:
    first = channels[0]
    schema = schemas.get(first.schema_id)
    for other in channels[1:]:
        theirs = schemas.get(other.schema_id)
        if other.message_encoding != first.message_encoding or (
            (theirs.name, theirs.encoding, theirs.data) if theirs else None
        ) != ((schema.name, schema.encoding, schema.data) if schema else None):
            return None
    formats = _schema_format(schema, first.message_encoding)
    if formats is None or schema is None:
        return None
    encoding, fmt = formats
    msgtype = ros2_msgtype(schema.name)
    text = schema.data.decode("utf-8", errors="replace")
    layout = _layout(registry, msgtype, fmt, text, request, encoding)
    if layout is None:
        return None
    return _Topic(topic, msgtype, request, layout, expected)


def _read_mcap(
    source: McapSource, requests: Mapping[str, Request], progress: Progress
) -> dict[str, TopicRows]:
    if not source.indexed:
        return {}
    path: Path = source.path
    try:
        stream = path.open("rb")
    except OSError:
        return {}
    with stream:
        summary = source.summary  # parsed and checked once, when the file was opened
        if summary is None or not summary.chunk_indexes:
            return {}
        by_topic: dict[str, list[Channel]] = {}
        for cid in sorted(summary.channels):
            channel = summary.channels[cid]
            if channel.topic in requests:
                by_topic.setdefault(channel.topic, []).append(channel)
        registry = source.type_registry
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        limit = _row_limit(path)
        topics: dict[str, _Topic] = {}
        wanted = frozenset(ch.id for chs in by_topic.values() for ch in chs)
        try:
            # The first groups decompress while the decoders are built (the message definitions
            # parsed, the types generated and the layouts compiled: 30 ms for the Zarco types).
            with scan_chunks(stream, summary.chunk_indexes, wanted) as groups:
                for topic, channels in by_topic.items():
                    expected = min(sum(counts.get(c.id, 0) for c in channels), limit)
                    state = _mcap_topic(
                        registry, topic, channels, summary.schemas, requests[topic], expected
                    )
                    if state is not None:
                        topics[topic] = state
                if not topics:
                    return {}
                _decode_groups(groups, topics, by_topic, progress)
        except (ScanError, OSError):
            return {}
    out: dict[str, TopicRows] = {}
    for topic, state in topics.items():
        rows_or_none = state.finish(source)
        if rows_or_none is not None:
            out[topic] = rows_or_none
    return out


def _decode_groups(
    groups: Iterable[ChunkGroup],
    topics: Mapping[str, _Topic],
    by_topic: Mapping[str, list[Channel]],
    progress: Progress,
) -> None:
    """Decode each topic's messages of each group, in file order."""
    for group in groups:
        for topic, state in topics.items():
            rows = _in_file_order(group, (c.id for c in by_topic[topic]))
            if rows is not None:
                progress.advance(state.add(group.buffer, rows.starts, rows.sizes, rows.log_ns))


# --- ROS 2 (sqlite3) ----------------------------------------------------------------------------


def _read_ros2(
    source: BagSource, requests: Mapping[str, Request], progress: Progress
) -> dict[str, TopicRows]:
    from safety_audit.readers._sqlite_scan import Bag2Error, iter_rows, open_bag2  # noqa: PLC0415

    folder = source.path
    if not (folder / "metadata.yaml").is_file():
        # A lone storage file, or a directory without metadata.yaml that the library path
        # reads from its storage files (split order, counts, compression): it reads them all.
        return {}
    try:
        bag = open_bag2(folder)
    except Bag2Error:
        return {}
    registry = source.type_registry
    limit = _row_limit(folder)
    topics: dict[str, _Topic] = {}
    for topic, request in requests.items():
        types = {t for s in bag.storages for name, t in s.topics.values() if name == topic}
        if len(types) != 1:
            continue
        (msgtype,) = types
        if (topic, msgtype) not in bag.topics:
            continue  # the library finds no connection to decode it with
        fmt, text = bag.definition(msgtype)
        fmts: dict[str, DefinitionFormat] = {"msg": "msg", "idl": "idl", "none": "none"}
        layout = _layout(registry, msgtype, fmts[fmt], text, request, "cdr")
        if layout is not None:
            expected = min(source.topics[topic][1], limit)
            topics[topic] = _Topic(topic, msgtype, request, layout, expected, file_known=False)
    if not topics:
        return {}
    try:
        for storage in bag.storages:
            wanted = [tid for tid, (name, _) in storage.topics.items() if name in requests]
            if not wanted:
                continue
            own = {
                topic: np.array(
                    [tid for tid, (name, _) in storage.topics.items() if name == topic],
                    dtype=np.int64,
                )
                for topic in topics
            }
            for batch in iter_rows(storage, wanted):
                for topic, state in topics.items():
                    if len(own[topic]) == 1:
                        chosen = np.flatnonzero(batch.topic_ids == own[topic][0])
                    else:
                        chosen = np.flatnonzero(np.isin(batch.topic_ids, own[topic]))
                    if len(chosen) == 0:
                        continue
                    done = state.add(
                        batch.buffer,
                        batch.starts[chosen],
                        batch.sizes[chosen],
                        batch.log_ns[chosen],
                    )
                    progress.advance(done)
    except Bag2Error:
        return {}
    out: dict[str, TopicRows] = {}
    for topic, state in topics.items():
        rows = state.finish(source)
        if rows is not None:
            out[topic] = rows
    return out


# --- ROS 1 --------------------------------------------------------------------------------------


def _read_ros1(
    source: BagSource, requests: Mapping[str, Request], progress: Progress
) -> dict[str, TopicRows]:
    from safety_audit.readers._ros1_scan import Bag1Error, iter_groups, open_bag1  # noqa: PLC0415

    try:
        stream = source.path.open("rb")
    except OSError:
        return {}
    with stream:
        bag = source.ros1_index
        if bag is None:
            try:
                bag = open_bag1(stream)
            except Bag1Error:
                return {}
        by_topic: dict[str, list[int]] = {}
        definitions: dict[str, tuple[str, str]] = {}
        for conn in bag.connections:
            if conn.topic in requests:
                by_topic.setdefault(conn.topic, []).append(conn.id)
                definitions.setdefault(conn.topic, (conn.msgtype, conn.definition))
        types: dict[str, set[str]] = {c.topic: set() for c in bag.connections}
        for conn in bag.connections:
            types[conn.topic].add(conn.msgtype)
        registry = source.type_registry
        limit = _row_limit(source.path)
        topics: dict[str, _Topic] = {}
        for topic, conns in by_topic.items():
            msgtype, text = definitions[topic]
            if types[topic] != {msgtype} or source.topics[topic][0] != msgtype:
                continue
            layout = _layout(registry, msgtype, "msg", text, requests[topic], "ros1")
            if layout is not None:
                expected = min(source.topics[topic][1], limit)
                topics[topic] = _Topic(
                    topic,
                    msgtype,
                    requests[topic],
                    layout,
                    expected,
                    ranked=len(conns) > 1,
                )
        if not topics:
            return {}
        wanted = frozenset(cid for conns in by_topic.values() for cid in conns)
        try:
            for group in iter_groups(stream, bag, wanted):
                for topic, state in topics.items():
                    for rank, cid in enumerate(by_topic[topic]):
                        found = group.rows.get(cid)
                        if found is not None:
                            progress.advance(state.add(group.buffer, *found, rank=rank))
        except (Bag1Error, OSError):
            return {}
    out: dict[str, TopicRows] = {}
    for topic, state in topics.items():
        rows = state.finish(source)
        if rows is not None:
            out[topic] = rows
    return out
