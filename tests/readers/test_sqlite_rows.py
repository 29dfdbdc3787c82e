"""The fast path's rows of a rosbag2 sqlite3 storage are rosbags' rows, topic by topic.

:func:`~safety_audit.readers._sqlite_scan.iter_rows` reads a storage in row id ranges, one
sqlite statement a range, when sqlite answers rosbags' query through an ascending index on
the log time alone, and through rosbags' query otherwise. Either way, each topic's rows
(stably sorted by log time, as the fast path sorts them) must be the ones rosbags' own
storage reader yields for it, in its order, log time and payload alike; and a row rosbag2
would not write (a log time that is not a non-negative integer, a payload that is not binary
data) must make it give up (``Bag2Error``), so that the library path skips and records it.
Storages are generated with every kind of row that matters: equal log times, log times out of
row order, foreign and NULL topic ids, gaps in the row ids, empty, large and non-UTF-8
payloads, and with other indexes (none, descending, on two columns) and a UTF-16 database.
"""

from __future__ import annotations

import random
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

from safety_audit.readers import _sqlite_scan
from safety_audit.readers._sqlite_scan import Bag2Error, Storage, iter_rows

_INDEXES = {
    "asc": "CREATE INDEX timestamp_idx ON messages (timestamp ASC)",
    "none": "",
    "desc": "CREATE INDEX timestamp_idx ON messages (timestamp DESC)",
    "pair": "CREATE INDEX timestamp_idx ON messages (timestamp, topic_id)",
}

_Rows = dict[int, tuple[list[int], list[bytes]]]


def _payload(rng: random.Random) -> bytes:
    size = rng.choice([0, 1, 4, 17, 300, 300, 300, 5000])  # 5000: an overflow page
    head = rng.choice([b"", b"\x00\x01\x00\x00", b"\xff\xfe\x80"])  # CDR header, not UTF-8
    return (head + rng.randbytes(size))[: max(size, len(head))]


def _storage(
    path: Path,
    rng: random.Random,
    *,
    index: str = "asc",
    encoding: str = "UTF-8",
    hostile: bool = False,
    sparse: bool = False,
) -> Storage:
    """A storage of random rows; ``hostile`` adds rows of types rosbag2 never writes."""
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA encoding = '{encoding}'")
    db.execute(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
        "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL)"
    )
    # Hostile: log times and payloads of any type; topic ids NULL too, half the time (sqlite
    # then plans rosbags' query another way, and the rows are read through it).
    null_topics = hostile and rng.random() < 0.5
    strict = "" if hostile else "NOT NULL"
    db.execute(
        "CREATE TABLE messages(id INTEGER PRIMARY KEY, "
        f"topic_id INTEGER {'' if null_topics else 'NOT NULL'}, "
        f"timestamp INTEGER {strict}, data BLOB {strict})"
    )
    if _INDEXES[index]:
        db.execute(_INDEXES[index])
    ids = rng.sample([1, 2, 3, 5, 8, 40], rng.randint(1, 4))
    topics = {}
    for tid in ids:
        name = f"/t{rng.choice(ids)}"  # some topics on several ids
        topics[tid] = (name, "std_msgs/msg/Int32")
        db.execute("INSERT INTO topics VALUES (?, ?, ?, 'cdr', '')", (tid, *topics[tid]))
    spread = rng.choice([3, 50, 10**9])  # 3: many equal log times
    rowid = rng.randint(-5, 5)
    bad = rng.choice([0.0, 0.02, 0.1]) if hostile else 0.0
    for _ in range(rng.randint(0, 120)):
        rowid += rng.choice([1, 1, 1, 2, 9]) if not sparse else rng.randint(1, 10**6)
        topic: object = rng.choice([*ids, *ids, 99]) if rng.random() < 0.95 else None
        stamp: object = rng.randint(0, spread)
        data: object = _payload(rng)
        if rng.random() < bad:
            stamp = rng.choice([None, "late", 2.5, -1, b"\x01"])
        if rng.random() < bad:
            data = rng.choice([None, 7, 1.5, "text"])
        if topic is None and not null_topics:
            topic = 99
        db.execute("INSERT INTO messages VALUES (?, ?, ?, ?)", (rowid, topic, stamp, data))
    db.commit()
    db.close()
    return Storage(path, dict(sorted(topics.items())), {})


def _rosbags(storage: Storage, wanted: list[int]) -> _Rows | None:
    """Each wanted topic id's (log times, payloads) as rosbags yields them; None if bad."""
    reader = Sqlite3Reader(storage.path)
    reader.open()
    try:
        out: _Rows = {tid: ([], []) for tid in wanted}
        conns = [c for c in reader.connections if c.id in wanted]
        for conn, stamp, data in reader.messages(conns):
            if type(stamp) is not int or stamp < 0 or type(data) is not bytes:
                return None
            out[conn.id][0].append(stamp)
            out[conn.id][1].append(data)
        return out
    finally:
        reader.close()


