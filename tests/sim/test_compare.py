"""safety_audit.sim.compare on hand-made cases over one real, short, fault-free mission.

The ``nominal`` scenario (one GoTo of about 94 s) is simulated and audited once; each case then
replaces its truth faults and the detector's fault records with a few written here, relative to
the GoTo's start, so that every verdict of the comparison is checked on a case built for it.
"""

from __future__ import annotations

import dataclasses
import pickle
import warnings
from pathlib import Path

import pytest

from safety_audit.detectors import FaultRecord, Unknown
from safety_audit.domains import FaultSource, Persistence
from safety_audit.errors import SafetyAuditWarning
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import load_profile
from safety_audit.sim import SimResult, run_scenario, write_recording
from safety_audit.sim._truth import JUDGED_PRIMITIVES, SkillFault, TruthFault
from safety_audit.sim.compare import (
    compare,
    compare_outcome,
    coverage,
    false_alarms,
    match_faults,
    match_skill_faults,
    missed_skill_unknown,
    missed_unknown,
    monitor_lag_ns,
    on_true_motion,
    skill_coverage,
    skill_false_alarms,
    truth_for,
)
from safety_audit.supervisor.machine import Mode

S = 1_000_000_000
MISSION = load_profile("zarco_mission")


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> tuple[SimResult, AuditResult]:
    out: Path = tmp_path_factory.mktemp("compare") / "nominal.mcap"
    sim = write_recording(run_scenario("nominal"), out)
    assert len(sim.gotos) == 1
    assert sim.gotos[0].params["p1_s"] + sim.gotos[0].params["p2_s"] == 7.0
    return sim, audit(sim.path, progress=False)


@pytest.fixture
def sim(base: tuple[SimResult, AuditResult]) -> SimResult:
    return base[0]


def _t(sim: SimResult, s: float) -> int:
    """``s`` seconds after the GoTo's start."""
    return sim.gotos[0].start_ns + round(s * S)


def truth(
    sim: SimResult,
    lo_s: float,
    hi_s: float | None,
    primitive: str = "line",
    persistence: str = "intermittent",
    source: str = "hardware",
    cause: str = "CUT",
) -> TruthFault:
    hi = _t(sim, hi_s) if hi_s is not None else None
    return TruthFault(primitive, 0, _t(sim, lo_s), hi, persistence, source, cause)


def record(
    sim: SimResult,
    lo_s: float,
    hi_s: float | None,
    primitive: str = "line",
    source: FaultSource = FaultSource.HARDWARE,
    persistence: Persistence = Persistence.INTERMITTENT,
    rule: str = "p1_distance",
    skill: str = "goto",
    fid: str = "F001",
) -> FaultRecord:
    hi = _t(sim, hi_s) if hi_s is not None else None
    return FaultRecord(fid, skill, primitive, rule, persistence, source, _t(sim, lo_s), hi)


def skill_truth(
    sim: SimResult,
    lo_s: float,
    hi_s: float | None,
    primitive: str = "gnss",
    unit: str | None = "gnss.gps1",
    persistence: str = "intermittent",
    cause: str = "OUT",
) -> SkillFault:
    skill = next(sk for sk, p in JUDGED_PRIMITIVES if p == primitive)
    hi = _t(sim, hi_s) if hi_s is not None else None
    return SkillFault(skill, primitive, unit, _t(sim, lo_s), hi, persistence, "hardware", cause)


def monitor(
    sim: SimResult,
    lo_s: float,
    hi_s: float | None,
    primitive: str = "gnss",
    unit: str | None = "gnss.gps1",
    rule: str = "gps1_silent",
    persistence: Persistence = Persistence.INTERMITTENT,
    source: FaultSource = FaultSource.HARDWARE,
    fid: str = "F001",
) -> FaultRecord:
    skill = next(sk for sk, p in JUDGED_PRIMITIVES if p == primitive)
    hi = _t(sim, hi_s) if hi_s is not None else None
    return FaultRecord(
        fid, skill, primitive, rule, persistence, source, _t(sim, lo_s), hi, unit=unit
    )


def with_skill_truth(
    sim: SimResult, *faults: SkillFault, unknown: tuple[tuple[str, str, int, int], ...] = ()
) -> SimResult:
    expected = dataclasses.replace(
        sim.expected, skill_faults=faults, skill_unknown=unknown, judged=JUDGED_PRIMITIVES
    )
    return dataclasses.replace(sim, expected=expected)


