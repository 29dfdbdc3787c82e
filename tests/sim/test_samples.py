"""The shipped sample recordings are what make_samples.py writes today, with honest truth files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from zarco_checker import Run

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
FILES = {"nominal": "zarco_nominal", "thruster": "zarco_thruster_fault"}


def _raw(path: Path) -> list[tuple[str, int, bytes]]:
    with path.open("rb") as stream:
        return [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=False)
        ]


@pytest.mark.parametrize("which", ["nominal", "thruster"])
def test_sample_is_current(which: str, request: pytest.FixtureRequest) -> None:
    run: Run = request.getfixturevalue(which)
    sample = SAMPLES / f"{FILES[which]}.mcap"
    assert sample.stat().st_size < 2 * 1024 * 1024
    # Compare messages, not bytes: another zstd build may compress the same chunks differently.
    assert _raw(sample) == _raw(run.path), "run: python sample_logs/make_samples.py"


@pytest.mark.parametrize("which", ["nominal", "thruster"])
def test_truth_matches_the_simulation(which: str, request: pytest.FixtureRequest) -> None:
    run: Run = request.getfixturevalue(which)
    truth = json.loads((SAMPLES / f"{FILES[which]}.truth.json").read_text(encoding="utf-8"))
    assert truth["seed"] == run.result.seed == 0
    assert truth["scenario"] == run.result.scenario
    assert truth["skill"]["result"] == run.result.skill_result
    assert truth["skill"]["start_s"] == run.rec_s(run.result.skill_start_ns)
    assert truth["skill"]["end_s"] == run.rec_s(run.result.skill_end_ns)
    assert truth["message_counts"] == dict(run.result.message_counts)
    injected = [
        (f["kind"], f["start_s"], f["end_s"], f["affects"]) for f in truth["injected_faults"]
    ]
    assert injected == [
        (f.kind, run.rec_s(f.start_ns), run.rec_s(f.end_ns), list(f.affects))
        for f in run.result.faults
    ]
    assert truth["expected"]["aborted"] is (which == "thruster")
