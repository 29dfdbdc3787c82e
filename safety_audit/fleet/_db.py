"""The fleet database file: opened safely, migrated, written one audit per transaction.

SQLite (the standard library's ``sqlite3``) in WAL mode: readers never block the writer, and
several writers (two batches into one file, a batch and an ``audit --db``) take turns, each
audit one ``BEGIN IMMEDIATE`` transaction that waits up to ``timeout_s`` for the lock. A
Dask or pool worker never opens the file: workers return results and the driver writes.

Before anything is written the file is checked: a file that is not SQLite, a SQLite file that is
not a fleet database, or one from a newer schema is refused with one line and left untouched
(not even switched to WAL). A database that stays locked, or cannot be written (a read-only
file or folder), fails with one line, its content as it was.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import stat
from collections.abc import Iterator, Sequence
from pathlib import Path
from urllib.parse import quote

from safety_audit.errors import ConfigError, SafetyAuditError
from safety_audit.fleet._rows import AuditRecord
from safety_audit.fleet._schema import MIGRATIONS, SCHEMA_VERSION

__all__ = [
    "LOCK_TIMEOUT_S",
    "FleetDBError",
    "FleetDBRefusedError",
    "check_db",
    "connect_read",
    "record_audit",
    "record_audits",
]

LOCK_TIMEOUT_S = 30.0
"""How long a write waits for another writer's lock before it fails. [s]"""

_HEADER = b"SQLite format 3\x00"


class FleetDBError(SafetyAuditError):
    """The fleet database cannot be read or written (locked, read-only); the CLI exits 3."""

    slug = "errors"


class FleetDBRefusedError(FleetDBError, ConfigError):
    """A file not this tool's to change: not a fleet database, corrupt, or a newer schema.

    A usage error: the CLI exits 2, and the file is left untouched.
    """

    slug = "errors"


def _where(path: Path) -> str:
    return f"fleet database {os.fspath(path)!r}"


def _sqlite_error(path: Path, err: sqlite3.Error, doing: str) -> FleetDBError:
    text = str(err) or type(err).__name__
    if "locked" in text or "busy" in text:
        text += " (another process holds the write lock; try again when it is done)"
    return FleetDBError(f"{_where(path)}: could not {doing}: {text}")


def _check_file(path: Path, *, must_exist: bool) -> bool:
    """Whether the file exists; refuse one that is not a regular SQLite file. Reads 16 bytes.

    A link to an existing fleet database is followed (a shared database linked into a project);
    a link to nothing is refused: SQLite would create the database wherever it points, and a
    database is never created through a link.
    """
    try:
        st = path.stat()
    except FileNotFoundError:
        if path.is_symlink():
            msg = f"{_where(path)}: a link to nothing (a database is never created through a link)"
            raise FleetDBRefusedError(msg) from None
        if must_exist:
            raise FleetDBError(f"{_where(path)}: no such file") from None
        return False
    except OSError as err:
        raise FleetDBError(f"{_where(path)}: {err.strerror or err}") from None
    if not stat.S_ISREG(st.st_mode):
        raise FleetDBRefusedError(f"{_where(path)}: not a regular file")
    if st.st_size == 0:
        if must_exist:
            raise FleetDBError(f"{_where(path)}: the file is empty (no audit recorded yet)")
        return True
    try:
        with path.open("rb") as fh:
            head = fh.read(len(_HEADER))
    except OSError as err:
        raise FleetDBError(f"{_where(path)}: {err.strerror or err}") from None
    if head != _HEADER:
        msg = f"{_where(path)}: not a SQLite database (corrupt, or another kind of file)"
        raise FleetDBRefusedError(msg)
    return True


def _version(path: Path, conn: sqlite3.Connection) -> int:
    """The schema version, after checking the file is a fleet database this tool can read."""
    try:
        version = int(conn.execute("PRAGMA user_version").fetchone()[0])
        names = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.DatabaseError as err:
        raise FleetDBRefusedError(f"{_where(path)}: corrupt: {err}") from None
    if version > SCHEMA_VERSION:
        msg = (
            f"{_where(path)}: schema version {version} is newer than this safety-audit reads "
            f"(up to {SCHEMA_VERSION}); upgrade safety-audit"
        )
        raise FleetDBRefusedError(msg)
    if version == 0 and names:
        msg = f"{_where(path)}: a SQLite database, but not a fleet database (tables: "
        msg += ", ".join(sorted(names)[:5]) + ")"
        raise FleetDBRefusedError(msg)
    if version > 0 and "audits" not in names:
        raise FleetDBRefusedError(f"{_where(path)}: corrupt: no table audits")
    return version


