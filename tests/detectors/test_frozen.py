"""The frozen rule: a value that keeps publishing but stops changing while a reference moves.

Three layers. The numerics (``rules.frozen``) against a per-sample oracle written here with
plain Python loops, over generated signals (random walks, steps, stuck stretches, NaN runs,
gaps, a reference that stops and starts, goes NaN or silent), and the raise-time bound the
profiles document (``window_s + confirm_s`` plus one period). The profile keys: every bad value
is refused naming its key path. And real backgrounds: ``safety-audit inject`` freezes the
Husky's fix in robot_localization's test1.bag and the Zarco fixes and compass in the shipped
nominal sample; each freeze is found within the rule's window plus 2 s, with its unit, and the
untouched recordings raise no frozen fault. A gap in the reference is UNKNOWN, never a score.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
import yaml

from safety_audit.detectors import FaultRecord, rules
from safety_audit.errors import ConfigError
from safety_audit.inject import inject, parse_fault
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import (
    MonitorSpec,
    Profile,
    load_profile,
    parse_profile,
    read_profile_text,
)

ROOT = Path(__file__).resolve().parents[2]
REALDATA = ROOT.parent / "shared" / "realdata"
TEST1 = REALDATA / "ros1" / "robot_localization" / "test1.bag"
NOMINAL = ROOT / "sample_logs" / "zarco_nominal.mcap"
NS = 1_000_000_000
SLACK_S = 2.0
"""The issue's budget: a freeze is found within the rule's window plus this. [s]"""

Ints = npt.NDArray[np.int64]
Floats = npt.NDArray[np.float64]


# --- the oracle --------------------------------------------------------------------------------


def oracle_masks(
    t: Ints,
    cols: list[Floats],
    tr: Ints,
    ref: Floats,
    *,
    window_s: float,
    tolerance: float,
    min_motion: float,
    max_age_s: float,
    wrap: float | None = None,
    max_gap_s: float | None = None,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_], Floats, list[int]]:
    """Per sample, by loops: bad, valid, the reference motion and the window's first index."""
    w, age = round(window_s * NS), round(max_age_s * NS)
    if wrap is not None:
        cols = [np.asarray(unwrap_loop(c, wrap)) for c in cols]
    n = len(t)
    bad, valid = np.zeros(n, bool), np.zeros(n, bool)
    motion = np.full(n, np.nan)
    firsts: list[int] = []
    for i in range(n):
        before = [j for j in range(n) if t[j] <= t[i] - w]
        first = before[-1] if before else 0
        firsts.append(first)
        idx = range(first, i + 1)
        covered = bool(before) and all(all(math.isfinite(c[j]) for c in cols) for j in idx)
        if max_gap_s is not None:
            gap = round(max_gap_s * NS)
            covered = covered and all(t[j] - t[j - 1] <= gap for j in range(first + 1, i + 1))
        spreads = [max(c[j] for j in idx) - min(c[j] for j in idx) for c in cols] if covered else []
        spread = math.hypot(*spreads) if covered else math.nan
        r_at = [k for k in range(len(tr)) if tr[k] <= t[i]]
        r_before = [k for k in range(len(tr)) if tr[k] <= t[i] - w]
        ref_ok = bool(r_at) and bool(r_before)
        if ref_ok:
            lo, hi = r_before[-1], r_at[-1]
            ks = range(lo, hi + 1)
            ref_ok = (
                t[i] - tr[hi] <= age
                and all(math.isfinite(ref[k]) for k in ks)
                and all(tr[k] - tr[k - 1] <= age for k in range(lo + 1, hi + 1))
            )
            if ref_ok and all(abs(ref[k]) >= min_motion for k in ks):
                motion[i] = sum(abs(ref[k]) for k in ks) / len(ks)
        bad[i] = covered and bool(np.isfinite(motion[i])) and spread <= tolerance
        valid[i] = bad[i] or (covered and spread > tolerance)
    return bad, valid, motion, firsts


def unwrap_loop(x: Floats, period: float) -> list[float]:
    out, last, acc = [], None, 0.0
    for v in x:
        if not math.isfinite(v):
            out.append(math.nan)
            continue
        if last is None:
            acc = v
        else:
            acc += (v - last + period / 2) % period - period / 2
        last = v
        out.append(acc)
    return out


