"""CountingSqlite3Reader opens sqlite3 storage exactly as rosbags' own Sqlite3Reader does.

Only the query counting each topic's messages differs, so its connections, metadata, schema
and definitions are compared field for field with rosbags' on generated databases of every
schema rosbags tells apart, with the rows a damaged or hostile file holds (foreign and NULL
topic ids, ids stored as text or real numbers, NULL message ids, topics without messages, no
messages at all, missing tables), and on the real sqlite3 bags.
"""

from __future__ import annotations

import itertools
import random
import sqlite3
from pathlib import Path
from typing import Any

import pytest
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

from safety_audit.readers import open_log
from safety_audit.readers._bag2_metadata import read_metadata
from safety_audit.readers._sqlite_scan import CountingSqlite3Reader

from .conftest import write_ros2, zarco_recs


def _opened(cls: type[Sqlite3Reader], path: Path, **kwargs: bool) -> tuple[Any, ...]:
    reader = cls(path, **kwargs)
    try:
        reader.open()
    except ReaderError as err:
        return ("error", str(err).split(":")[0])
    except Exception as err:  # rosbags' own failures on hostile rows: the same ones
        return ("raised", type(err).__name__, str(err))
    try:
        conns = [c._replace(owner=None) for c in reader.connections]
        return ("ok", reader.schema, reader.msgtypes, conns, reader.metadata)
    finally:
        reader.close()


def _assert_same(path: Path) -> tuple[Any, ...]:
    ours = _opened(CountingSqlite3Reader, path)
    theirs = _opened(Sqlite3Reader, path)
    assert ours == theirs
    # Without per-topic counts: the same connections with a count of 0, the same metadata.
    uncounted = _opened(CountingSqlite3Reader, path, per_topic=False)
    if theirs[0] == "ok":
        conns = [c._replace(msgcount=0) for c in theirs[3]]
        assert uncounted == (*theirs[:3], conns, theirs[4])
    else:
        assert uncounted[0] != "ok"
    return ours


def _database(path: Path, rng: random.Random, schema: int, topic_id_type: str) -> None:
    """A storage file of ``schema`` (0: no schema table, no QoS) with random hostile rows."""
    db = sqlite3.connect(path)
    if schema:
        db.execute("CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT)")
        db.execute("INSERT INTO schema VALUES (?, 'humble')", (schema,))
    qos = ", offered_qos_profiles TEXT" if schema != 0 else ""
    digest = ", type_description_hash TEXT" if schema >= 4 else ""
    db.execute(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
        f"serialization_format TEXT{qos}{digest})"
    )
    if schema >= 4:
        db.execute(
            "CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT, "
            "encoding TEXT, encoded_message_definition TEXT, type_description_hash TEXT)"
        )
        db.execute(
            "INSERT INTO message_definitions VALUES (1, 'std_msgs/msg/Int32', 'ros2msg', "
            "'int32 data', 'RIHS01_x')"
        )
    db.execute(
        f"CREATE TABLE messages(id INTEGER, topic_id {topic_id_type}, timestamp INTEGER, data BLOB)"
    )
    db.execute("CREATE INDEX timestamp_idx ON messages (timestamp ASC)")
    n_topics = rng.randint(0, 4)
    for tid in range(1, n_topics + 1):
        values: list[object] = [tid, f"/t{tid}", "std_msgs/msg/Int32", "cdr"]
        values += [""] if qos else []
        values += [f"RIHS01_{tid}"] if digest else []
        db.execute(f"INSERT INTO topics VALUES ({','.join('?' * len(values))})", values)
    choices: list[object] = [1, 2, 3, 9, None, "1", "2", "x", 1.0, 2.5, b"\x01"]
    for row in range(rng.randint(0, 60)):
        topic_id = rng.choice(choices)
        message_id = None if rng.random() < 0.1 else row
        stamp = rng.choice([rng.randint(0, 10**9), None, "late", 2**63 - 1])
        db.execute("INSERT INTO messages VALUES (?, ?, ?, x'00')", (message_id, topic_id, stamp))
    db.commit()
    db.close()


