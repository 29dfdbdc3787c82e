"""The multi-skill Zarco profile on simulated missions: the generic rules against injected faults.

Each scenario is simulated once per session, written as MCAP and audited with
``profiles/zarco_mission.yaml``. The checks are the issue's: one receiver lost raises
Localization without aborting (the other is left), both lost leaves none (Singular), a link loss
raises Communication, a sagging pack raises Energy, and nominal missions raise nothing in the
skills the generic rules watch, whatever the seed.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import pytest

from safety_audit.detectors import FaultRecord
from safety_audit.domains import Availability, FaultSource, Persistence
from safety_audit.model.score import Level
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import Profile, load_profile
from safety_audit.sim import FaultInterval, SimResult, run_scenario, write_recording

MISSION = load_profile(
    Path(str(resources.files("safety_audit") / "profiles" / "zarco_mission.yaml"))
)
GENERIC_SKILLS = ("localization", "communication", "energy")
NS = 1_000_000_000

Run = tuple[SimResult, AuditResult]
WARNED: dict[tuple[str, int | None], list[str]] = {}
"""The warnings each audit gave, by (scenario, seed)."""


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Run]:
    cache: dict[tuple[str, int | None], Run] = {}
    base = tmp_path_factory.mktemp("mission")

    def get(name: str, seed: int | None = None) -> Run:
        key = (name, seed)
        if key not in cache:
            path = base / f"{name}_{seed}.mcap"
            sim = write_recording(run_scenario(name, seed=seed), path)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                result = audit(path, MISSION, progress=False)
            WARNED[key] = [str(w.message) for w in caught]
            cache[key] = (sim, result)
        return cache[key]

    return get


def generic(result: AuditResult) -> list[FaultRecord]:
    return [f for f in result.detection.faults if f.skill in GENERIC_SKILLS]


def injected(sim: SimResult, fault_id: str) -> FaultInterval:
    return next(f for f in sim.faults if f.id == fault_id)


def worst(result: AuditResult, skill: str) -> Level | None:
    return result.scores.worst_level(skill)


def test_the_mission_profile_declares_four_skills_over_one_sum() -> None:
    assert set(MISSION.skills) == {"goto", *GENERIC_SKILLS}
    assert MISSION.tasks[0].skills == ("goto", "localization", "communication", "energy")
    assert MISSION.supervisor.zzcrit > MISSION.supervisor.zcrit
    assert all(MISSION.skills[s].active == "always" for s in GENERIC_SKILLS)


@pytest.mark.parametrize(
    ("name", "seed"), [("nominal", 0), ("nominal", 1), ("nominal", 7), ("bridge_windy", 0)]
)
def test_nominal_missions_raise_nothing_in_the_generic_skills(
    mission: Callable[..., Run], name: str, seed: int
) -> None:
    sim, result = mission(name, seed)
    assert generic(result) == []
    for skill in GENERIC_SKILLS:
        assert worst(result, skill) is Level.HIGH, skill
    assert not result.verdict.aborted
    assert sim.mission_result == "success"


def test_one_receiver_lost_raises_localization_without_aborting(
    mission: Callable[..., Run],
) -> None:
    sim, result = mission("sensors_degraded")
    lost = injected(sim, "GPS1_OUT")
    (fault,) = [f for f in generic(result) if f.rule == "gps1_silent"]
    assert (fault.skill, fault.primitive, fault.unit) == ("localization", "gnss", "gnss.gps1")
    assert fault.source is FaultSource.HARDWARE
    assert fault.persistence is Persistence.INTERMITTENT  # 20 s, under permanent_after_s
    # Detected within the watchdog's three periods (plus one), cleared with the first fix back.
    assert 0 < fault.raised_ns - lost.start_ns <= 0.4 * NS
    assert lost.end_ns is not None
    assert fault.cleared_ns is not None
    assert abs(fault.cleared_ns - lost.end_ns) <= 0.2 * NS
    assert fault.chi_steps == ((fault.raised_ns, Availability.EMINENT),)  # gps2 is left
    assert worst(result, "localization") is Level.WEAK  # 12 x (1 + 1 x 2) = 36
    assert not result.verdict.aborted


def test_the_second_receivers_jumps_are_a_disagreement_of_unknown_unit(
    mission: Callable[..., Run],
) -> None:
    sim, result = mission("sensors_degraded")
    jumps = [f for f in sim.faults if f.id.startswith("GPS2_JUMP")]
    found = [f for f in generic(result) if f.rule == "gps_disagree"]
    assert len(found) == len(jumps) == 3
    for jump, fault in zip(jumps, found, strict=True):
        assert fault.unit is None
        assert 0 <= fault.raised_ns - jump.start_ns <= (0.5 + 0.2) * NS
        assert fault.chi_steps[0][1] is Availability.EMINENT  # one of two, not known which


def test_both_receivers_lost_leave_no_position(mission: Callable[..., Run]) -> None:
    _, result = mission("gps_no_fix_under_deck")
    found = [f for f in generic(result) if f.primitive == "gnss"]
    assert {f.rule for f in found} == {"gps1_no_fix", "gps2_no_fix"}
    for fault in found:
        assert fault.chi_steps[-1][1] is Availability.SINGULAR
    assert worst(result, "localization") is Level.SERIOUS  # 12 x (2 + 1 x 2) = 48


def test_a_link_loss_raises_communication(mission: Callable[..., Run]) -> None:
    sim, result = mission("link_loss")
    loss = injected(sim, "WIFI")
    (fault,) = [f for f in generic(result) if f.skill == "communication"]
    assert (fault.primitive, fault.rule) == ("link", "heartbeat_lost")
    period_ns = 1 * NS
    assert 2 * period_ns <= fault.raised_ns - loss.start_ns <= 4 * period_ns
    assert loss.end_ns is not None
    assert fault.cleared_ns is not None
    assert abs(fault.cleared_ns - loss.end_ns) <= period_ns
    assert worst(result, "communication") is Level.MEDIUM  # 4 x (2 + 1 x 3) = 20


def test_a_sagging_pack_raises_energy_and_turns_permanent(mission: Callable[..., Run]) -> None:
    sim, result = mission("battery_sag")
    cell = injected(sim, "CELL")
    battery = [f for f in generic(result) if f.primitive == "battery"]
    assert [f.rule for f in battery] == ["under_voltage"]
    (fault,) = battery
    assert fault.raised_ns >= cell.start_ns
    assert fault.persistence is Persistence.PERMANENT
    assert fault.permanent_ns == fault.raised_ns + 30 * NS
    drives = {f.rule for f in generic(result) if f.primitive == "drives"}
    # The under-voltage cut-outs: the drives deliver nothing, absolutely and relatively.
    assert drives == {"left_departs", "right_departs", "left_weak", "right_weak"}


def test_a_lost_thruster_is_seen_by_its_drive_tracking(mission: Callable[..., Run]) -> None:
    sim, result = mission("thruster_loss")
    fault, weak = [f for f in generic(result) if f.primitive == "drives"]
    assert (fault.rule, fault.unit) == ("right_departs", "drives.right")
    # Delivering nothing is also a departure of 100 % of the command.
    assert (weak.rule, weak.unit) == ("right_weak", "drives.right")
    assert fault.chi_steps[0][1] is Availability.SINGULAR  # a differential drive needs both
    assert fault.raised_ns >= sim.faults[0].start_ns
    # The thruster is behind GoTo too (the shared resource drives): one fault, two skills.
    (shared,) = [w for w in WARNED[("thruster_loss", None)] if "shared resource" in w]
    assert f"{fault.id} (energy.drives, drives.right) with " in shared
    assert "(goto.line)" in shared


def test_no_shared_resource_warning_without_a_unit_out(mission: Callable[..., Run]) -> None:
    mission("gps_jumps")
    assert not [w for w in WARNED[("gps_jumps", None)] if "shared resource" in w]


def test_a_silent_input_is_unknown_not_safe(tmp_path: Path, mission: Callable[..., Run]) -> None:
    """Without the compass, the heading cross-check is blind: UNKNOWN, unless a fault covers it."""
    text = (
        Path(str(resources.files("safety_audit") / "profiles" / "zarco_mission.yaml"))
    ).read_text()
    text = text.replace("/zarco/compass/heading", "/zarco/compass/absent")
    watchdog = "          - {rule: watchdog, name: compass_silent, signal: compass,"
    start = text.index(watchdog)
    text = text[:start] + text[text.index("\n", text.index("\n", start) + 1) + 1 :]
    path = tmp_path / "no_compass_watchdog.yaml"
    path.write_text(text)
    profile: Profile = load_profile(path)
    sim, _ = mission("nominal", 0)
    result = audit(sim.path, profile, progress=False)
    gaps = [
        u for u in result.detection.unknown if (u.skill, u.primitive) == ("localization", "heading")
    ]
    assert gaps
    assert gaps[0].start_ns == result.signals.start_ns
    assert worst(result, "localization") is None  # never High for data it did not have


@pytest.mark.parametrize(
    ("name", "cause", "goto_primitive"),
    [
        ("gps_jumps", "gnss", "line"),
        ("compass_stuck", "heading", "rotation"),
        ("imu_bias", "inertial", "acceleration_control"),
        ("imu_spikes", "inertial", "acceleration_control"),
    ],
)
def test_a_sensor_fault_that_propagates_makes_gotos_fault_hardware(
    mission: Callable[..., Run], name: str, cause: str, goto_primitive: str
) -> None:
    """GoTo's own rule says software (the thrusters obey); Localization saw the sensor fail."""
    sim, result = mission(name)
    first = min(f.start_ns for f in sim.faults)
    sensor = [f for f in generic(result) if f.primitive == cause]
    assert sensor, "Localization must see the injected sensor fault"
    assert min(f.raised_ns for f in sensor) >= first
    goto = [f for f in result.detection.faults if f.skill == "goto" and f.rule != "timeout"]
    hit = [f for f in goto if f.primitive == goto_primitive]
    assert hit
    for f in hit:
        assert f.source is FaultSource.HARDWARE, f
        assert str(f.evidence["source_from"]).startswith(f"localization.{cause} ")


