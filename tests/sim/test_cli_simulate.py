"""``safety-audit simulate``: the scenario list, names or files, three formats, the ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from safety_audit.cli import EXIT_OK, EXIT_USAGE, main
from safety_audit.sim import list_scenarios

TINY = """\
name: tiny
description: One short GoTo with a stalled Line.
mission:
  start: {x_m: 0, y_m: 0, yaw_deg: 0}
  waypoints:
    - {x_m: 6, y_m: 0, theta_deg: 0}
faults:
  - {target: software.line, mode: stall, start_s: 1, duration_s: 2, expect: {affects: [line]}}
"""


def test_list_shows_every_scenario_with_its_description(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["simulate", "--list"]) == EXIT_OK
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(list_scenarios())
    for line, (name, description) in zip(lines, list_scenarios(), strict=True):
        assert line.split(maxsplit=1) == [name, description]


@pytest.mark.parametrize(
    ("fmt", "out"), [("ros1", "run.bag"), ("ros2", "run_bag"), ("mcap", "r.mcap")]
)
def test_a_scenario_file_in_each_format(
    fmt: str, out: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(TINY, encoding="utf-8")
    path = tmp_path / out
    args = ["simulate", str(scenario), "-o", str(path), "--format", fmt, "--seed", "4"]
    assert main(args) == EXIT_OK
    assert "tiny, seed 4" in capsys.readouterr().out
    assert path.exists()
    truth = json.loads((tmp_path / f"{Path(out).stem}.truth.json").read_text())
    assert truth["scenario"] == "tiny"
    assert truth["format"] == fmt
    assert truth["seed"] == 4
    assert [f["affects"] for f in truth["injected_faults"]] == [["line"]]
    assert main(["audit", str(path)]) == EXIT_OK


def test_no_truth_and_compressed(tmp_path: Path) -> None:
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(TINY, encoding="utf-8")
    plain, packed = tmp_path / "plain.bag", tmp_path / "packed.bag"
    assert main(["simulate", str(scenario), "-o", str(plain), "--format", "ros1"]) == EXIT_OK
    args = ["simulate", str(scenario), "-o", str(packed), "--format", "ros1", "--compress"]
    assert main([*args, "--no-truth"]) == EXIT_OK
    assert not (tmp_path / "packed.truth.json").exists()
    assert packed.stat().st_size < plain.stat().st_size / 2


@pytest.mark.parametrize(
    "args",
    [
        ["simulate"],
        ["simulate", "nominal"],
        ["simulate", "kraken", "-o", "x.mcap"],
        ["simulate", "nominal", "-o", "x.mcap", "--format", "bag"],
        ["simulate", "nominal", "-o", "x.mcap", "--seed", "-2"],
    ],
)
def test_usage_errors(args: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(args) == EXIT_USAGE
    assert not (tmp_path / "x.mcap").exists()


def test_an_invalid_scenario_file_names_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tmp_path / "bad.yaml"
    scenario.write_text(TINY.replace("stall", "explode"), encoding="utf-8")
    assert main(["simulate", str(scenario), "-o", str(tmp_path / "x.mcap")]) == EXIT_USAGE
    assert "faults[0].mode must be one of stall, veer" in capsys.readouterr().err


def test_a_bag_directory_is_never_overwritten(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    args = ["simulate", "nominal", "-o", str(tmp_path / "bag"), "--format", "ros2"]
    assert main(args) == EXIT_USAGE