@pytest.mark.parametrize(
    ("schema", "topic_id_type"),
    list(itertools.product([0, 2, 3, 4, 9], ["INTEGER", "", "TEXT", "REAL"])),
)
def test_counts_match_rosbags_on_generated_storage(
    tmp_path: Path, schema: int, topic_id_type: str
) -> None:
    rng = random.Random(f"{schema}{topic_id_type}")
    counted = 0
    for i in range(6):
        path = tmp_path / f"s{i}.db3"
        _database(path, rng, schema, topic_id_type)
        opened = _assert_same(path)
        counted += sum(c.msgcount for c in opened[3]) if opened[0] == "ok" else 0
    assert counted > 0  # the generator made topics with messages


def test_missing_tables_fail_as_rosbags_fails(tmp_path: Path) -> None:
    path = tmp_path / "empty.db3"
    sqlite3.connect(path).execute("CREATE TABLE topics(id INTEGER)").connection.close()
    assert _assert_same(path)[0] == "error"
    broken = tmp_path / "broken.db3"
    broken.write_bytes(b"not a database" * 100)
    assert _assert_same(broken)[0] == "error"


def test_counts_match_rosbags_on_real_bags(realdata: Path) -> None:
    paths = sorted(realdata.glob("ros2/**/*.db3"))
    assert paths
    for path in paths:
        _assert_same(path)


def test_counts_match_rosbags_on_damaged_copies(tmp_path: Path, realdata: Path) -> None:
    source = realdata / "ros2/rosbag2/talker_sqlite3/talker.db3"
    data = source.read_bytes()
    for share in (0.3, 0.6, 0.9):
        path = tmp_path / f"cut{share}.db3"
        path.write_bytes(data[: int(len(data) * share)])
        _assert_same(path)


def _counts_in_metadata(bag: Path) -> dict[str, int]:
    with open_log(bag) as source:
        return {topic: count for topic, (_, count) in source.topics.items()}


def test_a_bag_with_metadata_counts_opens_without_counting_and_keeps_its_records(
    tmp_path: Path,
) -> None:
    """metadata.yaml gives every count: none is counted, foreign rows are still noted."""
    bag = write_ros2(tmp_path / "bag", zarco_recs(1.0))
    db3 = next(bag.glob("*.db3"))
    declared = _counts_in_metadata(bag)
    opened: list[bool] = []
    original = CountingSqlite3Reader.__init__

    def spy(self: CountingSqlite3Reader, path: Path, *, per_topic: bool = True) -> None:
        opened.append(per_topic)
        original(self, path, per_topic=per_topic)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(CountingSqlite3Reader, "__init__", spy)
        assert _counts_in_metadata(bag) == declared
    assert opened == [False]
    db = sqlite3.connect(db3)
    db.execute("UPDATE messages SET topic_id = 999 WHERE rowid % 7 = 0")
    foreign = db.execute("SELECT count(*) FROM messages WHERE topic_id = 999").fetchone()[0]
    db.commit()
    db.close()
    with open_log(bag) as source:
        assert {t: c for t, (_, c) in source.topics.items()} == declared  # metadata's counts
        details = " | ".join(i.detail for i in source.integrity)
    assert f"{foreign} messages name a topic id its topics table does not hold" in details


def test_a_topic_without_a_count_in_metadata_is_counted_in_the_storage(tmp_path: Path) -> None:
    bag = write_ros2(tmp_path / "bag", zarco_recs(1.0))
    declared = _counts_in_metadata(bag)
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    first = text.index("- message_count: ")
    end = text.index("\n", first)
    meta.write_text(text[:first] + "- " + text[end:].lstrip("\n").lstrip())
    assert [t.message_count is None for t in read_metadata(bag).topics].count(True) == 1
    assert _counts_in_metadata(bag) == declared  # counted by sqlite instead
