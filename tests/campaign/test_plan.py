"""The campaign's plan: the expectation table, the probes per monitor, and the judge.

No recording is read here: the plan takes spans, the judge a JSON result built by hand.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safety_audit.campaign import (
    EXPECTATIONS,
    GOTO_EXPECTATIONS,
    Expected,
    Gate,
    Probe,
    expectation,
    known_rules,
    moving_spans,
    plan_probes,
)
from safety_audit.campaign._judge import faults_of, judge
from safety_audit.inject import KINDS, parse_fault
from safety_audit.profile import MONITOR_RULES, load_profile

HUSKY = load_profile("husky")
MISSION = load_profile("zarco_mission")
ZARCO = load_profile("zarco")


def test_every_rule_key_of_the_profile_has_a_row_and_frozen_is_ready() -> None:
    assert set(known_rules()) == set(MONITOR_RULES)
    assert set(MONITOR_RULES) - set(EXPECTATIONS) == set()
    assert {"stuck", "stale"} <= set(EXPECTATIONS["frozen"].kinds)
    for row in EXPECTATIONS.values():
        assert set(row.kinds) <= set(KINDS)
    for goto in GOTO_EXPECTATIONS.values():
        assert goto.kind in KINDS
    assert expectation("no_such_rule") is None


def _spans(profile_name: str, end_s: float = 100.0) -> dict[str, tuple[float, float]]:
    profile = load_profile(profile_name)
    spans = dict.fromkeys(profile.skill_order(), (0.0, end_s))
    if "goto" in spans:
        spans["goto"] = (2.0, 96.0)
    return spans


@pytest.mark.parametrize("name", ["husky", "zarco", "zarco_mission"])
@pytest.mark.parametrize("times", [1, 2, 3])
def test_every_monitor_is_probed_times_per_kind(name: str, times: int) -> None:
    profile = load_profile(name)
    probes, unplanned, _ = plan_probes(profile, [(0.0, 100.0)], [_spans(name)], times)
    # A stuck holds one field: a frozen monitor of a position (x and y) is probed by stale.
    assert all(u.rule == "frozen" and u.kind == "stuck" for u in unplanned), unplanned
    assert all("the stale probe freezes it whole" in u.reason for u in unplanned)
    skipped = {(u.skill, u.primitive, u.monitor, u.kind) for u in unplanned}
    monitors = {
        (s, p.name, m.name)
        for s in profile.skill_order()
        for p in profile.skills[s].primitives
        for m in p.monitors
    }
    expected = [
        (e.skill, e.primitive, e.monitor, pr.fault.kind) for pr in probes for e in pr.expected
    ]
    probed = {(s, p, m) for s, p, m, _ in expected}
    assert monitors <= probed
    for s, p, m in monitors:
        rule = next(x for x in profile.skills[s].primitive(p).monitors if x.name == m).rule
        for kind in EXPECTATIONS[rule].kinds:
            n = sum(1 for e in expected if e == (s, p, m, kind))
            assert n == (0 if (s, p, m, kind) in skipped else times), (s, p, m, kind)
    names = [pr.name for pr in probes]
    assert len(names) == len(set(names))
    for pr in probes:  # every window inside the recording, every spec parses again
        assert pr.fault.start_s >= 0
        assert pr.fault.end_s <= 100.0
        assert parse_fault(pr.fault.text) == pr.fault


def test_a_rule_the_table_does_not_know_is_listed_as_no_expectation() -> None:
    skill = HUSKY.skills["drive"]
    prim = skill.primitive("speed")
    odd = dataclasses.replace(prim.monitors[0], rule="frozen_someday", name="odd")
    prim2 = dataclasses.replace(prim, monitors=(*prim.monitors, odd))
    skill2 = dataclasses.replace(skill, primitives=(prim2,))
    profile = dataclasses.replace(HUSKY, skills={**HUSKY.skills, "drive": skill2})
    probes, unplanned, _ = plan_probes(profile, [(0.0, 100.0)], [_spans("husky")], 1)
    assert [(u.monitor, u.reason) for u in unplanned if u.kind != "stuck"] == [
        ("odd", "no expectation: the table has no row for rule 'frozen_someday'")
    ]
    assert probes  # the rest is planned as before


def test_goto_rotation_is_probed_at_the_skill_start_and_controls_expect_nothing() -> None:
    probes, _, _ = plan_probes(MISSION, [(0.0, 100.0)], [_spans("zarco_mission")], 2)
    rotation = [p for p in probes if any(e.primitive == "rotation" for e in p.expected)]
    assert [p.fault.start_s for p in rotation] == [2.5]
    controls = [p for p in probes if p.control]
    assert controls
    assert all(p.fault.kind in ("delay", "stale") for p in controls)
    for p in controls:
        assert all(f.kind == "stale" for f in p.fallbacks)


def test_what_the_profile_cannot_see() -> None:
    _, _, unseen = plan_probes(MISSION, [(0.0, 100.0)], [_spans("zarco_mission")], 1)
    names = {u.signal for u in unseen}
    assert {"events", "supervisor_mode", "battery.current_a"} <= names
    assert "gps1" not in names
    assert "gps1.lat_deg" not in names


def test_a_skill_that_never_runs_is_unplanned_with_its_reason() -> None:
    spans = _spans("zarco")
    del spans["goto"]
    probes, unplanned, _ = plan_probes(ZARCO, [(0.0, 100.0)], [spans], 1)
    assert probes == ()
    assert {u.primitive for u in unplanned} == {"line", "rotation", "acceleration_control"}
    assert all("never runs" in u.reason for u in unplanned)


def _doc(*faults: tuple[str, str, str, float, float | None, str]) -> dict[str, object]:
    return {
        "faults": [
            {
                "id": f"F{i:03d}",
                "skill": skill,
                "primitive": prim,
                "rule": rule,
                "persistence": "INTERMITTENT",
                "source": source,
                "raised_t_s": raised,
                "cleared_t_s": cleared,
                "unit": None,
            }
            for i, (skill, prim, rule, raised, cleared, source) in enumerate(faults, start=1)
        ],
        "unknown": [],
    }


PROBE = Probe(
    "p",
    parse_fault("gps:dropout@30+5"),
    (Expected("localization", "gnss", "fix_silent", "watchdog", 1.6),),
)


@pytest.mark.parametrize(
    ("raised", "status"),
    [
        (31.0, "detected"),
        (30.0 + 1.6 + 2.0, "detected"),
        (36.0 + 1.6 + 2.5, "missed"),
        (29.0, "missed"),
    ],
)
def test_judge_window(raised: float, status: str) -> None:
    doc = _doc(("localization", "gnss", "fix_silent", raised, raised + 1, "hardware"))
    outcomes, _ = judge(PROBE, doc, [])
    assert outcomes[0].status == status
    assert outcomes[0].reason == ("" if status == "detected" else outcomes[0].reason)
    if status != "detected":
        assert outcomes[0].reason


def test_judge_late_unknown_background_and_other_faults() -> None:
    late = _doc(("localization", "gnss", "fix_silent", 35.0, 36.0, "software"))
    (o,), _ = judge(PROBE, late, [])
    assert o.status == "late"
    assert not o.source_ok
    assert "past its window" in o.reason
    unknown = {
        "faults": [],
        "unknown": [
            {"skill": "localization", "primitive": "gnss", "start_t_s": 31.0, "end_t_s": 40.0}
        ],
    }
    (o,), _ = judge(PROBE, unknown, [])
    assert o.status == "unknown"
    assert o.seen
    other = _doc(("drive", "speed", "over_speed", 31.0, 32.0, "hardware"))
    (o,), unexpected = judge(PROBE, other, [])
    assert o.status == "missed"
    assert "drive.speed/over_speed" in o.reason
    assert unexpected == ("drive.speed/over_speed",)
    # The same fault on the untouched recording is the background's, not the probe's.
    hit = _doc(("localization", "gnss", "fix_silent", 31.0, 32.0, "hardware"))
    (o,), _ = judge(PROBE, hit, faults_of(hit))
    assert o.status == "missed"


def test_a_frozen_monitor_lights_up_with_stuck_and_stale() -> None:
    skill = HUSKY.skills["localization"]
    prim = skill.primitive("gnss")
    frozen = dataclasses.replace(
        prim.monitors[0],
        rule="frozen",
        name="fix_frozen",
        refs={"x": ("gps", "north_m"), "reference": ("odom", "vx_mps")},
        params={"window_s": 3.0, "tolerance": 0.05},
    )
    prim2 = dataclasses.replace(prim, monitors=(*prim.monitors, frozen))
    skill2 = dataclasses.replace(
        skill, primitives=tuple(prim2 if p.name == "gnss" else p for p in skill.primitives)
    )
    profile = dataclasses.replace(HUSKY, skills={**HUSKY.skills, "localization": skill2})
    probes, unplanned, _ = plan_probes(profile, [(0.0, 100.0)], [_spans("husky")], 1)
    # The shipped fix_frozen watches x and y: a stuck (one field) is no probe of it.
    assert [u.kind for u in unplanned] == ["stuck"]
    kinds = {p.fault.kind for p in probes for e in p.expected if e.monitor == "fix_frozen"}
    assert kinds == {"stuck", "stale"}
    stuck = next(
        p
        for p in probes
        if p.fault.kind == "stuck" and any(e.monitor == "fix_frozen" for e in p.expected)
    )
    assert stuck.fault.field == "lat_deg"  # north moves with the latitude
    window = next(e.window_s for e in stuck.expected if e.monitor == "fix_frozen")
    assert stuck.fault.duration_s >= window + 2.0


def test_a_background_without_the_signal_gets_no_probe_on_it() -> None:
    spans = [(0.0, 100.0), (0.0, 60.0)]
    present = [frozenset(HUSKY.signals), frozenset({"imu"})]
    probes, unplanned, _ = plan_probes(
        HUSKY, spans, [_spans("husky"), _spans("husky", 60.0)], 1, present
    )
    assert [u.kind for u in unplanned] == ["stuck"]  # fix_frozen's: x and y
    assert {p.fault.signal for p in probes if p.recording == 1} == {"imu"}
    only_imu = [frozenset({"imu"})]
    _, unplanned, _ = plan_probes(HUSKY, spans[1:], [_spans("husky", 60.0)], 1, only_imu)
    assert any("no recording has the topic of gps (/fix)" in u.reason for u in unplanned)


# --- gated rules: frozen probes go where the reference moves -------------------------------

_RATES = {"imu.wz_radps": (0.01, 0.05), "odom.vx_mps": (0.02, 0.3)}
"""zarco_mission's gated references: sample period [s] and min_motion."""


