"""The shipped sample recordings are what make_samples.py writes today, byte for byte."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from simkit import SHIPPED, Samples

from safety_audit.cli import main
from safety_audit.sim import truth_document

MIB = 1024 * 1024


def _files(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` but the script and the README, by relative path."""
    skip = {"make_samples.py", "README.md"}
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name not in skip and "__pycache__" not in p.parts
    }


def test_make_samples_regenerates_every_byte(samples: Samples) -> None:
    shipped, fresh = _files(SHIPPED), _files(samples.out)
    assert sorted(shipped) == sorted(fresh), "run: python sample_logs/make_samples.py"
    # With other numpy, zstandard, lz4 or sqlite builds the messages stay the same but the
    # compressed bytes may not: regenerate with the pinned environment and say so in a commit.
    changed = [name for name in shipped if shipped[name] != fresh[name]]
    assert not changed, f"differ from make_samples.py's output: {changed}"


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def test_samples_stay_small() -> None:
    recordings = [
        p
        for p in SHIPPED.iterdir()
        if p.suffix in (".mcap", ".bag") or (p / "metadata.yaml").is_file()
    ]
    assert len(recordings) >= 7
    for path in recordings:
        assert _size(path) < 2 * MIB, path.name
    assert sum(_size(p) for p in SHIPPED.iterdir()) < 10 * MIB


def test_readme_describes_every_sample() -> None:
    readme = (SHIPPED / "README.md").read_text(encoding="utf-8")
    for path in SHIPPED.iterdir():
        if path.name.endswith(".truth.json") or path.name in ("README.md", "make_samples.py"):
            continue
        assert f"`{path.name}`" in readme, path.name


@pytest.mark.parametrize(
    "recording",
    [
        "zarco_nominal.mcap",
        "zarco_thruster_fault.mcap",
        "zarco_bridge_inspection.mcap",
        "zarco_onboard_misconfigured.mcap",
        "zarco_gps_jumps.mcap",
        "zarco_gps_jumps_ros2",
        "zarco_gps_jumps_ros1.bag",
    ],
)
def test_truth_is_the_simulators(recording: str, samples: Samples) -> None:
    name = recording.removesuffix(".mcap").removesuffix(".bag")
    truth = json.loads((SHIPPED / f"{name}.truth.json").read_text(encoding="utf-8"))
    result = samples.results[recording]
    assert truth == json.loads(json.dumps(truth_document(result, recording)))
    assert truth["recording"] == recording
    assert truth["format"] == result.format


def test_existing_samples_keep_their_meaning(samples: Samples) -> None:
    nominal = samples.results["zarco_nominal.mcap"]
    assert [g.result for g in nominal.gotos] == ["success"]
    assert not nominal.faults
    assert not nominal.expected.replay.aborted
    thruster = samples.results["zarco_thruster_fault.mcap"]
    assert [g.result for g in thruster.gotos] == ["aborted"]
    assert [(f.fault.mode, f.fault.target) for f in thruster.faults] == [
        ("surge", "thruster.right"),
        ("cutout", "thruster.right"),
        ("surge", "thruster.right"),
        ("cutout", "thruster.right"),
        ("surge", "thruster.right"),
        ("cutout", "thruster.right"),
        ("surge", "thruster.right"),
    ]
    task = thruster.expected.replay.tasks[0]
    assert task.final_mode.value == "ABORT"
    assert task.abort_reason is not None
    assert task.abort_reason.startswith("ABORT_SINGLE")


def test_the_same_sample_from_the_command_line(tmp_path: Path) -> None:
    out = tmp_path / "zarco_gps_jumps_ros1.bag"
    args = ["simulate", "gps_jumps", "-o", str(out), "--seed", "0", "--format", "ros1"]
    assert main([*args, "--compress"]) == 0
    assert out.read_bytes() == (SHIPPED / out.name).read_bytes()
    written = json.loads((tmp_path / "zarco_gps_jumps_ros1.truth.json").read_text())
    shipped = json.loads((SHIPPED / "zarco_gps_jumps_ros1.truth.json").read_text())
    assert written == shipped
