"""``info``'s timing of one topic: its rate, its expected period, and its gaps.

Everything here works on one topic's sorted log times; nothing is deserialised.

**With a profile** that maps the topic, the profile's period rules, exactly as the audit's GAP
records do (:func:`profile_gaps`): a silence of more than ``gap_factor`` periods, counted from
the recording's start to its end (a mapped signal must cover the whole mission), is one finding
each, with the audit's wording.

**Without one** (or for a topic the profile does not map), the expected period is the topic's
own median interval, and a silence is a gap only when it is both longer than
:data:`GAP_RATIO` median periods and at least :data:`MIN_GAP_S` long. A topic's gaps are
collapsed into one finding (how many, the longest, where the first few are). No gap is ever
raised for a topic whose own rate says nothing about when its next message is due:

- an *event-like* type or topic (:func:`event_like`: strings, logs, empty messages, service and
  action events, a topic named ``...event...``);
- too few messages (fewer than :data:`MIN_MESSAGES`);
- an *irregular* publisher: intervals spread widely around their median (a robust coefficient
  of variation, ``1.4826 * MAD / median``, above :data:`MAX_ROBUST_CV`), or bursts (more than
  :data:`MAX_LONG_SHARE` of the intervals over :data:`LONG_FACTOR` medians).

A rate is only given for at least two messages spanning at least :data:`MIN_RATE_SPAN_S`,
and never above :data:`MAX_RATE_HZ` (stamps bunched in one instant give no rate at all).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from safety_audit.readers._types import IntegrityIssue, IntegrityKind

if TYPE_CHECKING:
    from safety_audit.profile import SignalSpec

__all__ = [
    "GAP_RATIO",
    "LONG_FACTOR",
    "MAX_LONG_SHARE",
    "MAX_RATE_HZ",
    "MAX_ROBUST_CV",
    "MIN_GAP_S",
    "MIN_MESSAGES",
    "MIN_PERIOD_S",
    "MIN_RATE_SPAN_S",
    "SHOWN_GAPS",
    "TopicTiming",
    "event_like",
    "profile_gaps",
    "time_topic",
]

Int64Array = npt.NDArray[np.int64]

_NS_PER_S = 1_000_000_000

GAP_RATIO = 10.0
"""Without a profile, a silence must exceed this many of the topic's median periods. [1]"""

MIN_GAP_S = 1.0
"""Without a profile, a silence shorter than this is never a gap, whatever the ratio. [s]"""

MIN_MESSAGES = 20
"""Without a profile, a topic with fewer messages has no observed period to hold it to."""

MAX_ROBUST_CV = 0.5
"""Above this robust coefficient of variation of its intervals a publisher is irregular. [1]"""

LONG_FACTOR = 3.0
"""An interval over this many median periods counts as long (bursts, pauses). [1]"""

MAX_LONG_SHARE = 0.05
"""A publisher with more than this share of long intervals is bursty, thus irregular. [1]"""

MIN_RATE_SPAN_S = 1e-3
"""A topic whose messages span less than this has no rate (its stamps are one instant). [s]"""

MIN_PERIOD_S = 1e-6
"""A median interval shorter than this is no period (stamps bunched in one instant). [s]"""

MAX_RATE_HZ = 1e6
"""A mean rate above this is not a publisher's (synthetic or coarse stamps): no rate. [Hz]"""

SHOWN_GAPS = 3
"""Gaps a collapsed finding names by their place; the rest are counted."""

_EVENT_TYPE = re.compile(
    r"(?:^|/)(?:String|Empty|Log|[A-Za-z0-9]*Events?|[A-Za-z0-9]*_Event|"
    r"[A-Za-z0-9]*_(?:Goal|Result|Feedback)|GoalStatusArray|KeyValue)$"
)
_EVENT_TOPIC = re.compile(r"event|goal|/rosout|_service_event|/_action/|/tf_static$", re.IGNORECASE)


def event_like(topic: str, msgtype: str) -> bool:
    """Whether a topic publishes when something happens, not at a rate.

    Strings, log records, empty messages, ``...Event`` types, service and action events, and
    topics named after events or goals (``/mission/events``, ``/mission/goal``), ``/rosout``
    and ``/tf_static``.
    """
    return bool(_EVENT_TYPE.search(msgtype) or _EVENT_TOPIC.search(topic))


@dataclass(frozen=True, slots=True)
class TopicTiming:
    """How one topic was timed.

    Attributes:
        rate_hz: Mean rate over its own span; None with fewer than two messages or no span. [Hz]
        period_s: Expected period: the profile's, else its own median interval; None when it
            has none (too few messages, stamps at one instant). [s]
        max_gap_s: Longest interval between consecutive messages. [s]
        regular: ``periodic`` (gaps are looked for), or why not: ``event``, ``few``,
            ``irregular``, ``bursty``; ``profile`` when the profile's period rules.
        gaps: Silences found (each gap of a mapped topic; one collapsed finding otherwise
            counts several).
        findings: The GAP integrity records.
    """

    rate_hz: float | None
    period_s: float | None
    max_gap_s: float
    regular: str
    gaps: int
    findings: tuple[IntegrityIssue, ...]


def _rate(stamps: Int64Array) -> float | None:
    if len(stamps) < 2:
        return None
    span_s = float(stamps[-1] - stamps[0]) / _NS_PER_S
    if span_s < MIN_RATE_SPAN_S:
        return None
    rate = (len(stamps) - 1) / span_s
    return rate if rate <= MAX_RATE_HZ else None


