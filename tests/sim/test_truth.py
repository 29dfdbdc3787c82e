"""Ground truth: honest about the physics, and matched against what the detectors find.

Three things are checked for every shipped scenario:

* the declared effect of each fault is what happened: an actuator, battery, link or software
  fault impairs exactly the primitives whose paper rule holds on the *true* motion; a sensor
  fault shows where its scenario says (a wrong final pose, a wrong measurement);
* what ``safety_audit.detectors.detect`` finds in the recording, fault by fault, against the
  ground truth, with the gaps of today's detectors listed in ``KNOWN_GAPS`` (a test fails when a
  gap closes, so the list stays true: update it then);
* where the detectors cover the truth, the audit's verdict is the perfect auditor's.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import pytest
from simkit import Full

from safety_audit.sim import SimResult, scenario_names, truth_document
from safety_audit.sim.compare import (
    RULE_SLACK_NS,
    compare_outcome,
    coverage,
    false_alarms,
    match_faults,
    missed_unknown,
    true_rule_fires_ns,
)

NAMES = scenario_names()

KNOWN_GAPS: dict[str, dict[str, str]] = {
    # The compass bias turns every final heading 20 deg off, but the odometry (fused with the
    # biased compass) says it is aligned: no rule compares the compass with the IMU's own yaw.
    "compass_bias": {"MAG:rotation": "missed"},
    # The rules see the stall on the odometry, but the thrusters obey: the source rule (thruster
    # feedback against command) cannot see a sensor fault and says software.
    "compass_stuck": {"FROZEN:rotation": "wrong_source:software"},
    "gps_jumps": {
        "MULTIPATH.1:line": "wrong_source:software",
        "MULTIPATH.2:line": "wrong_source:software",
    },
    "imu_bias": {"DRIFT:acceleration_control": "wrong_source:software"},
    "imu_spikes": {"RATTLE:acceleration_control": "wrong_source:software"},
    # Dead reckoning under the deck ends the GoTo 2.4 m from its station; the odometry says
    # 1 m. No rule checks the GNSS fixes after the outage against where the GoTo ended.
    "gps_no_fix_under_deck": {"DECK:line": "missed"},
}
"""Per scenario, ``fault:primitive`` -> what the detectors do instead of finding it."""

KNOWN_LATE: dict[str, set[str]] = {
    # The frozen compass holds the fused yaw still, but the fusion leans on the gyro between
    # compass updates, so the heading error creeps down and P1 waits for the compass to thaw.
    "compass_stuck": {"FROZEN:rotation"},
}
"""Per scenario, truth faults found later than the rule's own window plus 1 s."""

OUTCOME_DIFFERS = {"compass_bias", "gps_no_fix_under_deck", "imu_bias", "imu_spikes"}
"""Scenarios whose gaps change the verdict (a missed fault, or chi from the wrong source)."""

MOTION_TARGETS = ("thruster.", "software.", "link", "battery")
"""Faults whose effect is on the motion itself: the paper's rules hold on the true state."""


def true_symptoms(result: SimResult, lo_ns: int, hi_ns: int) -> set[str]:
    """Primitives whose rule holds on the true motion in a window ending in [lo, hi + P]."""
    return {
        primitive
        for goto in result.gotos
        for primitive in ("line", "rotation", "acceleration_control")
        if true_rule_fires_ns(result, goto, primitive, lo_ns, hi_ns) is not None
    }


@pytest.mark.parametrize("name", NAMES)
def test_declared_effects_are_what_happened(name: str, full_run: Callable[[str], Full]) -> None:
    full = full_run(name)
    result = full.result
    if not result.faults:
        assert true_symptoms(result, result.start_ns, result.end_ns) == set()
    for fault in result.faults:
        target = fault.fault.target
        end_ns = fault.end_ns if fault.end_ns is not None else result.end_ns
        if target.startswith(MOTION_TARGETS):
            assert true_symptoms(result, fault.start_ns, end_ns) == set(fault.affects), fault.id
        elif target == "compass" and fault.fault.mode == "bias":
            for goto in result.gotos:
                tolerance = goto.params["tolerance_deg"]
                assert abs(goto.heading_error_deg) > tolerance + 10.0, goto.waypoint
        elif target == "gps" and fault.fault.mode == "no_fix":
            (goto,) = [g for g in result.gotos if g.index == fault.goto]
            assert goto.arrival_error_m is not None
            assert goto.arrival_error_m > 2.0 * goto.params["tolerance_m"]
        elif target == "imu" and fault.affects:
            imu = full.audit.signals.frames["imu"]
            t = imu.t_ns
            a_h = np.hypot(imu["ax_mps2"], imu["ay_mps2"])
            inside = (t >= fault.start_ns) & (t < end_ns)
            assert np.mean(np.convolve(a_h, np.ones(20) / 20, "same")[inside] > 0.5) > 0.8


