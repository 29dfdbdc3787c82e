"""The generic rules on synthetic signals with a known truth, plus properties of the core."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safety_audit.detectors.rules import (
    Episode,
    cross_check,
    distance_check,
    episodes,
    floor,
    hold,
    latlon_to_local,
    limit,
    rate_of_change,
    tracking,
    trend,
    unknown_intervals,
    watchdog,
)

NS = 1_000_000_000
MS = 1_000_000
SEEDS = (0, 1, 2, 3)
PERIOD_NS = 100 * MS  # 10 Hz unless told


def grid(duration_s: float, period_ns: int = PERIOD_NS, start_ns: int = 0) -> np.ndarray:
    """Sample times every ``period_ns`` over ``duration_s``, int64 nanoseconds."""
    n = round(duration_s * NS / period_ns)
    return start_ns + np.arange(n, dtype=np.int64) * period_ns


def s(t_ns: int | None) -> float:
    assert t_ns is not None
    return t_ns / NS


def noise(seed: int, n: int, sigma: float) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, sigma, n)


def assert_well_formed(eps: list[Episode], confirm_ns: int = 0) -> None:
    for ep in eps:
        assert ep.start_ns - ep.onset_ns >= confirm_ns
        assert ep.end_ns is None or ep.end_ns >= ep.start_ns
    for a, b in itertools.pairwise(eps):
        assert a.end_ns is not None
        assert b.onset_ns >= a.end_ns


# --- reference implementation of episodes: one sample at a time ----------------------------


def reference_episodes(
    t: list[int],
    bad: list[bool],
    valid: list[bool],
    severity: list[float],
    confirm: int,
    heal: int,
    max_gap: int | None,
) -> list[Episode]:
    out: list[Episode] = []
    active = False
    run_state: str | None = None
    run_t0 = 0
    prev_t: int | None = None
    streak_peak = -math.inf
    start = onset = 0
    peak = -math.inf
    for ti, b, v, sev in zip(t, bad, valid, severity, strict=True):
        state = "invalid" if not v else ("bad" if b else "good")
        gap = max_gap is not None and prev_t is not None and ti - prev_t > max_gap
        if state != run_state or gap:
            run_state, run_t0, streak_peak = state, ti, -math.inf
        prev_t = ti
        if state == "bad":
            streak_peak = max(streak_peak, sev)
        if not active:
            if state == "bad" and ti - run_t0 >= confirm:
                active, onset, start, peak = True, run_t0, ti, streak_peak
        elif state == "bad":
            peak = max(peak, sev)
        elif state == "good" and ti - run_t0 >= heal:
            out.append(Episode(start, ti, onset, peak))
            active = False
    if active:
        out.append(Episode(start, None, onset, peak))
    return out


samples = st.lists(
    st.tuples(
        st.integers(0, 4),  # time step, ties allowed
        st.booleans(),  # bad
        st.sampled_from([True, True, True, False]),  # valid
        st.integers(0, 9),  # severity
    ),
    max_size=40,
)


@settings(max_examples=400, deadline=None)
@given(
    rows=samples,
    confirm=st.integers(0, 8),
    heal=st.integers(0, 8),
    max_gap=st.one_of(st.none(), st.integers(1, 4)),
)
def test_episodes_match_the_reference(
    rows: list[tuple[int, bool, bool, int]], confirm: int, heal: int, max_gap: int | None
) -> None:
    t = np.cumsum([r[0] for r in rows], dtype=np.int64)
    bad = [r[1] for r in rows]
    valid = [r[2] for r in rows]
    sev = [float(r[3]) for r in rows]
    got = episodes(
        t,
        np.asarray(bad, dtype=bool),
        confirm_ns=confirm,
        heal_ns=heal,
        valid=np.asarray(valid, dtype=bool),
        severity=np.asarray(sev),
        max_gap_ns=max_gap,
    )
    assert got == reference_episodes([int(x) for x in t], bad, valid, sev, confirm, heal, max_gap)


@settings(max_examples=200, deadline=None)
@given(rows=samples, confirm=st.integers(0, 8), heal=st.integers(0, 8), cut=st.integers(0, 80))
def test_episodes_properties(
    rows: list[tuple[int, bool, bool, int]], confirm: int, heal: int, cut: int
) -> None:
    t = np.cumsum([r[0] for r in rows], dtype=np.int64)
    bad = np.asarray([r[1] for r in rows], dtype=bool)
    valid = np.asarray([r[2] for r in rows], dtype=bool)
    got = episodes(t, bad, confirm_ns=confirm, heal_ns=heal, valid=valid)
    assert_well_formed(got, confirm)
    assert all(ep.end_ns is not None for ep in got[:-1])
    # Every episode's onset and start are valid bad samples.
    bad_times = set(t[bad & valid].tolist())
    assert all(ep.onset_ns in bad_times and ep.start_ns in bad_times for ep in got)
    assert episodes(t, np.zeros(len(t), bool), confirm_ns=confirm, heal_ns=heal) == []
    assert episodes(t, bad, confirm_ns=confirm, heal_ns=heal, valid=np.zeros(len(t), bool)) == []
    # end_ns is the same as dropping the later samples.
    keep = t <= cut
    assert episodes(t, bad, confirm_ns=confirm, heal_ns=heal, valid=valid, end_ns=cut) == (
        episodes(t[keep], bad[keep], confirm_ns=confirm, heal_ns=heal, valid=valid[keep])
    )


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x=st.lists(st.floats(-10, 10) | st.just(math.nan), max_size=40),
    confirm=st.integers(0, 3),
    heal=st.integers(0, 3),
)
def test_limit_properties(x: list[float], confirm: int, heal: int) -> None:
    t = grid(len(x) / 10)
    vals = np.asarray(x, dtype=np.float64)
    got = limit(t, vals, lo=-5.0, hi=5.0, confirm_s=confirm / 10, heal_s=heal / 10)
    assert_well_formed(got, confirm * PERIOD_NS)
    for ep in got:
        assert ep.peak > 0
        end = len(t) if ep.end_ns is None else int(np.searchsorted(t, ep.end_ns))
        inside = vals[int(np.searchsorted(t, ep.onset_ns)) : end]
        assert ep.peak == pytest.approx(np.nanmax(np.abs(inside)) - 5.0)


# --- episodes: the core, by hand ------------------------------------------------------------


def test_episodes_empty_and_one_sample() -> None:
    empty = np.zeros(0, dtype=np.int64)
    assert episodes(empty, np.zeros(0, bool), confirm_ns=0, heal_ns=0) == []
    one = np.asarray([5 * NS])
    assert episodes(one, np.asarray([True]), confirm_ns=1, heal_ns=0) == []
    assert episodes(one, np.asarray([True]), confirm_ns=0, heal_ns=0) == [
        Episode(5 * NS, None, 5 * NS, 0.0)
    ]
    assert (
        episodes(one, np.asarray([True]), confirm_ns=0, heal_ns=0, valid=np.asarray([False])) == []
    )


def test_single_spike_needs_confirm_zero() -> None:
    t = grid(10.0)
    bad = np.zeros(len(t), bool)
    bad[50] = True
    sev = np.where(bad, 7.0, 0.0)
    assert episodes(t, bad, confirm_ns=PERIOD_NS // 2, heal_ns=0) == []
    assert episodes(t, bad, confirm_ns=0, heal_ns=0, severity=sev) == [
        Episode(int(t[50]), int(t[51]), int(t[50]), 7.0)
    ]


def test_confirm_and_heal_are_measured_between_samples() -> None:
    t = grid(10.0)
    bad = (t >= 2 * NS) & (t < 5 * NS)
    eps = episodes(t, bad, confirm_ns=NS, heal_ns=NS // 2)
    assert eps == [Episode(3 * NS, 5 * NS + NS // 2, 2 * NS, 0.0)]
    # Held 0.9 s (2.0 to 2.9 s): short of a one-second confirm.
    assert episodes(t, (t >= 2 * NS) & (t < 3 * NS), confirm_ns=NS, heal_ns=0) == []


def test_fault_at_first_and_last_sample() -> None:
    t = grid(10.0)
    bad = (t < 2 * NS) | (t >= 8 * NS)
    eps = episodes(t, bad, confirm_ns=NS, heal_ns=NS)
    assert eps == [Episode(NS, 3 * NS, 0, 0.0), Episode(9 * NS, None, 8 * NS, 0.0)]
    # end_ns cuts the observation: the second streak is too short by then.
    assert episodes(t, bad, confirm_ns=NS, heal_ns=NS, end_ns=8_500 * MS) == eps[:1]


def test_invalid_sample_interrupts_streaks_and_never_heals() -> None:
    t = grid(10.0)
    bad = (t >= 1 * NS) & (t < 3 * NS)
    valid = np.ones(len(t), bool)
    valid[15] = False  # 1.5 s: cuts the streak before a one-second confirm
    eps = episodes(t, bad, confirm_ns=NS, heal_ns=0, valid=valid)
    assert eps == [Episode(int(t[16]) + NS, 3 * NS, int(t[16]), 0.0)]
    # An active fault over an invalid stretch stays active; good samples on both sides do not
    # add up to healing.
    bad = (t >= 1 * NS) & (t < 3 * NS)
    valid = np.ones(len(t), bool)
    valid[(t >= 3_500 * MS) & (t < 6 * NS)] = False
    eps = episodes(t, bad, confirm_ns=0, heal_ns=NS, valid=valid)
    assert eps == [Episode(NS, 7 * NS, NS, 0.0)]  # healed a second after 6.0 s, not at 4.0 s
    # All invalid: nothing, whatever bad says.
    assert (
        episodes(t, np.ones(len(t), bool), confirm_ns=0, heal_ns=0, valid=np.zeros(len(t), bool))
        == []
    )


def test_max_gap_breaks_a_streak_only_when_exceeded() -> None:
    t = np.asarray([0, 1, 2, 5, 6], dtype=np.int64) * NS
    bad = np.ones(5, bool)
    assert episodes(t, bad, confirm_ns=4 * NS, heal_ns=0, max_gap_ns=3 * NS) == [
        Episode(5 * NS, None, 0, 0.0)
    ]  # a gap exactly max_gap does not break
    assert episodes(t, bad, confirm_ns=4 * NS, heal_ns=0, max_gap_ns=3 * NS - 1) == []


def test_episodes_reject_bad_input() -> None:
    t = grid(1.0)
    with pytest.raises(ValueError, match="sorted"):
        episodes(t[::-1], np.zeros(len(t), bool), confirm_ns=0, heal_ns=0)
    with pytest.raises(ValueError, match="shape"):
        episodes(t, np.zeros(3, bool), confirm_ns=0, heal_ns=0)
    with pytest.raises(ValueError, match=">= 0"):
        episodes(t, np.zeros(len(t), bool), confirm_ns=-1, heal_ns=0)


def test_an_hour_of_noisy_samples_is_fast() -> None:
    t = grid(3600.0, period_ns=10 * MS)  # 360k samples
    x = noise(0, len(t), 1.0)
    begin = time.perf_counter()
    eps = limit(t, x, hi=2.0, confirm_s=0.2, heal_s=0.2)
    assert time.perf_counter() - begin < 2.0
    assert eps == []  # 20 consecutive samples above 2σ: never by chance
    assert len(episodes(t, x > 2.0, confirm_ns=0, heal_ns=0)) > 1000


# --- edge cases shared by the threshold rules -----------------------------------------------


def run_rule(
    name: str, t: np.ndarray, x: np.ndarray, confirm_s: float, heal_s: float
) -> list[Episode]:
    """Each threshold rule with ``x`` as its quantity, alarm above 1 (floor: below -1)."""
    zeros = np.zeros(len(t))
    if name == "limit":
        return limit(t, x, hi=1.0, confirm_s=confirm_s, heal_s=heal_s)
    if name == "floor":
        return floor(t, -x, minimum=-1.0, confirm_s=confirm_s, heal_s=heal_s)
    kw = {"tolerance": 1.0, "confirm_s": confirm_s, "heal_s": heal_s, "max_age_s": 0.15}
    if name == "cross_check":
        return cross_check(t, x, t, zeros, **kw)
    if name == "distance_check":
        return distance_check(t, zeros, x, t, zeros, zeros, **kw)
    assert name == "tracking"
    return tracking(t, zeros, t, x, **kw)


THRESHOLD_RULES = ("limit", "floor", "cross_check", "distance_check", "tracking")


@pytest.mark.parametrize("name", THRESHOLD_RULES)
def test_threshold_rules_edge_cases(name: str) -> None:
    # limit and floor report the excess beyond the bound, the cross-checks the difference.
    bound = 1.0 if name in ("limit", "floor") else 0.0
    t = grid(10.0)
    spike = np.zeros(len(t))
    spike[50] = 3.0
    assert run_rule(name, t, spike, 0.5, 0.5) == []
    assert run_rule(name, t, spike, 0.0, 0.0) == [Episode(5 * NS, 5_100 * MS, 5 * NS, 3.0 - bound)]
    edges = np.where((t < NS) | (t >= 9 * NS), 2.0, 0.0)  # faulty at the first and last sample
    assert run_rule(name, t, edges, 0.5, 0.5) == [
        Episode(500 * MS, 1_500 * MS, 0, 2.0 - bound),
        Episode(9_500 * MS, None, 9 * NS, 2.0 - bound),
    ]
    empty = np.zeros(0)
    assert run_rule(name, empty.astype(np.int64), empty, 0.0, 0.0) == []
    one = np.asarray([3.0])
    assert run_rule(name, np.asarray([0]), one, 0.5, 0.5) == []
    assert run_rule(name, np.asarray([0]), one, 0.0, 0.0) == [Episode(0, None, 0, 3.0 - bound)]
    # NaN samples never raise and never heal.
    gappy = np.full(len(t), np.nan)
    assert run_rule(name, t, gappy, 0.0, 0.0) == []
    gappy[:20] = 2.0  # faulty, then unusable to the end: still active
    [ep] = run_rule(name, t, gappy, 0.5, 0.0)
    assert ep.end_ns is None


# --- limit and floor ------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_limit_nominal_noise_gives_nothing(seed: int) -> None:
    t = grid(120.0)
    x = 1.0 + noise(seed, len(t), 0.1)
    assert limit(t, x, lo=0.0, hi=2.0, confirm_s=0.5, heal_s=0.5) == []


def test_limit_finds_an_injected_fault_and_heals() -> None:
    t = grid(60.0)
    x = 1.0 + noise(0, len(t), 0.05)
    fault = (t >= 20 * NS) & (t < 30 * NS)
    x[fault] = 2.6 + noise(1, int(fault.sum()), 0.05)
    [ep] = limit(t, x, hi=2.0, confirm_s=0.5, heal_s=1.0)
    assert s(ep.onset_ns) == pytest.approx(20.0)
    assert 20.5 <= s(ep.start_ns) <= 20.6
    assert 31.0 <= s(ep.end_ns) <= 31.1
    assert ep.peak == pytest.approx(float(x[fault].max()) - 2.0)


def test_limit_below_lo_reports_the_shortfall() -> None:
    t = grid(10.0)
    x = np.where((t >= 4 * NS) & (t < 6 * NS), -3.0, 0.0)
    [ep] = limit(t, x, lo=-1.0, hi=1.0, confirm_s=0.0, heal_s=0.0)
    assert (s(ep.start_ns), s(ep.end_ns), ep.peak) == (4.0, 6.0, 2.0)


def test_limit_on_the_bound_is_inside() -> None:
    t = grid(5.0)
    assert limit(t, np.full(len(t), 2.0), hi=2.0, confirm_s=0, heal_s=0) == []


def test_limit_nan_run_is_not_a_fault_but_is_unknown() -> None:
    t = grid(30.0)
    x = np.full(len(t), 1.0)
    gap = (t >= 10 * NS) & (t < 15 * NS)
    x[gap] = np.nan
    assert limit(t, x, lo=0.0, hi=2.0, confirm_s=0.0, heal_s=0.0) == []
    assert unknown_intervals(
        t, np.isfinite(x), period_s=0.1, factor=3.0, start_ns=0, end_ns=int(t[-1])
    ) == [(10 * NS, 15 * NS)]
    # A fault interrupted by NaN samples is not confirmed across them.
    x[(t >= 8 * NS) & (t < 10 * NS)] = 5.0
    x[(t >= 15 * NS) & (t < 17 * NS)] = 5.0
    assert limit(t, x, hi=2.0, confirm_s=3.0, heal_s=0.0) == []


def test_limit_empty_and_one_sample() -> None:
    empty = np.zeros(0, dtype=np.int64)
    assert limit(empty, np.zeros(0), hi=1.0, confirm_s=1.0, heal_s=1.0) == []
    one = np.asarray([0], dtype=np.int64)
    assert limit(one, np.asarray([2.0]), hi=1.0, confirm_s=1.0, heal_s=1.0) == []
    assert limit(one, np.asarray([2.0]), hi=1.0, confirm_s=0.0, heal_s=0.0) == [
        Episode(0, None, 0, 1.0)
    ]
    with pytest.raises(ValueError, match="lo, hi"):
        limit(one, np.asarray([2.0]), confirm_s=0.0, heal_s=0.0)


@pytest.mark.parametrize("seed", SEEDS)
def test_floor_battery(seed: int) -> None:
    t = grid(600.0, period_ns=NS)
    charge = np.linspace(90.0, 30.0, len(t)) + noise(seed, len(t), 0.5)
    assert floor(t, charge, minimum=20.0, confirm_s=5.0, heal_s=5.0) == []
    sag = charge.copy()
    sag[300:] = 15.0 + noise(seed + 10, len(t) - 300, 0.5)  # drops at 300 s, never recovers
    [ep] = floor(t, sag, minimum=20.0, confirm_s=5.0, heal_s=5.0)
    assert (s(ep.onset_ns), s(ep.start_ns), ep.end_ns) == (300.0, 305.0, None)
    assert ep.peak == pytest.approx(20.0 - float(sag[300:].min()))


# --- trend (the paper's P1) -----------------------------------------------------------------


def distance(t: np.ndarray, stall: tuple[float, float] | None, seed: int) -> np.ndarray:
    """Distance to a goal 50 m away at 1 m/s, optionally stalled, with 1 cm of noise."""
    ts = t / NS
    moved = ts.copy()
    if stall is not None:
        a, b = stall
        moved = np.where(ts < a, ts, np.where(ts < b, a, ts - (b - a)))
    return 50.0 - moved + noise(seed, len(t), 0.01)


@pytest.mark.parametrize("seed", SEEDS)
def test_trend_nominal_progress_gives_nothing(seed: int) -> None:
    t = grid(40.0)
    assert trend(t, distance(t, None, seed), window_s=5.0, margin=0.05, floor=1.0) == []


@pytest.mark.parametrize("seed", SEEDS)
def test_trend_finds_a_stall_and_heals(seed: int) -> None:
    t = grid(40.0)
    err = distance(t, (10.0, 20.0), seed)
    [ep] = trend(t, err, window_s=5.0, margin=0.05, confirm_s=0.3, heal_s=0.3, floor=1.0)
    # Not decreasing by 5 cm over 5 s from 15 s; moving again at 20 s, healed 0.3 s after.
    assert 14.8 <= s(ep.onset_ns) <= 15.1
    assert 0.3 <= s(ep.start_ns) - s(ep.onset_ns) <= 0.4
    assert 20.3 <= s(ep.end_ns) <= 20.5
    assert ep.peak == pytest.approx(0.05, abs=0.06)


def test_trend_needs_a_full_window_and_uses_a_sample_exactly_one_window_back() -> None:
    stuck = np.full(3, 10.0)
    # A gap of exactly the window: the sample at 5 s looks back at the one at 0 s.
    t = np.asarray([0, 5 * NS, 5 * NS + PERIOD_NS], dtype=np.int64)
    [ep] = trend(t, stuck, window_s=5.0, margin=0.05)
    assert ep.onset_ns == 5 * NS
    # One nanosecond short of the window: no history for that sample yet.
    t = np.asarray([0, 5 * NS - 1, 5 * NS + PERIOD_NS], dtype=np.int64)
    [ep] = trend(t, stuck, window_s=5.0, margin=0.05)
    assert ep.onset_ns == 5 * NS + PERIOD_NS
    # Without any full window nothing is assessed.
    assert trend(grid(4.9), np.full(49, 10.0), window_s=5.0, margin=0.05) == []


def test_trend_floor_heals_and_stalls_within_tolerance_are_fine() -> None:
    t = grid(30.0)
    err = np.maximum(0.5, 10.0 - t / NS)  # arrives within the 1 m tolerance at 9 s, stays
    assert trend(t, err, window_s=5.0, margin=0.05, floor=1.0) == []
    [ep] = trend(t, err, window_s=5.0, margin=0.05)  # no floor: stalled at 0.5 m is a fault
    assert ep.end_ns is None
    assert 9.5 + 4.9 <= s(ep.onset_ns) <= 9.5 + 5.1  # first time 5 s back is also at 0.5 m


def test_trend_missing_data() -> None:
    empty = np.zeros(0, dtype=np.int64)
    assert trend(empty, np.zeros(0), window_s=5.0, margin=0.05) == []
    assert trend(np.asarray([0]), np.asarray([3.0]), window_s=5.0, margin=0.05) == []
    t = grid(30.0)
    assert trend(t, np.full(len(t), np.nan), window_s=5.0, margin=0.05) == []
    err = np.full(len(t), 10.0)  # stuck, but unusable from 5 s on
    err[50:] = np.nan
    assert trend(t, err, window_s=5.0, margin=0.05) == []


# --- rate of change -------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_rate_nominal_gives_nothing(seed: int) -> None:
    t = grid(60.0)
    heading = (20.0 * t / NS + noise(seed, len(t), 0.2)) % 360.0  # 20 °/s, wrapping 3 times
    assert rate_of_change(t, heading, max_rate=60.0, confirm_s=0.0, heal_s=0.0, wrap=360.0) == []
    # Without wrap the 360 -> 0 steps are jumps: the test is not vacuous.
    assert len(rate_of_change(t, heading, max_rate=60.0, confirm_s=0.0, heal_s=0.0)) == 3


def test_rate_finds_a_jump_and_a_sustained_drift() -> None:
    t = grid(20.0)
    x = np.zeros(len(t))
    x[100:] += 5.0  # a 5-unit jump at 10 s: 50 /s
    [ep] = rate_of_change(t, x, max_rate=10.0, confirm_s=0.0, heal_s=0.0)
    assert (s(ep.start_ns), s(ep.end_ns), ep.peak) == (10.0, 10.1, pytest.approx(50.0))
    assert rate_of_change(t, x, max_rate=10.0, confirm_s=0.2, heal_s=0.0) == []
    ramp = np.where(t >= 5 * NS, 20.0 * (t / NS - 5.0), 0.0)  # 20 /s from 5 s
    [ep] = rate_of_change(t, np.minimum(ramp, 40.0), max_rate=10.0, confirm_s=0.5, heal_s=0.2)
    assert 5.5 <= s(ep.start_ns) <= 5.7
    assert 7.2 <= s(ep.end_ns) <= 7.4


def test_rate_wraps_radians() -> None:
    t = grid(2.0)
    yaw = np.where(t < NS, math.pi - 0.01, -math.pi + 0.01)  # crosses ±π: a 0.02 rad step
    assert rate_of_change(t, yaw, max_rate=1.0, confirm_s=0, heal_s=0, wrap=2 * math.pi) == []
    assert rate_of_change(t, yaw, max_rate=0.1, confirm_s=0, heal_s=0, wrap=2 * math.pi) != []


def test_rate_missing_data() -> None:
    empty = np.zeros(0, dtype=np.int64)
    assert rate_of_change(empty, np.zeros(0), max_rate=1.0, confirm_s=0, heal_s=0) == []
    assert (
        rate_of_change(np.asarray([0]), np.asarray([1.0]), max_rate=1.0, confirm_s=0, heal_s=0)
        == []
    )
    t = grid(10.0)
    x = np.zeros(len(t))
    x[40:60] = np.nan
    x[60:] = 100.0  # the value changed while unusable: no rate across the NaN run
    assert rate_of_change(t, x, max_rate=1.0, confirm_s=0.0, heal_s=0.0) == []
    dup = np.asarray([0, 0, PERIOD_NS], dtype=np.int64)  # same timestamp twice: no rate there
    assert (
        rate_of_change(dup, np.asarray([0.0, 9.0, 9.0]), max_rate=1.0, confirm_s=0, heal_s=0) == []
    )


# --- watchdog -------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_watchdog_nominal_jitter_gives_nothing(seed: int) -> None:
    t = np.sort(grid(60.0) + (noise(seed, 600, 0.01) * NS).astype(np.int64))
    assert watchdog(t, period_s=0.1, factor=3.0, start_ns=0, end_ns=60 * NS) == []


def test_watchdog_finds_silences() -> None:
    t = grid(10.0)
    t = t[(t < 5 * NS) | (t >= 7 * NS)]
    eps = watchdog(t, period_s=0.1, factor=3.0, start_ns=0, end_ns=12 * NS)
    assert eps == [
        Episode(5_200 * MS, 7 * NS, 4_900 * MS, pytest.approx(2.1)),
        Episode(10_200 * MS, None, 9_900 * MS, pytest.approx(2.1)),
    ]


def test_watchdog_window_edges() -> None:
    # No message at all: silent from the window start.
    assert watchdog(np.zeros(0, np.int64), period_s=0.1, start_ns=NS, end_ns=3 * NS) == [
        Episode(NS + 300 * MS, None, NS, 2.0)
    ]
    # Shorter than the allowed silence: nothing yet.
    assert watchdog(np.zeros(0, np.int64), period_s=0.1, start_ns=NS, end_ns=NS + 300 * MS) == []
    # Late first message; messages outside the window do not count.
    t = np.asarray([0, 2 * NS, 2 * NS + 100 * MS, 9 * NS], dtype=np.int64)
    assert watchdog(t, period_s=0.1, start_ns=NS, end_ns=2_200 * MS) == [
        Episode(1_300 * MS, 2 * NS, NS, 1.0)
    ]
    # A gap of exactly factor·period is not a silence.
    t = np.asarray([0, 300 * MS, 600 * MS], dtype=np.int64)
    assert watchdog(t, period_s=0.1, start_ns=0, end_ns=600 * MS) == []
    assert watchdog(t, period_s=0.1, start_ns=0, end_ns=900 * MS + 1) == [
        Episode(900 * MS, None, 600 * MS, (300 * MS + 1) / NS)
    ]


# --- unknown intervals ----------------------------------------------------------------------


def test_unknown_intervals_nan_runs_silence_and_edges() -> None:
    t = grid(10.0, start_ns=NS)  # 1.0 .. 10.9 s
    valid = np.ones(len(t), bool)
    valid[(t >= 3 * NS) & (t < 4 * NS)] = False
    keep = (t < 6 * NS) | (t >= 8 * NS)
    got = unknown_intervals(
        t[keep], valid[keep], period_s=0.1, factor=3.0, start_ns=0, end_ns=12 * NS
    )
    assert got == [
        (0, NS),  # before the first sample
        (3 * NS, 4 * NS),  # NaN run
        (6_200 * MS, 8 * NS),  # silence from 5.9 s + 0.3 s
        (11_200 * MS, 12 * NS),  # silent to the end
    ]
    # Samples before the window cover its start; results stay inside the window.
    assert unknown_intervals(
        t, valid, period_s=0.1, factor=3.0, start_ns=2 * NS, end_ns=5 * NS
    ) == [(3 * NS, 4 * NS)]


def test_unknown_intervals_merge_and_missing_input() -> None:
    t = grid(10.0)
    valid = np.ones(len(t), bool)
    valid[20:30] = False  # NaN from 2.0 s...
    keep = (t < 3 * NS) | (t >= 5 * NS)  # ...then silent until 5.0 s: one interval
    got = unknown_intervals(
        t[keep], valid[keep], period_s=0.1, factor=3.0, start_ns=0, end_ns=int(t[-1])
    )
    assert got == [(2 * NS, 5 * NS)]
    assert unknown_intervals(
        np.zeros(0, np.int64), np.zeros(0, bool), period_s=0.1, factor=3, start_ns=0, end_ns=NS
    ) == [(0, NS)]
    assert unknown_intervals(
        t, np.zeros(len(t), bool), period_s=0.1, factor=3, start_ns=0, end_ns=NS
    ) == [(0, NS)]
    assert (
        unknown_intervals(t, valid | True, period_s=0.1, factor=3, start_ns=0, end_ns=int(t[-1]))
        == []
    )


# --- hold, cross_check, distance_check, tracking --------------------------------------------


def test_hold_is_a_zero_order_hold_with_a_maximum_age() -> None:
    t_src = np.asarray([10, 20, 30], dtype=np.int64)
    x_src = np.asarray([1.0, np.nan, 3.0])
    t_dst = np.asarray([5, 10, 15, 25, 30, 45, 60], dtype=np.int64)
    got = hold(t_src, x_src, t_dst, max_age_ns=15)
    np.testing.assert_array_equal(got, [np.nan, 1.0, 1.0, np.nan, 3.0, 3.0, np.nan])
    np.testing.assert_array_equal(hold(t_src, x_src, t_dst, None)[-1:], [3.0])
    assert np.isnan(hold(np.zeros(0, np.int64), np.zeros(0), t_dst, None)).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_cross_check_nominal_and_injected_bias(seed: int) -> None:
    t_a = grid(60.0)
    t_b = grid(60.0, period_ns=40 * MS, start_ns=7 * MS)  # 25 Hz, offset
    truth_a, truth_b = np.sin(t_a / NS / 5), np.sin(t_b / NS / 5)
    a = truth_a + noise(seed, len(t_a), 0.02)
    b = truth_b + noise(seed + 100, len(t_b), 0.02)
    kw = {"tolerance": 0.2, "confirm_s": 0.5, "heal_s": 0.5, "max_age_s": 0.2}
    assert cross_check(t_a, a, t_b, b, **kw) == []
    b_biased = b + np.where((t_b >= 30 * NS) & (t_b < 40 * NS), 1.0, 0.0)
    [ep] = cross_check(t_a, a, t_b, b_biased, **kw)
    assert 30.0 <= s(ep.onset_ns) <= 30.1
    assert 0.5 <= s(ep.start_ns) - s(ep.onset_ns) <= 0.6
    assert 40.5 <= s(ep.end_ns) <= 40.6
    assert ep.peak == pytest.approx(1.0, abs=0.15)


def test_cross_check_stale_or_missing_source_is_invalid_not_a_fault() -> None:
    t_a = grid(30.0)
    a = np.zeros(len(t_a))
    t_b = grid(30.0)[:50]  # b stops at 4.9 s with a value far from a
    b = np.full(len(t_b), 5.0)
    kw = {"tolerance": 0.2, "confirm_s": 1.0, "heal_s": 0.5, "max_age_s": 0.25}
    [ep] = cross_check(t_a, a, t_b, b, **kw)  # disagrees while b is fresh only
    assert (s(ep.onset_ns), s(ep.start_ns)) == (0.0, 1.0)
    assert ep.end_ns is None  # stale b does not heal it
    assert cross_check(t_a, a, t_b[:5], b[:5], **kw) == []  # fresh too briefly to confirm
    assert cross_check(t_a, a, np.zeros(0, np.int64), np.zeros(0), **kw) == []
    assert cross_check(np.zeros(0, np.int64), np.zeros(0), t_b, b, **kw) == []


def test_cross_check_wraps_angles() -> None:
    t = grid(10.0)
    a = np.full(len(t), 179.0)
    b = np.full(len(t), -179.0)  # 2° apart across ±180
    kw = {"tolerance": 5.0, "confirm_s": 0.0, "heal_s": 0.0, "max_age_s": 0.2}
    assert cross_check(t, a, t, b, wrap=360.0, **kw) == []
    [ep] = cross_check(t, a, t, b, **kw)
    assert ep.peak == 358.0
    [ep] = cross_check(t, a, t, b + 20.0, wrap=360.0, **kw)  # 179° against -159°
    assert ep.peak == pytest.approx(22.0)


def test_latlon_to_local() -> None:
    east, north = latlon_to_local(
        np.asarray([41.0, 41.01, 41.0]), np.asarray([-8.0, -8.0, -7.99]), 41.0, -8.0
    )
    np.testing.assert_allclose(east, [0.0, 0.0, 841.0], atol=2.0)  # 0.01° of longitude at 41°N
    np.testing.assert_allclose(north, [0.0, 1110.5, 0.0], atol=1.0)  # 0.01° of latitude
    # Across the antimeridian the longitude difference wraps.
    east, _ = latlon_to_local(np.asarray([0.0]), np.asarray([-179.999]), 0.0, 179.999)
    assert east[0] == pytest.approx(222.6, abs=0.5)


@pytest.mark.parametrize("seed", SEEDS)
def test_distance_check_gnss_against_odometry(seed: int) -> None:
    t_odom = grid(100.0, period_ns=50 * MS)
    x = 1.0 * t_odom / NS  # 1 m/s east
    y = 0.2 * t_odom / NS
    t_gnss = grid(100.0, period_ns=NS)
    lat0, lon0 = 41.0, -8.0
    e_true, n_true = 1.0 * t_gnss / NS, 0.2 * t_gnss / NS
    # GNSS fixes from the true track, 0.5 m of noise, through the inverse of the projection.
    e0, n0 = latlon_to_local(np.asarray([lat0 + 1.0]), np.asarray([lon0 + 1.0]), lat0, lon0)
    lat = lat0 + (n_true + noise(seed, len(t_gnss), 0.5)) / n0[0]
    lon = lon0 + (e_true + noise(seed + 1, len(t_gnss), 0.5)) / e0[0]
    east, north = latlon_to_local(lat, lon, lat0, lon0)
    kw = {"tolerance": 3.0, "confirm_s": 2.0, "heal_s": 2.0, "max_age_s": 1.5}
    assert distance_check(t_odom, x, y, t_gnss, east, north, **kw) == []
    drift = np.where(t_odom >= 50 * NS, 0.5 * (t_odom / NS - 50.0), 0.0)  # odometry drifts
    [ep] = distance_check(t_odom, x + drift, y, t_gnss, east, north, **kw)
    assert 54.0 <= s(ep.onset_ns) <= 58.5  # 3 m of drift at 56 s, give or take the noise
    assert ep.end_ns is None
    assert ep.peak == pytest.approx(25.0, abs=2.5)


@pytest.mark.parametrize("seed", SEEDS)
def test_tracking_thruster_feedback(seed: int) -> None:
    t_cmd = grid(60.0, period_ns=50 * MS)
    cmd = 0.5 + 0.3 * np.sin(t_cmd / NS)
    t_fb = grid(60.0, period_ns=100 * MS, start_ns=20 * MS)
    fb = 0.5 + 0.3 * np.sin((t_fb - 20 * MS) / NS) + noise(seed, len(t_fb), 0.01)
    kw = {"tolerance": 0.1, "confirm_s": 0.5, "heal_s": 0.5, "max_age_s": 0.2}
    assert tracking(t_cmd, cmd, t_fb, fb, **kw) == []
    cut = (t_fb >= 20 * NS) & (t_fb < 25 * NS)
    [ep] = tracking(t_cmd, cmd, t_fb, np.where(cut, 0.0, fb), **kw)
    assert 20.0 <= s(ep.onset_ns) <= 20.1
    assert 20.5 <= s(ep.start_ns) <= 20.7
    assert 25.5 <= s(ep.end_ns) <= 25.7
    assert ep.peak == pytest.approx(
        float(np.max(cmd[(t_cmd >= 20 * NS) & (t_cmd < 25 * NS)])), abs=0.05
    )
    # Commands stop at 10 s: the feedback cannot be judged afterwards, whatever it does.
    early = t_cmd < 10 * NS
    assert tracking(t_cmd[early], cmd[early], t_fb, np.where(cut, 0.0, fb), **kw) == []


@pytest.mark.parametrize("seed", SEEDS)
def test_tracking_relative_sees_a_weak_drive_at_every_command(seed: int) -> None:
    # Commands sweep 0 to 0.8 and back; the drive delivers 60 % of each from 30 s on.
    t = grid(60.0, period_ns=50 * MS)
    cmd = 0.4 - 0.4 * np.cos(t / NS)
    fb = cmd + noise(seed, len(t), 0.005)
    kw = {"tolerance": 0.2, "confirm_s": 1.0, "heal_s": 1.0, "max_age_s": 0.2}
    weak = np.where(t >= 30 * NS, 0.6 * cmd, fb)
    assert tracking(t, cmd, t, fb, min_command=0.1, **kw) == []  # nominal: no fault
    # Absolute: the 0.4 x command departure passes 0.2 only above commands of 0.5, so the
    # fault comes and goes with the sweep.
    assert len(tracking(t, cmd, t, weak, **kw)) > 1
    # Relative: one episode, from 30 s (+ the confirmation) to the end, across the low
    # commands, which are not judged.
    [ep] = tracking(t, cmd, t, weak, min_command=0.1, **kw)
    # 30.0-30.7 s is judged (0.34 down to 0.1) but shorter than the confirmation; the command
    # is under 0.1 until 32.15 s, where the streak that confirms begins.
    assert s(ep.onset_ns) == pytest.approx(32.15, abs=0.06)
    assert ep.end_ns is None
    assert ep.peak == pytest.approx(0.4, abs=0.01)


def test_tracking_relative_edge_cases() -> None:
    t = grid(10.0, period_ns=100 * MS)
    cmd = np.full(len(t), 0.5)
    kw = {"tolerance": 0.2, "confirm_s": 0.0, "heal_s": 0.0, "max_age_s": 0.2}
    # One spiked sample with confirm 0 raises; with a confirmation it does not.
    spike = cmd.copy()
    spike[40] = 0.0
    assert len(tracking(t, cmd, t, spike, min_command=0.1, **kw)) == 1
    assert tracking(t, cmd, t, spike, min_command=0.1, **(kw | {"confirm_s": 0.5})) == []
    # A fault at the first and at the last sample.
    first = cmd.copy()
    first[0] = 0.0
    [ep] = tracking(t, cmd, t, first, min_command=0.1, **kw)
    assert ep.onset_ns == t[0]
    last = cmd.copy()
    last[-1] = 0.0
    [ep] = tracking(t, cmd, t, last, min_command=0.1, **kw)
    assert (ep.start_ns, ep.end_ns) == (t[-1], None)
    # No commands at all: nothing can be judged, so nothing is raised (the watchdog's job).
    assert tracking(t[:0], cmd[:0], t, np.zeros(len(t)), min_command=0.1, **kw) == []
    # Commands below min_command are never judged, whatever the feedback does.
    assert tracking(t, cmd * 0.1, t, np.zeros(len(t)), min_command=0.1, **kw) == []
    with pytest.raises(ValueError, match="min_command"):
        tracking(t, cmd, t, cmd, min_command=0.0, **kw)
