"""Hostile rosbag2 bags: every field of metadata.yaml and every column of the sqlite schema.

A rosbag2 bag is untrusted input. A bag is written with the rosbags writer (the first 20 s of
the nominal Zarco sample) and then damaged, one thing at a time:

- each field of ``metadata.yaml`` (and each nested field of a topic and of a file entry) set to
  each wrong YAML type (null, a boolean, an integer, a number, a huge integer, a string, a list,
  a mapping, a billion-laughs alias, deep nesting), or removed;
- each column of the sqlite schema (``topics``, ``messages``, ``schema``, ``metadata``,
  ``message_definitions``) given each wrong SQLite type (TEXT, INTEGER, REAL, BLOB, NULL) in one
  row; missing tables, a corrupt page, a foreign ``topic_id``, negative and huge timestamps;
- a file-compressed storage file that expands to gigabytes (a zstd bomb), and a per-message
  bomb.

Each must end in one of two ways, never a traceback: the bag is read, its damage stated in an
integrity record and the rest audited; or the command exits 3 with one line naming the bag and
the cause. The metadata class is checked whole on the metadata reader (it is pure and fast);
end to end (``audit`` and ``info`` from the command line) every field and every wrong type is
covered at least once, rotating the types over the fields, to keep the run short.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import textwrap
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml
import zstandard
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

import safety_audit.readers._ros2_dir as ros2_dir
from safety_audit.cli import EXIT_UNASSESSABLE, main
from safety_audit.errors import LogReadError, SafetyAuditWarning
from safety_audit.profile import load_profile
from safety_audit.readers import extract_signals, open_log
from safety_audit.readers._bag2_metadata import MetadataError, read_metadata
from safety_audit.readers._decode import memory_budget
from safety_audit.readers._info import describe

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "sample_logs" / "zarco_nominal.mcap"
HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
SECONDS = 6
ZARCO = load_profile()
MAX_LINE = 500

# --- the bag --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def messages() -> list[tuple[str, str, int, bytes]]:
    """The first 20 s of the nominal sample, as (topic, type, log time, CDR payload)."""
    with open_log(SOURCE) as source:
        stop = source.start_ns + SECONDS * 1_000_000_000
        return [
            (m.topic, m.msgtype, m.log_time_ns, m.data) for m in source.iter_messages(stop_ns=stop)
        ]


def _write(
    path: Path,
    messages: list[tuple[str, str, int, bytes]],
    compression: CompressionMode | None = None,
) -> Path:
    writer = Ros2Writer(path, version=9)
    if compression is not None:
        writer.set_compression(compression, CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for topic, msgtype, t, data in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=HUMBLE)
            writer.write(conns[topic], t, data)
    return path


@pytest.fixture(scope="module")
def pristine(
    tmp_path_factory: pytest.TempPathFactory, messages: list[tuple[str, str, int, bytes]]
) -> Path:
    return _write(tmp_path_factory.mktemp("bag") / "bag", messages)


@pytest.fixture
def bag(pristine: Path, tmp_path: Path) -> Path:
    """A fresh copy of the pristine bag, to damage."""
    return Path(shutil.copytree(pristine, tmp_path / "bag"))


def _db3(bag: Path) -> Path:
    (db3,) = bag.glob("*.db3")
    return db3


# --- what every hostile bag must end in -----------------------------------------------------


def _one_line(text: str, bag: Path) -> None:
    lines = [line for line in text.splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line.lower() or str(bag) in line]
    assert errors, text
    assert "Traceback" not in text
    for line in errors:
        assert len(line) <= 2 * MAX_LINE, line


def _library_outcome(bag: Path) -> str:
    """Read the bag as ``info`` and the audit do; return 'refused' or 'read', never raise more.

    A refusal is one LogReadError line naming the bag; a read bag's integrity is returned.
    """
    try:
        with warnings_allowed():
            info = describe(bag, ZARCO)
            signals = extract_signals(bag, ZARCO, progress=False)
    except LogReadError as err:
        text = str(err)
        assert "\n" not in text
        assert text.startswith(str(bag)), text
        assert len(text) <= 2 * MAX_LINE, text
        return "refused"
    assert {i.detail for i in info.integrity if i.kind.value == "unreadable"} <= {
        i.detail for i in signals.integrity
    } | {i.detail for i in info.integrity}
    return "read: " + " | ".join(i.detail for i in signals.integrity)


def _cli(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, int]:
    """Exit codes of ``info`` and ``audit`` (in this process: a traceback fails the test)."""
    codes = []
    for argv in (
        ["info", str(bag)],
        ["audit", str(bag), "-q", "--json", str(tmp_path / "r.json")],
    ):
        capsys.readouterr()
        code = main(argv)
        err = capsys.readouterr().err
        assert code in (0, 1, EXIT_UNASSESSABLE), (argv, code, err)
        if code == EXIT_UNASSESSABLE:
            _one_line(err, bag)
        codes.append(code)
    return codes[0], codes[1]


# --- metadata.yaml --------------------------------------------------------------------------

_ROOT = "rosbag2_bagfile_information"

FIELDS: list[tuple[object, ...]] = [
    ("version",),
    ("storage_identifier",),
    ("relative_file_paths",),
    ("relative_file_paths", 0),
    ("duration",),
    ("duration", "nanoseconds"),
    ("starting_time",),
    ("starting_time", "nanoseconds_since_epoch"),
    ("message_count",),
    ("topics_with_message_count",),
    ("topics_with_message_count", 0),
    ("topics_with_message_count", 0, "message_count"),
    ("topics_with_message_count", 0, "topic_metadata"),
    ("topics_with_message_count", 0, "topic_metadata", "name"),
    ("topics_with_message_count", 0, "topic_metadata", "type"),
    ("topics_with_message_count", 0, "topic_metadata", "serialization_format"),
    ("topics_with_message_count", 0, "topic_metadata", "offered_qos_profiles"),
    ("topics_with_message_count", 0, "topic_metadata", "type_description_hash"),
    ("compression_format",),
    ("compression_mode",),
    ("files",),
    ("files", 0),
    ("files", 0, "path"),
    ("files", 0, "starting_time"),
    ("files", 0, "duration"),
    ("files", 0, "message_count"),
    ("custom_data",),
    ("ros_distro",),
]

_LAUGHS = (
    "["
    + ", ".join(
        [f"&l0 [{', '.join(['lol'] * 10)}]"]
        + [f"&l{i} [{', '.join([f'*l{i - 1}'] * 10)}]" for i in range(1, 10)]
    )
    + "]"
)

WRONG: dict[str, str] = {
    "null": "null",
    "bool": "true",
    "int": "7",
    "float": "2.5",
    "huge int": "9" * 5000,
    "big int": str(2**70),
    "string": "'hostile'",
    "list": "[1, 2]",
    "mapping": "{a: 1}",
    "billion laughs": _LAUGHS,
    "deep nesting": "[" * 100 + "]" * 100,
    "deeper nesting": "[" * 20000 + "]" * 20000,
    "missing": "",
}

_MARK = "HOSTILE_VALUE_HERE"


def _hostile_metadata(original: str, field: tuple[object, ...], value: str) -> str:
    """metadata.yaml with ``field`` set to the YAML text ``value`` ('' removes it)."""
    document = yaml.load(original, Loader=yaml.CSafeLoader)
    parent = document[_ROOT]
    for part in field[:-1]:
        parent = parent[part]
    last = field[-1]
    if value == "":
        if isinstance(parent, list):
            assert isinstance(last, int)
            parent.pop(last)
        else:
            parent.pop(last)
        return yaml.dump(document, Dumper=yaml.CSafeDumper)
    parent[last] = _MARK
    return yaml.dump(document, Dumper=yaml.CSafeDumper, width=10**9).replace(_MARK, value)


def _field_name(field: tuple[object, ...]) -> str:
    return ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in field).replace(".[", "[")


@pytest.mark.parametrize("wrong", list(WRONG), ids=list(WRONG))
def test_every_metadata_field_of_every_wrong_type_is_refused_or_noted(
    pristine: Path, tmp_path: Path, wrong: str
) -> None:
    """The metadata reader over the whole class: one line naming the field, or a note."""
    original = (pristine / "metadata.yaml").read_text()
    for field in FIELDS:
        folder = tmp_path / _field_name(field).replace("[", "_").replace("]", "")
        folder.mkdir()
        (folder / "metadata.yaml").write_text(_hostile_metadata(original, field, WRONG[wrong]))
        started = time.process_time()
        try:
            meta = read_metadata(folder)
        except MetadataError as err:
            text = str(err)
            assert "\n" not in text, text
            assert len(text) <= MAX_LINE, text
            assert text.startswith("metadata.yaml"), text
        else:
            last = [p for p in field if isinstance(p, str)][-1]
            named = any(last in note for note in meta.notes)
            harmless = wrong in ("missing", "null") or (wrong, field[-1]) in _STILL_VALID
            assert named or harmless, (field, wrong, meta.notes)
            assert all("\n" not in n and len(n) <= MAX_LINE for n in meta.notes)
        assert time.process_time() - started < 2, (field, wrong)  # CPU, not wall, seconds


_STILL_VALID = {
    # values of the right type for these fields
    ("int", "version"),
    ("int", "nanoseconds"),
    ("int", "nanoseconds_since_epoch"),
    ("int", "message_count"),
    ("string", "name"),
    ("string", "type"),
    ("string", "serialization_format"),  # the reader then refuses all but cdr
    ("string", "offered_qos_profiles"),
    ("string", "type_description_hash"),
    ("string", "compression_format"),
    ("string", "ros_distro"),
    ("string", "path"),
    ("string", 0),
    ("list", "offered_qos_profiles"),
    ("mapping", "custom_data"),
    ("list", "relative_file_paths"),
    ("list", "files"),
    ("list", "topics_with_message_count"),
}


def _rotation() -> Iterator[tuple[tuple[object, ...], str]]:
    """Every field once, with the wrong types taken in turn: every type is used too."""
    names = [w for w in WRONG if w != "deeper nesting"]
    for i, field in enumerate(FIELDS):
        yield field, names[i % len(names)]
    yield ("ros_distro",), "deeper nesting"
    yield ("ros_distro",), "int"  # the reported reproductions
    yield ("ros_distro",), "bool"


@pytest.mark.parametrize(
    ("field", "wrong"), list(_rotation()), ids=[f"{_field_name(f)}={w}" for f, w in _rotation()]
)
def test_a_hostile_metadata_field_end_to_end(
    bag: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    field: tuple[object, ...],
    wrong: str,
) -> None:
    """``info`` and ``audit``: exit 3 in one line, or the bag read with the damage recorded."""
    path = bag / "metadata.yaml"
    path.write_text(_hostile_metadata(path.read_text(), field, WRONG[wrong]))
    info_code, audit_code = _cli(bag, tmp_path, capsys)
    assert info_code in (0, EXIT_UNASSESSABLE)
    if info_code == EXIT_UNASSESSABLE:
        assert audit_code == EXIT_UNASSESSABLE


def test_ros_distro_true_is_an_integrity_record_not_a_traceback(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = bag / "metadata.yaml"
    path.write_text(path.read_text().replace("ros_distro: rosbags", "ros_distro: true"))
    assert main(["info", str(bag)]) == 0
    assert "ros_distro should be a distribution name, not a boolean" in capsys.readouterr().out
    with open_log(bag) as source:
        assert any("ros_distro" in i.detail for i in source.integrity)
        assert sum(1 for _ in source.iter_messages()) > 1000


# --- the sqlite storage ---------------------------------------------------------------------

_SQL_VALUES = {
    "TEXT": "'hostile'",
    "INTEGER": "7",
    "REAL": "2.5",
    "BLOB": "x'00ff'",
    "NULL": "NULL",
}

COLUMNS: dict[tuple[str, str], str] = {
    # (table, column): its right SQLite type
    ("topics", "id"): "INTEGER",
    ("topics", "name"): "TEXT",
    ("topics", "type"): "TEXT",
    ("topics", "serialization_format"): "TEXT",
    ("topics", "offered_qos_profiles"): "TEXT",
    ("topics", "type_description_hash"): "TEXT",
    ("messages", "id"): "INTEGER",
    ("messages", "topic_id"): "INTEGER",
    ("messages", "timestamp"): "INTEGER",
    ("messages", "data"): "BLOB",
    ("metadata", "metadata_version"): "INTEGER",
    ("metadata", "metadata"): "TEXT",
    ("schema", "schema_version"): "INTEGER",
    ("schema", "ros_distro"): "TEXT",
    ("message_definitions", "topic_type"): "TEXT",
    ("message_definitions", "encoding"): "TEXT",
    ("message_definitions", "encoded_message_definition"): "TEXT",
}

_MATTERS = {("messages", "topic_id"), ("messages", "timestamp"), ("messages", "data")}
"""Columns whose damage loses messages: a record (or a refusal) must say so."""


def _untyped(db: sqlite3.Connection, table: str) -> None:
    """Rebuild ``table`` with untyped columns, so that any value keeps its SQLite type."""
    columns = [row[1] for row in db.execute(f"PRAGMA table_info({table})")]
    db.execute(f"ALTER TABLE {table} RENAME TO old_{table}")
    db.execute(f"CREATE TABLE {table} ({', '.join(columns)})")
    db.execute(f"INSERT INTO {table} SELECT * FROM old_{table}")
    db.execute(f"DROP TABLE old_{table}")
    if table == "messages":
        db.execute("CREATE INDEX timestamp_idx ON messages (timestamp ASC)")


def _damage(db3: Path, *statements: str, untyped: str | None = None) -> None:
    with sqlite3.connect(db3) as db:
        if untyped is not None:
            _untyped(db, untyped)
        for statement in statements:
            db.execute(statement)
    sqlite3.connect(db3).close()


def _column_cases() -> Iterator[tuple[str, str, str]]:
    for (table, column), right in COLUMNS.items():
        for kind in _SQL_VALUES:
            if kind != right:
                yield table, column, kind


@pytest.mark.parametrize(
    ("table", "column", "kind"),
    list(_column_cases()),
    ids=[f"{t}.{c}={k}" for t, c, k in _column_cases()],
)
def test_every_sqlite_column_of_every_wrong_type(
    bag: Path, table: str, column: str, kind: str
) -> None:
    """One row's value of the wrong type: a refusal in one line, or a record of what is lost."""
    db3 = _db3(bag)
    row = (
        "(SELECT min(rowid) + 2 FROM messages)"
        if table == "messages"
        else "(SELECT min(rowid) FROM " + table + ")"
    )
    _damage(
        db3,
        f"UPDATE {table} SET {column} = {_SQL_VALUES[kind]} WHERE rowid = {row}",
        untyped=table,
    )
    outcome = _library_outcome(bag)
    if (table, column) in _MATTERS:
        assert outcome == "refused" or "skipped" in outcome, outcome


