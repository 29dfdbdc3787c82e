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


# --- --set and --overrides (the tuning loop closes on the command line) --------------------------

RAISED = ["--set", "supervisor.zcrit=100", "--set", "supervisor.zzcrit=100"]


def test_set_raises_the_thresholds_and_the_audit_does_not_abort(tmp_path: Path) -> None:
    html = tmp_path / "r.html"
    code, result = audit_json(
        THRUSTER, tmp_path, "-q", *RAISED, "-o", str(html), "--fail-on", "abort"
    )
    assert code == EXIT_OK
    assert result["verdict"]["aborted"] is False  # type: ignore[index]
    profile = result["profile"]
    assert isinstance(profile, dict)
    assert profile["supervisor"]["zcrit"] == 100
    assert profile["supervisor"]["zzcrit"] == 100
    # Provenance: what was overridden is in the result and in the report.
    assert "supervisor.zcrit=100, supervisor.zzcrit=100" in profile["source"]
    assert "supervisor.zcrit=100, supervisor.zzcrit=100" in html.read_text()
    _, plain = audit_json(THRUSTER, tmp_path, "-q")
    assert plain["profile"]["sha256"] != profile["sha256"]  # type: ignore[index]


def test_overrides_file_as_tune_writes_it(tmp_path: Path) -> None:
    overlay = tmp_path / "recommended.yaml"
    overlay.write_text(
        "# safety-audit tuning overlay: profile values by key path. Load it as overrides:\n"
        "# base profile: zarco\nsupervisor.zcrit: 100\nsupervisor.zzcrit: 100\n"
    )
    code, result = audit_json(THRUSTER, tmp_path, "-q", "--overrides", str(overlay))
    assert code == EXIT_OK
    assert result["verdict"]["aborted"] is False  # type: ignore[index]
    # --set wins over the file.
    code, result = audit_json(
        THRUSTER, tmp_path, "-q", "--overrides", str(overlay), "--set", "supervisor.zzcrit=60"
    )
    assert result["profile"]["supervisor"]["zzcrit"] == 60  # type: ignore[index]
    assert result["profile"]["supervisor"]["zcrit"] == 100  # type: ignore[index]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "supervisor.nope=3"], "supervisor.nope"),
        (["--set", "supervisor.zcrit"], "expected PATH=VALUE"),
        (["--set", "supervisor.zcrit=banana"], "supervisor.zcrit"),
        (["--overrides", "OVERLAY:- a list\n"], "must be a YAML mapping"),
        (["--overrides", "OVERLAY:supervisor.zcrit: [unclosed\n"], "not valid YAML"),
        (["--overrides", "OVERLAY:supervisor.nope: 1\n"], "supervisor.nope"),
        (["--overrides", "MISSING"], "cannot read"),
    ],
)
def test_bad_overrides_exit_2_with_one_line(tmp_path: Path, args: list[str], needle: str) -> None:
    resolved = []
    for given_arg in args:
        if given_arg.startswith("OVERLAY:"):
            overlay = tmp_path / "o.yaml"
            overlay.write_text(given_arg.removeprefix("OVERLAY:"))
            resolved.append(str(overlay))
        elif given_arg == "MISSING":
            resolved.append(str(tmp_path / "missing.yaml"))
        else:
            resolved.append(given_arg)
    for command in (["audit"], ["replay"], ["batch", "-o", str(tmp_path / "out")]):
        proc = run_cli(*command, str(NOMINAL), "-q", *resolved)
        assert proc.returncode == EXIT_USAGE, (command, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1, proc.stderr
        assert needle in lines[0]
        assert "Traceback" not in proc.stderr


def test_batch_takes_set(tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = main(["batch", str(THRUSTER), "-o", str(out), "-j", "1", "-q", *RAISED])
    assert code == EXIT_OK
    result = json.loads((out / "zarco_thruster_fault.json").read_text())
    assert result["verdict"]["aborted"] is False
    assert "supervisor.zcrit=100" in result["profile"]["source"]
    assert (
        main(["batch", str(THRUSTER), "-o", str(out), "-j", "1", "-q", "--fail-on", "abort"]) == 1
    )


def test_replay_takes_an_overrides_file(tmp_path: Path) -> None:
    overlay = tmp_path / "recommended.yaml"
    overlay.write_text("supervisor.zcrit: 100\nsupervisor.zzcrit: 100\n")
    proc = run_cli(
        "replay", str(THRUSTER), "-q", "--no-cache", "--overrides", str(overlay), "--json", "-"
    )
    assert proc.returncode == EXIT_OK, proc.stderr
    doc = json.loads(proc.stdout)
    assert "supervisor.zcrit" in json.dumps(doc)
    assert proc.stderr.strip()  # the summary moved to stderr


# --- --json - -------------------------------------------------------------------------------------


def test_json_dash_prints_json_on_stdout_and_the_summary_on_stderr(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "safety_audit", "audit", str(THRUSTER), "-q", "--json", "-"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == EXIT_OK, proc.stderr
    result = json.loads(proc.stdout)
    assert result["schema"] == "safety-audit/result"
    assert result["verdict"]["aborted"] is True
    assert "ABORT at" in proc.stderr
    assert not (tmp_path / "-").exists()


# --- outputs never overwrite an input ------------------------------------------------------------


def _copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes())
    return dst


@pytest.mark.parametrize("option", ["--json", "-o", "--pdf", "--mcap-out"])
def test_an_output_over_the_recording_is_refused(tmp_path: Path, option: str) -> None:
    recording = _copy(NOMINAL, tmp_path / "mission.mcap")
    before = recording.read_bytes()
    for target in (str(recording), str(tmp_path / "." / "mission.mcap")):
        proc = run_cli("audit", str(recording), "-q", option, target)
        assert proc.returncode == EXIT_USAGE, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1
        assert "would overwrite the input" in lines[0]
        assert recording.read_bytes() == before


def test_outputs_over_the_profile_or_into_a_bag_are_refused(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    assert main(["simulate", "nominal", "-o", str(bag), "--format", "ros2", "--no-truth"]) == 0
    profile = _copy(default_profile_path(), tmp_path / "p.yaml")
    overlay = tmp_path / "o.yaml"
    overlay.write_text("{}\n")
    cases = [
        ["audit", str(bag), "--export", str(bag)],
        ["audit", str(bag), "--json", str(bag / "metadata.yaml")],
        ["audit", str(NOMINAL), "--profile", str(profile), "--json", str(profile)],
        ["audit", str(NOMINAL), "--overrides", str(overlay), "-o", str(overlay)],
        ["replay", str(NOMINAL), "--set", "supervisor.xcrit=30", "--json", str(NOMINAL)],
        ["batch", str(bag), "-o", str(bag)],
        ["tune", str(bag), "--truth", str(overlay), "-o", str(tmp_path / "t" / ".." / "bag")],
        ["simulate", str(overlay), "-o", str(overlay)],
    ]
    for args in cases:
        proc = run_cli(*args)
        assert proc.returncode == EXIT_USAGE, (args, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert "would overwrite the input" in proc.stderr, proc.stderr


# --- a write that fails: exit 4, nothing truncated, no temp file left ----------------------------


@pytest.mark.parametrize("where", ["fsync", "replace"])
@pytest.mark.parametrize("option", ["--json", "-o", "--pdf", "--mcap-out", "--export"])
def test_a_full_disk_leaves_no_truncated_output_and_exits_4(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    option: str,
    where: str,
) -> None:
    import errno  # noqa: PLC0415
    import os  # noqa: PLC0415

    out_dir = tmp_path / "out"
    out_dir.mkdir()
    target = out_dir / ("tables" if option == "--export" else "result.out")
    if option != "--export":
        target.write_bytes(b"the previous output")

    def full(*_args: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, where, full)
    code = main(["audit", str(NOMINAL), "-q", option, str(target)])
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert code == 4, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "No space left on device" in lines[0]
    assert str(target) in lines[0] or str(target.name) in lines[0]
    assert "errors-output" in lines[0]
    left = sorted(p.name for p in out_dir.rglob("*"))
    if option == "--export":
        assert left in ([], ["tables"])  # the folder, perhaps, but no table
    else:
        assert left == ["result.out"]
        assert target.read_bytes() == b"the previous output"
    assert not [p for p in out_dir.rglob("*") if p.name.endswith(".tmp")]


def test_a_failed_simulator_write_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import errno  # noqa: PLC0415
    import os  # noqa: PLC0415

    def full(*_args: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    for fmt in ("mcap", "ros2", "ros1"):
        out = tmp_path / fmt
        out.mkdir()
        monkeypatch.setattr(os, "fsync", full)
        code = main(["simulate", "nominal", "-o", str(out / "rec"), "--format", fmt])
        monkeypatch.undo()
        err = capsys.readouterr().err
        assert code == 4, err
        assert len(err.strip().splitlines()) == 1
        assert list(out.iterdir()) == []


def test_a_missing_folder_is_a_write_error_not_the_recordings(tmp_path: Path) -> None:
    folder = tmp_path / "here"
    folder.mkdir()
    proc = run_cli("audit", str(NOMINAL), "-q", "--json", str(folder / "no" / "r.json"))
    assert proc.returncode == 4, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "r.json" in proc.stderr


def test_two_outputs_on_one_file_are_refused(tmp_path: Path) -> None:
    same = tmp_path / "r.out"
    proc = run_cli("audit", str(NOMINAL), "-q", "--json", str(same), "-o", str(same))
    assert proc.returncode == EXIT_USAGE, proc.stderr
    assert "name the same file" in proc.stderr
    assert not same.exists()


def test_tune_may_write_inside_a_corpus_folder(tmp_path: Path) -> None:
    """A searched folder is no input: only the files (and bags) in it are."""
    from safety_audit.cli._common import check_outputs  # noqa: PLC0415

    corpus = tmp_path / "corpus"
    corpus.mkdir()
    check_outputs([("-o", corpus / "tuning")], [])
    proc = run_cli("tune", str(corpus), "--truth", str(corpus), "-o", str(corpus / "tuning"))
    assert "would overwrite" not in proc.stderr


def test_a_failed_replay_write_exits_4_and_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import errno  # noqa: PLC0415
    import os  # noqa: PLC0415

    def full(*_args: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    for option, file in (("--json", "r.json"), ("-o", "r.html")):
        monkeypatch.setattr(os, "replace", full)
        args = ["replay", str(NOMINAL), "-q", "--no-cache", "--set", "supervisor.xcrit=30"]
        code = main([*args, option, str(tmp_path / file)])
        monkeypatch.undo()
        err = capsys.readouterr().err
        assert code == 4, err
        assert file in err
        assert list(tmp_path.iterdir()) == []
