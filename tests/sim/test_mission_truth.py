"""The perfect auditor of the ``zarco_mission`` profile, against what the detectors find.

Every shipped scenario is simulated once per session (``full_run`` of conftest.py, shared with
test_truth.py), audited once more with ``profiles/zarco_mission.yaml`` and compared with
``perfect_audit_for``'s truth by ``safety_audit.sim.compare`` (the functions
``benchmarks/detection.py`` writes ``docs/detection_mission.md`` with):

* the profile-aware truth keeps the shipped one: with ``zarco`` it is ``SimResult.expected``,
  and its GoTo records are the same under ``zarco_mission``;
* the faults on the skills that run all the time (Localization, Communication, Energy), fault by
  fault, with the gaps of today's detectors in ``KNOWN_GAPS_MISSION`` (a test fails when a gap
  closes or opens: update it then), and no false alarm on them;
* GoTo under this profile, where propagation from Localization makes a sensor fault's GoTo
  fault hardware: the gaps left in ``GOTO_GAPS_MISSION``;
* the supervisor outcome is the truth's, but for ``OUTCOME_DIFFERS_MISSION``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import pytest
from simkit import Full

from safety_audit.errors import SafetyAuditWarning
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import load_profile
from safety_audit.sim import SimResult, scenario_names
from safety_audit.sim._truth import JUDGED_PRIMITIVES, perfect_audit_for
from safety_audit.sim.compare import ScenarioComparison, compare, coverage

NAMES = scenario_names()
MISSION = load_profile("zarco_mission")
NS = 1_000_000_000

KNOWN_GAPS_MISSION: dict[str, dict[str, str]] = {}
"""Per scenario, ``fault:skill.primitive[unit]`` -> what the detectors do instead of finding it.

