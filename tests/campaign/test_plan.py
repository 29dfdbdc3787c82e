"""The campaign's plan: the expectation table, the probes per monitor, and the judge.

No recording is read here: the plan takes spans, the judge a JSON result built by hand.
"""

from __future__ import annotations

import dataclasses

import pytest

from safety_audit.campaign import (
    EXPECTATIONS,
    GOTO_EXPECTATIONS,
    Expected,
    Probe,
    expectation,
    known_rules,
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
    assert unplanned == ()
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
            assert n == times, (s, p, m, kind)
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
    assert [(u.monitor, u.reason) for u in unplanned] == [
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
    assert unplanned == ()
    kinds = {p.fault.kind for p in probes for e in p.expected if e.monitor == "fix_frozen"}
    assert kinds == {"stuck", "stale"}
    stuck = next(
        p
        for p in probes
        if p.fault.kind == "stuck" and any(e.monitor == "fix_frozen" for e in p.expected)
    )
    assert stuck.fault.field == "lat_deg"  # north moves with the latitude
    assert stuck.fault.duration_s >= 3.0 + 3.0


def test_a_background_without_the_signal_gets_no_probe_on_it() -> None:
    spans = [(0.0, 100.0), (0.0, 60.0)]
    present = [frozenset(HUSKY.signals), frozenset({"imu"})]
    probes, unplanned, _ = plan_probes(
        HUSKY, spans, [_spans("husky"), _spans("husky", 60.0)], 1, present
    )
    assert unplanned == ()
    assert {p.fault.signal for p in probes if p.recording == 1} == {"imu"}
    only_imu = [frozenset({"imu"})]
    _, unplanned, _ = plan_probes(HUSKY, spans[1:], [_spans("husky", 60.0)], 1, only_imu)
    assert any("no recording has the topic of gps (/fix)" in u.reason for u in unplanned)
