"""The command line, end to end on the shipped samples and on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.writer import Writer as McapWriter

from safety_audit.cli import EXIT_FINDING, EXIT_OK, EXIT_UNASSESSABLE, EXIT_USAGE, main
from safety_audit.profile import default_profile_path

ROOT = Path(__file__).resolve().parent.parent
NOMINAL = ROOT / "sample_logs" / "zarco_nominal.mcap"
THRUSTER = ROOT / "sample_logs" / "zarco_thruster_fault.mcap"
NO_IMU = ROOT / "sample_logs" / "zarco_nominal_no_imu.mcap"
TRUNCATED = ROOT / "sample_logs" / "zarco_thruster_fault_truncated.mcap"


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "safety_audit", *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )


@pytest.fixture(scope="module")
def thruster_result(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    out = tmp_path_factory.mktemp("thruster")
    code = main(["audit", str(THRUSTER), "-o", str(out / "r.html"), "--json", str(out / "r.json")])
    assert code == EXIT_OK
    assert (out / "r.html").stat().st_size > 0
    result: dict[str, object] = json.loads((out / "r.json").read_text())
    return result


def test_thruster_fault_aborts_after_timeout(thruster_result: dict[str, object]) -> None:
    verdict = thruster_result["verdict"]
    assert isinstance(verdict, dict)
    assert verdict["aborted"] is True
    assert verdict["final_mode"] == "ABORT"
    assert "ABORT_SINGLE" in verdict["abort_reason"]
    # The GoTo starts at its skill_start event; the abort comes after its /timeout.
    runs = thruster_result["runs"]
    assert isinstance(runs, list)
    start_s = runs[0]["start_t_s"]
    timeout_s = runs[0]["params"]["timeout_s"]
    assert verdict["abort_t_s"] >= start_s + timeout_s


def test_thruster_fault_transition_story(thruster_result: dict[str, object]) -> None:
    transitions = thruster_result["transitions"]
    assert isinstance(transitions, list)
    pairs = [(t["from"], t["to"]) for t in transitions]
    first_fault = pairs.index(("NORMAL", "FAULT"))
    first_reconfig = pairs.index(("ASSESSMENT", "RECONFIGURING"))
    assert first_fault < first_reconfig
    assert pairs[-1][1] == "ABORT"
    assert transitions[-1]["guard"] == "ABORT_SINGLE"
    assert transitions[-1]["max_R"] >= 61


def test_thruster_fault_faults_are_hardware_on_all_primitives(
    thruster_result: dict[str, object],
) -> None:
    faults = thruster_result["faults"]
    assert isinstance(faults, list)
    intermittent = {f["primitive"] for f in faults if f["persistence"] == "INTERMITTENT"}
    assert intermittent == {"line", "rotation", "acceleration_control"}
    assert {f["source"] for f in faults if f["persistence"] == "INTERMITTENT"} == {"hardware"}
    permanent = {f["primitive"] for f in faults if f["persistence"] == "PERMANENT"}
    assert permanent == {"line", "rotation", "acceleration_control"}


def test_fail_on_abort_exits_1() -> None:
    assert main(["audit", str(THRUSTER), "--fail-on", "abort"]) == EXIT_FINDING


def test_nominal_audits_clean(tmp_path: Path) -> None:
    out = tmp_path / "n.json"
    assert main(["audit", str(NOMINAL), "--json", str(out), "--fail-on", "abort"]) == EXIT_OK
    verdict = json.loads(out.read_text())["verdict"]
    assert verdict["aborted"] is False
    assert verdict["worst_level"] in {"HIGH", "MEDIUM"}
    assert verdict["assessable"] is True
    assert main(["audit", str(NOMINAL), "--fail-on", "weak"]) == EXIT_OK


@pytest.mark.parametrize("kind", ["missing", "empty", "text"])
def test_unreadable_input_is_one_line_and_exit_3(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "mission.mcap"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "text":
        path.write_text("this is not a recording\n" * 20)
    proc = run_cli("audit", str(path))
    assert proc.returncode == EXIT_UNASSESSABLE, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "mission.mcap" in lines[0]
    assert "Traceback" not in proc.stderr


def test_bad_option_is_usage_error() -> None:
    proc = run_cli("audit", str(NOMINAL), "--fail-on", "purple")
    assert proc.returncode == EXIT_USAGE
    assert "Traceback" not in proc.stderr


def test_bad_profile_is_usage_error_naming_the_key(tmp_path: Path) -> None:

    text = default_profile_path().read_text().replace("severity: 2", "severity: 3", 1)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    proc = run_cli("audit", str(NOMINAL), "--profile", str(bad))
    assert proc.returncode == EXIT_USAGE
    assert "skills.goto.primitives.rotation.severity must be one of 0, 2, 6, got 3" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_simulate_writes_a_recording_that_audits(tmp_path: Path) -> None:
    out = tmp_path / "sim.mcap"
    assert main(["simulate", "nominal", "-o", str(out), "--seed", "3"]) == EXIT_OK
    assert main(["audit", str(out), "--fail-on", "abort"]) == EXIT_OK


def test_simulate_unknown_scenario_is_usage_error(tmp_path: Path) -> None:
    assert main(["simulate", "kraken", "-o", str(tmp_path / "x.mcap")]) == EXIT_USAGE


def audit_json(path: Path, tmp_path: Path, *extra: str) -> tuple[int, dict[str, object]]:
    out = tmp_path / "result.json"
    code = main(["audit", str(path), "--json", str(out), *extra])
    result: dict[str, object] = json.loads(out.read_text())
    return code, result


def test_missing_imu_is_unknown_not_high(tmp_path: Path) -> None:
    code, result = audit_json(NO_IMU, tmp_path)
    assert code == EXIT_OK
    verdict = result["verdict"]
    assert isinstance(verdict, dict)
    assert verdict["worst_level"] == "UNKNOWN"
    assert verdict["assessable"] is False
    assert "missing_topic /zarco/imu/data" in verdict["not_assessed"][0]
    unknown = result["unknown"]
    assert isinstance(unknown, list)
    assert [u["primitive"] for u in unknown] == ["acceleration_control"]
    assert main(["audit", str(NO_IMU), "--fail-on", "medium"]) == EXIT_FINDING


def test_truncated_recording_keeps_what_was_read(tmp_path: Path) -> None:
    code, result = audit_json(TRUNCATED, tmp_path)
    assert code == EXIT_OK
    verdict = result["verdict"]
    assert isinstance(verdict, dict)
    assert verdict["assessable"] is False
    assert verdict["not_assessed"][0].startswith("truncated")
    integrity = result["integrity"]
    assert isinstance(integrity, list)
    assert "truncated" in {i["kind"] for i in integrity}
    faults = result["faults"]
    assert isinstance(faults, list)
    assert len(faults) >= 3  # the faults before the cut are still found


def test_ros2_bag_audits_like_the_mcap(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    assert main(["simulate", "thruster_intermittent", "-o", str(bag), "--format", "ros2"]) == 0
    mcap = tmp_path / "run.mcap"
    assert main(["simulate", "thruster_intermittent", "-o", str(mcap)]) == 0
    _, from_bag = audit_json(bag, tmp_path)
    _, from_mcap = audit_json(mcap, tmp_path)
    assert from_bag["recording"]["format"] == "ros2"  # type: ignore[index]
    for key in ("verdict", "faults", "transitions", "skills"):
        assert from_bag[key] == from_mcap[key], key


def test_quiet_audit_prints_no_progress(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["audit", "-q", str(NOMINAL)]) == EXIT_OK
    captured = capsys.readouterr()
    assert "reading" not in captured.err
    assert "no abort" in captured.out


def test_a_recording_with_nothing_to_assess_says_so_not_normal(tmp_path: Path) -> None:
    """A recording without the profile's topics: the summary and the report never read safe."""
    recording = tmp_path / "other.mcap"
    with recording.open("wb") as f:
        writer = McapWriter(f)
        writer.start()
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = writer.register_channel("/chatter", "cdr", schema)
        for i in range(3):
            writer.add_message(
                channel, i * 10**8, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00", i * 10**8
            )
        writer.finish()
    html = tmp_path / "r.html"
    proc = run_cli("audit", str(recording), "-o", str(html))
    assert proc.returncode == EXIT_UNASSESSABLE, proc.stderr
    assert "nothing could be assessed (final mode NORMAL, on no data)" in proc.stdout
    assert "no abort" not in proc.stdout
    assert "NORMAL, on no data" in html.read_text()
    assert 'class="chip mode-NORMAL"' not in html.read_text()