def expected(t: Ints, cols: list[Floats], tr: Ints, ref: Floats, **kw: Any) -> list[rules.Episode]:
    confirm, heal = kw.pop("confirm_s"), kw.pop("heal_s")
    bad, valid, motion, firsts = oracle_masks(t, cols, tr, ref, **kw)
    gap = kw.get("max_gap_s")
    found = rules.episodes(
        t,
        bad,
        confirm_ns=round(confirm * NS),
        heal_ns=round(heal * NS),
        valid=valid,
        severity=motion,
        max_gap_ns=None if gap is None else round(gap * NS),
    )
    index = {int(v): k for k, v in reversed(list(enumerate(t)))}
    return [
        rules.Episode(e.start_ns, e.end_ns, int(t[firsts[index[e.onset_ns]]]), e.peak)
        for e in found
    ]


def run(t: Ints, cols: list[Floats], tr: Ints, ref: Floats, **kw: Any) -> list[rules.Episode]:
    y = cols[1] if len(cols) > 1 else None
    return rules.frozen(t, cols[0], tr, ref, y=y, **kw)


def same(a: list[rules.Episode], b: list[rules.Episode]) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if (x.start_ns, x.end_ns, x.onset_ns) != (y.start_ns, y.end_ns, y.onset_ns):
            return False
        if not (x.peak == pytest.approx(y.peak) or (math.isnan(x.peak) and math.isnan(y.peak))):
            return False
    return True


# --- generated signals -------------------------------------------------------------------------


def times(rng: np.random.Generator, n: int, period_s: float, jitter: float = 0.2) -> Ints:
    steps = period_s * (1 + jitter * rng.uniform(-1, 1, n))
    return np.cumsum(np.round(steps * NS)).astype(np.int64)


