"""rosbag2 sqlite3 bags read in batches of rows straight into numpy.

The library path reads a rosbag2 directory through rosbags: one sqlite3 storage reader per file
(apsw, ``immutable=1``), its messages merged by log time. This module reads the same files
through the same binding, and gives each topic's rows in the order rosbags' query gives them.
When sqlite answers that query by walking an ascending index on the log time (every bag
rosbag2 writes), each topic's rows are its rows in row id order, stably sorted by log time:
the table is then read in row id ranges, one sqlite statement a range that returns the range's
payloads concatenated and its columns as text, on two worker threads while the caller decodes
(no Python step per row). Otherwise rosbags' own query is run, its rows fetched in batches.
Either way the result is one buffer of payloads and arrays of topic ids and log times.

It also resolves what the library path needs to decode a topic the way rosbags' reader does:
the topic's storage ids and type, and the message definition (the first storage connection of
that type that carries one) or, without one, the distribution's type store.

Only directories with a ``metadata.yaml`` are read here; the library path reads a directory
without one from its storage files.
"""

from __future__ import annotations

import collections
import contextlib
import gc
import itertools
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import apsw
import numpy as np
import numpy.typing as npt
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
)
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.rosbag2.metadata import ReaderMetadata, parse_qos
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

from safety_audit.readers._bag2_metadata import MetadataError, parse_bounded, read_metadata
from safety_audit.readers._decode import decompression_limit

__all__ = [
    "Bag2",
    "Bag2Error",
    "CountingSqlite3Reader",
    "RowBatch",
    "Storage",
    "count_foreign_rows",
    "iter_rows",
    "open_bag2",
    "sqlite_storage_problem",
]

Int64Array = npt.NDArray[np.int64]

_BATCH_ROWS = 1 << 13
"""Rows a batch holds (row ids a range spans): with two ranges read ahead, 8192 keep the peak
memory of an hour's extraction below that of reading rows one by one (about 5 MB a batch)."""
_CACHE_KIB = 16 << 10


class Bag2Error(Exception):
    """The bag is not one the fast path reads; the library path reads it."""


@dataclass(frozen=True, slots=True)
class Storage:
    """One sqlite3 storage file of the bag.

    Attributes:
        path: The ``.db3`` file.
        topics: Storage topic id to (topic name, type), in id order.
        definitions: Type name to (``msg`` or ``idl``, text): the first definition of the type
            in the file's ``message_definitions`` table.
    """

    path: Path
    topics: dict[int, tuple[str, str]]
    definitions: dict[str, tuple[str, str]]


@dataclass(frozen=True, slots=True)
class Bag2:
    """What the fast path needs of a rosbag2 sqlite3 directory.

    Attributes:
        distro: ``ros_distro`` of its metadata (None when absent).
        topics: (topic, type) of its metadata's ``topics_with_message_count``, in order.
        storages: Its storage files, in metadata order.
    """

    distro: str | None
    topics: list[tuple[str, str]]
    storages: list[Storage] = field(default_factory=list)

    def definition(self, msgtype: str) -> tuple[str, str]:
        """(format, text) the library path decodes ``msgtype`` with; ``("none", "")`` if none."""
        for storage in self.storages:
            found = storage.definitions.get(msgtype)
            if found is not None and any(t == msgtype for _, t in storage.topics.values()):
                return found
        return ("none", "")


@dataclass(frozen=True, slots=True)
class RowBatch:
    """Consecutive rows of the query.

    Attributes:
        buffer: The payloads, one after the other.
        starts: Offset of each payload in ``buffer``.
        sizes: Size of each payload. [B]
        topic_ids: Storage topic id of each row.
        log_ns: Log time of each row. [ns]
    """

    buffer: npt.NDArray[np.uint8]
    starts: Int64Array
    sizes: Int64Array
    topic_ids: Int64Array
    log_ns: Int64Array


def _connect(path: Path) -> apsw.Connection:
    return apsw.Connection(
        f"file:{path}?immutable=1", flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI
    )