def with_truth(sim: SimResult, *faults: TruthFault) -> SimResult:
    return dataclasses.replace(sim, expected=dataclasses.replace(sim.expected, faults=faults))


def test_a_fault_found(sim: SimResult) -> None:
    s = with_truth(sim, truth(sim, 10, 20))
    d = record(sim, 12.5, 18)
    (m,) = match_faults(s, [d])
    assert (m.status, m.coverage, m.key) == ("found", "found", "CUT:line")
    assert m.hits == (d,)
    assert m.latency_ns == 2_500_000_000
    assert m.persistence_ok
    assert m.source_ok
    assert coverage(s, [d]) == {"CUT:line": "found"}
    assert false_alarms(s, [d]) == ()


def test_found_late_within_the_lag_and_too_late(sim: SimResult) -> None:
    s = with_truth(sim, truth(sim, 10, 20))
    late = record(sim, 26.5, 30)  # 6.5 s after the truth cleared: within P1 + P2 = 7 s
    (m,) = match_faults(s, [late])
    assert m.status == "found"
    assert m.latency_ns == 16_500_000_000
    assert false_alarms(s, [late]) == ()
    too_late = record(sim, 27.5, 30)  # past the lag: it explains nothing
    (m,) = match_faults(s, [too_late])
    assert m.status == "missed"
    assert m.latency_ns is None
    assert false_alarms(s, [too_late]) == (too_late,)


def test_the_earliest_hit_gives_the_latency(sim: SimResult) -> None:
    s = with_truth(sim, truth(sim, 10, 20))
    early = record(sim, 8, 11)  # raised before the truth, still active when it began
    later = record(sim, 14, 16, fid="F002")
    (m,) = match_faults(s, [early, later])
    assert m.hits == (early, later)
    assert m.latency_ns == -2 * S
    # Raised before the truth: a match, but not explained as the truth's consequence.
    assert false_alarms(s, [early, later]) == (early,)
    cleared_before = record(sim, 5, 9.9)
    assert match_faults(s, [cleared_before])[0].status == "missed"


def test_found_with_the_wrong_source(sim: SimResult) -> None:
    s = with_truth(sim, truth(sim, 10, 20))
    software = record(sim, 12, 18, source=FaultSource.SOFTWARE)
    (m,) = match_faults(s, [software])
    assert (m.status, m.coverage) == ("wrong_source", "wrong_source:software")
    assert m.latency_ns == 2 * S
    assert not m.source_ok
    unknown = record(sim, 19, 21, source=FaultSource.UNKNOWN, fid="F002")
    assert coverage(s, [software, unknown]) == {"CUT:line": "wrong_source:software,unknown"}
    # One hit with the truth's source is enough.
    hardware = record(sim, 19, 21, fid="F002")
    assert match_faults(s, [software, hardware])[0].status == "found"
    assert false_alarms(s, [software, hardware]) == ()


def test_found_with_the_wrong_persistence(sim: SimResult) -> None:
    s = with_truth(sim, truth(sim, 10, None, persistence="permanent"))
    d = record(sim, 15, 40)
    (m,) = match_faults(s, [d])
    assert (m.status, m.coverage) == ("wrong_persistence", "found")
    assert not m.persistence_ok
    permanent = dataclasses.replace(d, persistence=Persistence.PERMANENT)
    assert match_faults(s, [permanent])[0].status == "found"


def test_missed_and_on_the_wrong_primitive(sim: SimResult) -> None:
    s = with_truth(sim, truth(sim, 10, 20))
    (m,) = match_faults(s, [])
    assert (m.status, m.coverage, m.latency_ns) == ("missed", "missed", None)
    rotation = record(sim, 12, 18, primitive="rotation", rule="p1_orientation")
    (m,) = match_faults(s, [rotation])
    assert (m.status, m.coverage) == ("wrong_primitive", "missed")
    assert m.elsewhere == (rotation,)
    assert false_alarms(s, [rotation]) == (rotation,)
    # Another skill's finding is neither a hit, nor elsewhere, nor a false alarm.
    other = record(sim, 12, 18, skill="localization", primitive="line", rule="gps1_jump_east")
    assert match_faults(s, [other])[0].status == "missed"
    assert false_alarms(s, [other]) == ()