def _ours(storage: Storage, wanted: list[int]) -> _Rows | None:
    parts: dict[int, list[tuple[int, bytes]]] = {tid: [] for tid in wanted}
    try:
        for batch in iter_rows(storage, wanted):
            rows = zip(
                batch.topic_ids.tolist(),
                batch.log_ns.tolist(),
                batch.starts.tolist(),
                batch.sizes.tolist(),
                strict=True,
            )
            for tid, stamp, start, size in rows:
                parts[tid].append((stamp, batch.buffer[start : start + size].tobytes()))
    except Bag2Error:
        return None
    out: _Rows = {}
    for tid, rows_of in parts.items():
        order = np.argsort(np.array([t for t, _ in rows_of], dtype=np.int64), kind="stable")
        out[tid] = ([rows_of[i][0] for i in order], [rows_of[i][1] for i in order])
    return out


def _ranged(storage: Storage, wanted: list[int]) -> bool:
    """Whether the storage is read in row id ranges (not through rosbags' query)."""
    query = (
        "SELECT topics.id,messages.timestamp,messages.data "
        "FROM messages JOIN topics ON messages.topic_id=topics.id "
        f"WHERE topics.id IN ({','.join('?' for _ in wanted)}) ORDER BY timestamp"
    )
    connection = _sqlite_scan._connect(storage.path)
    try:
        return _sqlite_scan._rowid_span(connection, query, wanted) is not None
    finally:
        connection.close()


@pytest.mark.parametrize("batch", [1, 3, 16, 1 << 14])
@pytest.mark.parametrize("index", sorted(_INDEXES))
def test_rows_are_rosbags_rows_topic_by_topic(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, batch: int, index: str
) -> None:
    monkeypatch.setattr(_sqlite_scan, "_BATCH_ROWS", batch)
    rng = random.Random(f"{batch}-{index}")
    ranged = rows = 0
    for i in range(12):
        storage = _storage(tmp_path / f"s{i}.db3", rng, index=index)
        wanted = rng.sample(sorted(storage.topics), rng.randint(1, len(storage.topics)))
        expected = _rosbags(storage, wanted)
        assert expected is not None
        assert _ours(storage, wanted) == expected
        ranged += _ranged(storage, wanted)
        rows += sum(len(stamps) for stamps, _ in expected.values())
    assert rows > 100
    # Only an ascending index on the log time alone gives rosbags' order among equal times.
    assert (ranged > 0) == (index == "asc")


def test_rows_of_types_rosbag2_never_writes_make_it_give_up(tmp_path: Path) -> None:
    rng = random.Random(7)
    outcomes = set()
    for i in range(40):
        storage = _storage(tmp_path / f"s{i}.db3", rng, hostile=True)
        wanted = sorted(storage.topics)
        expected = _rosbags(storage, wanted)
        assert _ours(storage, wanted) == expected
        outcomes.add((expected is None, _ranged(storage, wanted)))
    assert {(True, True), (False, True)} <= outcomes  # both kinds met on the ranged path


@pytest.mark.parametrize(("encoding", "sparse"), [("UTF-16le", False), ("UTF-8", True)])
def test_a_utf16_database_or_sparse_row_ids_are_read_through_rosbags_query(
    tmp_path: Path, encoding: str, sparse: bool
) -> None:
    rng = random.Random(encoding)
    for i in range(6):
        storage = _storage(tmp_path / f"s{i}.db3", rng, encoding=encoding, sparse=sparse)
        wanted = sorted(storage.topics)
        assert _ours(storage, wanted) == _rosbags(storage, wanted)
        rows = sum(1 for _ in sqlite3.connect(storage.path).execute("SELECT 1 FROM messages"))
        assert not _ranged(storage, wanted) or rows == 0


def test_row_ids_at_the_ends_of_int64(tmp_path: Path) -> None:
    path = tmp_path / "ends.db3"
    db = sqlite3.connect(path)
    db.execute(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
        "serialization_format TEXT)"
    )
    db.execute(
        "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
        "timestamp INTEGER NOT NULL, data BLOB NOT NULL)"
    )
    db.execute("CREATE INDEX timestamp_idx ON messages (timestamp ASC)")
    db.execute("INSERT INTO topics VALUES (1, '/a', 'std_msgs/msg/Int32', 'cdr')")
    top = 2**63 - 1
    for rowid in (top - 2, top - 1, top):
        db.execute("INSERT INTO messages VALUES (?, 1, ?, ?)", (rowid, top - rowid, b"\x00"))
    db.commit()
    db.close()
    storage = Storage(path, {1: ("/a", "std_msgs/msg/Int32")}, {})
    assert _ranged(storage, [1])
    assert _ours(storage, [1]) == _rosbags(storage, [1])


