"""χ over time from a primitive's redundant units (paper §3.2), and how the timeline scores a
fault whose persistence and χ change while it is active."""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from safety_audit.detectors._records import Detection, FaultRecord
from safety_audit.detectors.generic import resource_chi
from safety_audit.domains import Availability, FaultSource, Persistence
from safety_audit.errors import ConfigError
from safety_audit.model.score import leite2018_score
from safety_audit.model.timeline import ScoreTimeline, score
from safety_audit.profile import parse_profile

NS = 1_000_000_000
R, E, S = Availability.REDUNDANT, Availability.EMINENT, Availability.SINGULAR
INT, PERM = Persistence.INTERMITTENT, Persistence.PERMANENT

# The paper's four-wheel Ackerman robot: four motors, two enough to move (§3.2). "move" rests
# on the motors; "powered" also on the power source that feeds all four; "steer" on nothing.
ROBOT: dict[str, Any] = {
    "name": "ackerman",
    "signals": {
        "odom": {
            "topic": "/odom",
            "type": "nav_msgs/msg/Odometry",
            "period_s": 0.02,
            "fields": {"vx_mps": "twist.twist.linear.x"},
        }
    },
    "resources": {
        "motors": {"units": ["m1", "m2", "m3", "m4"], "need": 2},
        "power": {"units": ["pack"]},
    },
    "tasks": [{"name": "t", "skills": ["drive"]}],
    "skills": {
        "drive": {
            "primitives": {
                "move": {
                    "severity": 6,
                    "extent": 2,
                    "occurrence": 2,
                    "chi_by_source": {"hardware": 2, "software": 2},
                    "resources": ["motors"],
                },
                "powered": {
                    "severity": 6,
                    "extent": 2,
                    "occurrence": 2,
                    "resources": ["motors", "power"],
                },
                "steer": {"severity": 2, "extent": 1, "occurrence": 3},
            }
        }
    },
}
PROFILE = parse_profile(yaml.safe_dump(ROBOT))


def fault(
    fid: str,
    raised_s: float,
    cleared_s: float | None = None,
    *,
    unit: str | None = None,
    primitive: str = "move",
    persistence: Persistence = INT,
    permanent_s: float | None = None,
    chi: Availability | None = None,
    chi_steps: tuple[tuple[int, Availability], ...] = (),
    source: FaultSource = FaultSource.HARDWARE,
) -> FaultRecord:
    return FaultRecord(
        id=fid,
        skill="drive",
        primitive=primitive,
        rule="test",
        persistence=persistence,
        source=source,
        raised_ns=round(raised_s * NS),
        cleared_ns=None if cleared_s is None else round(cleared_s * NS),
        chi=chi,
        permanent_ns=None if permanent_s is None else round(permanent_s * NS),
        chi_steps=chi_steps,
        unit=unit,
    )


def steps(*pairs: tuple[float, Availability]) -> tuple[tuple[int, Availability], ...]:
    return tuple((round(t * NS), a) for t, a in pairs)


# --- resource_chi: the four motors -----------------------------------------------------------


def test_one_motor_then_another() -> None:
    """One motor lost: Redundant. A second one later: Eminent, for both faults."""
    m1 = fault("F001", 10, unit="motors.m1")
    m2 = fault("F002", 20, unit="motors.m2")
    out = resource_chi([m1, m2], PROFILE)
    assert out[0].chi_steps == steps((10, R), (20, E))
    assert out[1].chi_steps == steps((20, E))


def test_everything_else_unchanged() -> None:
    m1 = fault("F001", 10, unit="motors.m1")
    m2 = fault("F002", 20, unit="motors.m2")
    out = resource_chi([m1, m2], PROFILE)
    assert [dataclasses.replace(f, chi_steps=()) for f in out] == [m1, m2]


def test_three_motors_lost_is_singular() -> None:
    faults = [fault(f"F{i}", 10 * i, unit=f"motors.m{i}") for i in (1, 2, 3)]
    out = resource_chi(faults, PROFILE)
    assert out[0].chi_steps == steps((10, R), (20, E), (30, S))
    assert out[1].chi_steps == steps((20, E), (30, S))
    assert out[2].chi_steps == steps((30, S))