def _background(
    seed: int, end_s: float = 200.0
) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, list[tuple[float, float]]]]:
    """References with random moving and still stretches, and the moving ones (truth)."""
    rng = np.random.default_rng(seed)
    motion, truth = {}, {}
    for ref, (period, min_motion) in _RATES.items():
        t = np.arange(0.0, end_s, period)
        v = np.zeros(len(t))
        stretches, at, move = [], 0.0, bool(rng.integers(2))
        while at < end_s:
            length = float(rng.uniform(1.0, 25.0))
            if move:
                on = (t >= at) & (t < at + length)
                v[on] = rng.choice([-1.0, 1.0]) * min_motion * rng.uniform(1.05, 4.0)
                if on.any():
                    stretches.append((float(t[on][0]), float(t[on][-1])))
            at, move = at + length, not move
        motion[ref], truth[ref] = (t, v), stretches
    return motion, truth


def _gated(probes: tuple[Probe, ...]) -> list[tuple[Probe, Expected]]:
    return [(p, e) for p in probes for e in p.expected if e.gate is not None]


@pytest.mark.parametrize("seed", range(8))
def test_frozen_probes_are_planned_only_where_the_reference_moves(seed: int) -> None:
    motion, truth = _background(seed)
    probes, unplanned, _ = plan_probes(
        MISSION, [(0.0, 200.0)], [_spans("zarco_mission", 200.0)], 3, None, [motion]
    )
    gated = _gated(probes)
    for p, e in gated:
        assert e.gate is not None
        inside = [
            (a, b)
            for a, b in truth[e.gate.reference]
            if a <= p.fault.start_s and p.fault.end_s <= b
        ]
        assert inside, (p.fault.text, truth[e.gate.reference])
        assert p.fault.duration_s >= e.window_s  # long enough for the rule to raise
    frozen = {
        m.name
        for s in MISSION.skill_order()
        for pr in MISSION.skills[s].primitives
        for m in pr.monitors
        if m.rule == "frozen"
    }
    for name in frozen:  # each probed, or listed with its still reference
        probed = any(e.monitor == name for _, e in gated)
        listed = [u for u in unplanned if u.monitor == name and "never exceeds" in u.reason]
        assert probed or listed, name