def test_a_reader_that_stops_early_leaves_no_thread(tmp_path: Path) -> None:
    import threading  # noqa: PLC0415

    rng = random.Random(3)
    storage = _storage(tmp_path / "s0.db3", rng)
    while sum(1 for _ in sqlite3.connect(storage.path).execute("SELECT 1 FROM messages")) < 50:
        storage = _storage(tmp_path / f"s{rng.random()}.db3", rng)
    before = threading.active_count()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(_sqlite_scan, "_BATCH_ROWS", 2)
        rows = iter_rows(storage, sorted(storage.topics))
        next(rows)
        rows.close()
    assert threading.active_count() == before


_SINGLE = (
    "SELECT count(*) FROM messages WHERE topic_id NOT IN (SELECT id FROM topics) "
    "OR topic_id IS NULL"
)


@pytest.mark.parametrize(
    "table",
    [
        "id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB",
        "id INTEGER, topic_id, timestamp INTEGER, data BLOB",  # no affinity, rowid apart
        "id INTEGER PRIMARY KEY DESC, topic_id TEXT, timestamp INTEGER, data BLOB",
        "rowid INTEGER, topic_id INTEGER, timestamp INTEGER, data BLOB",  # rowid shadowed
        "id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp, data) WITHOUT ROWID; --",
    ],
)
def test_foreign_rows_counted_in_halves_are_those_of_one_query(tmp_path: Path, table: str) -> None:
    rng = random.Random(table)
    found = 0
    for i in range(8):
        path = tmp_path / f"s{i}.db3"
        db = sqlite3.connect(path)
        db.execute("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT)")
        db.execute(f"CREATE TABLE messages({table})")
        for tid in rng.sample(range(1, 9), rng.randint(0, 4)):
            db.execute("INSERT INTO topics VALUES (?, 't')", (tid,))
        choices: list[object] = [1, 2, 3, 5, 9, None, "1", "x", 2.5, 2.0, b"\x01"]
        for row in range(rng.randint(0, 80)):
            key = row * rng.choice([1, 1, 3, 10**12]) - 40 if rng.random() < 0.9 else None
            db.execute(
                "INSERT OR IGNORE INTO messages VALUES (?, ?, 0, x'00')", (key, rng.choice(choices))
            )
        db.commit()
        (expected,) = db.execute(_SINGLE).fetchone()
        db.close()
        assert _sqlite_scan.count_foreign_rows(path) == expected
        found += expected
    assert found > 0


@pytest.mark.parametrize("limit", [6000, 20_000])
def test_ranges_past_the_memory_unit_are_read_in_halves(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, limit: int
) -> None:
    """A statement's result is bounded by the memory unit: its range is read again narrower."""
    monkeypatch.setattr(_sqlite_scan, "decompression_limit", lambda: limit)
    rng = random.Random(limit)
    split = 0
    for i in range(10):
        storage = _storage(tmp_path / f"s{i}.db3", rng)
        wanted = sorted(storage.topics)
        expected = _rosbags(storage, wanted)
        assert _ours(storage, wanted) == expected
        assert expected is not None
        split += sum(sum(map(len, payloads)) for _, payloads in expected.values()) > limit
    assert split  # some storages needed several statements


def test_one_payload_past_the_memory_unit_leaves_the_storage_to_the_library(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_sqlite_scan, "decompression_limit", lambda: 4000)
    path = tmp_path / "big.db3"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT)")
    db.execute(
        "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
        "timestamp INTEGER NOT NULL, data BLOB NOT NULL)"
    )
    db.execute("CREATE INDEX timestamp_idx ON messages (timestamp ASC)")
    db.execute("INSERT INTO topics VALUES (1, '/a', 'x'), (2, '/b', 'x')")
    for i in range(20):
        db.execute("INSERT INTO messages VALUES (?, ?, ?, ?)", (i + 1, 1, i, bytes(100)))
    db.execute("INSERT INTO messages VALUES (21, 2, 5, ?)", (bytes(5000),))
    db.commit()
    db.close()
    topics = {1: ("/a", "x"), 2: ("/b", "x")}
    storage = Storage(path, topics, {})
    assert _ranged(storage, [1, 2])
    with pytest.raises(Bag2Error):
        list(iter_rows(storage, [1, 2]))
    assert sum(len(b.sizes) for b in iter_rows(storage, [1])) == 20  # the big one not wanted