def _whole_table_cases() -> dict[str, Callable[[Path], None]]:
    def drop(table: str) -> Callable[[Path], None]:
        return lambda db3: _damage(db3, f"DROP TABLE {table}")

    def corrupt(db3: Path) -> None:
        data = bytearray(db3.read_bytes())
        page = int.from_bytes(data[16:18], "big")
        for at in range(2 * page, min(len(data), 4 * page)):
            data[at] = 0xA5
        db3.write_bytes(bytes(data))

    return {
        "no messages table": drop("messages"),
        "no topics table": drop("topics"),
        "no schema table": drop("schema"),
        "no metadata table": drop("metadata"),
        "no message_definitions table": drop("message_definitions"),
        "corrupt pages": corrupt,
        "foreign topic_id": lambda db3: _damage(
            db3, "UPDATE messages SET topic_id = 999 WHERE rowid % 10 = 0"
        ),
        "negative timestamps": lambda db3: _damage(
            db3, "UPDATE messages SET timestamp = -5 - rowid WHERE rowid % 10 = 0"
        ),
        "huge timestamp": lambda db3: _damage(
            db3, f"UPDATE messages SET timestamp = {2**63 - 1} WHERE rowid = 5"
        ),
        "text timestamps everywhere": lambda db3: _damage(
            db3, "UPDATE messages SET timestamp = 'soon'", untyped="messages"
        ),
        "integer payloads everywhere": lambda db3: _damage(
            db3, f"UPDATE messages SET data = {2**62}", untyped="messages"
        ),
        "text payload": lambda db3: _damage(
            db3, "UPDATE messages SET data = 'hostile' WHERE rowid = 3", untyped="messages"
        ),
        "a qos billion laughs": lambda db3: _damage(
            db3, f"UPDATE topics SET offered_qos_profiles = '{_LAUGHS}'"
        ),
        "not a database": lambda db3: db3.write_bytes(b"SQLite format 3\x00" + b"\xa5" * 8000),
        "empty file": lambda db3: db3.write_bytes(b""),
    }


