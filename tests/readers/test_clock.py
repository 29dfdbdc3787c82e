"""Time-base reconciliation: ``reconcile`` over generated clocks, one defect class at a time.

Each case builds one topic's log times and header stamps (a steady rate, transport latency
with jitter, now and then a stalled queue) and adds one kind of defect of a given size; the
findings must be exactly that defect, with that size, and nothing on the clean control.
"""

from __future__ import annotations

import numpy as np
import pytest

from safety_audit.readers import IntegrityKind
from safety_audit.readers._clock import (
    DRIFT_LIMIT_S,
    EPOCH_FLOOR_NS,
    JUMP_LIMIT_S,
    OFFSET_LIMIT_S,
    in_file_order,
    reconcile,
)

NS = 1_000_000_000
T0 = 1_780_308_000 * NS
K = IntegrityKind


def clocks(
    seed: int,
    *,
    period_s: float = 0.02,
    duration_s: float = 300.0,
    latency_s: float = 0.01,
    stalls: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """(log_ns, stamp_ns) of a healthy topic: stamps on the period, logged after a latency."""
    rng = np.random.default_rng(seed)
    n = int(duration_s / period_s)
    stamps = T0 + np.round(np.arange(n) * period_s * NS).astype(np.int64)
    latency = latency_s + rng.exponential(0.002, n)
    stall = max(2, round(0.5 / period_s))  # a queue stalls for 0.5 s, then drains
    for start in rng.integers(0, n - stall, stalls):
        latency[start : start + stall] += np.linspace(0.4, 0.0, stall)
    log = stamps + np.round(latency * NS).astype(np.int64)
    return np.maximum.accumulate(log), stamps


def kinds(found) -> list[IntegrityKind]:
    return [i.kind for i in found]


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("period_s", [0.005, 0.02, 0.1, 1.0])
def test_a_healthy_topic_has_no_findings(seed: int, period_s: float) -> None:
    log, stamps = clocks(seed, period_s=period_s, duration_s=max(60.0, 400 * period_s))
    assert reconcile("/t", log, stamps, period_s) == []
    assert reconcile("/t", log, stamps) == []  # against its own median period
    assert reconcile("/t", log, None) == []


@pytest.mark.parametrize("lag_s", [-0.3, -0.15, 0.12, 0.5, -2.0, -40.0])
def test_a_constant_offset_is_one_finding_of_its_size(lag_s: float) -> None:
    log, stamps = clocks(1)
    stamps = stamps + round(lag_s * NS)
    (issue,) = reconcile("/odom", log, stamps, 0.02, clock_note="signal 'odom' uses log time")
    assert issue.kind is K.CLOCK_OFFSET
    assert issue.unit == "s"
    # The stamps sit lag_s from the log times, less the latency (10 ms plus 2 ms of jitter).
    assert issue.size == pytest.approx(lag_s - 0.0114, abs=0.002)
    assert ("lag" if lag_s < 0 else "lead") in issue.detail
    assert issue.detail.endswith("signal 'odom' uses log time")
    assert (issue.start_ns, issue.end_ns) == (log[0], log[-1])


@pytest.mark.parametrize("lag_s", [-0.08, 0.05, -OFFSET_LIMIT_S + 0.02])
def test_an_offset_within_the_limit_is_not_a_finding(lag_s: float) -> None:
    log, stamps = clocks(2)
    assert reconcile("/t", log, stamps + round(lag_s * NS), 0.02) == []


def test_a_slow_topic_may_lag_by_up_to_one_period() -> None:
    log, stamps = clocks(3, period_s=0.5, duration_s=600.0)
    assert reconcile("/gps", log, stamps - round(0.3 * NS), 0.5) == []
    (issue,) = reconcile("/gps", log, stamps - round(0.7 * NS), 0.5)
    assert issue.kind is K.CLOCK_OFFSET
    assert issue.size == pytest.approx(-0.71, abs=0.003)


@pytest.mark.parametrize(("rate_s_per_h", "duration_s"), [(-2.0, 300), (1.5, 300), (-4.0, 120)])
def test_a_drift_is_one_finding_in_seconds_per_hour(rate_s_per_h: float, duration_s: float) -> None:
    log, stamps = clocks(4, duration_s=duration_s)
    drift = (log - log[0]) / NS / 3600 * rate_s_per_h
    found = reconcile("/t", log, stamps + np.round(drift * NS).astype(np.int64), 0.02)
    (issue,) = found  # the offset's median stays within the limit over 300 s
    assert issue.kind is K.CLOCK_OFFSET
    assert issue.unit == "s/h"
    assert issue.size == pytest.approx(rate_s_per_h, rel=0.03)
    assert ("gain on" if rate_s_per_h > 0 else "fall behind") in issue.detail


def test_a_drift_under_the_limit_over_the_recording_is_not_a_finding() -> None:
    log, stamps = clocks(5, duration_s=300.0)
    rate = 0.8 * DRIFT_LIMIT_S / 300.0  # [s/s]
    drift = np.round((log - log[0]) * rate).astype(np.int64)
    assert reconcile("/t", log, stamps + drift, 0.02) == []


@pytest.mark.parametrize("jump_s", [0.5, -1.0, 3.0, -0.2])
@pytest.mark.parametrize("at", [0.3, 0.8])
def test_a_header_clock_jump_is_one_finding_at_the_step(jump_s: float, at: float) -> None:
    log, stamps = clocks(6)
    k = int(len(log) * at)
    stamps = stamps.copy()
    stamps[k:] += round(jump_s * NS)
    found = {i.kind: i for i in reconcile("/t", log, stamps, 0.02)}
    # Stamps jumping back go back; a jump before the middle moves the median offset too.
    expected = {K.CLOCK_JUMP}
    if jump_s < -0.02:
        expected.add(K.OUT_OF_ORDER)
    if at < 0.5 and abs(jump_s) > OFFSET_LIMIT_S:
        expected.add(K.CLOCK_OFFSET)
        assert found[K.CLOCK_OFFSET].size == pytest.approx(jump_s - 0.0114, abs=0.003)
    assert set(found) == expected
    issue = found[K.CLOCK_JUMP]
    assert issue.unit == "s"
    assert issue.size == pytest.approx(jump_s, abs=0.003)
    assert (issue.start_ns, issue.end_ns) == (log[k - 1], log[k])
    assert "header stamps stepped" in issue.detail


def test_a_log_clock_jump_says_the_log_time_stepped() -> None:
    log, stamps = clocks(7)
    k = len(log) * 2 // 3
    log = log.copy()
    log[k:] += 2 * NS  # the recorder's clock was set forward
    (issue,) = reconcile("/t", log, stamps, 0.02)
    assert issue.kind is K.CLOCK_JUMP
    assert issue.size == pytest.approx(-2.0, abs=0.003)
    assert "log time stepped +2.0" in issue.detail


def test_a_jump_below_the_limit_or_a_stall_is_not_a_finding() -> None:
    log, stamps = clocks(8, stalls=12)
    stamps = stamps.copy()
    stamps[len(stamps) // 2 :] += round(0.7 * JUMP_LIMIT_S * NS)
    assert reconcile("/t", log, stamps, 0.02) == []


@pytest.mark.parametrize(("count", "epoch_s"), [(1, 0.0), (17, 0.0), (5, 1025.5), (40, 3.0)])
def test_zero_and_1970_stamps_are_counted_and_left_out(count: int, epoch_s: float) -> None:
    log, stamps = clocks(9)
    stamps = stamps.copy()
    rows = np.linspace(10, len(stamps) - 10, count).astype(int)
    stamps[rows] = round(epoch_s * NS) + np.arange(count) if epoch_s else 0
    (issue,) = reconcile("/t", log, stamps, 0.02)
    assert issue.kind is K.ZERO_STAMP
    assert issue.unit == "messages"
    assert issue.size == count
    assert ("zero" if not epoch_s else "1970") in issue.detail
    assert (issue.start_ns, issue.end_ns) == (log[rows[0]], log[rows[-1]])


def test_simulated_time_against_a_wall_clock_log_is_all_1970() -> None:
    log, stamps = clocks(10, duration_s=60.0)
    sim = stamps - stamps[0] + 12 * NS  # the publisher's clock starts at 12 s
    (issue,) = reconcile("/t", log, sim, 0.02)
    assert issue.kind is K.ZERO_STAMP
    assert issue.size == len(log)
    assert int(sim.max()) < EPOCH_FLOOR_NS


def test_log_and_header_both_in_1970_is_fine() -> None:
    log, stamps = clocks(11, duration_s=60.0)
    shift = log[0] - 5 * NS
    assert reconcile("/t", log - shift, stamps - shift, 0.02) == []


@pytest.mark.parametrize(("back", "max_ms"), [(1, 3.0), (650, 41.0), (30, 250.0), (5, 2000.0)])
def test_log_times_stepping_back_in_file_order(back: int, max_ms: float) -> None:
    log, stamps = clocks(12)
    log = log.copy()
    rows = np.linspace(5, len(log) - 5, back).astype(int)
    steps = np.linspace(max_ms, max_ms / 3, back)
    log[rows] = log[rows - 1] - np.round(steps * 1e6).astype(np.int64)
    found = reconcile("/imu", log, stamps, 0.02)
    (issue,) = [i for i in found if i.kind is K.OUT_OF_ORDER]
    assert issue.size == pytest.approx(max_ms / 1e3)
    times = "once" if back == 1 else f"{back} times"
    assert issue.detail.startswith(f"log time steps back {times} in file order")
    assert (issue.start_ns, issue.end_ns) == (log[rows].min(), log[rows].max())
    # Header stamps in file order are fine: only the log times moved.
    assert "header stamps step back" not in " ".join(i.detail for i in found)
    # Read by log time (the order is not known): nothing goes backwards.
    order = np.argsort(log, kind="stable")
    late = reconcile("/imu", log[order], stamps[order], 0.02, file_order=False)
    assert K.OUT_OF_ORDER not in kinds(late) or all("header" in i.detail for i in late)
    assert not list(reconcile("/imu", log[order], None, file_order=False))


def test_header_stamps_stepping_back() -> None:
    log, stamps = clocks(13)
    stamps = stamps.copy()
    stamps[[100, 2000, 9000]] -= [NS // 25, NS // 20, NS // 10]  # 20 ms apart
    (issue,) = reconcile("/t", log, stamps, 0.02)
    assert issue.kind is K.OUT_OF_ORDER
    assert issue.size == pytest.approx(0.08, abs=1e-6)
    assert issue.detail.startswith("header stamps step back 3 times in file order")


def test_several_defects_at_once_are_each_found() -> None:
    log, stamps = clocks(14)
    log, stamps = log.copy(), stamps.copy()
    stamps = stamps - round(0.3 * NS)
    stamps[len(stamps) * 3 // 4 :] += NS
    stamps[[50, 60, 70]] = 0
    log[[500, 600]] = log[[499, 599]] - 10_000_000
    found = {i.kind: i for i in reconcile("/t", log, stamps, 0.02)}
    assert set(found) == {K.CLOCK_OFFSET, K.CLOCK_JUMP, K.ZERO_STAMP, K.OUT_OF_ORDER}
    assert found[K.CLOCK_OFFSET].size == pytest.approx(-0.311, abs=0.003)
    assert found[K.CLOCK_JUMP].size == pytest.approx(1.0, abs=0.003)
    assert found[K.ZERO_STAMP].size == 3
    assert found[K.OUT_OF_ORDER].size == pytest.approx(0.01)


@pytest.mark.parametrize("n", [0, 1, 2, 5, 31])
def test_few_messages(n: int) -> None:
    log = T0 + np.arange(n, dtype=np.int64) * NS
    assert reconcile("/t", log, log - NS // 1000, 1.0) == []
    found = reconcile("/t", log, log - 5 * NS, 1.0)
    assert kinds(found) == ([K.CLOCK_OFFSET] if n >= 2 else [])


def test_in_file_order_puts_library_rows_back() -> None:
    file_log = np.array([10, 30, 20, 40, 20], dtype=np.int64)
    order = np.argsort(file_log, kind="stable")
    stamps_file = np.array([1, 3, 2, 4, 5], dtype=np.int64)
    log, stamps, known = in_file_order(file_log[order], stamps_file[order], file_log)
    assert known
    assert log.tolist() == file_log.tolist()
    assert stamps.tolist() == [1, 3, 2, 4, 5]
    _, _, known = in_file_order(file_log[order][:4], stamps_file[order][:4], file_log)
    assert not known
    assert not in_file_order(file_log[order], stamps_file[order], None)[2]