def _storage(path: Path) -> Storage:
    connection = _connect(path)
    try:
        names = {
            row[0]
            for row in connection.execute(
                "SELECT name FROM sqlite_master WHERE type='table' AND name IN "
                "('messages', 'topics', 'schema', 'message_definitions')"
            )
        }
        if not {"messages", "topics"} <= names:
            raise Bag2Error("storage without messages or topics")
        schema = 0
        if "schema" in names:
            row = connection.execute("SELECT schema_version FROM schema").fetchone()
            schema = int(row[0]) if row else -1
        topics = {
            int(tid): (str(name), str(typ))
            for tid, name, typ in connection.execute(
                "SELECT id, name, type FROM topics ORDER BY id"
            )
        }
        definitions: dict[str, tuple[str, str]] = {}
        if schema >= 4 and "message_definitions" in names:
            formats = {"ros2msg": "msg", "ros2idl": "idl"}
            for name, encoding, text in connection.execute(
                "SELECT topic_type, encoding, encoded_message_definition "
                "FROM message_definitions ORDER BY id"
            ):
                if name in definitions:
                    continue
                if encoding not in formats:
                    raise Bag2Error(f"definition encoding {encoding!r}")
                definitions[str(name)] = (formats[encoding], str(text))
    finally:
        connection.close()
    return Storage(path, topics, definitions)


def open_bag2(folder: Path) -> Bag2:
    """Read the metadata and the storage tables of an uncompressed sqlite3 bag directory.

    The metadata is read through :func:`~._bag2_metadata.read_metadata`, as the library path
    reads it, and each storage file's schema checked as there (:func:`sqlite_storage_problem`).

    Raises:
        Bag2Error: Another storage plugin, compression, a missing or unreadable metadata file,
            or an unreadable storage: the library path reads (or reports) it.
    """
    try:
        meta = read_metadata(folder)
    except MetadataError as err:
        raise Bag2Error(str(err)) from None
    if meta.storage_identifier != "sqlite3":
        raise Bag2Error("not sqlite3 storage")
    if meta.compression_mode is not None:
        raise Bag2Error("compressed bag")
    topics = [(t.name, t.msgtype) for t in meta.topics]
    bag = Bag2(meta.ros_distro, topics)
    try:
        for name in meta.relative_file_paths:
            path = folder / name
            problem = sqlite_storage_problem(path)
            if problem is not None:
                raise Bag2Error(problem)
            bag.storages.append(_storage(path))
    except Bag2Error:
        raise
    except Exception as err:  # apsw and key errors: let the library path report it
        raise Bag2Error(str(err)) from None
    return bag