def test_power_fault_removes_the_service() -> None:
    """The power source feeding all four motors: its loss alone is Singular for moving."""
    out = resource_chi([fault("F001", 5, unit="power.pack", primitive="powered")], PROFILE)
    assert out[0].chi_steps == steps((5, S))


def test_power_outage_reaches_a_motor_fault() -> None:
    """A motor fault on a primitive needing the power too is Singular while the power is out."""
    m1 = fault("F001", 10, unit="motors.m1", primitive="powered")
    pack = fault("F002", 15, 25, unit="power.pack", primitive="powered")
    out = resource_chi([m1, pack], PROFILE)
    assert out[0].chi_steps[1:] == steps((15, S), (25, out[0].chi_steps[0][1]))
    assert out[1].chi_steps == steps((15, S))


def test_untouched_single_unit_resource_does_not_raise_chi() -> None:
    """Paper §3.2: one motor lost 'only reduces the number of viable options' (Redundant),
    whether or not the profile also declares the power source the motors share."""
    m1 = fault("F001", 10, unit="motors.m1", primitive="powered")
    out = resource_chi([m1], PROFILE)
    assert out[0].chi_steps == steps((10, R))


def test_outage_of_a_resource_the_primitive_does_not_use_is_ignored() -> None:
    m1 = fault("F001", 10, unit="motors.m1")
    pack = fault("F002", 15, unit="power.pack", primitive="powered")
    out = resource_chi([m1, pack], PROFILE)
    assert out[0].chi_steps == steps((10, R))


def test_unitless_fault_counts_one_unit_lost() -> None:
    alone = resource_chi([fault("F001", 10)], PROFILE)
    assert alone[0].chi_steps == steps((10, R))  # 3 of 4 healthy, need 2
    m1 = fault("F001", 10, unit="motors.m1")
    disagree = fault("F002", 20)
    out = resource_chi([m1, disagree], PROFILE)
    assert out[1].chi_steps == steps((20, R))  # m1 being out explains it: 3 healthy
    # The unit-less fault takes out no named unit: m1 sees only itself.
    assert out[0].chi_steps == steps((10, R))
    m2 = fault("F003", 25, unit="motors.m2")
    out = resource_chi([m1, disagree, m2], PROFILE)
    assert out[1].chi_steps == steps((20, R), (25, E))  # two out: no unit more


def test_unitless_fault_on_one_unit_resource_is_singular() -> None:
    doc = yaml.safe_load(yaml.safe_dump(ROBOT))
    doc["skills"]["drive"]["primitives"]["move"]["resources"] = ["power"]
    out = resource_chi([fault("F001", 10)], parse_profile(yaml.safe_dump(doc)))
    assert out[0].chi_steps == steps((10, S))


def test_whole_resource_unit_takes_every_unit_out() -> None:
    """A bare resource name: what the units make together is lost, whichever is wrong."""
    whole = fault("F001", 10, 20, unit="motors")
    m1 = fault("F002", 5, unit="motors.m1")
    out = resource_chi([m1, whole], PROFILE)
    assert out[1].chi_steps == steps((10, S))
    # It is an outage of all four for the other faults too, until it clears.
    assert out[0].chi_steps == steps((5, R), (10, S), (20, R))


def test_whole_resource_unit_is_validated() -> None:
    def with_unit(unit: str) -> dict[str, Any]:
        doc: dict[str, Any] = yaml.safe_load(yaml.safe_dump(ROBOT))
        doc["skills"]["drive"]["primitives"]["move"]["monitors"] = [
            {"rule": "limit", "name": "slow", "x": "odom.vx_mps", "lo": 0.1, "unit": unit}
        ]
        return doc

    parsed = parse_profile(yaml.safe_dump(with_unit("motors")))
    (mon,) = parsed.skills["drive"].primitive("move").monitors
    assert mon.unit == "motors"
    for bad in ("wheels", "motors.m9", "motors."):
        with pytest.raises(ConfigError, match="unit"):
            parse_profile(yaml.safe_dump(with_unit(bad)))