def test_a_false_alarm(sim: SimResult) -> None:
    s = with_truth(sim)
    d = record(sim, 30, 33, primitive="rotation", rule="p1_orientation")
    timeout = record(sim, 60, None, rule="timeout", fid="F002")
    assert match_faults(s, [d, timeout]) == ()
    assert false_alarms(s, [d, timeout]) == (d,)


def test_the_timeout_within_20_ms(sim: SimResult) -> None:
    s = with_truth(sim, truth(sim, 60, None, persistence="permanent", cause="timeout"))
    on_time = record(sim, 60.01, None, rule="timeout", persistence=Persistence.PERMANENT)
    assert match_faults(s, [on_time])[0].status == "found"
    off = dataclasses.replace(on_time, raised_ns=_t(sim, 60.03))
    assert match_faults(s, [off])[0].status == "missed"
    ordinary = dataclasses.replace(on_time, rule="p1_distance")
    assert match_faults(s, [ordinary])[0].status == "missed"


def test_coverage_keeps_the_last_of_a_shared_key(sim: SimResult) -> None:
    s = with_truth(sim, truth(sim, 10, 20), truth(sim, 40, 50))
    d = record(sim, 42, 48)
    assert [m.status for m in match_faults(s, [d])] == ["missed", "found"]
    assert coverage(s, [d]) == {"CUT:line": "found"}


def test_missed_unknown(sim: SimResult, base: tuple[SimResult, AuditResult]) -> None:
    gap = ("acceleration_control", 0, _t(sim, 10), _t(sim, 20))
    s = dataclasses.replace(sim, expected=dataclasses.replace(sim.expected, unknown=(gap,)))
    assert missed_unknown(s, base[1].detection.unknown) == (gap,)
    seen = Unknown("goto", "acceleration_control", _t(sim, 19), _t(sim, 25), "imu silent")
    assert missed_unknown(s, [seen]) == ()


def test_compare_a_scenario(sim: SimResult, base: tuple[SimResult, AuditResult]) -> None:
    result = base[1]
    assert compare(sim, result).agrees, "the real nominal mission agrees with its truth"
    s = with_truth(sim, truth(sim, 10, 20), truth(sim, 40, 50, primitive="rotation"))
    faults = (
        record(sim, 13, 18),
        record(sim, 70, 72, primitive="rotation", rule="p1_orientation", fid="F002"),
        record(sim, 30, None, skill="energy", primitive="drives", rule="left_departs", fid="F3"),
    )
    detection = dataclasses.replace(result.detection, faults=faults)
    c = compare(s, dataclasses.replace(result, detection=detection))
    assert (c.scenario, c.seed, c.profile) == ("nominal", 0, "zarco")
    assert [m.status for m in c.faults] == ["found", "missed"]
    assert c.count("found") == 1
    assert c.count("missed", "wrong_primitive") == 1
    assert c.max_latency_ns == 3 * S
    assert c.false_alarms == (faults[1],)
    assert c.other_skills == (faults[2],)
    assert c.false_alarms_per_hour == pytest.approx(1 / c.hours)
    assert c.worst_levels == (("goto", result.scores.worst_level("goto")),)
    assert not c.agrees
    # The process pool of benchmarks/detection.py sends comparisons back pickled.
    assert pickle.loads(pickle.dumps(c)) == c


def test_outcome(sim: SimResult, base: tuple[SimResult, AuditResult]) -> None:
    result = base[1]
    o = compare_outcome(sim, result)
    assert o.compared
    assert o.verdict == o.truth_verdict == (False, "NORMAL", "HIGH")
    assert o.abort_matches
    assert o.agrees
    at = _t(sim, 50)
    aborted = dataclasses.replace(
        result.verdict, aborted=True, final_mode=Mode.ABORT, abort_t_ns=at, abort_reason="x"
    )
    o = compare_outcome(sim, dataclasses.replace(result, verdict=aborted))
    assert o.verdict == (True, "ABORT", "HIGH")
    assert not o.abort_matches
    assert not o.agrees
    # With skills beyond GoTo the truth's outcome is not comparable.
    mission = dataclasses.replace(result, profile=load_profile("zarco_mission"))
    assert not compare_outcome(sim, mission).compared