@contextlib.contextmanager
def _no_gc() -> Iterator[None]:
    """Hold the cyclic garbage collector while a batch of row tuples is made.

    Each row is a fresh tuple, so a batch sets off collections whose cost grows with the
    recording: measured on a 4-hour bag (3.3 M rows), extraction took 19.2 s with them and 11.8 s
    without, 4.9 times the 1-hour bag's instead of 4. The tuples hold no cycles and die with the
    batch, so nothing is left for the collector to find.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def iter_rows(storage: Storage, topic_ids: Sequence[int]) -> Iterator[RowBatch]:
    """The rows of these topic ids, each topic's in the order of rosbags' own query.

    rosbags asks for the rows ``ORDER BY timestamp``. When sqlite answers that through an
    index on the log time alone (as it does for every bag rosbag2 writes), rows of equal log
    times come in row id order, so each topic's rows in row id order, stably sorted by log time
    (as :class:`~._fast._Topic` sorts them), are rosbags' order: they are then read in row id
    ranges, each range in one sqlite statement (:func:`_ranges`), the next ranges on two
    worker threads while this one is decoded. Otherwise they are read through rosbags' query
    itself, row by row (:func:`_queried`), in its order.

    Raises:
        Bag2Error: sqlite fails while reading, or a row holds a log time or payload of a type
            rosbag2 does not write, or a negative log time (the library path skips and
            records those rows).
    """
    query = (
        "SELECT topics.id,messages.timestamp,messages.data "
        "FROM messages JOIN topics ON messages.topic_id=topics.id "
        f"WHERE topics.id IN ({','.join('?' for _ in topic_ids)}) ORDER BY timestamp"
    )
    connection = _connect(storage.path)
    try:
        # Rows come in index order, each looked up in the table: keep its inner pages cached.
        connection.execute(f"PRAGMA cache_size = -{_CACHE_KIB}")
        span = _rowid_span(connection, query, topic_ids)
        if span is None:
            yield from _queried(connection, query, topic_ids)
        else:
            yield from _ranges(connection, storage.path, topic_ids, *span)
    except apsw.Error as err:
        raise Bag2Error(str(err)) from None
    finally:
        connection.close()


def _queried(
    connection: apsw.Connection, query: str, topic_ids: Sequence[int]
) -> Iterator[RowBatch]:
    """The rows through rosbags' query, fetched a batch of row tuples at a time.

    Read on the caller's thread: apsw releases and retakes the GIL for every row, so a reader
    thread beside the decoding one would hand the GIL back and forth 835 000 times an hour
    (measured: more CPU time, 3.20 s against 2.91 s for the 1-hour bag, and more wall time).
    """
    cursor = connection.execute(query, tuple(topic_ids))
    while True:
        with _no_gc():
            rows = list(itertools.islice(cursor, _BATCH_ROWS))
            if not rows:
                break
            ids, stamps, payloads = zip(*rows, strict=True)
            # The library path skips (and records) rows of other types: leave them to it.
            if set(map(type, stamps)) != {int} or set(map(type, payloads)) != {bytes}:
                raise Bag2Error("a row holds a log time or payload of another type")
        sizes = np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads))
        starts = np.zeros(len(sizes), dtype=np.int64)
        np.cumsum(sizes[:-1], out=starts[1:])
        buffer = np.frombuffer(b"".join(payloads), dtype=np.uint8)
        del rows, payloads
        log_ns = np.fromiter(stamps, dtype=np.int64, count=len(stamps))
        if log_ns.min() < 0:
            raise Bag2Error("a row holds a negative log time")
        yield RowBatch(
            buffer,
            starts,
            sizes,
            np.fromiter(ids, dtype=np.int64, count=len(ids)),
            log_ns,
        )


_SPARSE = 16
"""Row ids are read in ranges only when they span at most this many times the row count."""


def _rowid_span(
    connection: apsw.Connection, query: str, topic_ids: Sequence[int]
) -> tuple[int, int] | None:
    """(first, last) row id when each topic's rows may be read in row id order; else None.

    That is when sqlite answers rosbags' query by walking one ascending index on ``timestamp``
    alone, the topics looked up by their integer primary key, nothing sorted apart: the
    index's entries are (log time, row id), so rows of equal log times come by row id. The
    batch query must also mean what rosbags' does: ``messages`` an ordinary table whose
    ``rowid`` is its own, its ``topic_id`` of integer affinity (compared with the topic ids as
    rosbags' join compares it), a UTF-8 database (its payloads concatenated as they are), a
    range read as a search of row ids, and row ids dense enough that their ranges are not
    mostly empty.
    """
    if not topic_ids:
        return None
    if connection.execute("PRAGMA encoding").fetchone() != ("UTF-8",):
        return None
    if not _own_rowid(connection):
        return None
    affinity = {
        str(name).lower(): str(kind).upper()
        for _, name, kind, *_ in connection.execute("PRAGMA table_info(messages)")
    }.get("topic_id", "")
    if "INT" not in affinity:
        return None
    indexes = {
        str(name): bool(partial)
        for _, name, _, _, partial in connection.execute("PRAGMA index_list(messages)")
    }
    plan = [
        str(row[3]) for row in connection.execute(f"EXPLAIN QUERY PLAN {query}", tuple(topic_ids))
    ]
    lookup = "SEARCH topics USING INTEGER PRIMARY KEY (rowid=?)"
    if len(plan) == 2 and plan[0] == lookup and len(set(topic_ids)) == 1:
        plan.reverse()  # one topic id: its one topic looked up first, then the index walked
    if len(plan) != 2 or plan[1] != lookup:
        return None
    prefix = "SCAN messages USING INDEX "
    if not plan[0].startswith(prefix):
        return None
    index = plan[0][len(prefix) :]
    if index not in indexes or indexes[index]:
        return None
    keys = [
        (str(name), int(desc))
        for _, _, name, desc, _, key in connection.execute(
            "SELECT seqno, cid, name, desc, coll, key FROM pragma_index_xinfo(?)", (index,)
        )
        if key
    ]
    if keys != [("timestamp", 0)]:
        return None
    ranged = f"EXPLAIN QUERY PLAN {_range_query(topic_ids)}"
    plan = [str(row[3]) for row in connection.execute(ranged, (0, 0, *topic_ids))]
    if plan != ["SEARCH messages USING INTEGER PRIMARY KEY (rowid>? AND rowid<?)"]:
        return None  # the ranges would not be read as row id ranges
    span = _rowids(connection)
    if span is None:
        return None  # no rows
    first, last = span
    ((count,),) = connection.execute("SELECT count(*) FROM messages")
    if last - first >= _SPARSE * count + _BATCH_ROWS:
        return None
    return first, last


def _own_rowid(connection: apsw.Connection) -> bool:
    """Whether ``rowid`` in a query on ``messages`` is its row id.

    Not when a column is named so, nor in a ``WITHOUT ROWID`` table (or one whose primary
    key is not the row id), which sqlite gives a primary key index.
    """
    names = {str(row[1]).lower() for row in connection.execute("PRAGMA table_info(messages)")}
    if {"rowid", "oid", "_rowid_"} & names:
        return False
    origins = [str(row[3]) for row in connection.execute("PRAGMA index_list(messages)")]
    return "pk" not in origins


def _rowids(connection: apsw.Connection) -> tuple[int, int] | None:
    """(first, last) row id of ``messages`` (two lookups); None without rows."""
    ((first,),) = connection.execute("SELECT min(rowid) FROM messages")
    ((last,),) = connection.execute("SELECT max(rowid) FROM messages")
    if type(first) is not int or type(last) is not int:
        return None
    return first, last


_FOREIGN = "topic_id NOT IN (SELECT id FROM topics) OR topic_id IS NULL"
"""A ``messages`` row whose topic id names no topic: rosbags' join drops it unseen."""


def count_foreign_rows(path: Path) -> int:
    """How many rows of a storage name a topic id its ``topics`` table does not hold.

    The rows are counted in two halves of the row ids at once, on two threads with a
    connection each (sqlite releases the GIL while it counts; one pass over the table takes
    0.16 s for the 1-hour benchmark bag), or, when ``rowid`` is not the table's own, in one
    query on this thread.

    Raises:
        apsw.Error: sqlite cannot read the table.
    """
    connection = _connect(path)
    try:
        span = _rowids(connection) if _own_rowid(connection) else None
        if span is None:
            ((count,),) = connection.execute(f"SELECT count(*) FROM messages WHERE {_FOREIGN}")
            return int(count)
        first, last = span
        middle = first + (last - first) // 2
        query = f"SELECT count(*) FROM messages WHERE rowid BETWEEN ? AND ? AND ({_FOREIGN})"

        def counted(bounds: tuple[int, int]) -> int:
            own = _connect(path)
            try:
                ((count,),) = own.execute(query, bounds)
                return int(count)
            finally:
                own.close()

        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="sqlite-count") as pool:
            upper = pool.submit(counted, (middle + 1, last))
            lower = counted((first, middle))
            return lower + upper.result()
    finally:
        connection.close()


