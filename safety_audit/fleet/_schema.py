"""The fleet database's schema: every version's tables, and the migrations between them.

The version is SQLite's ``user_version`` (0 for a file no fleet command made yet). Version 1
held the audits, their skills and their primitives' episodes; version 2 adds the time in each
persistence per primitive (table ``persistence``) and the UNKNOWN time (``unknown_s`` on audits
and primitives). A version 1 database is migrated in place, in one transaction, on the first
write; its old rows keep NULL there, which every reader shows as "not recorded", never as 0.
"""

from __future__ import annotations

__all__ = ["MIGRATIONS", "SCHEMA_V1", "SCHEMA_VERSION", "TABLES"]

SCHEMA_VERSION = 2
"""The schema this tool writes; a database of a later version is refused, untouched."""

TABLES = ("audits", "skills", "primitives", "persistence")
"""The tables of the current schema."""

SCHEMA_V1 = """
CREATE TABLE audits (
    id INTEGER PRIMARY KEY,
    recording_sha256 TEXT NOT NULL,
    profile_sha256 TEXT NOT NULL,
    tool_version TEXT NOT NULL,
    robot TEXT NOT NULL,
    path TEXT NOT NULL,
    format TEXT,
    start_ns INTEGER,
    end_ns INTEGER,
    duration_s REAL,
    size_bytes INTEGER,
    profile_name TEXT,
    overrides TEXT NOT NULL,
    run_at TEXT,
    final_mode TEXT,
    aborted INTEGER,
    abort_t_s REAL,
    abort_reason TEXT,
    worst_level TEXT NOT NULL,
    assessable INTEGER NOT NULL,
    nothing_assessed INTEGER NOT NULL,
    fault_mode_entries INTEGER NOT NULL,
    fault_mode_s REAL NOT NULL,
    UNIQUE (recording_sha256, profile_sha256, tool_version)
);
CREATE INDEX audits_robot ON audits (robot, start_ns);
CREATE TABLE skills (
    audit_id INTEGER NOT NULL REFERENCES audits (id) ON DELETE CASCADE,
    skill TEXT NOT NULL,
    ran INTEGER NOT NULL,
    worst_level TEXT NOT NULL,
    max_score REAL,
    PRIMARY KEY (audit_id, skill)
);
CREATE TABLE primitives (
    audit_id INTEGER NOT NULL REFERENCES audits (id) ON DELETE CASCADE,
    skill TEXT NOT NULL,
    primitive TEXT NOT NULL,
    episodes INTEGER NOT NULL,
    faults INTEGER NOT NULL,
    skill_s REAL NOT NULL,
    declared TEXT NOT NULL,
    observed TEXT,
    PRIMARY KEY (audit_id, skill, primitive)
);
"""
"""Version 1, as it was created (kept to build the migration test's database)."""

_V1_TO_V2 = """
ALTER TABLE audits ADD COLUMN unknown_s REAL;
ALTER TABLE primitives ADD COLUMN unknown_s REAL;
CREATE TABLE persistence (
    audit_id INTEGER NOT NULL REFERENCES audits (id) ON DELETE CASCADE,
    skill TEXT NOT NULL,
    primitive TEXT NOT NULL,
    persistence TEXT NOT NULL,
    episodes INTEGER NOT NULL,
    time_s REAL NOT NULL,
    PRIMARY KEY (audit_id, skill, primitive, persistence)
);
"""

MIGRATIONS: dict[int, str] = {0: SCHEMA_V1, 1: _V1_TO_V2}
"""From each version, the statements that make the next one (0: an empty file)."""