def _uri(path: Path, mode: str) -> str:
    return f"file:{quote(os.path.abspath(path))}?mode={mode}"


def connect_read(path: Path | str) -> sqlite3.Connection:
    """Open an existing fleet database to read (never creating or changing it).

    Raises:
        FleetDBError: No such file, not a fleet database, a newer schema, or corrupt.
    """
    p = Path(path)
    _check_file(p, must_exist=True)
    try:
        conn = sqlite3.connect(_uri(p, "ro"), uri=True, timeout=LOCK_TIMEOUT_S)
    except sqlite3.Error as err:
        raise _sqlite_error(p, err, "open it") from None
    try:
        version = _version(p, conn)
        if version < SCHEMA_VERSION:
            conn.close()
            msg = (
                f"{_where(p)}: schema version {version}: record one audit into it (audit "
                "--db or batch --db) to migrate it, then read it"
            )
            raise FleetDBRefusedError(msg)
        conn.execute("PRAGMA query_only = ON")
        conn.row_factory = sqlite3.Row
        return conn
    except sqlite3.DatabaseError as err:
        conn.close()
        raise FleetDBRefusedError(f"{_where(p)}: corrupt: {err}") from None


def check_db(path: Path | str) -> None:
    """Check, before any audit runs, that ``path`` can take the fleet's records.

    The file, if it exists, must be a fleet database of this or an older schema whose pages
    pass SQLite's ``quick_check``, and its folder must be writable. Nothing is written.

    Raises:
        FleetDBError: It cannot (the message says why).
    """
    p = Path(path)
    exists = _check_file(p, must_exist=False)
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise FleetDBError(f"{_where(p)}: no folder {os.fspath(folder)!r}")
    if not os.access(folder, os.W_OK | os.X_OK):  # WAL needs its -wal and -shm files beside it
        raise FleetDBError(f"{_where(p)}: the folder is not writable (read-only path)")
    if exists:
        if not os.access(p, os.W_OK):
            raise FleetDBError(f"{_where(p)}: the file is not writable (read-only path)")
        if p.stat().st_size:
            try:
                conn = sqlite3.connect(_uri(p, "ro"), uri=True, timeout=LOCK_TIMEOUT_S)
            except sqlite3.Error as err:
                raise _sqlite_error(p, err, "open it") from None
            try:
                _version(p, conn)
                _quick_check(p, conn)
            finally:
                conn.close()


def _quick_check(path: Path, conn: sqlite3.Connection) -> None:
    """Refuse a database whose pages are damaged (SQLite's ``quick_check``), before a write."""
    try:
        rows = conn.execute("PRAGMA quick_check(5)").fetchall()
    except sqlite3.DatabaseError as err:
        raise FleetDBRefusedError(f"{_where(path)}: corrupt: {err}") from None
    found = [str(r[0]) for r in rows]
    if found != ["ok"]:
        raise FleetDBRefusedError(f"{_where(path)}: corrupt: {'; '.join(found)[:300]}")


@contextlib.contextmanager
def _writer(path: Path, timeout_s: float) -> Iterator[sqlite3.Connection]:
    """A connection to write, the schema checked, migrated and in WAL mode."""
    _check_file(path, must_exist=False)
    try:
        conn = sqlite3.connect(_uri(path, "rwc"), uri=True, timeout=timeout_s, isolation_level=None)
    except sqlite3.Error as err:
        raise _sqlite_error(path, err, "open it") from None
    try:
        _version(path, conn)  # before WAL: a file refused is left as it was
        try:
            conn.execute("PRAGMA journal_mode = WAL")
            conn.execute("PRAGMA foreign_keys = ON")
            conn.execute("PRAGMA synchronous = NORMAL")
            _migrate(path, conn)
        except sqlite3.Error as err:
            raise _sqlite_error(path, err, "prepare it") from None
        yield conn
    finally:
        conn.close()