def _range_query(topic_ids: Sequence[int]) -> str:
    wanted = ",".join("?" for _ in topic_ids)
    return (
        "SELECT count(*), "
        "count(*) FILTER (WHERE typeof(timestamp) <> 'integer' OR timestamp < 0 "
        "OR typeof(data) <> 'blob'), "
        "group_concat(topic_id), group_concat(timestamp), group_concat(length(data)), "
        "CAST(group_concat(data, '') AS BLOB) "
        f"FROM messages WHERE rowid >= ? AND rowid <= ? AND topic_id IN ({wanted})"
    )


_SQLITE_LENGTH = 1_000_000_000
"""sqlite's own default length limit (its highest is 2**31 - 1). [B]"""

_WORKERS = 2
"""Threads reading row id ranges at once, each on its own connection, while the caller decodes.

sqlite's scan of a range (its rows' text and payloads gathered) takes about twice as long as
decoding them: with one worker the caller waits for it, with two the two cores stay busy."""


class _TooBig:
    """A range whose payloads (or one payload) pass the statement's length limit."""


_TOO_BIG = _TooBig()


def _ranges(
    connection: apsw.Connection,
    path: Path,
    topic_ids: Sequence[int],
    first: int,
    last: int,
) -> Iterator[RowBatch]:
    """The rows in ranges of at most ``_BATCH_ROWS`` row ids, in order, read ahead on workers.

    Each range is one sqlite statement (which releases the GIL while it runs): the count of
    rows, of rows of a type rosbag2 does not write, each column's values as text and the
    payloads concatenated. ``_WORKERS`` threads, each with its own connection to ``path``,
    read the next ranges while the caller decodes this one. A statement's result is bounded
    by one unit of the memory budget (:func:`~._decode.decompression_limit`, sqlite's length
    limit): a range past it is read again in halves, and the ranges after it are narrower; a
    single payload past it leaves the storage to the library path.
    """
    query = _range_query(topic_ids)
    ids = tuple(topic_ids)
    limit = min(decompression_limit(), _SQLITE_LENGTH)
    local = threading.local()
    opened: list[apsw.Connection] = []
    guard = threading.Lock()

    def read(low: int, high: int) -> RowBatch | _TooBig | None:
        own: apsw.Connection | None = getattr(local, "connection", None)
        if own is None:
            own = _connect(path)
            own.limit(apsw.SQLITE_LIMIT_LENGTH, limit)
            with guard:
                opened.append(own)
            local.connection = own
        try:
            return _range_batch(own, query, (low, high, *ids))
        except apsw.TooBigError:
            return _TOO_BIG

    width = _BATCH_ROWS
    following = first
    try:
        with ThreadPoolExecutor(max_workers=_WORKERS, thread_name_prefix="sqlite-rows") as pool:
            pending: collections.deque[tuple[int, int, Future[RowBatch | _TooBig | None]]]
            pending = collections.deque()

            def submit() -> None:
                nonlocal following
                while following <= last and len(pending) < _WORKERS:
                    high = min(following + width - 1, last)
                    pending.append((following, high, pool.submit(read, following, high)))
                    following = high + 1

            submit()
            try:
                while pending:
                    low, high, job = pending.popleft()
                    batch = job.result()
                    if isinstance(batch, _TooBig):
                        if low == high:
                            raise Bag2Error("a payload longer than the memory budget's unit")
                        width = max(1, (high - low + 1) // 2)
                        middle = low + (high - low) // 2
                        pending.appendleft((middle + 1, high, pool.submit(read, middle + 1, high)))
                        pending.appendleft((low, middle, pool.submit(read, low, middle)))
                        continue
                    submit()
                    if batch is not None:
                        yield batch
            finally:
                for _, _, job in pending:
                    job.cancel()
    finally:
        for own in opened:
            own.close()


def _range_batch(connection: apsw.Connection, query: str, args: tuple[int, ...]) -> RowBatch | None:
    """One row id range's rows as a batch (None when it holds none of the topics)."""
    ((count, other, ids, stamps, sizes_text, payloads),) = connection.execute(query, args)
    if not count:
        return None
    if other:
        raise Bag2Error("a row holds a log time or payload of another type, or a negative time")
    topic_ids, log_ns, sizes = (
        np.fromstring(text, dtype=np.int64, sep=",") for text in (ids, stamps, sizes_text)
    )
    buffer = np.frombuffer(payloads, dtype=np.uint8)
    if not len(topic_ids) == len(log_ns) == len(sizes) == count or int(sizes.sum()) != len(buffer):
        raise Bag2Error("a row id range's columns do not line up")
    starts = np.zeros(count, dtype=np.int64)
    np.cumsum(sizes[:-1], out=starts[1:])
    return RowBatch(buffer, starts, sizes, topic_ids, log_ns)


_MAX_QOS_CHARS = 1 << 20
"""Longest ``offered_qos_profiles`` text accepted (1 MiB; rosbag2 writes about 400 B a profile)."""

_TOPIC_COLUMNS = ("name", "type", "serialization_format", "offered_qos_profiles")


def _sql_kind(kind: str) -> str:
    return {
        "null": "NULL",
        "integer": "an integer",
        "real": "a real number",
        "blob": "binary data",
    }.get(kind, kind)


def sqlite_storage_problem(path: Path) -> str | None:
    """Why a rosbag2 sqlite3 storage file cannot be read, or None when its schema is sound.

    The tables rosbags reads when opening the file (``topics``, ``schema``,
    ``message_definitions``) are checked for the SQLite types rosbag2 writes, since rosbags
    trusts them: an integer topic name, a text schema version or a billion-laughs QoS string
    would otherwise become a traceback, or a topic whose messages are silently never read. The
    ``messages`` rows are checked while they are read (a wrong row is skipped and counted).

    Args:
        path: The ``.db3`` file.

    Returns:
        One line naming the table, the column and what it holds; None when sound.
    """
    try:
        connection = _connect(path)
    except apsw.Error as err:
        return f"sqlite cannot open it ({err})"
    try:
        return _schema_problem(connection)
    except apsw.Error as err:
        return f"sqlite cannot read its tables ({err})"
    finally:
        connection.close()


def _columns(connection: apsw.Connection, table: str) -> list[str]:
    return [str(row[1]) for row in connection.execute(f"PRAGMA table_info({table})")]


def _schema_problem(connection: apsw.Connection) -> str | None:
    tables = {
        str(row[0])
        for row in connection.execute("SELECT name FROM sqlite_master WHERE type='table'")
    }
    missing = [t for t in ("messages", "topics") if t not in tables]
    if missing:
        return f"no {' and no '.join(missing)} table, so not rosbag2 storage"
    if "schema" in tables:
        if "schema_version" not in _columns(connection, "schema"):
            return "its schema table has no schema_version column"
        row = connection.execute("SELECT typeof(schema_version) FROM schema").fetchone()
        if row is not None and row[0] != "integer":
            return f"schema.schema_version is {_sql_kind(row[0])}, not an integer"
    present = _columns(connection, "topics")
    needed = ("id", "name", "type", "serialization_format")
    if absent := [c for c in needed if c not in present]:
        return f"its topics table has no {', '.join(absent)} column"
    checks = [c for c in _TOPIC_COLUMNS if c in present]
    if "type_description_hash" in present:
        checks.append("type_description_hash")
    kinds = ", ".join(f"typeof({c})" for c in checks)
    for row in connection.execute(f"SELECT id, typeof(id), {kinds} FROM topics"):
        tid, tid_kind, *found = row
        if tid_kind != "integer":
            return f"a topics.id is {_sql_kind(tid_kind)}, not an integer"
        for column, kind in zip(checks, found, strict=True):
            if kind != "text":
                return f"topics.{column} of topic id {tid} is {_sql_kind(kind)}, not text"
    if "offered_qos_profiles" in present:
        for tid, qos in connection.execute("SELECT id, offered_qos_profiles FROM topics"):
            problem = _qos_problem(str(qos))
            if problem is not None:
                return f"topics.offered_qos_profiles of topic id {tid} {problem}"
    if "message_definitions" in tables:
        columns = ("topic_type", "encoding", "encoded_message_definition")
        if absent := [c for c in columns if c not in _columns(connection, "message_definitions")]:
            return f"its message_definitions table has no {', '.join(absent)} column"
        kinds = ", ".join(f"typeof({c})" for c in columns)
        for row in connection.execute(f"SELECT id, {kinds} FROM message_definitions"):
            did, *found = row
            for column, kind in zip(columns, found, strict=True):
                if kind != "text":
                    return (
                        f"message_definitions.{column} of row {did} is {_sql_kind(kind)}, not text"
                    )
    return None


def _qos_problem(text: str) -> str | None:
    """Why a QoS string must not reach rosbags' YAML parser, or None."""
    if len(text) > _MAX_QOS_CHARS:
        return f"is longer than {_MAX_QOS_CHARS} characters"
    if not text.strip():
        return None
    try:
        value = parse_bounded(text)
    except MetadataError as err:
        return f"is {err}"
    if value is not None and not isinstance(value, list):
        return "is not a list of QoS profiles"
    return None


_COUNTED = (
    "FROM topics LEFT JOIN (SELECT topic_id, count(id) AS n FROM messages GROUP BY topic_id) "
    "AS counted ON topics.id == counted.topic_id GROUP BY topics.id ORDER BY topics.id"
)
"""rosbags' per-topic counts, the messages grouped once instead of joined to each topic.

rosbags joins ``topics`` to ``messages`` on ``topic_id``, which no index covers: sqlite builds
an automatic index over the whole table first (0.6 s of CPU for the 1-hour benchmark bag, the
largest cost of opening it). Grouping the messages by topic id and joining the few groups
counts the same rows (``count(id)``, grouped and compared as rosbags' join compares them) in
half the time.
"""


class CountingSqlite3Reader(Sqlite3Reader):
    """rosbags' sqlite3 storage reader, its per-topic message counts found in one pass, or none.

    Its connections and metadata are those of :class:`rosbags.rosbag2.storage_sqlite3.
    Sqlite3Reader` field for field (tests/readers/test_sqlite_counts.py compares them); only the
    query that counts each topic's messages differs (see ``_COUNTED``), and the time span and
    count are asked in three queries instead of one. The schema detection, message definitions
    and QoS parsing are rosbags' own steps, in its order.

    Args:
        path: The ``.db3`` file.
        per_topic: Count each topic's messages (a pass over the whole table). False when
            ``metadata.yaml`` gives every topic's count: each connection's ``msgcount`` is then
            0 and :attr:`counted` False, and nothing may read them; the file's total (its
            ``metadata.message_count``, through the timestamp index) is still counted.
    """

    def __init__(self, path: Path, *, per_topic: bool = True) -> None:
        super().__init__(path)
        self.counted = per_topic

    def _open(self) -> None:
        conn = apsw.Connection(
            f"file:{self.path}?immutable=1",
            flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI,
        )
        try:
            self._read(conn)
        finally:
            conn.close()

    def _read(self, conn: apsw.Connection) -> None:
        row = conn.execute(
            "SELECT count(*) FROM sqlite_master "
            "WHERE type='table' AND name IN ('messages', 'topics')"
        ).fetchone()
        if row is None or row[0] != 2:
            msg = f"Cannot open database {self.path} or database missing tables."
            raise Ros2ReaderError(msg)
        if conn.execute("PRAGMA table_info(schema)").fetchall():
            found = conn.execute("SELECT schema_version FROM schema").fetchone()
            schema = found[0] if found is not None else -1
        elif any(x[1] == "offered_qos_profiles" for x in conn.execute("PRAGMA table_info(topics)")):
            schema = 2
        else:
            schema = 1
        msgtypes: list[dict[str, str]] = []
        if schema >= 4:
            msgtypes = [
                {"name": x[0], "encoding": x[1], "msgdef": x[2], "digest": x[3]}
                for x in conn.execute(
                    "SELECT topic_type, encoding, encoded_message_definition,"
                    " type_description_hash FROM message_definitions ORDER BY id"
                )
            ]
        formats = {"ros2msg": MessageDefinitionFormat.MSG, "ros2idl": MessageDefinitionFormat.IDL}

        def msgdef(name: str) -> MessageDefinition:
            if found := next((x for x in msgtypes if x["name"] == name), None):
                return MessageDefinition(formats[found["encoding"]], found["msgdef"])
            return MessageDefinition(MessageDefinitionFormat.NONE, "")

        columns = "serialization_format"
        if schema >= 2:
            columns += ", offered_qos_profiles"
        if schema >= 4:
            columns += ", type_description_hash"
        query = f"SELECT topics.id, name, type, coalesce(sum(counted.n), 0), {columns} {_COUNTED}"
        if not self.counted:  # the same rows, their columns checked as counting them would
            conn.execute("SELECT id, topic_id FROM messages LIMIT 0").fetchall()
            query = f"SELECT id, name, type, 0, {columns} FROM topics GROUP BY id ORDER BY id"
        connections = []
        for cid, topic, msgtype, msgcount, fmt, *rest in conn.execute(query):
            qos = parse_qos(rest[0]) if schema >= 2 else []
            digest = rest[1] if schema >= 4 else ""
            ext = ConnectionExtRosbag2(fmt, qos)
            connections.append(
                Connection(cid, topic, msgtype, msgdef(msgtype), digest, msgcount, ext, self)
            )
        # rosbags' one query, asked in three: together, sqlite walks the whole timestamp index;
        # apart, the first and last log times are two index lookups and the count is taken from
        # the table's pages without reading their rows (0.06 s against 0.01 s an hour).
        ((start,),) = conn.execute("SELECT MIN(timestamp) FROM messages")
        ((end,),) = conn.execute("SELECT MAX(timestamp) + 1 FROM messages")
        ((count,),) = conn.execute("SELECT COUNT(*) FROM messages")
        self.schema = schema
        self.msgtypes = msgtypes
        self.connections = connections
        self.metadata = ReaderMetadata(
            end - start if start is not None and end is not None else 0,
            start if start is not None else 2**63 - 1,
            end if end is not None else 0,
            count,
            None,
            None,
            None,
            None,
        )
