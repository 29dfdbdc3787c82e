"""``safety-audit info``: what a recording holds, for people and for scripts."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.writer import Writer

from safety_audit.cli import EXIT_OK, EXIT_UNASSESSABLE, main

ROOT = Path(__file__).resolve().parent.parent
NO_IMU = ROOT / "sample_logs" / "zarco_nominal_no_imu.mcap"
PROFILE = ROOT / "safety_audit" / "profiles" / "zarco.yaml"


def info_json(*args: str) -> dict[str, object]:
    proc = subprocess.run(
        [sys.executable, "-m", "safety_audit", "info", "--format", "json", *args],
        capture_output=True,
        text=True,
        check=True,
    )
    result: dict[str, object] = json.loads(proc.stdout)
    return result


def test_json_lists_topics_rates_and_missing_topics() -> None:
    doc = info_json(str(NO_IMU), "--profile", str(PROFILE))
    assert doc["schema"] == "safety-audit/info"
    assert doc["format"] == "mcap"
    topics = {t["topic"]: t for t in doc["topics"]}  # type: ignore[union-attr,index]
    assert topics["/zarco/odom"]["count"] == 4956
    assert abs(topics["/zarco/odom"]["rate_hz"] - 50.0) < 0.01
    assert topics["/zarco/odom"]["profile_signal"] == "odom"
    kinds = [(i["kind"], i["topic"]) for i in doc["integrity"]]  # type: ignore[union-attr,index]
    assert kinds == [("missing_topic", "/zarco/imu/data")]


def test_text_output_and_exit_code(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(NO_IMU), "--profile", str(PROFILE)]) == EXIT_OK
    out = capsys.readouterr().out
    assert "format:    mcap" in out
    assert "topics:    10" in out
    odom = next(line for line in out.splitlines() if "/zarco/odom" in line)
    assert odom.split()[1:4] == ["nav_msgs/msg/Odometry", "4956", "50.00"]
    assert "missing_topic /zarco/imu/data" in out


def test_gap_is_found_on_an_unmapped_topic(tmp_path: Path) -> None:
    path = tmp_path / "gappy.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("Ping", "jsonschema", b"{}")
        cid = w.register_channel("/ping", "json", sid)
        stamps = [i * 100_000_000 for i in range(50)] + [i * 100_000_000 for i in range(80, 100)]
        for t in stamps:
            w.add_message(cid, t, b"{}", t)
        w.finish()
    doc = info_json(str(path))
    gaps = [i for i in doc["integrity"] if i["kind"] == "gap"]  # type: ignore[union-attr]
    assert len(gaps) == 1
    assert gaps[0]["start_t_s"] == 4.9  # type: ignore[index]
    assert gaps[0]["end_t_s"] == 8.0  # type: ignore[index]


def test_hostile_topic_name_is_escaped_for_the_terminal(tmp_path: Path) -> None:
    path = tmp_path / "hostile.mcap"
    hostile = "/x\x1b[2J\x07</script><img src=x onerror=alert(1)>"
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("Ping", "jsonschema", b"{}")
        cid = w.register_channel(hostile, "json", sid)
        for t in range(3):
            w.add_message(cid, t, b"{}", t)
        w.finish()
    proc = subprocess.run(
        [sys.executable, "-m", "safety_audit", "info", str(path)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "\x1b" not in proc.stdout
    assert "\x07" not in proc.stdout
    assert "\\x1b[2J\\x07" in proc.stdout
    doc = info_json(str(path))
    assert doc["topics"][0]["topic"] == hostile  # type: ignore[index]  # JSON keeps it verbatim


def test_unreadable_is_one_line_exit_3(tmp_path: Path) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("just text\n")
    proc = subprocess.run(
        [sys.executable, "-m", "safety_audit", "info", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == EXIT_UNASSESSABLE
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "notes.mcap" in proc.stderr
