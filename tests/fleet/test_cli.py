"""``audit --db``, ``batch --db`` and ``fleet``: the workflow, and bad databases, end to end."""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
from pathlib import Path

import pytest

from safety_audit.cli import EXIT_OK, EXIT_UNASSESSABLE, EXIT_USAGE, main
from safety_audit.fleet import SCHEMA_VERSION

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
BRIDGE = SAMPLES / "zarco_bridge_inspection.mcap"
NOMINAL = SAMPLES / "zarco_nominal.mcap"
GPS = SAMPLES / "zarco_gps_jumps.mcap"

STRICT = "goto.a_max_mps2=0.05"
"""A changed profile: a tighter acceleration bound, so AccelerationControl fails far more often."""


@pytest.fixture(scope="module")
def two_batches(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two batches over sample logs into one database, the second with a changed profile."""
    out = tmp_path_factory.mktemp("two_batches")
    db = out / "fleet.sqlite"
    paths = [str(BRIDGE), str(GPS)]
    assert main(["batch", *paths, "-o", str(out / "b1"), "--db", str(db), "-q", "-j", "2"]) == 0
    second = ["batch", *paths, "-o", str(out / "b2"), "--db", str(db), "--set", STRICT]
    assert main([*second, "-q", "-j", "2"]) == EXIT_OK
    return db


def test_fleet_report_shows_both_batches_and_flags_the_change(
    two_batches: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main(["fleet", "report", str(two_batches), "-o", str(tmp_path / "f.html")]) == 0
    said = capsys.readouterr().out
    assert "4 audit(s), 2 configuration(s), 1 change flag(s)" in said
    page = (tmp_path / "f.html").read_text("ascii")
    assert "goto.a_max_mps2" in page  # the second configuration's overrides
    assert main(["fleet", "report", str(two_batches), "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["audits"] == 4
    assert len(doc["configs"]) == 2
    flagged = [c for c in doc["config_changes"] if c["flagged"]]
    assert [(c["primitive"], c["direction"]) for c in flagged] == [("acceleration_control", "up")]
    assert flagged[0]["baseline_episodes"] < flagged[0]["recent_episodes"]  # counts shown


def test_a_batch_again_replaces_its_rows(two_batches: Path, tmp_path: Path) -> None:
    db = tmp_path / "again.sqlite"
    db.write_bytes(two_batches.read_bytes())
    for suffix in ("-wal", "-shm"):
        side = Path(f"{two_batches}{suffix}")
        if side.exists():
            Path(f"{db}{suffix}").write_bytes(side.read_bytes())
    out = tmp_path / "b"
    assert main(["batch", str(GPS), "-o", str(out), "--db", str(db), "-q", "-j", "1"]) == 0
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM audits").fetchone()[0] == 4


def test_fleet_occurrence_writes_an_overlay_audit_reads(
    two_batches: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    overlay = tmp_path / "occurrence.yaml"
    assert main(["fleet", "occurrence", str(two_batches), "-o", str(overlay)]) == 0
    text = overlay.read_text()
    assert "goto.line.occurrence:" in text
    assert "episode(s) in" in text
    assert main(["fleet", "occurrence", str(two_batches), "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out.split("\n", 1)[1])
    assert doc["same_profile"] is True  # the shipped zarco: the first batch's audits
    code = main(["audit", str(GPS), "--overrides", str(overlay), "-q", "--json", "-"])
    result = json.loads(capsys.readouterr().out)
    assert code == EXIT_OK
    used = {p["primitive"]: p["occurrence"] for p in result["profile"]["primitives"]}
    assert used == {k.split(".")[1]: v for k, v in doc["overlay"].items()}


def test_audit_db_and_robot(tmp_path: Path) -> None:
    db = tmp_path / "fleet.sqlite"
    code = main(["audit", str(GPS), "-q", "--db", str(db), "--robot", "zarco-2"])
    assert code == EXIT_OK
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT robot FROM audits").fetchall() == [("zarco-2",)]
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION


def test_robot_without_db_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["audit", str(GPS), "-q", "--robot", "x"]) == EXIT_USAGE
    assert "give --db too" in capsys.readouterr().err


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _newer(path: Path) -> None:
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE audits (id INTEGER PRIMARY KEY)")
        conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 3}")


def _corrupt(path: Path) -> None:
    path.write_bytes(b"SQLite format 3\x00" + bytes(range(256)) * 16)


@pytest.mark.parametrize(
    ("make", "words"),
    [(_newer, "newer than this safety-audit reads"), (_corrupt, "corrupt")],
)
def test_a_bad_database_is_one_line_exit_2_untouched(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], make: object, words: str
) -> None:
    db = tmp_path / "fleet.sqlite"
    make(db)  # type: ignore[operator]
    before = hashlib.sha256(db.read_bytes()).hexdigest()
    out = tmp_path / "r.json"
    commands = [
        ["audit", str(GPS), "-q", "--db", str(db), "--json", str(out)],
        ["batch", str(GPS), "-o", str(tmp_path / "b"), "-q", "--db", str(db)],
        ["fleet", "report", str(db), "-o", str(tmp_path / "f.html")],
        ["fleet", "occurrence", str(db)],
    ]
    for argv in commands:
        capsys.readouterr()
        assert main(argv) == EXIT_USAGE, argv
        assert words in _one_line(capsys.readouterr().err)
    assert not out.exists()  # refused before the audit ran
    assert not (tmp_path / "b").exists()
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before
    assert sorted(os.listdir(tmp_path)) == ["fleet.sqlite"]


def test_a_locked_database_is_one_line_exit_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    db = tmp_path / "fleet.sqlite"
    assert main(["audit", str(GPS), "-q", "--db", str(db)]) == EXIT_OK
    monkeypatch.setattr("safety_audit.fleet._db.LOCK_TIMEOUT_S", 0.2)
    holder = sqlite3.connect(db, isolation_level=None)
    try:
        holder.execute("BEGIN EXCLUSIVE")
        capsys.readouterr()
        assert main(["audit", str(NOMINAL), "-q", "--db", str(db)]) == EXIT_UNASSESSABLE
        assert "locked" in _one_line(capsys.readouterr().err)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM audits").fetchone()[0] == 1


@pytest.mark.parametrize("where", ["nowhere/fleet.sqlite", "missing.sqlite"])
def test_no_such_database_or_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str
) -> None:
    db = tmp_path / where
    if "/" in where:  # a folder that is not there: nothing to write into
        code = main(["audit", str(GPS), "-q", "--db", str(db)])
    else:  # a database that is not there: nothing to read
        code = main(["fleet", "report", str(db), "--format", "json"])
    assert code == EXIT_UNASSESSABLE
    _one_line(capsys.readouterr().err)
    assert not db.exists()


def test_the_fleet_command_loads_no_plotting_until_it_draws() -> None:
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415

    code = (
        "import sys, safety_audit.cli.fleet, safety_audit.fleet; "
        "print(','.join(m for m in ('matplotlib', 'jinja2', 'pandas') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_a_dask_batch_records_through_the_driver(tmp_path: Path) -> None:
    from distributed import LocalCluster  # noqa: PLC0415

    corpus = tmp_path / "corpus"
    corpus.mkdir()
    (corpus / "gps.mcap").write_bytes(GPS.read_bytes())
    (corpus / "cut.mcap").write_bytes(b"#ROSBAG V2.0\n" + bytes(64))  # not read: no row
    db = tmp_path / "fleet.sqlite"
    with LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0"
    ) as cluster:
        argv = ["batch", str(corpus), "-o", str(tmp_path / "out"), "--db", str(db), "-q"]
        code = main([*argv, "--scheduler", cluster.scheduler_address, "--robot", "boat"])
    assert code == EXIT_UNASSESSABLE  # the cut file
    with sqlite3.connect(db) as conn:
        rows = conn.execute("SELECT robot, path FROM audits").fetchall()
    assert rows == [("boat", str(corpus / "gps.mcap"))]
