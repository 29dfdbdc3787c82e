"""The fleet database: one row per audit, replaced on re-audit, migrated, and hard to break."""

from __future__ import annotations

import hashlib
import os
import sqlite3
import subprocess
import sys
import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

from safety_audit.fleet import (
    SCHEMA_V1,
    SCHEMA_VERSION,
    FleetDBError,
    FleetDBRefusedError,
    check_db,
    fleet_history,
    record_of,
    record_result,
)

from .conftest import SimAudit, mission


def _rows(db: Path, table: str) -> list[tuple[Any, ...]]:
    with sqlite3.connect(db) as conn:
        return conn.execute(f"SELECT * FROM {table}").fetchall()


def _doc(sim_audits: dict[str, SimAudit], name: str = "thruster_intermittent") -> dict[str, Any]:
    return dict(sim_audits[name].doc)


def test_an_audit_is_one_row_and_an_audit_again_replaces_it(
    tmp_path: Path, sim_audits: dict[str, SimAudit]
) -> None:
    db = tmp_path / "fleet.sqlite"
    doc = _doc(sim_audits)
    record_result(db, doc, overrides={"goto.p1_s": 6})
    first = _rows(db, "audits")
    assert len(first) == 1
    again = {**doc, "audit": {**doc["audit"], "run_at": "2027-01-01T00:00:00Z"}}
    record_result(db, again, robot="zarco-7")
    rows = _rows(db, "audits")
    assert len(rows) == 1  # the same recording, profile and tool version: one row
    with sqlite3.connect(db) as conn:
        robot, run_at, overrides = conn.execute(
            "SELECT robot, run_at, overrides FROM audits"
        ).fetchone()
        n_prims = conn.execute("SELECT COUNT(*) FROM primitives").fetchone()[0]
        journal = conn.execute("PRAGMA journal_mode").fetchone()[0]
        version = conn.execute("PRAGMA user_version").fetchone()[0]
    assert (robot, run_at, overrides) == ("zarco-7", "2027-01-01T00:00:00Z", "{}")
    assert n_prims == len(doc["occurrence"]["primitives"])  # the old rows went with it
    assert journal == "wal"
    assert version == SCHEMA_VERSION
    # Another profile (or tool version) is another row.
    other = {**doc, "profile": {**doc["profile"], "sha256": "0" * 64}}
    record_result(db, other)
    assert len(_rows(db, "audits")) == 2


def test_what_a_row_holds(tmp_path: Path, sim_audits: dict[str, SimAudit]) -> None:
    doc = _doc(sim_audits)
    rec = record_of(doc)
    assert rec.robot == doc["profile"]["name"]  # no --robot: the profile's name
    assert rec.recording_sha256 == doc["recording"]["sha256"]
    assert rec.tool_version == doc["tool_version"]
    assert rec.worst_level == doc["verdict"]["worst_level"]
    assert {s.skill: s.worst_level for s in rec.skills} == {
        s["name"]: s["worst_level"] for s in doc["skills"]
    }
    episodes = {(p.skill, p.primitive): p.episodes for p in rec.primitives}
    assert episodes == {
        (o["skill"], o["primitive"]): o["episodes"] for o in doc["occurrence"]["primitives"]
    }
    assert rec.fault_mode_entries == sum(1 for t in doc["transitions"] if t["to"] == "FAULT")
    kinds = {p.persistence for p in rec.persistence}
    assert kinds <= {"INTERMITTENT", "PERMANENT"}
    assert all(p.time_s >= 0 for p in rec.persistence)


def test_nothing_assessed_is_unknown_never_safe(sim_audits: dict[str, SimAudit]) -> None:
    doc = _doc(sim_audits, "nominal")
    blind = {
        **doc,
        "verdict": {**doc["verdict"], "nothing_assessed": True, "aborted": False},
    }
    rec = record_of(blind)
    assert rec.worst_level == "UNKNOWN"
    assert rec.aborted is None  # "no abort" on no data would read as safety
    assert rec.final_mode is None