def test_clearing_restores_the_others() -> None:
    """m1 clears at 30 s: m2's χ steps back from Eminent to Redundant."""
    m1 = fault("F001", 10, 30, unit="motors.m1")
    m2 = fault("F002", 20, unit="motors.m2")
    out = resource_chi([m1, m2], PROFILE)
    assert out[0].chi_steps == steps((10, R), (20, E))
    assert out[1].chi_steps == steps((20, E), (30, R))


def test_outage_after_a_fault_clears_does_not_reach_it() -> None:
    m1 = fault("F001", 10, 15, unit="motors.m1")
    m2 = fault("F002", 20, unit="motors.m2")
    out = resource_chi([m1, m2], PROFILE)
    assert out[0].chi_steps == steps((10, R))
    assert out[1].chi_steps == steps((20, R))


def test_two_faults_on_one_unit_count_it_once() -> None:
    """A silent motor also failing its limit is still one motor lost."""
    a = fault("F001", 10, unit="motors.m1")
    b = fault("F002", 12, unit="motors.m1")
    out = resource_chi([a, b], PROFILE)
    assert out[0].chi_steps == steps((10, R))
    assert out[1].chi_steps == steps((12, R))


def test_equal_chi_is_not_repeated() -> None:
    """m2 comes and goes while m3 stays out: m1 stays Eminent, one step at each change only."""
    m1 = fault("F001", 0, unit="motors.m1")
    m2 = fault("F002", 10, 20, unit="motors.m2")
    m3 = fault("F003", 15, unit="motors.m3")
    out = resource_chi([m1, m2, m3], PROFILE)
    assert out[0].chi_steps == steps((0, R), (10, E), (15, S), (20, E))
    times = [t for t, _ in out[0].chi_steps]
    assert times == sorted(set(times))


def test_faults_without_resources_unchanged_and_order_kept() -> None:
    steer = fault("F001", 30, primitive="steer", chi=E)
    m2 = fault("F002", 20, unit="motors.m2")
    other = dataclasses.replace(fault("F003", 5), skill="no_such_skill")
    ghost = fault("F004", 1, primitive="no_such_primitive")
    m1 = fault("F005", 10, unit="motors.m1")
    faults = [steer, m2, other, ghost, m1]
    out = resource_chi(faults, PROFILE)
    assert [f.id for f in out] == ["F001", "F002", "F003", "F004", "F005"]
    assert out[0] is steer
    assert out[2] is other
    assert out[3] is ghost
    assert out[1].chi_steps == steps((20, E))
    assert out[4].chi_steps == steps((10, R), (20, E))


def test_no_faults() -> None:
    assert resource_chi([], PROFILE) == []


@st.composite
def motor_faults(draw: st.DrawFn) -> list[FaultRecord]:
    out = []
    for i in range(draw(st.integers(min_value=1, max_value=6))):
        raised = draw(st.integers(min_value=0, max_value=50))
        cleared = draw(st.none() | st.integers(min_value=raised + 1, max_value=60))
        unit = draw(st.sampled_from([None, "motors.m1", "motors.m2", "motors.m3", "motors.m4"]))
        out.append(fault(f"F{i:03d}", raised, cleared, unit=unit))
    return out


def chi_at(f: FaultRecord, t_ns: int) -> Availability | None:
    """The last χ step of ``f`` at or before ``t_ns``."""
    chi = None
    for t, step in f.chi_steps:
        if t <= t_ns:
            chi = step
    return chi