Empty: at the scenarios' own seeds the generic monitors find every truth fault with its unit,
source and persistence. (The persistence is the monitors' own: a lost thruster stays
intermittent in both, its monitors declaring no ``permanent_after_s``; a compass biased all
mission turns permanent after the heading cross-check's 30 s in both.)
"""

GOTO_GAPS_MISSION: dict[str, dict[str, str]] = {}
"""GoTo's ``fault:primitive`` -> coverage under this profile. Empty: the KNOWN_GAPS of
test_truth.py are closed by the propagation from Localization. A sensor fault is not called
software; both receivers lost under the deck impair Line (``feeds: [goto.line]``); the compass
disagreeing with the IMU's yaw takes the whole fused heading out, which impairs Rotation
(``feeds: [goto.rotation]``), so a biased compass is seen though the odometry says aligned."""

OUTCOME_DIFFERS_MISSION: dict[str, str] = {
    "thruster_intermittent": (
        "the surge S2 impairs Line and AccelerationControl from its onset in the truth, where with "
        "the right drive's fault S = 60 + 48 reaches ZZcrit at 38.0 s; GoTo's rules need their P1 "
        "and P2 windows, so the audit's ABORT_CUM comes at 44.0 s"
    ),
    "thruster_stuck": (
        "the stuck drive impairs AccelerationControl from its onset in the truth (S = 60 + 48 >= "
        "ZZcrit at 36.3 s); the audit raises it after its P2 window and aborts at 41.3 s"
    ),
    "compass_bias": (
        "the biased compass takes the heading out from the start in the truth, permanent at "
        "30 s (96, Fatal, ABORT_SINGLE at 32.0 s); the cross-check confirms it after 2 s, so the "
        "audit aborts at 34.0 s"
    ),
}
"""Scenarios whose audit ends otherwise than the truth, and why."""


@dataclass(frozen=True)
class Mission:
    """A shipped scenario audited with zarco_mission and compared with its profile-aware truth."""

    result: SimResult
    audit: AuditResult
    comparison: ScenarioComparison


@pytest.fixture(scope="module")
def mission(full_run: Callable[[str], Full]) -> Callable[[str], Mission]:
    """Return the (cached) zarco_mission audit of a shipped scenario's session recording."""
    cache: dict[str, Mission] = {}

    def get(name: str) -> Mission:
        if name not in cache:
            sim = full_run(name).result
            with warnings.catch_warnings():
                # One thruster behind GoTo and Energy counts in both (test_mission_profile.py).
                warnings.simplefilter("ignore", SafetyAuditWarning)
                result = audit(sim.path, MISSION, progress=False)
            cache[name] = Mission(sim, result, compare(sim, result))
        return cache[name]

    return get


@pytest.mark.parametrize("name", NAMES)
def test_the_profile_aware_truth_keeps_the_shipped_one(
    name: str, full_run: Callable[[str], Full]
) -> None:
    sim = full_run(name).result
    shipped = perfect_audit_for(sim, load_profile("zarco"))
    assert shipped.faults == sim.expected.faults
    assert shipped.unknown == sim.expected.unknown
    assert shipped.replay == sim.expected.replay
    assert shipped.skill_faults == shipped.skill_unknown == shipped.judged == ()
    truth = perfect_audit_for(sim, MISSION)
    assert truth.faults == sim.expected.faults  # GoTo's records do not depend on the profile
    assert truth.unknown == sim.expected.unknown
    assert truth.judged == JUDGED_PRIMITIVES
    for fault in truth.skill_faults:
        assert fault.source == "hardware"
        assert (fault.skill, fault.primitive) in JUDGED_PRIMITIVES
        assert fault.cleared_ns is None or fault.cleared_ns > fault.raised_ns
    if not sim.faults:
        assert truth.skill_faults == ()


@pytest.mark.parametrize("name", NAMES)
def test_generic_skills_against_the_truth(name: str, mission: Callable[[str], Mission]) -> None:
    m = mission(name)
    found = {f.key: f.coverage for f in m.comparison.skill_faults}
    gaps = KNOWN_GAPS_MISSION.get(name, {})
    expected = {key: gaps.get(key, "found") for key in found}
    assert found == expected, "a gap closed or opened: update KNOWN_GAPS_MISSION and the notes"
    assert set(gaps) <= set(found), "KNOWN_GAPS_MISSION names a truth fault there is not"
    assert not m.comparison.missed_skill_unknown


@pytest.mark.parametrize("name", NAMES)
def test_no_false_alarm_on_the_generic_skills(name: str, mission: Callable[[str], Mission]) -> None:
    m = mission(name)
    assert m.comparison.skill_false_alarms == ()
    assert m.comparison.other_skills == ()  # every primitive of the profile is judged
    if not m.result.faults:  # nominal and the bridge missions: nothing at all on them
        generic = [f for f in m.audit.detection.faults if f.skill != "goto"]
        assert generic == []
        assert m.comparison.skill_faults == ()


@pytest.mark.parametrize("name", NAMES)
def test_goto_under_the_mission_profile(name: str, mission: Callable[[str], Mission]) -> None:
    m = mission(name)
    found = coverage(m.result, m.audit.detection.faults)
    gaps = GOTO_GAPS_MISSION.get(name, {})
    assert found == {key: gaps.get(key, "found") for key in found}
    assert m.comparison.false_alarms == ()
    assert m.comparison.missed_unknown == ()


@pytest.mark.parametrize("name", NAMES)
def test_outcome_against_the_mission_truth(name: str, mission: Callable[[str], Mission]) -> None:
    outcome = mission(name).comparison.outcome
    assert outcome.compared
    assert outcome.agrees is (name not in OUTCOME_DIFFERS_MISSION), outcome
    if name in OUTCOME_DIFFERS_MISSION:
        # Each difference is the same abort, by the same guard, later by no more than the
        # slowest rule's window (P1) plus the 1 s a detection may take beyond it.
        late = outcome.abort_late_ns
        assert late is not None, outcome
        assert 0 < late <= round(MISSION.skills["goto"].params["p1_s"] * NS) + NS


def test_the_truth_holds_sensors_to_the_profiles_tolerance(
    full_run: Callable[[str], Full],
) -> None:
    """sensors_degraded: 6 deg of compass noise and a stray IMU spike a second are no fault."""
    sim = full_run("sensors_degraded").result
    truth = perfect_audit_for(sim, MISSION)
    causes = {f.cause for f in truth.skill_faults}
    assert "NOISE" not in causes
    assert "SPIKES" not in causes
    assert {f.unit for f in truth.skill_faults} == {"gnss.gps1", "gnss.gps2"}
    # The RATTLE of imu_spikes (60 Hz) is one.
    (rattle,) = perfect_audit_for(full_run("imu_spikes").result, MISSION).skill_faults
    assert (rattle.primitive, rattle.unit) == ("inertial", None)


def test_both_receivers_jumping_are_two_units(full_run: Callable[[str], Full]) -> None:
    sim = full_run("gps_jumps").result
    truth = perfect_audit_for(sim, MISSION)
    assert [(f.cause, f.unit) for f in truth.skill_faults] == [
        ("MULTIPATH.1", "gnss.gps1"),
        ("MULTIPATH.1", "gnss.gps2"),
        ("MULTIPATH.2", "gnss.gps1"),
        ("MULTIPATH.2", "gnss.gps2"),
    ]


def test_a_sagging_pack_and_its_cut_outs(full_run: Callable[[str], Full]) -> None:
    sim = full_run("battery_sag").result
    truth = perfect_audit_for(sim, MISSION)
    (cell,) = sim.faults
    battery, *drives = truth.skill_faults
    assert (battery.primitive, battery.raised_ns, battery.cleared_ns) == (
        "battery",
        cell.start_ns,
        None,
    )
    # Permanent after the floor monitor's permanent_after_s, read from the profile.
    (floor,) = MISSION.skills["energy"].primitive("battery").monitors
    assert floor.permanent_after_s is not None
    assert battery.persistence == "permanent"
    assert battery.permanent_ns == battery.raised_ns + round(floor.permanent_after_s * NS)
    # The drives restart for a third of a second between cut-outs: one fault per drive.
    assert [(f.primitive, f.unit, f.cause) for f in drives] == [
        ("drives", "drives.left", "CELL"),
        ("drives", "drives.right", "CELL"),
    ]
    cut = sim.track.t_ns[sim.track.undervoltage]
    assert drives[0].raised_ns == cut[0]
    assert drives[0].cleared_ns is not None
    assert drives[0].cleared_ns == cut[-1] + 10_000_000
    assert drives[0].persistence == "intermittent"


def test_a_silent_imu_is_a_heading_unit_and_an_unknown_accelerometer(
    full_run: Callable[[str], Full],
) -> None:
    sim = full_run("imu_dropout").result
    truth = perfect_audit_for(sim, MISSION)
    (silent,) = sim.faults
    (fault,) = truth.skill_faults
    assert (fault.primitive, fault.unit) == ("heading", "heading.imu")
    assert silent.end_ns is not None
    assert truth.skill_unknown == (("localization", "inertial", silent.start_ns, silent.end_ns),)