# --- the skills that run all the time (zarco_mission) -------------------------------------------


@pytest.fixture(scope="module")
def mission(base: tuple[SimResult, AuditResult]) -> AuditResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)
        return audit(base[0].path, MISSION, progress=False)


def test_monitor_lag_from_the_profile() -> None:
    # A watchdog: factor + 1 periods; else confirm_s + max_age_s + the slowest input's period.
    assert monitor_lag_ns(MISSION, "communication", "link") == 4 * S  # (3 + 1) x 1 s
    assert monitor_lag_ns(MISSION, "localization", "gnss") == 1_100_000_000  # no fix: 1 + 0.1
    assert monitor_lag_ns(MISSION, "localization", "heading") == 2_250_000_000  # 2 + 0.2 + 0.05
    assert monitor_lag_ns(MISSION, "energy", "drives") == 1_250_000_000  # weak: 1 + 0.2 + 0.05


def test_a_skill_fault_found_with_its_unit(sim: SimResult) -> None:
    s = with_skill_truth(sim, skill_truth(sim, 10, 20))
    d = monitor(sim, 10.3, 20.1)
    (m,) = match_skill_faults(s, [d], MISSION)
    assert (m.status, m.coverage, m.key) == ("found", "found", "OUT:localization.gnss[gnss.gps1]")
    assert m.hits == (d,)
    assert m.latency_ns == 300_000_000
    assert skill_false_alarms(s, [d], MISSION) == ()
    # GoTo's matching does not look at them.
    assert match_faults(s, [d]) == ()
    assert false_alarms(s, [d]) == ()


def test_a_skill_fault_on_the_wrong_unit(sim: SimResult) -> None:
    s = with_skill_truth(sim, skill_truth(sim, 10, 20))
    other = monitor(sim, 10.3, 20.1, unit="gnss.gps2", rule="gps2_silent")
    (m,) = match_skill_faults(s, [other], MISSION)
    assert (m.status, m.coverage) == ("wrong_unit", "wrong_unit:gnss.gps2")
    assert m.other_units == (other,)
    assert m.latency_ns is None
    assert skill_false_alarms(s, [other], MISSION) == (other,)  # gps2 was fine
    # Two receivers disagreeing (no unit) fit the truth's unit: not a false alarm, not found.
    disagree = monitor(sim, 10.5, 13, unit=None, rule="gps_disagree", fid="F002")
    assert skill_coverage(s, [disagree], MISSION) == {
        "OUT:localization.gnss[gnss.gps1]": "wrong_unit:none"
    }
    assert skill_false_alarms(s, [disagree], MISSION) == ()
    # With one hit on the right unit, it is found.
    assert match_skill_faults(s, [monitor(sim, 10.3, 20.1), disagree], MISSION)[0].status == (
        "found"
    )


def test_a_disagreement_of_unknown_unit(sim: SimResult) -> None:
    s = with_skill_truth(sim, skill_truth(sim, 10, None, primitive="heading", unit=None))
    cross = monitor(sim, 12, None, primitive="heading", unit=None, rule="compass_vs_imu")
    assert match_skill_faults(s, [cross], MISSION)[0].status == "found"
    silent = monitor(
        sim, 12, 14, primitive="heading", unit="heading.compass", rule="compass_silent"
    )
    (m,) = match_skill_faults(s, [silent], MISSION)
    assert m.coverage == "wrong_unit:heading.compass"
    assert skill_false_alarms(s, [silent], MISSION) == ()


def test_a_skill_fault_with_the_wrong_persistence_or_source(sim: SimResult) -> None:
    s = with_skill_truth(sim, skill_truth(sim, 10, None, persistence="permanent"))
    d = monitor(sim, 10.3, None)
    assert match_skill_faults(s, [d], MISSION)[0].coverage == "wrong_persistence:intermittent"
    permanent = dataclasses.replace(d, persistence=Persistence.PERMANENT)
    assert match_skill_faults(s, [permanent], MISSION)[0].status == "found"
    software = dataclasses.replace(permanent, source=FaultSource.SOFTWARE)
    assert match_skill_faults(s, [software], MISSION)[0].coverage == "wrong_source:software"


