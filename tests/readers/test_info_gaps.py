"""``info``'s gap rule without a profile, on generated topic timing with known silences.

Each case draws a topic (rate, jitter, duration, silences of known length at known places) and
checks that exactly the silences longer than both ``GAP_RATIO`` median periods and ``MIN_GAP_S``
are found, collapsed into one finding; bursts, Poisson publishers, event types, short topics and
stamps bunched in one instant never give a finding, and never a rate above ``MAX_RATE_HZ``.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from safety_audit.readers._gaps import (
    GAP_RATIO,
    MAX_RATE_HZ,
    MIN_GAP_S,
    MIN_MESSAGES,
    event_like,
    time_topic,
)
from safety_audit.readers._types import IntegrityKind

NS = 1_000_000_000
T0 = 1_700_000_000 * NS


def _periodic(
    rng: np.random.Generator, rate_hz: float, duration_s: float, jitter: float
) -> np.ndarray:
    period = 1.0 / rate_hz
    n = int(duration_s * rate_hz)
    t = np.arange(n) * period + rng.uniform(-jitter, jitter, n) * period
    return np.sort(T0 + np.round(t * NS).astype(np.int64))


def _cut(stamps: np.ndarray, at_s: float, length_s: float) -> np.ndarray:
    """Remove the messages of ``length_s`` seconds from ``at_s`` after the first message."""
    lo = stamps[0] + round(at_s * NS)
    return stamps[(stamps < lo) | (stamps >= lo + round(length_s * NS))]


@pytest.mark.parametrize("seed", range(40))
def test_exactly_the_real_gaps_are_found(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rate = float(rng.choice([1.0, 5.0, 10.0, 20.0, 50.0, 100.0, 400.0]))
    jitter = float(rng.uniform(0.0, 0.25))
    period = 1.0 / rate
    limit = max(GAP_RATIO * period, MIN_GAP_S)
    n_real = int(rng.integers(0, 5))
    n_short = int(rng.integers(0, 3))  # silences under the limit: never a finding
    spacing = 4 * limit + 10  # silences never touch
    # A gap is an exception: silences stay under 2 % of the intervals (over MAX_LONG_SHARE of
    # them, a publisher is bursty and has no gaps of its own rate).
    duration = max(
        float(rng.uniform(120.0, 400.0)),
        (n_real + n_short + 2) * spacing,
        (n_real + n_short) / (0.02 * rate),
    )
    stamps = _periodic(rng, rate, duration, jitter)
    places = [5 + k * spacing for k in range(n_real + n_short)]
    lengths = [float(rng.uniform(1.5 * limit, 3 * limit + 5)) for _ in range(n_real)]
    lengths += [float(rng.uniform(0.3, 0.6) * limit) for _ in range(n_short)]
    order = rng.permutation(n_real + n_short)
    real_at = []
    for k, i in enumerate(order):
        stamps = _cut(stamps, float(places[k]), lengths[i])
        if i < n_real:
            real_at.append((float(places[k]), lengths[i]))
    timing = time_topic("/sensor", "sensor_msgs/msg/Imu", stamps, int(stamps[0]), int(stamps[-1]))
    assert timing.regular == "periodic"
    assert timing.period_s == pytest.approx(period, rel=0.1)
    span_s = (stamps[-1] - stamps[0]) / NS
    assert timing.rate_hz == pytest.approx((len(stamps) - 1) / span_s)
    assert timing.gaps == n_real
    assert len(timing.findings) == (1 if n_real else 0)
    if n_real:
        (finding,) = timing.findings
        assert finding.kind is IntegrityKind.GAP
        longest = max(length for _, length in real_at)
        assert (finding.end_ns - finding.start_ns) / NS == pytest.approx(longest, abs=3 * period)
        assert f"{n_real} silence" in finding.detail
        starts = [float(s) for s in re.findall(r"(\d+\.\d+)-\d+\.\d+ s", finding.detail)]
        expected = sorted(at for at, _ in real_at)[:3]
        assert starts == pytest.approx(expected, abs=2 * period)


@pytest.mark.parametrize("seed", range(10))
def test_bursts_never_give_a_gap(seed: int) -> None:
    """Two to five messages within a millisecond, every 50-500 ms, with a long pause."""
    rng = np.random.default_rng(seed)
    every = float(rng.uniform(0.05, 0.5))
    per = int(rng.integers(2, 6))
    starts = np.arange(0, 300, every)
    stamps = (starts[:, None] + np.arange(per)[None, :] * 2e-4).ravel()
    stamps = T0 + np.round(stamps * NS).astype(np.int64)
    stamps = _cut(stamps, 100.0, 3.0)
    timing = time_topic("/laser", "sensor_msgs/msg/LaserScan", stamps, T0, int(stamps[-1]))
    assert timing.regular in ("bursty", "irregular")
    assert timing.findings == ()


@pytest.mark.parametrize("seed", range(10))
def test_a_poisson_publisher_is_irregular(seed: int) -> None:
    rng = np.random.default_rng(seed)
    mean = float(rng.uniform(0.05, 5.0))
    stamps = T0 + np.cumsum(np.round(rng.exponential(mean, 500) * NS)).astype(np.int64)
    timing = time_topic("/detections", "vision_msgs/msg/Detection2DArray", stamps, T0, T0)
    assert timing.regular == "irregular"
    assert timing.findings == ()


@pytest.mark.parametrize(
    ("topic", "msgtype"),
    [
        ("/zarco/mission/events", "std_msgs/msg/String"),
        ("/status", "std_msgs/msg/String"),
        ("/rosout", "rcl_interfaces/msg/Log"),
        ("/mission/state", "zarco_msgs/msg/MissionEvent"),
        ("/mission/goal", "geometry_msgs/msg/PoseStamped"),
        ("/add_two_ints/_service_event", "example_interfaces/srv/AddTwoInts_Event"),
        ("/trigger", "std_msgs/msg/Empty"),
    ],
)
def test_event_topics_never_give_a_gap(topic: str, msgtype: str) -> None:
    assert event_like(topic, msgtype)
    stamps = T0 + np.arange(200, dtype=np.int64) * NS
    stamps = _cut(stamps, 50.0, 127.0)  # "silent 127 s" on the shipped sample's event topic
    timing = time_topic(topic, msgtype, stamps, T0, int(stamps[-1]))
    assert timing.regular == "event"
    assert timing.findings == ()


def test_sensor_types_are_not_event_like() -> None:
    for topic, msgtype in [
        ("/zarco/odom", "nav_msgs/msg/Odometry"),
        ("/imu/data", "sensor_msgs/msg/Imu"),
        ("/battery", "sensor_msgs/msg/BatteryState"),
        ("/heartbeat", "std_msgs/msg/Header"),
        ("/scan", "sensor_msgs/msg/LaserScan"),
    ]:
        assert not event_like(topic, msgtype), topic


@pytest.mark.parametrize("n", [0, 1, 2, 5, MIN_MESSAGES - 1])
def test_few_messages_give_no_gap_and_a_sane_rate(n: int) -> None:
    stamps = T0 + np.array([0, 1, 2, 60, 61, 62] * 4, dtype=np.int64)[:n].cumsum() * NS
    stamps = np.sort(stamps)
    timing = time_topic("/x", "std_msgs/msg/Float64", stamps, T0, T0 + 100 * NS)
    assert timing.findings == ()
    if n < 2:
        assert timing.rate_hz is None


@pytest.mark.parametrize(
    "spacing_ns", [0, 1, 3], ids=["one instant", "1 ns apart", "3 ns apart (402 MHz)"]
)
def test_bunched_stamps_give_no_rate_and_no_gap(spacing_ns: int) -> None:
    """rosbag2's wbag fixtures: 800 messages within 2 us gave 402,304,609 Hz and 0 s gaps."""
    stamps = T0 + np.arange(800, dtype=np.int64) * spacing_ns
    stamps[400:] += 5_000  # a "silence" of 5 us
    timing = time_topic("/AAA", "sensor_msgs/msg/Imu", stamps, T0, int(stamps[-1]))
    assert timing.rate_hz is None or timing.rate_hz <= MAX_RATE_HZ
    assert timing.findings == ()


def test_one_long_silence_on_a_slow_topic_needs_the_ratio_too() -> None:
    """A 1 Hz battery silent for 5 s: over MIN_GAP_S but under 10 periods, so no gap."""
    stamps = _cut(T0 + np.arange(100, dtype=np.int64) * NS, 40.0, 4.0)
    assert time_topic("/battery", "sensor_msgs/msg/BatteryState", stamps, T0, T0).findings == ()
    stamps = _cut(T0 + np.arange(100, dtype=np.int64) * NS, 40.0, 12.0)
    (finding,) = time_topic("/battery", "sensor_msgs/msg/BatteryState", stamps, T0, T0).findings
    assert (finding.end_ns - finding.start_ns) / NS == pytest.approx(13.0)