def _migrate(path: Path, conn: sqlite3.Connection) -> None:
    """Bring the schema to `SCHEMA_VERSION`, one transaction for all steps (or none)."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        version = _version(path, conn)  # again, under the lock: another writer may have begun
        while version < SCHEMA_VERSION:
            for statement in _statements(MIGRATIONS[version]):
                conn.execute(statement)
            version += 1
            conn.execute(f"PRAGMA user_version = {version}")
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise


def _statements(script: str) -> list[str]:
    """The statements of a migration script (each ends with ``;``; none holds one inside)."""
    return [s.strip() for s in script.split(";") if s.strip()]


def _insert(conn: sqlite3.Connection, rec: AuditRecord) -> None:
    conn.execute(
        "DELETE FROM audits WHERE recording_sha256 = ? AND profile_sha256 = ? AND tool_version = ?",
        (rec.recording_sha256, rec.profile_sha256, rec.tool_version),
    )
    cur = conn.execute(
        "INSERT INTO audits (recording_sha256, profile_sha256, tool_version, robot, path, "
        "format, start_ns, end_ns, duration_s, size_bytes, profile_name, overrides, run_at, "
        "final_mode, aborted, abort_t_s, abort_reason, worst_level, assessable, "
        "nothing_assessed, fault_mode_entries, fault_mode_s, unknown_s) "
        "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        (
            rec.recording_sha256,
            rec.profile_sha256,
            rec.tool_version,
            rec.robot,
            _storable(rec.path),
            rec.format,
            rec.start_ns,
            rec.end_ns,
            rec.duration_s,
            rec.size_bytes,
            rec.profile_name,
            rec.overrides,
            rec.run_at,
            rec.final_mode,
            rec.aborted,
            rec.abort_t_s,
            rec.abort_reason,
            rec.worst_level,
            rec.assessable,
            rec.nothing_assessed,
            rec.fault_mode_entries,
            rec.fault_mode_s,
            rec.unknown_s,
        ),
    )
    audit_id = cur.lastrowid
    conn.executemany(
        "INSERT INTO skills (audit_id, skill, ran, worst_level, max_score) VALUES (?, ?, ?, ?, ?)",
        [(audit_id, s.skill, s.ran, s.worst_level, s.max_score) for s in rec.skills],
    )
    conn.executemany(
        "INSERT INTO primitives (audit_id, skill, primitive, episodes, faults, skill_s, "
        "declared, observed, unknown_s) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
        [
            (
                audit_id,
                p.skill,
                p.primitive,
                p.episodes,
                p.faults,
                p.skill_s,
                p.declared,
                p.observed,
                p.unknown_s,
            )
            for p in rec.primitives
        ],
    )
    conn.executemany(
        "INSERT INTO persistence (audit_id, skill, primitive, persistence, episodes, time_s) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        [
            (audit_id, p.skill, p.primitive, p.persistence, p.episodes, p.time_s)
            for p in rec.persistence
        ],
    )


def _storable(text: str) -> str:
    """Text SQLite can hold: a lone surrogate (a non-UTF-8 file name) backslash-escaped."""
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def record_audits(
    path: Path | str, records: Sequence[AuditRecord], *, timeout_s: float | None = None
) -> None:
    """Record audits, one transaction each: the same recording, profile and tool replace.

    ``timeout_s`` is how long to wait for another writer's lock (None: `LOCK_TIMEOUT_S`). [s]

    Raises:
        FleetDBError: The database is refused (not a fleet database, a newer schema, corrupt),
            stays locked past ``timeout_s``, or cannot be written.
    """
    p = Path(path)
    with _writer(p, LOCK_TIMEOUT_S if timeout_s is None else timeout_s) as conn:
        for rec in records:
            try:
                conn.execute("BEGIN IMMEDIATE")
                try:
                    _insert(conn, rec)
                    conn.execute("COMMIT")
                except BaseException:
                    conn.execute("ROLLBACK")
                    raise
            except sqlite3.Error as err:
                raise _sqlite_error(p, err, "record an audit") from None


def record_audit(path: Path | str, record: AuditRecord, *, timeout_s: float | None = None) -> None:
    """Record one audit (see `record_audits`)."""
    record_audits(path, [record], timeout_s=timeout_s)


def overrides_of(text: str) -> dict[str, object]:
    """An audit's overrides, from the text recorded."""
    try:
        value = json.loads(text)
    except ValueError:
        return {}
    return value if isinstance(value, dict) else {}