def value(rng: np.random.Generator, n: int, kind: str) -> Floats:
    """A watched value of one class: a walk, steps, stuck stretches, NaN runs."""
    if kind == "walk":
        x = np.cumsum(rng.normal(0, 0.3, n))
    elif kind == "steps":
        x = np.repeat(rng.normal(0, 3, n // 7 + 1), 7)[:n]
    else:
        x = np.cumsum(rng.normal(0.2, 0.1, n))
    for _ in range(rng.integers(0, 3)):  # stuck stretches
        a = int(rng.integers(0, n))
        x[a : a + int(rng.integers(5, 60))] = x[a]
    if kind in ("nan", "steps"):
        for _ in range(rng.integers(1, 4)):
            a = int(rng.integers(0, n))
            x[a : a + int(rng.integers(1, 6))] = np.nan
    return x


def reference(rng: np.random.Generator, n: int) -> Floats:
    """A reference that stops and starts, and now and then goes NaN."""
    r = np.repeat(rng.choice([0.0, 0.1, 0.5, 1.0, -0.8], n // 10 + 1), 10)[:n]
    r = r + rng.normal(0, 0.02, n)
    for _ in range(rng.integers(0, 3)):
        a = int(rng.integers(0, n))
        r[a : a + int(rng.integers(1, 5))] = np.nan
    return r


def with_gaps(rng: np.random.Generator, t: Ints, x: Floats) -> tuple[Ints, Floats]:
    keep = np.ones(len(t), bool)
    for _ in range(rng.integers(0, 3)):
        a = int(rng.integers(0, len(t)))
        keep[a : a + int(rng.integers(2, 15))] = False
    return t[keep], x[keep]


KINDS = ("walk", "steps", "stuck", "nan")


@pytest.mark.parametrize("seed", range(40))
def test_matches_the_oracle_on_generated_signals(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 120))
    kind = KINDS[seed % len(KINDS)]
    t, x = with_gaps(rng, times(rng, n, 0.1), value(rng, n, kind))
    cols = [x] if seed % 3 else [x, value(rng, n, "walk")[: len(x)]]
    m = int(rng.integers(10, 150))
    tr, ref = with_gaps(rng, times(rng, m, 0.07), reference(rng, m))
    kw: dict[str, Any] = {
        "window_s": float(rng.choice([0.3, 1.0, 2.5])),
        "tolerance": float(rng.choice([0.05, 0.5, 2.0])),
        "min_motion": float(rng.choice([0.05, 0.3])),
        "max_age_s": float(rng.choice([0.1, 0.3, 1.0])),
        "confirm_s": float(rng.choice([0.0, 0.3])),
        "heal_s": float(rng.choice([0.0, 0.5])),
        "max_gap_s": None if seed % 2 else 0.35,
        "wrap": 360.0 if seed % 5 == 0 else None,
    }
    if kw["wrap"] is not None:
        cols = [np.where(np.isfinite(c), (c * 40 + 180) % 360 - 180, np.nan) for c in cols]
    got = run(t, cols, tr, ref, **kw)
    want = expected(t, cols, tr, ref, **kw)
    assert same(got, want), (got, want)


@pytest.mark.parametrize("seed", range(25))
def test_a_freeze_while_moving_is_raised_within_the_window_and_one_period(seed: int) -> None:
    """The documented raise time: window_s + confirm_s and at most a period per step later."""
    rng = np.random.default_rng(100 + seed)
    period, window = 0.1, float(rng.uniform(1.0, 5.0))
    confirm = float(rng.choice([0.0, 0.5]))
    n = 600
    t = times(rng, n, period, jitter=0.1)
    x = np.cumsum(rng.uniform(0.05, 0.15, n))  # moves at about 1 unit/s
    a = int(rng.integers(50, 300))
    length = int((window + confirm) / period) + int(rng.integers(5, 100))
    x[a : a + length] = x[a]
    tr = times(rng, 2 * n, period / 2, jitter=0.1)
    ref = np.full(len(tr), 1.0)
    found = rules.frozen(
        t, x, tr, ref, window_s=window, tolerance=0.01, min_motion=0.3, max_age_s=0.2,
        confirm_s=confirm, heal_s=0.0, max_gap_s=0.3,
    )  # fmt: skip
    assert len(found) == 1
    ep = found[0]
    frozen_at = int(t[a])
    assert frozen_at + round((window + confirm) * NS) <= ep.start_ns
    steps = 2 if confirm else 1  # the window's first bad sample, then confirm's first sample
    assert ep.start_ns <= frozen_at + round((window + confirm + steps * 1.1 * period) * NS)
    # The first bad sample's window starts with the freeze (within a period: a sample time).
    assert frozen_at <= ep.onset_ns <= frozen_at + round(1.1 * period * NS)
    assert ep.end_ns == int(t[a + length])  # heals as it moves
    assert ep.peak == pytest.approx(1.0)


@pytest.mark.parametrize("seed", range(10))
def test_a_moving_value_never_raises(seed: int) -> None:
    """Control: a value that changes by more than the tolerance in every window, any reference."""
    rng = np.random.default_rng(200 + seed)
    t = times(rng, 400, 0.1)
    x = np.cumsum(rng.uniform(0.3, 1.0, 400) * rng.choice([-1, 1], 400))
    tr = times(rng, 400, 0.1)
    ref = reference(rng, 400)
    found = rules.frozen(
        t, x, tr, ref, window_s=2.0, tolerance=0.25, min_motion=0.05, max_age_s=0.5,
        confirm_s=0.0, heal_s=0.0,
    )  # fmt: skip
    assert found == []


def grid(seconds: float, period: float) -> Ints:
    return (np.arange(0, seconds, period) * NS).round().astype(np.int64)


def test_a_still_reference_neither_raises_nor_heals() -> None:
    t = grid(60, 0.1)
    x = np.arange(len(t), dtype=np.float64) * 0.1
    x[100:500] = x[100]  # frozen 10-50 s
    tr = grid(60, 0.1)
    ref = np.ones(len(tr))
    ref[200:300] = 0.0  # stops 20-30 s: the fault raised at 15 s stays
    ref[50:60] = 0.0
    kw: dict[str, Any] = {"window_s": 5.0, "tolerance": 0.05, "min_motion": 0.3, "max_age_s": 0.3}
    found = rules.frozen(t, x, tr, ref, confirm_s=0, heal_s=0, **kw)
    assert [(e.start_ns / NS, e.end_ns and e.end_ns / NS) for e in found] == [(15.0, 50.0)]
    ref_all_still = np.zeros(len(tr))
    assert rules.frozen(t, x, tr, ref_all_still, confirm_s=0, heal_s=0, **kw) == []


@pytest.mark.parametrize("hole", ["nan", "silent", "absent"])
def test_a_missing_reference_never_raises_and_never_heals(hole: str) -> None:
    t = grid(60, 0.1)
    x = np.arange(len(t), dtype=np.float64) * 0.1
    x[100:] = x[100]  # frozen from 10 s to the end
    tr = grid(60, 0.1)
    ref = np.ones(len(tr))
    if hole == "nan":
        ref[:] = np.nan
        ref[100:160] = 1.0  # known 10-16 s only: raised at 15 s
    elif hole == "silent":
        tr, ref = tr[tr < 16 * NS], ref[tr < 16 * NS]
    else:
        tr, ref = tr[:0], ref[:0]
    kw: dict[str, Any] = {"window_s": 5.0, "tolerance": 0.05, "min_motion": 0.3, "max_age_s": 0.3}
    found = rules.frozen(t, x, tr, ref, confirm_s=0, heal_s=0, **kw)
    if hole == "absent":
        assert found == []
    else:  # raised while it was known, never healed by the hole after
        assert [(e.start_ns / NS, e.end_ns) for e in found] == [(15.0, None)]


def test_a_heading_turning_through_north_is_not_frozen_and_one_stuck_is() -> None:
    t = grid(40, 0.05)
    heading = np.asarray((170.0 + 3.0 * t / NS + 180) % 360 - 180, dtype=np.float64)  # +-180
    tr = grid(40, 0.01)
    rate = np.full(len(tr), math.radians(3.0))
    kw: dict[str, Any] = {
        "window_s": 2.0,
        "tolerance": 1.0,
        "min_motion": 0.05,
        "max_age_s": 0.03,
        "wrap": 360.0,
    }
    assert rules.frozen(t, heading, tr, rate, confirm_s=0, heal_s=1, **kw) == []
    stuck = heading.copy()
    stuck[200:400] = stuck[200]  # 10-20 s
    found = rules.frozen(t, stuck, tr, rate, confirm_s=0, heal_s=1, **kw)
    assert len(found) == 1
    # Frozen from 10 s, or from the samples within 1 deg of it: raised about 2 s later.
    assert 11.5 <= found[0].start_ns / NS <= 12.1
    # Without wrap the crossing itself reads as 360 deg of change: still never frozen.
    assert rules.frozen(t, heading, tr, rate, confirm_s=0, heal_s=1, **{**kw, "wrap": None}) == []


@pytest.mark.parametrize(
    "bad",
    [{"window_s": 0.0}, {"tolerance": 0.0}, {"min_motion": -1.0}, {"max_age_s": math.nan}],
)
def test_bad_numbers_are_refused(bad: dict[str, float]) -> None:
    t = grid(5, 0.1)
    kw: dict[str, Any] = {
        "window_s": 1.0,
        "tolerance": 0.1,
        "min_motion": 0.1,
        "max_age_s": 0.3,
        "confirm_s": 0.0,
        "heal_s": 0.0,
    }
    with pytest.raises(ValueError, match="must be"):
        rules.frozen(t, np.zeros(len(t)), t, np.ones(len(t)), **{**kw, **bad})


# --- profile keys ------------------------------------------------------------------------------

HUSKY_MON = "skills.localization.primitives.gnss.monitors"


def husky_doc() -> dict[str, Any]:
    doc: dict[str, Any] = yaml.safe_load(read_profile_text("husky")[0])
    return doc


def fix_frozen(doc: dict[str, Any]) -> tuple[int, dict[str, Any]]:
    mons = doc["skills"]["localization"]["primitives"]["gnss"]["monitors"]
    i = next(k for k, m in enumerate(mons) if m.get("rule") == "frozen")
    return i, mons[i]


@pytest.mark.parametrize(
    ("change", "key", "words"),
    [
        ({"tolerance": 0}, "tolerance", "> 0"),
        ({"tolerance": -0.5}, "tolerance", "> 0"),
        ({"window_s": 0}, "window_s", "> 0"),
        ({"window_s": 0.8}, "window_s", "at least 3 periods of 'gps'"),
        ({"min_motion": 0}, "min_motion", "> 0"),
        ({"max_age_s": 0}, "max_age_s", "> 0"),
        ({"wrap": -360}, "wrap", "> 0"),
        ({"reference": "odom"}, "reference", "signal.column"),
        ({"reference": "wheels.vx_mps"}, "reference", "which signals does not declare"),
        ({"reference": "odom.speed"}, "reference", "has no column"),
        ({"reference": "gps.alt_m"}, "reference", "another signal than x's"),
        ({"y": "odom.vx_mps"}, "y", "a column of x's signal 'gps'"),
        ({"reference": None}, "reference", "missing"),
        ({"tolerance": None}, "tolerance", "missing"),
        ({"window_s": None}, "window_s", "missing"),
    ],
)
def test_bad_keys_are_refused_naming_the_key_path(
    change: dict[str, Any], key: str, words: str
) -> None:
    doc = husky_doc()
    i, mon = fix_frozen(doc)
    for k, v in change.items():
        if v is None:
            del mon[k]
        else:
            mon[k] = v
    with pytest.raises(ConfigError) as caught:
        parse_profile(yaml.safe_dump(doc))
    message = str(caught.value)
    assert f"{HUSKY_MON}[{i}].{key}" in message, message
    assert words in message, message


def test_the_shipped_monitors() -> None:
    def frozen_monitors(profile: Profile) -> dict[str, MonitorSpec]:
        return {
            f"{s.name}.{p.name}.{m.name}": m
            for s in profile.skills.values()
            for p in s.primitives
            for m in p.monitors
            if m.rule == "frozen"
        }

    husky = frozen_monitors(load_profile("husky"))
    assert set(husky) == {"localization.gnss.fix_frozen"}
    mission = frozen_monitors(load_profile("zarco_mission"))
    assert set(mission) == {
        "localization.gnss.gps1_frozen",
        "localization.gnss.gps2_frozen",
        "localization.heading.compass_frozen",
    }
    assert mission["localization.heading.compass_frozen"].refs["reference"] == ("imu", "wz_radps")
    for mon in [*husky.values(), *mission.values()]:
        p = mon.params
        # The motion the reference vouches for over the window is at least 3x the tolerance
        # (the compass's in degrees: its reference is in rad/s).
        scale = 180 / math.pi if mon.refs["x"][1] == "heading_deg" else 1.0
        assert p["min_motion"] * scale * p["window_s"] >= 3 * p["tolerance"], mon.name


# --- real backgrounds --------------------------------------------------------------------------


def frozen_faults(result: AuditResult) -> list[FaultRecord]:
    return [f for f in result.detection.faults if f.rule.endswith("_frozen")]


def injected(src: Path, tmp: Path, profile: Profile, *faults: str) -> AuditResult:
    out = tmp / f"x{src.suffix}"
    inject(src, out, [parse_fault(f) for f in faults], profile)
    return audit(out, profile, progress=False)


def at(result: AuditResult, ns: int) -> float:
    return (ns - result.signals.start_ns) / NS


@pytest.fixture(scope="module")
def husky_bag() -> Path:
    if not (REALDATA / "SOURCES.md").is_file():
        pytest.skip(f"real recordings not available at {REALDATA}")
    return TEST1


@pytest.fixture(scope="module")
def husky_frozen(husky_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> AuditResult:
    """test1.bag with its fix frozen three times for 30 s while the robot drives at 1 m/s."""
    tmp = tmp_path_factory.mktemp("husky")
    faults = ("gps:stale@20+30", "gps:stuck@150+30", "gps:stale@270+30")
    return injected(husky_bag, tmp, load_profile("husky"), *faults)


def test_husky_untouched_raises_no_frozen_fault(husky_bag: Path) -> None:
    result = audit(husky_bag, load_profile("husky"), progress=False)
    assert frozen_faults(result) == []
    assert result.verdict.assessable


@pytest.mark.parametrize("start", [20.0, 150.0, 270.0])
def test_husky_a_frozen_fix_is_found_within_the_window_plus_2s(
    husky_frozen: AuditResult, start: float
) -> None:
    mon = next(
        m for m in load_profile("husky").skills["localization"].primitive("gnss").monitors
        if m.rule == "frozen"
    )  # fmt: skip
    budget = mon.params["window_s"] + mon.confirm_s + SLACK_S
    found = [f for f in frozen_faults(husky_frozen) if start <= at(husky_frozen, f.raised_ns)]
    first = min(found, key=lambda f: f.raised_ns)
    assert (first.skill, first.primitive, first.rule) == ("localization", "gnss", "fix_frozen")
    assert at(husky_frozen, first.raised_ns) - start <= budget
    assert first.cleared_ns is not None
    assert start + 30 <= at(husky_frozen, first.cleared_ns) <= start + 30 + 2 * mon.heal_s + 1
    assert float(first.evidence["peak"]) >= 0.3  # the wheels drove while the fix stood still


def test_husky_a_frozen_fix_while_the_odometry_is_lost_is_unknown_not_high(
    husky_bag: Path, tmp_path: Path
) -> None:
    """A gap in the reference is not "not moving": no frozen fault, and the GNSS is UNKNOWN."""
    profile = load_profile("husky")
    result = injected(husky_bag, tmp_path, profile, "gps:stale@100+30", "odom:dropout@95+40")
    assert [f for f in frozen_faults(result) if at(result, f.raised_ns) < 135] == []
    gnss = [u for u in result.detection.unknown if u.primitive == "gnss"]
    # UNKNOWN from the odometry's last sample to the fix's jump back at 130 s (a known fault).
    assert any(
        at(result, u.start_ns) <= 96 and at(result, u.end_ns) >= 129.9 and "odom" in u.reason
        for u in gnss
    ), gnss
    scores = result.scores.primitives["localization.gnss"]
    t_s = (result.scores.primitives.t_ns - result.signals.start_ns) / NS
    rows = np.searchsorted(t_s, np.arange(96.0, 129.9, 0.5), side="right") - 1  # steps
    assert np.isnan(scores[rows]).all()  # UNKNOWN, never a score (High)
    assert not result.verdict.assessable


@pytest.fixture(scope="module")
def zarco() -> Callable[..., AuditResult]:
    profile = load_profile("zarco_mission")

    def get(tmp: Path, *faults: str) -> AuditResult:
        return injected(NOMINAL, tmp, profile, *faults)

    return get


def test_zarco_nominal_raises_no_frozen_fault() -> None:
    result = audit(NOMINAL, load_profile("zarco_mission"), progress=False)
    assert frozen_faults(result) == []


@pytest.mark.parametrize(
    ("fault", "rule", "unit"),
    [
        ("gps1:stale@30+30", "gps1_frozen", "gnss.gps1"),
        ("gps2:stuck@40+30", "gps2_frozen", "gnss.gps2"),
        # The boat turns 90.6-95.9 s (the IMU at 0.05 rad/s or more): frozen in the turn.
        ("compass.heading_deg:stuck@90.5+5", "compass_frozen", "heading.compass"),
        ("compass:stale@2.5+6", "compass_frozen", "heading.compass"),
    ],
)
def test_zarco_a_freeze_is_found_within_the_window_plus_2s(
    zarco: Callable[..., AuditResult], tmp_path: Path, fault: str, rule: str, unit: str
) -> None:
    result = zarco(tmp_path, fault)
    start = parse_fault(fault).start_s
    mon = next(
        m for p in result.profile.skills["localization"].primitives for m in p.monitors
        if m.name == rule
    )  # fmt: skip
    found = [f for f in frozen_faults(result) if f.rule == rule]
    assert len(found) == 1, frozen_faults(result)
    assert found[0].unit == unit
    delay = at(result, found[0].raised_ns) - start
    assert 0 <= delay <= mon.params["window_s"] + mon.confirm_s + SLACK_S
    assert [f.rule for f in frozen_faults(result)] == [rule]  # the other receiver is quiet


def test_zarco_a_compass_frozen_on_a_straight_leg_is_not_a_frozen_fault(
    zarco: Callable[..., AuditResult], tmp_path: Path
) -> None:
    """Control: the boat holds its heading 20-80 s; a constant compass there is right."""
    result = zarco(tmp_path, "compass.heading_deg:stuck@40+20")
    assert frozen_faults(result) == []
    assert not [u for u in result.detection.unknown if u.primitive == "heading"]