@pytest.mark.parametrize("case", list(_whole_table_cases()))
def test_missing_tables_corrupt_pages_foreign_ids_and_odd_timestamps(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    _whole_table_cases()[case](_db3(bag))
    outcome = _library_outcome(bag)
    info_code, audit_code = _cli(bag, tmp_path, capsys)
    if outcome == "refused":
        assert info_code == audit_code == EXIT_UNASSESSABLE
    else:
        assert info_code == 0
    if case in ("foreign topic_id", "negative timestamps", "text payload"):
        assert "skipped" in outcome, outcome


def test_the_reported_sqlite_reproductions(
    bag: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    messages: list[tuple[str, str, int, bytes]],
) -> None:
    """``messages.data`` as TEXT and as INTEGER, and a text timestamp: records, exit 0."""
    _damage(
        _db3(bag),
        "UPDATE messages SET data = 'hostile' WHERE rowid = 3",
        "UPDATE messages SET data = 12 WHERE rowid = 4",
        "UPDATE messages SET timestamp = 'noon' WHERE rowid = 5",
        untyped="messages",
    )
    assert _cli(bag, tmp_path, capsys)[0] == 0
    with open_log(bag) as source:
        read = sum(1 for _ in source.iter_messages())
        details = " | ".join(i.detail for i in source.integrity)
    assert read == len(messages) - 3
    assert "its payload is text, not binary data" in details
    assert "its payload is an integer, not binary data" in details
    assert "its log time is text, not an integer" in details


def test_a_lone_db3_with_wrong_types_is_read_with_records(
    bag: Path, messages: list[tuple[str, str, int, bytes]]
) -> None:
    db3 = _db3(bag)
    _damage(db3, "UPDATE messages SET data = 5 WHERE rowid = 3", untyped="messages")
    with open_log(db3) as source:
        assert sum(1 for _ in source.iter_messages()) == len(messages) - 1
        assert any("payload is an integer" in i.detail for i in source.integrity)


# --- decompression bombs --------------------------------------------------------------------

_BOMB = textwrap.dedent(
    """
    import os, resource, sys, time
    from safety_audit.cli import main
    # CPU seconds, not wall time: a loaded machine must not fail the bound.
    def cpu():
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return usage.ru_utime + usage.ru_stime
    started = cpu()
    code = main(sys.argv[1:])
    took = cpu() - started
    # VmHWM is this image's own peak: ru_maxrss would keep the forking parent's across exec.
    with open("/proc/self/status") as status:
        rss = next(int(line.split()[1]) for line in status if line.startswith("VmHWM:"))
    print(f"code={code} took={took:.2f} rss_kib={rss}", file=sys.stderr)
    sys.exit(code)
    """
)


def _zstd_bomb(path: Path, gib: int) -> None:
    """``gib`` GiB of zeros as a run of identical 64 MiB zstd frames: a few hundred KB on disk."""
    frame = zstandard.ZstdCompressor(level=1).compress(bytes(64 << 20))
    path.write_bytes(frame * (gib * 16))


@pytest.fixture(scope="module")
def bomb_bag(
    tmp_path_factory: pytest.TempPathFactory, messages: list[tuple[str, str, int, bytes]]
) -> Path:
    """A file-compressed bag whose storage file expands to 6 GiB."""
    bag = _write(tmp_path_factory.mktemp("bomb") / "bag", messages, CompressionMode.FILE)
    (storage,) = bag.glob("*.zstd")
    _zstd_bomb(storage, 6)
    return bag


def _run_bounded(argv: list[str], tmp: Path) -> tuple[int, float, int, str]:
    tmp.mkdir(exist_ok=True)
    env = dict(os.environ, TMPDIR=str(tmp))
    done = subprocess.run(
        [sys.executable, "-c", _BOMB, *argv],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    found = re.search(r"took=([0-9.]+) rss_kib=([0-9]+)", done.stderr)
    # The child's own CPU seconds and peak RSS: RUSAGE_CHILDREN would hold the largest child
    # this whole test process ever waited for.
    took = float(found[1]) if found else float("inf")
    rss = int(found[2]) if found else 1 << 40
    return done.returncode, took, rss, done.stderr


@pytest.mark.parametrize(
    ("command", "metadata"),
    [("audit", True), ("info", False)],
    ids=["audit with metadata", "info without metadata"],
)
def test_a_file_compression_bomb_stops_bounded_and_leaves_nothing(
    bomb_bag: Path, tmp_path: Path, command: str, metadata: bool
) -> None:
    bag = bomb_bag
    if not metadata:
        bag = tmp_path / "bare"
        bag.mkdir()
        for file in bomb_bag.glob("*.zstd"):
            os.link(file, bag / file.name)
    tmp = tmp_path / "tmpdir"
    code, took, rss_kib, err = _run_bounded(
        [command, str(bag), "-q"][: 2 + (command == "audit")], tmp
    )
    assert code == EXIT_UNASSESSABLE, err
    assert "Traceback" not in err
    (line,) = [
        x for x in err.splitlines() if x.startswith(("Error", "safety-audit")) and str(bag) in x
    ]
    assert "decompresses to more than" in line
    assert took < 10, took
    assert rss_kib < 300 * 1024, rss_kib
    assert list(tmp.iterdir()) == []  # nothing left in $TMPDIR


def test_a_per_message_bomb_is_skipped_with_a_record(
    tmp_path: Path, messages: list[tuple[str, str, int, bytes]]
) -> None:
    bag = _write(tmp_path / "bag", messages, CompressionMode.MESSAGE)
    bomb = zstandard.ZstdCompressor().compress(bytes(200 << 20))  # 200 MiB of zeros, 6 KB
    _damage(
        _db3(bag), "UPDATE messages SET data = ? WHERE rowid = 3".replace("?", f"x'{bomb.hex()}'")
    )
    with memory_budget(512 << 20), open_log(bag) as source:  # one message may take 64 MiB
        read = sum(1 for _ in source.iter_messages())
        details = " | ".join(i.detail for i in source.integrity)
    assert read == len(messages) - 1
    assert "a compressed message: declares 209715200 bytes, over the 67108864-byte limit" in details


@pytest.mark.parametrize("metadata", [True, False], ids=["with metadata", "without metadata"])
@pytest.mark.parametrize("stop", [KeyboardInterrupt, OSError], ids=["interrupted", "disk full"])
def test_the_decompressed_storage_is_removed_when_opening_stops(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    messages: list[tuple[str, str, int, bytes]],
    metadata: bool,
    stop: type[BaseException],
) -> None:
    """Interrupted (Ctrl-C) or failing after the storage file is decompressed: no temp left."""
    bag = _write(tmp_path / "bag", messages[:200], CompressionMode.FILE)
    if not metadata:
        (bag / "metadata.yaml").unlink()
    tmp = tmp_path / "tmpdir"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    real = ros2_dir._unzstd_file

    def stopping(source: Path, target: Path) -> None:
        real(source, target)
        assert target.stat().st_size > 0
        raise stop("stopped")

    monkeypatch.setattr(ros2_dir, "_unzstd_file", stopping)
    expected = KeyboardInterrupt if stop is KeyboardInterrupt else LogReadError
    with pytest.raises(expected), warnings_allowed():
        open_log(bag)
    assert list(tmp.iterdir()) == []
    monkeypatch.setattr(ros2_dir, "_unzstd_file", real)
    with warnings_allowed(), open_log(bag) as source:  # and a sound one is read, then removed
        assert sum(1 for _ in source.iter_messages()) == 200
        assert len(list(tmp.iterdir())) == 1
    assert list(tmp.iterdir()) == []


@contextlib.contextmanager
def warnings_allowed() -> Iterator[None]:
    """The metadata-less bag warns that it is read from its storage files: fine here."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)
        yield


def test_a_damaged_mcap_inside_a_compressed_storage_file_is_refused_in_one_line(
    tmp_path: Path, messages: list[tuple[str, str, int, bytes]]
) -> None:
    """A ``.mcap.zstd`` is checked like a ``.mcap`` once decompressed, before rosbags reads it."""
    bag = tmp_path / "bag"
    writer = Ros2Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for topic, msgtype, t, data in messages[:300]:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=HUMBLE)
            writer.write(conns[topic], t, data)
    (packed,) = bag.glob("*.mcap.zstd")
    inner = bytearray(zstandard.ZstdDecompressor().stream_reader(packed.read_bytes()).read())
    # the record after the header gets a length past the end of the file (then the file is cut)
    at = 8 + 9 + int.from_bytes(inner[9:17], "little")
    inner[at + 1 : at + 9] = (2**62).to_bytes(8, "little")
    inner = inner[: len(inner) // 2]
    packed.write_bytes(zstandard.ZstdCompressor().compress(bytes(inner)))
    with pytest.raises(LogReadError) as err:
        open_log(bag)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(str(bag))
    assert packed.name in text


def test_a_lying_time_span_does_not_stretch_the_mission(
    bag: Path, messages: list[tuple[str, str, int, bytes]]
) -> None:
    """rosbags takes the span from metadata.yaml; here the messages' own span wins."""
    path = bag / "metadata.yaml"
    document = yaml.safe_load(path.read_text())
    info = document[_ROOT]
    info["starting_time"]["nanoseconds_since_epoch"] = 1
    info["duration"]["nanoseconds"] = 10**18
    path.write_text(yaml.safe_dump(document))
    times = [t for _, _, t, _ in messages]
    with open_log(bag) as source:
        assert (source.start_ns, source.end_ns) == (min(times), max(times))


@pytest.mark.parametrize(
    ("damage", "cause"),
    [
        (lambda text: text + "#" * (17 << 20), "larger than"),
        (lambda text: "\xff".encode("latin-1").decode("latin-1") + text, ""),
        (
            lambda text: text.replace(
                "relative_file_paths:\n  - bag.db3",
                "relative_file_paths:\n  - bag.db3\n  - bag.db3",
            ),
            "twice",
        ),
        (lambda text: text.replace("- bag.db3", '- "bag\\e[2J.db3"'), r"relative_file_paths\[0\]"),
        (lambda text: text.replace("rosbag2_bagfile_information", "other"), "no 'rosbag2_"),
        (lambda text: "[1, 2", "not valid YAML"),
    ],
    ids=[
        "over 16 MiB",
        "not UTF-8",
        "a file listed twice",
        "an escape in a name",
        "no root",
        "cut",
    ],
)
def test_metadata_yaml_bounds(bag: Path, damage: Callable[[str], str], cause: str) -> None:
    path = bag / "metadata.yaml"
    text = damage(path.read_text())
    if cause == "":
        path.write_bytes(b"\xff\xfe" + text.encode())
        cause = "not UTF-8"
    else:
        path.write_text(text)
    with pytest.raises(MetadataError, match=cause):
        read_metadata(bag)
    with pytest.raises(LogReadError) as err:
        open_log(bag)
    assert "\n" not in str(err.value)
    assert "\x1b" not in str(err.value)