@settings(max_examples=150, deadline=None)
@given(motor_faults())
def test_chi_counts_the_healthy_motors(faults: list[FaultRecord]) -> None:
    """Against a brute-force count at every second: healthy > 2 R, == 2 E, < 2 S."""
    out = resource_chi(faults, PROFILE)
    assert [f.id for f in out] == [f.id for f in faults]
    for f in out:
        assert f.chi_steps[0][0] == f.raised_ns
        values = [a for _, a in f.chi_steps]
        assert all(a != b for a, b in itertools.pairwise(values))
        end = 61 * NS if f.cleared_ns is None else f.cleared_ns
        for t in range(f.raised_ns, end, NS // 2):
            down = {
                g.unit
                for g in faults
                if g.unit is not None
                and g.raised_ns <= t
                and (g.cleared_ns is None or t < g.cleared_ns)
            }
            healthy = 4 - (len(down) if f.unit is not None else max(len(down), 1))
            expected = R if healthy > 2 else E if healthy == 2 else S
            assert chi_at(f, t) == expected, (t, f.id)


# --- timeline: persistence and χ changing while a fault is active ----------------------------

MOVE = PROFILE.skills["drive"].primitive("move")
T0, T_END = 0, 100 * NS


def paper(chi: Availability, persistence: Persistence) -> float:
    """The paper's score of a fault on ``move`` (Eq. 1-3)."""
    return leite2018_score(
        int(MOVE.severity), int(MOVE.extent), int(chi), int(persistence), int(MOVE.occurrence)
    )


def at(timeline: ScoreTimeline, column: str, t_s: float) -> float:
    """The step function's value at ``t_s``."""
    t = round(t_s * NS)
    k = int(np.searchsorted(timeline.t_ns, t, side="right")) - 1
    return float(timeline.primitives[column][k])


def timeline_of(*faults: FaultRecord) -> ScoreTimeline:
    return score(Detection(faults=faults), PROFILE, T0, T_END)


def test_permanent_after_permanent_ns() -> None:
    f = fault("F001", 10, 60, persistence=PERM, permanent_s=40)
    tl = timeline_of(f)
    assert paper(S, INT) != paper(S, PERM)
    for t in (0, 9.999):
        assert at(tl, "drive.move", t) == 0.0
    for t in (10, 25, 39.999):
        assert at(tl, "drive.move", t) == paper(S, INT)
    for t in (40, 50, 59.999):
        assert at(tl, "drive.move", t) == paper(S, PERM)
    for t in (60, 99):
        assert at(tl, "drive.move", t) == 0.0
    assert at(tl, "drive.move", 45) == tl.skills["drive"].max()


def test_permanent_without_permanent_ns_is_permanent_throughout() -> None:
    tl = timeline_of(fault("F001", 10, persistence=PERM))
    for t in (10, 50, 99):
        assert at(tl, "drive.move", t) == paper(S, PERM)


def test_permanent_ns_at_raise_is_permanent_throughout() -> None:
    f = fault("F001", 10, 60, persistence=PERM, permanent_s=10)
    tl = timeline_of(f)
    for t in (10, 10.000001, 30, 59.999):
        assert at(tl, "drive.move", t) == paper(S, PERM)
    assert at(tl, "drive.move", 9.999) == 0.0


def test_intermittent_fault_ignores_permanent_ns() -> None:
    f = fault("F001", 10, persistence=INT, permanent_s=40)
    tl = timeline_of(f)
    for t in (20, 50):
        assert at(tl, "drive.move", t) == paper(S, INT)


def test_cleared_before_permanent_is_intermittent_throughout() -> None:
    f = fault("F001", 10, 30, persistence=PERM, permanent_s=40)
    tl = timeline_of(f)
    assert at(tl, "drive.move", 20) == paper(S, INT)
    assert at(tl, "drive.move", 35) == 0.0


def test_chi_steps_change_the_score_at_each_step() -> None:
    f = fault("F001", 10, 80, chi_steps=steps((10, R), (20, E), (30, S), (50, R)))
    tl = timeline_of(f)
    expected = [(10, R), (15, R), (20, E), (29.9, E), (30, S), (49.9, S), (50, R), (79.9, R)]
    for t, chi in expected:
        assert at(tl, "drive.move", t) == paper(chi, INT), t
    assert at(tl, "drive.move", 80) == 0.0
    assert {20 * NS, 30 * NS, 50 * NS} <= set(tl.t_ns.tolist())


def test_chi_before_first_step_comes_from_the_profile() -> None:
    """Steps starting after the raise: χ from chi_by_source (hardware: Singular) before."""
    f = fault("F001", 10, chi_steps=steps((20, R)))
    tl = timeline_of(f)
    assert at(tl, "drive.move", 15) == paper(S, INT)
    assert at(tl, "drive.move", 25) == paper(R, INT)


def test_chi_steps_override_explicit_chi() -> None:
    f = fault("F001", 10, chi=E, chi_steps=steps((20, R)))
    tl = timeline_of(f)
    assert at(tl, "drive.move", 15) == paper(E, INT)
    assert at(tl, "drive.move", 25) == paper(R, INT)


def test_chi_steps_and_permanence_together() -> None:
    f = fault("F001", 10, persistence=PERM, permanent_s=25, chi_steps=steps((10, R), (20, E)))
    tl = timeline_of(f)
    assert at(tl, "drive.move", 15) == paper(R, INT)
    assert at(tl, "drive.move", 22) == paper(E, INT)
    assert at(tl, "drive.move", 30) == paper(E, PERM)


def test_resource_chi_feeds_the_timeline() -> None:
    """The paper's example end to end: m1 at 10 s (Redundant), m2 at 20 s (Eminent both)."""
    faults = resource_chi(
        [fault("F001", 10, unit="motors.m1"), fault("F002", 20, unit="motors.m2")], PROFILE
    )
    tl = timeline_of(*faults)
    assert at(tl, "drive.move", 5) == 0.0
    assert at(tl, "drive.move", 15) == paper(R, INT)
    assert at(tl, "drive.move", 25) == paper(E, INT)


@pytest.mark.parametrize("persistence", [INT, PERM])
def test_faults_without_changes_score_as_before(persistence: Persistence) -> None:
    tl = timeline_of(fault("F001", 10, 20, persistence=persistence, chi=R))
    assert at(tl, "drive.move", 15) == paper(R, persistence)


# --- property: the score follows the last χ step at or before every time ----------------------

step_offsets = st.lists(
    st.integers(min_value=-5, max_value=90), min_size=0, max_size=6, unique=True
)
chis = st.sampled_from(list(Availability))


@st.composite
def stepped_faults(draw: st.DrawFn) -> FaultRecord:
    raised = draw(st.integers(min_value=0, max_value=60))
    cleared = draw(st.none() | st.integers(min_value=raised + 1, max_value=120))
    offsets = sorted(draw(step_offsets))
    chi_steps = tuple((raised + o, draw(chis)) for o in offsets)
    persistence = draw(st.sampled_from([INT, PERM]))
    permanent = draw(st.none() | st.integers(min_value=raised, max_value=100))
    return dataclasses.replace(
        fault("F001", 0, chi=draw(st.none() | chis), persistence=persistence),
        raised_ns=raised * NS,
        cleared_ns=None if cleared is None else cleared * NS,
        chi_steps=tuple((t * NS, a) for t, a in chi_steps),
        permanent_ns=None if permanent is None else permanent * NS,
    )


def expected_at(f: FaultRecord, t_ns: int) -> float:
    if t_ns < f.raised_ns or (f.cleared_ns is not None and t_ns >= f.cleared_ns):
        return 0.0
    chi = f.chi if f.chi is not None else MOVE.chi_by_source[f.source]
    for t, step in f.chi_steps:
        if t <= t_ns:
            chi = step
    persistence = f.persistence
    if f.permanent_ns is not None and t_ns < f.permanent_ns:
        persistence = INT
    return paper(chi, persistence)


@settings(max_examples=150, deadline=None)
@given(stepped_faults(), st.lists(st.integers(min_value=0, max_value=T_END - 1), max_size=20))
def test_score_follows_the_last_step(f: FaultRecord, probes: list[int]) -> None:
    tl = timeline_of(f)
    times = {*tl.t_ns.tolist(), *probes, *(t for t, _ in f.chi_steps if T0 <= t < T_END)}
    times |= {t - 1 for t in times if t > T0}
    column = tl.primitives["drive.move"]
    for t in sorted(times):
        k = int(np.searchsorted(tl.t_ns, t, side="right")) - 1
        assert column[k] == expected_at(f, t), (t, f)
