"""The two scenarios, read back with the oracle: what the audit's GoTo rules must find."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from zarco_checker import Run

from safety_audit.pipeline import audit
from safety_audit.sim import simulate

PARAMS = {
    "tolerance_m": 1.0,
    "tolerance_deg": 5.0,
    "vn_mps": 1.0,
    "timeout_s": 120.0,
    "p1_s": 5.0,
    "p2_s": 2.0,
    "a_max_mps2": 0.5,
}
RULES = {"line", "rotation", "acceleration_control"}


def test_nominal_trips_no_rule(nominal: Run) -> None:
    a = nominal.audit
    assert a.faults == []
    assert a.result == "success"
    assert [g.result for g in nominal.result.gotos] == ["success"]
    assert 70.0 <= a.skill_end_s - a.skill_start_s <= 100.0


def test_nominal_keeps_wide_margins(nominal: Run) -> None:
    a = nominal.audit
    # Line must fall by 0.05 m and rotations by 1 deg per P1; a_max is 0.5 m/s^2.
    assert a.line_min_progress_m > 1.0
    assert a.rotation_min_progress_deg > 10.0
    assert a.max_ah_mps2 < 0.3


def test_nominal_runs_all_three_phases_with_real_turns(nominal: Run) -> None:
    a = nominal.audit
    assert [p for p, _, _ in a.phases] == ["rot1", "line", "rot2"]
    rot1, line, rot2 = a.phases
    assert rot1[2] - rot1[1] > 3.0
    assert rot2[2] - rot2[1] > 3.0
    assert line[2] - line[1] > 60.0
    assert rot2[2] == a.skill_end_s


def test_oracle_rebuilds_the_controllers_phases(nominal: Run, thruster: Run) -> None:
    for run in (nominal, thruster):
        (goto,) = run.result.gotos
        sim = [(p.phase, run.rec_s(p.start_ns), run.rec_s(p.end_ns)) for p in goto.phases]
        assert [p for p, _, _ in sim] == [p for p, _, _ in run.audit.phases]
        sim_times = [t for _, s, e in sim for t in (s, e)]
        oracle_times = [t for _, s, e in run.audit.phases for t in (s, e)]
        assert sim_times == pytest.approx(oracle_times, abs=1e-6)


def test_mission_events_follow_the_convention(nominal: Run, thruster: Run) -> None:
    for run, result in ((nominal, "success"), (thruster, "aborted")):
        events = [e for _, e in run.audit.events]
        assert [e["event"] for e in events] == [
            "mission_start",
            "skill_start",
            "skill_end",
            "mission_end",
        ]
        assert events[0] == {"event": "mission_start", "task": "inspection"}
        assert events[1] == {
            "event": "skill_start",
            "task": "inspection",
            "skill": "goto",
            "params": PARAMS,
        }
        assert events[2] == {
            "event": "skill_end",
            "task": "inspection",
            "skill": "goto",
            "result": result,
        }
        assert events[3] == {"event": "mission_end", "task": "inspection"}
        times = [t for t, _ in run.audit.events]
        assert times[3] - times[2] == 1.0
        assert run.rec_s(run.result.end_ns) - times[3] == 2.0


def test_thruster_trips_every_rule_with_hardware_evidence(thruster: Run) -> None:
    faults = thruster.audit.faults
    assert {f.rule for f in faults} == RULES
    assert {f.source for f in faults} == {"hardware"}


def test_thruster_faults_are_intermittent(thruster: Run) -> None:
    a = thruster.audit
    for rule in RULES:
        cleared = [f for f in a.of(rule) if f.end_s is not None and f.end_s < a.skill_end_s]
        assert cleared, rule
    acc = a.of("acceleration_control")
    assert len(acc) >= 2
    gaps = [b.start_s - f.end_s for f, b in itertools.pairwise(acc) if f.end_s]
    assert max(gaps) > 10.0
    assert all(f.duration_s(a.skill_end_s) > 0.2 for f in acc)


def test_thruster_rotation_stalls_in_rot1_and_line_in_line(thruster: Run) -> None:
    a = thruster.audit
    phase = {name: (s, e) for name, s, e in a.phases}
    assert set(phase) == {"rot1", "line"}
    assert all(phase["rot1"][0] <= f.start_s < phase["rot1"][1] for f in a.of("rotation"))
    assert all(phase["line"][0] <= f.start_s < phase["line"][1] for f in a.of("line"))
    assert len(a.of("line")) >= 3


def test_thruster_times_out_then_aborts(thruster: Run) -> None:
    a = thruster.audit
    assert a.result == "aborted"
    assert 125.0 <= a.skill_end_s - a.skill_start_s <= 130.0
    assert a.final_distance_m > 10.0  # far from the goal: the timeout, not the goal, ends it
    msgs = thruster.messages
    t0 = a.t0_ns
    after = [m.data for t, m in msgs["/zarco/thrusters/cmd"] if (t - t0) / 1e9 >= a.skill_end_s]
    assert after
    assert np.all(np.asarray(after) == 0.0)


def test_each_injected_episode_trips_the_primitives_it_targets(thruster: Run) -> None:
    a = thruster.audit
    p1_s = PARAMS["p1_s"]
    assert len(thruster.result.faults) == 7
    for episode in thruster.result.faults:
        assert episode.end_ns is not None
        start_s, end_s = thruster.rec_s(episode.start_ns), thruster.rec_s(episode.end_ns)
        for primitive in episode.affects:
            hits = [
                f
                for f in a.of(primitive)
                if f.start_s <= end_s + p1_s and (f.end_s is None or f.end_s >= start_s)
            ]
            assert hits, (episode, primitive)


def test_feedback_departs_from_command_only_inside_injected_faults(
    nominal: Run, thruster: Run
) -> None:
    for run in (nominal, thruster):
        msgs = run.messages
        t_s = np.array([run.rec_s(t) for t, _ in msgs["/zarco/thrusters/cmd"]])
        cmd = np.array([m.data for _, m in msgs["/zarco/thrusters/cmd"]])
        fb = np.array([m.data for _, m in msgs["/zarco/thrusters/feedback"]])
        inside = np.zeros(len(t_s), dtype=bool)
        for episode in run.result.faults:
            assert episode.end_ns is not None
            a, b = run.rec_s(episode.start_ns), run.rec_s(episode.end_ns)
            inside |= (t_s >= a) & (t_s < b + 0.5)  # the lag settles within 0.5 s
            settled = (t_s >= a + 0.5) & (t_s < b)
            forced = 0.0 if episode.fault.mode == "cutout" else 1.0
            assert np.all(np.abs(fb[settled, 1] - forced) < 0.05), episode
            assert np.abs(fb[settled, 1] - cmd[settled, 1]).max() > 0.2, episode
        skill = (t_s >= run.audit.skill_start_s) & (t_s < run.audit.skill_end_s)
        assert np.abs(fb - cmd)[skill & ~inside].max() < 0.15


def test_another_seed_tells_the_same_story(thruster: Run, tmp_path: Path) -> None:
    # Other seeds of the nominal missions: bridge_windy (seed 11) and the CLI test (seed 3).
    # The audit, not the oracle, reads this one: the oracle has been checked on seed 0.
    other = simulate("thruster_intermittent", tmp_path / "t.mcap", seed=1)
    assert other.path.read_bytes() != thruster.path.read_bytes()
    found = [f for f in audit(other.path).detection.faults if f.rule != "timeout"]
    assert {f.primitive for f in found} == RULES
    assert {f.source.value for f in found} == {"hardware"}
    (goto,) = other.gotos
    assert goto.result == "aborted"
    assert goto.final_error_m > 10.0