def test_a_skill_fault_late_within_the_lag_and_too_late(sim: SimResult) -> None:
    s = with_skill_truth(sim, skill_truth(sim, 10, 20, primitive="link", unit=None, cause="WIFI"))
    late = monitor(sim, 23.9, 25, primitive="link", unit=None, rule="heartbeat_lost")
    assert match_skill_faults(s, [late], MISSION)[0].status == "found"
    assert skill_false_alarms(s, [late], MISSION) == ()
    too_late = dataclasses.replace(late, raised_ns=_t(sim, 24.1))
    assert match_skill_faults(s, [too_late], MISSION)[0].status == "missed"
    assert skill_false_alarms(s, [too_late], MISSION) == (too_late,)
    cleared_before = monitor(sim, 5, 9.9, primitive="link", unit=None, rule="heartbeat_lost")
    assert match_skill_faults(s, [cleared_before], MISSION)[0].status == "missed"


def test_skill_false_alarms_and_missed_unknown(sim: SimResult) -> None:
    gap = ("localization", "inertial", _t(sim, 10), _t(sim, 20))
    s = with_skill_truth(sim, unknown=(gap,))
    drive = monitor(sim, 30, 33, primitive="drives", unit="drives.left", rule="left_departs")
    assert skill_false_alarms(s, [drive], MISSION) == (drive,)
    # A primitive the truth does not judge is not a false alarm.
    unjudged = dataclasses.replace(s, expected=dataclasses.replace(s.expected, judged=()))
    assert skill_false_alarms(unjudged, [drive], MISSION) == ()
    assert missed_skill_unknown(s, []) == (gap,)
    seen = Unknown("localization", "inertial", _t(sim, 19), _t(sim, 25), "imu silent")
    assert missed_skill_unknown(s, [seen]) == ()
    elsewhere = Unknown("localization", "heading", _t(sim, 12), _t(sim, 14), "imu silent")
    assert missed_skill_unknown(s, [elsewhere]) == (gap,)


def test_compare_with_the_mission_truth(
    sim: SimResult, base: tuple[SimResult, AuditResult], mission: AuditResult
) -> None:
    assert truth_for(sim, base[1].profile) is sim.expected
    truth = truth_for(sim, MISSION)
    assert truth.judged == JUDGED_PRIMITIVES
    assert truth.faults == sim.expected.faults
    c = compare(sim, mission)
    assert c.profile == "zarco_mission"
    assert c.judged == JUDGED_PRIMITIVES
    assert c.skill_faults == c.skill_false_alarms == c.other_skills == ()
    assert c.outcome.compared
    assert c.outcome.verdict == c.outcome.truth_verdict == (False, "NORMAL", "HIGH")
    assert c.agrees
    # A drive fault the truth does not have: a false alarm now, not an other skill's finding.
    drive = monitor(sim, 30, 33, primitive="drives", unit="drives.left", rule="left_departs")
    detection = dataclasses.replace(mission.detection, faults=(drive,))
    c = compare(sim, dataclasses.replace(mission, detection=detection), truth)
    assert c.skill_false_alarms == (drive,)
    assert c.other_skills == ()
    assert not c.agrees
    assert pickle.loads(pickle.dumps(c)) == c
    # Against the GoTo-only truth, the other skills stay unjudged and the outcome uncompared.
    c = compare(sim, dataclasses.replace(mission, detection=detection), sim.expected)
    assert c.other_skills == (drive,)
    assert c.skill_false_alarms == ()
    assert not c.outcome.compared


def test_a_false_alarm_the_true_motion_explains(tmp_path: Path, sim: SimResult) -> None:
    # bridge_windy at seed 0: a gust holds the third GoTo's first Rotation back (19 s); the
    # paper's rule fires on the odometry at 82.7 s, and on the true motion too.
    windy = run_scenario("bridge_windy", seed=0)
    windy = write_recording(windy, tmp_path / "windy.mcap")
    result = audit(windy.path, progress=False)
    comparison = compare(windy, result)
    assert [d.primitive for d in comparison.false_alarms] == ["rotation"]
    assert comparison.environmental == comparison.false_alarms
    # In the nominal mission's steady Line phase the true motion makes progress: not explained.
    steady = record(sim, 15.0, 18.0)
    assert not on_true_motion(sim, steady)
    assert not on_true_motion(sim, record(sim, 15.0, 18.0, rule="timeout"))