def test_both_receivers_jumping_together_leave_no_redundancy(mission: Callable[..., Run]) -> None:
    sim, result = mission("gps_jumps")
    jumps = [f for f in generic(result) if f.rule.endswith("_jump_east")]
    assert {f.unit for f in jumps} == {"gnss.gps1", "gnss.gps2"}
    assert len(jumps) == 2 * len(sim.faults)  # each receiver, each of the two jumps
    for f in jumps:
        assert f.chi_steps[-1][1] is Availability.SINGULAR


def test_stray_imu_spikes_are_not_a_fault(mission: Callable[..., Run]) -> None:
    """sensors_degraded: a spike a second is noise; three samples in a row confirm a fault."""
    _, result = mission("sensors_degraded")
    assert [f for f in generic(result) if f.primitive == "inertial"] == []


def test_both_receivers_lost_impair_line_through_feeds(mission: Callable[..., Run]) -> None:
    """Under the deck neither receiver has a fix: Line runs on dead reckoning, and its own
    rule sees nothing wrong (the odometry says it is on track). Localization feeds goto.line."""
    sim, result = mission("gps_no_fix_under_deck")
    deck = injected(sim, "DECK")
    (line,) = [f for f in result.detection.faults if f.rule == "propagated"]
    assert (line.skill, line.primitive, line.source) == ("goto", "line", FaultSource.HARDWARE)
    assert 0 <= line.raised_ns - deck.start_ns <= 1.2 * NS  # the no-fix confirmation
    assert "gps1_no_fix" in str(line.evidence["source_from"])
    assert "gps2_no_fix" in str(line.evidence["source_from"])


def test_one_receiver_lost_impairs_nothing_it_feeds(mission: Callable[..., Run]) -> None:
    _, result = mission("sensors_degraded")
    assert [f for f in result.detection.faults if f.rule == "propagated"] == []
