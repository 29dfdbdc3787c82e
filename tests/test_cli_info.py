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


# --- index, rates, folders -------------------------------------------------------------------

SAMPLES = ROOT / "sample_logs"


def _mcap(path: Path, topics: dict[str, list[int]]) -> Path:
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("Ping", "jsonschema", b"{}")
        channels = {topic: w.register_channel(topic, "json", sid) for topic in topics}
        for t, topic in sorted((t, topic) for topic, ts in topics.items() for t in ts):
            w.add_message(channels[topic], t, b"{}", t)
        w.finish()
    return path


def test_json_says_where_the_times_came_from_and_gives_no_rate_without_a_span(
    tmp_path: Path,
) -> None:
    path = _mcap(
        tmp_path / "r.mcap", {"/once": [5], "/same": [7] * 30, "/ok": list(range(0, 10**9, 10**7))}
    )
    doc = info_json(str(path))
    assert doc["schema_version"] == 2
    assert doc["timing_source"] == "MCAP summary and message indexes"
    topics = {t["topic"]: t for t in doc["topics"]}  # type: ignore[union-attr,index]
    assert topics["/once"]["rate_hz"] is None
    assert topics["/same"]["rate_hz"] is None  # 30 messages in one instant
    assert topics["/ok"]["rate_hz"] == pytest.approx(100.0)
    assert doc["integrity_total"] == 0


def test_a_long_topic_name_is_cut_in_the_text_table(tmp_path: Path) -> None:
    long = "/" + "x" * 5000
    path = _mcap(tmp_path / "r.mcap", {long: list(range(0, 10**9, 10**8))})
    proc = subprocess.run(
        [sys.executable, "-m", "safety_audit", "info", str(path)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert max(len(line) for line in proc.stdout.splitlines()) < 400
    assert "xxx..." in proc.stdout


def test_the_samples_folder_is_listed_one_line_per_recording(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["info", str(SAMPLES)]) == EXIT_OK
    out = capsys.readouterr().out.splitlines()
    names = sorted(p.name for p in SAMPLES.iterdir() if p.suffix in (".mcap", ".bag"))
    names.append("zarco_gps_jumps_ros2")
    assert out[0].startswith(f"folder:    {SAMPLES} ({len(names)} recordings")
    rows = {line.split()[0]: line.split() for line in out[2:]}
    assert sorted(rows) == sorted(names)
    assert rows["zarco_gps_jumps_ros2"][1:3] == ["ros2", "73.860"]
    assert rows["zarco_nominal.mcap"][-1] == "0"
    assert rows["zarco_thruster_fault_truncated.mcap"][-3:] == ["1", "(truncated", "1)"]


def test_a_folder_lists_what_batch_finds_and_exits_3_for_an_unreadable_one(
    tmp_path: Path,
) -> None:
    folder = tmp_path / "missions"
    folder.mkdir()
    _mcap(folder / "a.mcap", {"/p": list(range(0, 10**9, 10**8))})
    (folder / "nested").mkdir()
    _mcap(folder / "nested" / "b.mcap", {"/p": [1, 2]})
    (folder / "broken.bag").write_bytes(b"#ROSBAG V2.0\n" + b"\0" * 20)
    (folder / "notes.txt").write_text("not a recording")
    proc = subprocess.run(
        [sys.executable, "-m", "safety_audit", "info", str(folder)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == EXIT_UNASSESSABLE
    lines = proc.stdout.splitlines()
    assert [line.split()[0] for line in lines[2:]] == ["a.mcap", "broken.bag", "nested/b.mcap"]
    assert "unreadable:" in lines[3]
    assert proc.stderr.strip() == f"safety-audit: {folder}: 1 of 3 recordings could not be read"
    doc = json.loads(
        subprocess.run(
            [sys.executable, "-m", "safety_audit", "info", "--format", "json", str(folder)],
            capture_output=True,
            text=True,
            check=False,
        ).stdout
    )
    assert doc["schema"] == "safety-audit/info-folder"
    by_name = {r["recording"]: r for r in doc["recordings"]}
    assert by_name["a.mcap"]["message_count"] == 10
    assert by_name["a.mcap"]["error"] is None
    assert by_name["broken.bag"]["error"]