def test_a_version_1_database_is_migrated(tmp_path: Path, sim_audits: dict[str, SimAudit]) -> None:
    db = tmp_path / "v1.sqlite"
    old = mission(_doc(sim_audits, "gps_jumps"), 900, 1_780_000_000_000_000_000)
    with sqlite3.connect(db) as conn:
        conn.executescript(SCHEMA_V1)
        conn.execute("PRAGMA user_version = 1")
        conn.execute(
            "INSERT INTO audits (recording_sha256, profile_sha256, tool_version, robot, path, "
            "start_ns, duration_s, overrides, worst_level, assessable, nothing_assessed, "
            "fault_mode_entries, fault_mode_s) VALUES (?, ?, ?, 'zarco', ?, ?, 11.0, '{}', "
            "'WEAK', 1, 0, 1, 3.0)",
            (
                old["recording"]["sha256"],
                old["profile"]["sha256"],
                old["tool_version"],
                old["recording"]["path"],
                old["recording"]["start_ns"],
            ),
        )
        conn.execute(
            "INSERT INTO primitives VALUES (1, 'goto', 'line', 1, 1, 11.0, 'VERY_LOW', 'HIGH')"
        )
    with pytest.raises(FleetDBRefusedError, match="schema version 1"):
        fleet_history(db)  # reading never migrates
    record_result(db, _doc(sim_audits))
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        old_unknown = conn.execute("SELECT unknown_s FROM audits WHERE id = 1").fetchone()[0]
    assert old_unknown is None  # not recorded in version 1: NULL, never 0
    history = fleet_history(db)
    assert history.audits == 2
    line = next(p for p in history.primitives if p.primitive == "line")
    assert not line.unknown_recorded
    assert line.episodes == 1 + next(
        o["episodes"]
        for o in _doc(sim_audits)["occurrence"]["primitives"]
        if o["primitive"] == "line"
    )


# --- bad input: one error, the file untouched --------------------------------------------------


def _fingerprint(path: Path) -> tuple[str, tuple[str, ...]]:
    """The file's bytes and the names beside it (a -wal or -shm appearing is a change)."""
    return hashlib.sha256(path.read_bytes()).hexdigest(), tuple(sorted(os.listdir(path.parent)))


def _newer(path: Path) -> None:
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE audits (id INTEGER PRIMARY KEY)")
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")


def _other_sqlite(path: Path) -> None:
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE notes (text TEXT)")


def _garbage(path: Path) -> None:
    path.write_bytes(os.urandom(8192))


def _text(path: Path) -> None:
    path.write_text("recording,verdict\na.mcap,ok\n")


def _bad_header(path: Path) -> None:
    path.write_bytes(b"SQLite format 3\x00" + b"\xff" * 4080)


BAD = {
    "newer schema": _newer,
    "another SQLite database": _other_sqlite,
    "random bytes": _garbage,
    "a CSV file": _text,
    "a SQLite header over garbage": _bad_header,
}


def _fleet_db(tmp: Path, doc: Mapping[str, Any]) -> Path:
    db = tmp / "good.sqlite"
    record_result(db, doc)
    with sqlite3.connect(db) as conn:
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    return db


@pytest.mark.parametrize("kind", sorted(BAD))
def test_a_file_not_ours_is_refused_untouched(
    tmp_path: Path, sim_audits: dict[str, SimAudit], kind: str
) -> None:
    db = tmp_path / "fleet.sqlite"
    BAD[kind](db)
    before = _fingerprint(db)
    with pytest.raises(FleetDBRefusedError):
        check_db(db)
    with pytest.raises(FleetDBRefusedError):
        record_result(db, _doc(sim_audits))
    with pytest.raises(FleetDBRefusedError):
        fleet_history(db)
    assert _fingerprint(db) == before