@pytest.mark.parametrize("name", NAMES)
def test_detectors_against_the_ground_truth(name: str, full_run: Callable[[str], Full]) -> None:
    full = full_run(name)
    detection = full.audit.detection
    found = coverage(full.result, detection.faults)
    gaps = KNOWN_GAPS.get(name, {})
    expected = {key: gaps.get(key, "found") for key in found}
    assert found == expected, "a gap closed or opened: update KNOWN_GAPS and the notes"
    matches = match_faults(full.result, detection.faults)
    late = {m.key for m in matches if m.delay_ns is not None and m.delay_ns > RULE_SLACK_NS}
    assert late == KNOWN_LATE.get(name, set()), "update KNOWN_LATE and the notes"
    for m in matches:
        assert m.reference_ns is not None
        assert m.reference_ns >= m.truth.raised_ns
    assert not false_alarms(full.result, detection.faults)
    assert not missed_unknown(full.result, detection.unknown)


@pytest.mark.parametrize("name", NAMES)
def test_audit_verdict_against_the_perfect_auditors(
    name: str, full_run: Callable[[str], Full]
) -> None:
    full = full_run(name)
    truth = truth_document(full.result)["expected"]
    assert isinstance(truth, dict)
    verdict = full.audit.verdict
    worst = verdict.worst_level.name if verdict.worst_level is not None else "UNKNOWN"
    got = (verdict.aborted, verdict.final_mode.value, worst)
    want = (truth["aborted"], truth["final_mode"], truth["worst_level"])
    # The detection report (benchmarks/detection.py) judges the outcome through compare_outcome.
    assert compare_outcome(full.result, full.audit).agrees is (name not in OUTCOME_DIFFERS)
    if name in OUTCOME_DIFFERS:
        assert got != want
        return
    assert got == want
    if verdict.aborted:
        assert verdict.abort_t_ns is not None
        assert round((verdict.abort_t_ns - full.result.start_ns) / 1e9, 3) == truth["abort_at_s"]
        assert verdict.abort_reason is not None
        assert verdict.abort_reason.startswith(str(truth["abort_guard"]))


@pytest.mark.parametrize("name", NAMES)
def test_truth_document_says_everything(name: str, full_run: Callable[[str], Full]) -> None:
    result = full_run(name).result
    doc = truth_document(result)
    json.dumps(doc, allow_nan=False)
    assert doc["schema"] == "safety-audit/sim-truth"
    assert doc["scenario"] == name
    faults = doc["injected_faults"]
    assert isinstance(faults, list)
    assert len(faults) == len(result.faults)
    for entry in faults:
        assert set(entry) >= {"id", "target", "mode", "start_s", "end_s", "affects"}
        assert entry["persistence"] in ("intermittent", "permanent")
        assert entry["source"] in ("hardware", "software")
        assert entry["observable"]
        assert entry["end_s"] is None or entry["end_s"] > entry["start_s"]
    expected = doc["expected"]
    assert isinstance(expected, dict)
    assert expected["summary"], "every shipped scenario says what a perfect auditor concludes"
    assert expected["worst_level"] in ("HIGH", "MEDIUM", "WEAK", "SERIOUS", "FATAL", "UNKNOWN")


def test_fault_free_mission_is_normal_throughout(full_run: Callable[[str], Full]) -> None:
    full = full_run("bridge_inspection")
    result = full.result
    assert result.scenario.onboard.publish_mode
    assert not result.onboard_differs
    recorded = [(m.t_ns, m.mode) for m in full.audit.detection.recorded_modes]
    assert recorded == list(result.onboard_modes)
    assert {mode for _, mode in recorded} == {"NORMAL"}


def test_the_onboard_supervisor_decides_otherwise(full_run: Callable[[str], Full]) -> None:
    full = full_run("onboard_misconfigured")
    result = full.result
    assert result.onboard_differs
    recorded = [(m.t_ns, m.mode) for m in full.audit.detection.recorded_modes]
    assert recorded == list(result.onboard_modes)
    assert {mode for _, mode in recorded} == {"NORMAL"}
    model = [mode.value for _, mode in result.expected.modes()]
    assert "FAULT" in model
    doc = truth_document(result)["onboard_supervisor"]
    assert isinstance(doc, dict)
    assert doc["thresholds"] == {"xcrit": 40.0}
    assert doc["differs_from_expected"] is True
