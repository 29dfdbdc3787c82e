"""The one matcher of detector faults against a truth window, shared by every judge.

:mod:`safety_audit.sim.compare` (the GoTo truth and the skills that run all the time) and
:mod:`safety_audit.tuning` (labels of any skill) all match through these functions, reached from
:mod:`safety_audit.sim.compare`, so they cannot disagree.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, Protocol

from safety_audit.detectors import FaultRecord, Unknown
from safety_audit.detectors.generic import WATCHDOG_FACTOR
from safety_audit.profile import Profile


def window_hits(
    faults: Sequence[FaultRecord],
    *,
    skill: str,
    primitive: str | None,
    lo_ns: int | None,
    hi_ns: int,
    onset_ns: int,
) -> list[FaultRecord]:
    """The detector faults that match one truth window, in their order.

    Args:
        faults: Detector fault records.
        skill: The truth's skill.
        primitive: The truth's primitive; None for any primitive of the skill.
        lo_ns: The earliest raise that counts; None for no lower bound. [ns]
        hi_ns: The latest raise that counts. [ns]
        onset_ns: When the truth began: a fault cleared before it does not match. [ns]
    """
    return [
        d
        for d in faults
        if d.skill == skill
        and (primitive is None or d.primitive == primitive)
        and (lo_ns is None or lo_ns <= d.raised_ns)
        and d.raised_ns <= hi_ns
        and (d.cleared_ns is None or d.cleared_ns >= onset_ns)
    ]


def explains(
    d: FaultRecord, *, skill: str, primitive: str | None, onset_ns: int, hi_ns: int
) -> bool:
    """Whether a truth on ``skill.primitive`` from ``onset_ns`` explains detector fault ``d``.

    It does when ``d`` is on the truth's primitive (any, for None) and was raised at or after
    the truth's onset and no later than ``hi_ns`` (its clearing plus the detection lag). [ns]
    """
    return (
        d.skill == skill
        and (primitive is None or d.primitive == primitive)
        and onset_ns <= d.raised_ns <= hi_ns
    )


def source_matches(hits: Sequence[FaultRecord], source: str) -> bool:
    """Whether some hit has the truth's ``source`` (a :class:`Source` value)."""
    return any(d.source.value == source for d in hits)


def persistence_matches(hits: Sequence[FaultRecord], persistence: str) -> bool:
    """Whether some hit has the truth's ``persistence`` (``intermittent`` or ``permanent``)."""
    return any(d.persistence.name.lower() == persistence for d in hits)


def earliest_raise_ns(hits: Sequence[FaultRecord]) -> int | None:
    """Return the earliest hit's ``raised_ns`` in ns; None without hits."""
    return min((d.raised_ns for d in hits), default=None)


class _Truth(Protocol):
    @property
    def raised_ns(self) -> int: ...
    @property
    def source(self) -> str: ...
    @property
    def persistence(self) -> str: ...


class _HitChecks:
    """What a truth fault's hits say of it, for both kinds of match below."""

    __slots__ = ()
    truth: _Truth
    hits: tuple[FaultRecord, ...]

    @property
    def source_ok(self) -> bool:
        """Whether some hit has the truth's source."""
        return source_matches(self.hits, self.truth.source)

    @property
    def persistence_ok(self) -> bool:
        """Whether some hit has the truth's persistence."""
        return persistence_matches(self.hits, self.truth.persistence)

    @property
    def latency_ns(self) -> int | None:
        """The earliest hit's ``raised_ns`` minus the truth's, in ns; None without hits."""
        first = earliest_raise_ns(self.hits)
        return None if first is None else first - self.truth.raised_ns

    def hit_status(self) -> Literal["found", "wrong_source", "wrong_persistence"]:
        """With hits: found, or the first criterion they fail (source, then persistence)."""
        if not self.source_ok:
            return "wrong_source"
        if not self.persistence_ok:
            return "wrong_persistence"
        return "found"


def _overlapped(unknown: Sequence[Unknown], skill: str, primitive: str, lo: int, hi: int) -> bool:
    """Whether a detector UNKNOWN of ``skill.primitive`` overlaps [lo, hi)."""
    return any(
        u.skill == skill and u.primitive == primitive and u.start_ns < hi and u.end_ns > lo
        for u in unknown
    )


def monitor_lag_ns(profile: Profile, skill: str, primitive: str) -> int:
    """How long after a fault clears a primitive's monitors may still raise it, in ns.

    The largest over its monitors of: for a watchdog, ``factor`` + 1 periods of its signal (the
    last message came up to a period before the silence began); for the other rules,
    ``confirm_s`` plus ``max_age_s`` plus the slowest input's period (the first bad sample,
    the other input's hold, the confirmation).
    """
    prim = profile.skills[skill].primitive(primitive)
    lag_s = 0.0
    for mon in prim.monitors:
        periods = [profile.signals[sig].period_s or 0.0 for sig, _ in mon.refs.values()]
        period = max(periods, default=0.0)
        if mon.rule == "watchdog":
            lag_s = max(lag_s, (mon.params.get("factor", WATCHDOG_FACTOR) + 1.0) * period)
        else:
            lag_s = max(lag_s, mon.confirm_s + mon.params.get("max_age_s", 0.0) + period)
    return round(lag_s * 1e9)