@pytest.mark.parametrize("keep", [0.3, 0.6, 0.9])
def test_a_truncated_database_is_refused_untouched(
    tmp_path: Path, sim_audits: dict[str, SimAudit], keep: float
) -> None:
    good = _fleet_db(tmp_path, _doc(sim_audits))
    data = good.read_bytes()
    db = tmp_path / "cut" / "fleet.sqlite"
    db.parent.mkdir()
    db.write_bytes(data[: max(4096, int(len(data) * keep) // 4096 * 4096 - 100)])
    before = hashlib.sha256(db.read_bytes()).hexdigest()
    with pytest.raises(FleetDBError):
        check_db(db)
    with pytest.raises(FleetDBError):
        fleet_history(db)
    # Its bytes as they were. (A WAL database read opens SQLite's -shm and -wal beside it, as
    # any reader of one does; the file itself is not written.)
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before
    assert set(os.listdir(db.parent)) <= {db.name, f"{db.name}-wal", f"{db.name}-shm"}


def test_a_locked_database_fails_in_time_untouched(
    tmp_path: Path, sim_audits: dict[str, SimAudit]
) -> None:
    db = _fleet_db(tmp_path, _doc(sim_audits))
    holder = sqlite3.connect(db, isolation_level=None)
    try:
        holder.execute("BEGIN EXCLUSIVE")
        with pytest.raises(FleetDBError, match="locked"):
            record_result(db, _doc(sim_audits, "gps_jumps"), timeout_s=0.2)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert len(_rows(db, "audits")) == 1


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through read-only modes")
def test_a_read_only_path_is_refused(tmp_path: Path, sim_audits: dict[str, SimAudit]) -> None:
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(FleetDBError, match="not writable"):
            check_db(folder / "fleet.sqlite")
    finally:
        folder.chmod(0o755)


def test_a_read_only_folder_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # As root the mode bits do not bind; os.access is what check_db asks, so ask it "no".
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if mode & os.W_OK else real(p, mode))
    with pytest.raises(FleetDBError, match="read-only path"):
        check_db(tmp_path / "fleet.sqlite")
    assert not (tmp_path / "fleet.sqlite").exists()


@pytest.mark.parametrize("target", ["elsewhere/../made.sqlite", "made.sqlite", "gone/made.sqlite"])
def test_a_link_to_nothing_is_refused_and_nothing_is_made(
    tmp_path: Path, sim_audits: dict[str, SimAudit], target: str
) -> None:
    """SQLite would create the database where a dangling link points (a planted link)."""
    db = tmp_path / "fleet.sqlite"
    db.symlink_to(tmp_path / target)
    for write in (check_db, lambda p: record_result(p, _doc(sim_audits))):
        with pytest.raises(FleetDBRefusedError, match="a link to nothing"):
            write(db)
    with pytest.raises(FleetDBRefusedError, match="a link to nothing"):
        fleet_history(db)
    assert sorted(os.listdir(tmp_path)) == ["fleet.sqlite"]


def test_a_link_to_a_fleet_database_is_followed(
    tmp_path: Path, sim_audits: dict[str, SimAudit]
) -> None:
    shared = _fleet_db(tmp_path, _doc(sim_audits))
    link = tmp_path / "project" / "fleet.sqlite"
    link.parent.mkdir()
    link.symlink_to(shared)
    check_db(link)
    record_result(link, _doc(sim_audits, "gps_jumps"))
    assert len(_rows(shared, "audits")) == 2
    assert link.is_symlink()


def test_a_missing_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(FleetDBError, match="no folder"):
        check_db(tmp_path / "nowhere" / "fleet.sqlite")


# --- concurrent writers -----------------------------------------------------------------------


def test_concurrent_writers_do_not_corrupt_it(
    tmp_path: Path, sim_audits: dict[str, SimAudit]
) -> None:
    """Three processes (three batches' drivers) write 15 audits each into one database."""
    import json  # noqa: PLC0415

    db = tmp_path / "fleet.sqlite"
    base = tmp_path / "doc.json"
    base.write_text(json.dumps(_doc(sim_audits)))
    script = textwrap.dedent(
        f"""
        import hashlib, json, sys
        from safety_audit.fleet import record_result
        doc = json.load(open({str(base)!r}))
        for i in range(15):
            key = f"{{sys.argv[1]}} {{i}}".encode()
            doc["recording"]["sha256"] = hashlib.sha256(key).hexdigest()
            record_result({str(db)!r}, doc, robot="robot-" + sys.argv[1])
        """
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", script, str(n)], stderr=subprocess.PIPE)
        for n in range(3)
    ]
    for p in procs:
        _, err = p.communicate(timeout=60)
        assert p.returncode == 0, err.decode()
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert conn.execute("SELECT COUNT(*) FROM audits").fetchone()[0] == 45
        robots = conn.execute("SELECT robot, COUNT(*) FROM audits GROUP BY robot").fetchall()
    assert robots == [("robot-0", 15), ("robot-1", 15), ("robot-2", 15)]
