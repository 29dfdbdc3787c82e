"""Tuning on real recordings labelled with a CSV: robot_localization's Husky bags.

The bags are read in place from ``../shared/realdata`` (skipped when absent). Labelled fault-free,
every fault the Husky profile's detectors raise on them is a false alarm: the tuning must count
exactly those the ordinary audit reports.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from safety_audit.pipeline import audit
from safety_audit.profile import load_profile
from safety_audit.tuning import tune
from safety_audit.tuning.sweep import default_parameters

REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"
BAGS = REALDATA / "ros1" / "robot_localization"
NAMES = ("test1.bag", "test2.bag")


@pytest.fixture(scope="module")
def bags() -> Path:
    if not (BAGS / NAMES[0]).is_file():
        pytest.skip(f"real recordings not available at {REALDATA}")
    return BAGS


def test_labelled_fault_free_every_detection_is_a_false_alarm(bags: Path, tmp_path: Path) -> None:
    labels = tmp_path / "labels.csv"
    labels.write_text(
        "recording,target,start_s,end_s\n" + "".join(f"{n},none,,\n" for n in NAMES),
        encoding="utf-8",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = tune(
            [bags / n for n in NAMES], [labels], "husky", sweeps=["supervisor.xcrit=20,30"]
        )
        audits = [audit(bags / n, load_profile("husky"), progress=False) for n in NAMES]
    expected = sum(1 for a in audits for f in a.detection.faults if f.rule != "timeout")
    assert expected > 0  # the GNSS altitude jumps of test1.bag
    metrics = result.baseline.metrics
    assert metrics is not None
    assert metrics.labels == 0
    assert metrics.false_alarms == expected
    hours = sum((a.recording.end_ns - a.recording.start_ns) / 3.6e12 for a in audits)
    assert metrics.false_alarms_per_h == pytest.approx(expected / hours)
    assert [m.aborted for m in metrics.per_mission] == [a.verdict.aborted for a in audits]
    assert metrics.wrong_aborts == sum(a.verdict.aborted for a in audits)


def test_default_grid_leaves_out_what_the_profile_lacks() -> None:
    profile = load_profile("husky")
    params, notes = default_parameters(profile, "husky", {})
    assert [p.key for p in params] == [
        "supervisor.xcrit",
        "supervisor.ycrit",
        "supervisor.zmin",
        "supervisor.w",
    ]
    assert any(n.startswith("goto.p1_s is not swept") for n in notes)
    assert all(p.stage == "replay" for p in params)