def test_a_reference_that_never_moves_long_enough_is_not_planned_with_its_reason() -> None:
    t = np.arange(0.0, 100.0, 0.01)
    turns = np.where((t % 10.0) < 3.0, 0.2, 0.0)  # 3 s turns: under 2 s window + 2 s + pads
    motion = {"imu.wz_radps": (t, turns), "odom.vx_mps": (t, np.full(len(t), 1.0))}
    probes, unplanned, _ = plan_probes(
        MISSION, [(0.0, 100.0)], [_spans("zarco_mission")], 2, None, [motion]
    )
    assert not [p for p, e in _gated(probes) if e.monitor == "compass_frozen"]
    reasons = {u.kind: u.reason for u in unplanned if u.monitor == "compass_frozen"}
    assert set(reasons) == {"stuck", "stale"}
    assert reasons["stale"].startswith("the reference imu.wz_radps never exceeds 0.05 for ")
    assert "in this recording" in reasons["stale"]
    assert any(e.monitor == "gps1_frozen" for _, e in _gated(probes))  # the boat makes way
    # The same with the turns long enough: planned inside them.
    motion["imu.wz_radps"] = (t, np.where((t % 20.0) < 9.0, 0.2, 0.0))
    probes, unplanned, _ = plan_probes(
        MISSION, [(0.0, 100.0)], [_spans("zarco_mission")], 2, None, [motion]
    )
    compass = [p for p, e in _gated(probes) if e.monitor == "compass_frozen"]
    assert compass
    assert all(p.fault.start_s % 20.0 >= 0.5 and p.fault.end_s % 20.0 <= 8.5 for p in compass)
    assert not [u for u in unplanned if u.monitor == "compass_frozen"]