def _regularity(deltas: Int64Array, median_ns: float) -> str:
    if median_ns <= 0:
        return "irregular"
    mad = float(np.median(np.abs(deltas - median_ns)))
    if 1.4826 * mad / median_ns > MAX_ROBUST_CV:
        return "irregular"
    if float(np.mean(deltas > LONG_FACTOR * median_ns)) > MAX_LONG_SHARE:
        return "bursty"
    return "periodic"


def profile_gaps(
    topic: str,
    spec: SignalSpec,
    stamps: Int64Array,
    start_ns: int,
    end_ns: int,
    gap_factor: float = 5.0,
) -> list[IntegrityIssue]:
    """The audit's GAP records for a profile signal on ``topic``: the same rule and wording.

    Args:
        topic: The topic.
        spec: The profile signal mapped to it (``period_s`` set).
        stamps: Its log times, sorted. [ns]
        start_ns: The recording's first message. [ns]
        end_ns: The recording's last message. [ns]
        gap_factor: A silence of more than this many periods is a gap. [1]
    """
    period_s = spec.period_s
    if period_s is None or not len(stamps):
        return []
    start = min(start_ns, int(stamps[0]))
    end = max(end_ns, int(stamps[-1]))
    edges = np.concatenate(([start], stamps, [end]))
    silent = np.diff(edges)
    out: list[IntegrityIssue] = []
    for i in np.flatnonzero(silent > gap_factor * period_s * _NS_PER_S):
        begin, finish = int(edges[i]), int(edges[i + 1])
        if i == 0:
            where = "before its first message"
        elif i == len(silent) - 1:
            where = "after its last message"
        else:
            where = "between two messages"
        detail = (
            f"signal {spec.name!r} silent for {(finish - begin) / _NS_PER_S:.6g} s "
            f"{where} (period {period_s:g} s, gap limit {gap_factor * period_s:g} s)"
        )
        out.append(IntegrityIssue(IntegrityKind.GAP, topic, begin, finish, detail))
    return out


def time_topic(
    topic: str,
    msgtype: str,
    stamps: Int64Array,
    start_ns: int,
    end_ns: int,
    spec: SignalSpec | None = None,
    gap_factor: float = 5.0,
) -> TopicTiming:
    """Time one topic and find its gaps (see the module's rules).

    Args:
        topic: The topic (untrusted text; findings quote no more of it than the caller shows).
        msgtype: Its type, ROS 2 spelling.
        stamps: Its log times, sorted. [ns]
        start_ns: The recording's first message. [ns]
        end_ns: The recording's last message. [ns]
        spec: The profile signal mapped to it, if any.
        gap_factor: With a profile period: a silence of more than this many periods. [1]
    """
    deltas = np.diff(stamps) if len(stamps) > 1 else np.zeros(0, dtype=np.int64)
    max_gap_s = float(deltas.max()) / _NS_PER_S if len(deltas) else 0.0
    rate = _rate(stamps)
    if spec is not None and spec.period_s is not None:
        found = profile_gaps(topic, spec, stamps, start_ns, end_ns, gap_factor)
        return TopicTiming(rate, spec.period_s, max_gap_s, "profile", len(found), tuple(found))
    median_ns = float(np.median(deltas)) if len(deltas) else 0.0
    period_s = median_ns / _NS_PER_S if median_ns >= MIN_PERIOD_S * _NS_PER_S else None
    if event_like(topic, msgtype):
        regular = "event"
    elif len(stamps) < MIN_MESSAGES or rate is None:
        regular = "few"
    else:
        regular = _regularity(deltas, median_ns)
    if regular != "periodic" or period_s is None:
        return TopicTiming(rate, period_s, max_gap_s, regular, 0, ())
    limit_ns = max(GAP_RATIO * median_ns, MIN_GAP_S * _NS_PER_S)
    where = np.flatnonzero(deltas > limit_ns)
    if not where.size:
        return TopicTiming(rate, period_s, max_gap_s, regular, 0, ())
    return TopicTiming(
        rate,
        period_s,
        max_gap_s,
        regular,
        int(where.size),
        (_collapsed(topic, stamps, where, deltas, period_s, start_ns, limit_ns),),
    )


def _collapsed(
    topic: str,
    stamps: Int64Array,
    where: npt.NDArray[np.intp],
    deltas: Int64Array,
    period_s: float,
    start_ns: int,
    limit_ns: float,
) -> IntegrityIssue:
    """One finding for all of a topic's gaps: how many, the longest, where the first few are."""
    longest = int(where[np.argmax(deltas[where])])
    begin, finish = int(stamps[longest]), int(stamps[longest + 1])
    places = ", ".join(
        f"{(stamps[i] - start_ns) / _NS_PER_S:.3f}-{(stamps[i + 1] - start_ns) / _NS_PER_S:.3f} s"
        for i in where[:SHOWN_GAPS]
    )
    more = f" and {where.size - SHOWN_GAPS} more" if where.size > SHOWN_GAPS else ""
    count = "1 silence" if where.size == 1 else f"{where.size} silences"
    detail = (
        f"{count} of more than {limit_ns / _NS_PER_S:.3g} s "
        f"({GAP_RATIO:g} x its median period {period_s:.3g} s, at least {MIN_GAP_S:g} s); "
        f"longest {(finish - begin) / _NS_PER_S:.3f} s; at {places}{more}"
    )
    return IntegrityIssue(IntegrityKind.GAP, topic, begin, finish, detail)