def test_a_recording_without_the_reference_gets_no_gated_probe() -> None:
    motion = {"imu.wz_radps": (np.zeros(0), np.zeros(0)), "odom.vx_mps": (np.zeros(0), np.zeros(0))}
    probes, unplanned, _ = plan_probes(
        MISSION, [(0.0, 100.0)], [_spans("zarco_mission")], 1, None, [motion]
    )
    assert _gated(probes) == []
    assert any(
        u.monitor == "compass_frozen" and "no recording has samples of the reference" in u.reason
        for u in unplanned
    )


def test_moving_spans_break_at_still_samples_nans_and_gaps() -> None:
    gate = Gate("imu.wz_radps", 0.05, 0.03)
    t = np.round(np.arange(0.0, 10.0, 0.01), 2)
    v = np.full(len(t), 0.1)
    v[(t >= 2.0) & (t < 3.0)] = 0.01  # still
    v[t == 5.0] = np.nan  # not known: not moving
    keep = ~((t > 7.0) & (t < 7.1))  # a 0.1 s gap, over max_age_s
    spans = moving_spans(t[keep], -v[keep], gate)  # the sign does not matter
    assert [(round(a, 2), round(b, 2)) for a, b in spans] == [
        (0.0, 1.99),
        (3.0, 4.99),
        (5.01, 7.0),
        (7.1, 9.99),
    ]
    assert moving_spans(np.zeros(0), np.zeros(0), gate) == []


_GATED = Expected(
    "localization",
    "heading",
    "compass_frozen",
    "frozen",
    2.05,
    30.0,
    Gate("imu.wz_radps", 0.05, 0.03),
)
_FROZEN_PROBE = Probe("f", parse_fault("compass.heading_deg:stuck@20+4.1"), (_GATED,))


def test_a_gated_miss_names_its_still_reference() -> None:
    t = np.arange(0.0, 60.0, 0.01)
    still = {"imu.wz_radps": (t, np.where(t < 15.0, 0.2, 0.0))}
    (o,), _ = judge(_FROZEN_PROBE, _doc(), [], still)
    assert o.status == "missed"
    assert "its reference imu.wz_radps was still over the fault" in o.reason
    assert "stayed inside its threshold" not in o.reason
    # A turn shorter than the window anywhere over the fault is still for the rule.
    short = {"imu.wz_radps": (t, np.where((t > 21.0) & (t < 22.5), 0.2, 0.0))}
    (o,), _ = judge(_FROZEN_PROBE, _doc(), [], short)
    assert "was still over the fault" in o.reason
    # Where it moved, the miss is the threshold's.
    moving = {"imu.wz_radps": (t, np.full(len(t), 0.2))}
    (o,), _ = judge(_FROZEN_PROBE, _doc(), [], moving)
    assert "stayed inside its threshold" in o.reason
    # Unknown motion: the old reason, nothing claimed about the reference.
    (o,), _ = judge(_FROZEN_PROBE, _doc(), [])
    assert "still" not in o.reason
    # Raised by another rule only, while the reference stood still: both said.
    other = _doc(("localization", "heading", "compass_vs_imu", 24.5, 26.0, "hardware"))
    (o,), _ = judge(_FROZEN_PROBE, other, [], still)
    assert "not by compass_frozen" in o.reason
    assert "imu.wz_radps was still" in o.reason
