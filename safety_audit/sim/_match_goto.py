"""Matching the GoTo truth (``SimResult.expected``) fault by fault.

Part of :mod:`safety_audit.sim.compare`, which re-exports these names; its module doc gives the
rules.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from safety_audit.detectors import FaultRecord, Unknown
from safety_audit.sim import GotoTruth, SimResult
from safety_audit.sim._match import (
    _HitChecks,
    _overlapped,
    earliest_raise_ns,
    explains,
    window_hits,
)
from safety_audit.sim._rule_window import (
    rule_reference_ns,
    rule_window_ns,
    true_rule_fires_ns,
)
from safety_audit.sim._truth import TruthFault

GOTO_SKILL = "goto"
"""The skill the ground truth covers."""

TIMEOUT_MATCH_NS = 20_000_000
"""How close a detector /timeout fault must be raised to the truth's. [ns]"""


Status = Literal["found", "missed", "wrong_primitive", "wrong_persistence", "wrong_source"]
"""How one truth fault fared."""


def _lag_ns(goto: GotoTruth) -> int:
    return round((goto.params["p1_s"] + goto.params["p2_s"]) * 1e9)


def _hi_ns(truth: TruthFault, goto: GotoTruth) -> int:
    """The latest a detection explained by ``truth`` can be raised (before the GoTo cap)."""
    return (truth.cleared_ns if truth.cleared_ns is not None else goto.end_ns) + _lag_ns(goto)


def _goto_window(
    faults: Sequence[FaultRecord], truth: TruthFault, goto: GotoTruth, primitive: str | None
) -> list[FaultRecord]:
    """Non-timeout faults on ``primitive`` (any, for None) in ``truth``'s window in ``goto``."""
    return window_hits(
        [d for d in faults if d.rule != "timeout"],
        skill=GOTO_SKILL,
        primitive=primitive,
        lo_ns=goto.start_ns,
        hi_ns=min(_hi_ns(truth, goto), goto.end_ns),
        onset_ns=truth.raised_ns,
    )


def _hits(truth: TruthFault, goto: GotoTruth, faults: Sequence[FaultRecord]) -> list[FaultRecord]:
    if truth.cause == "timeout":
        return [
            d
            for d in faults
            if d.primitive == truth.primitive
            and d.rule == "timeout"
            and abs(d.raised_ns - truth.raised_ns) < TIMEOUT_MATCH_NS
        ]
    return _goto_window(faults, truth, goto, truth.primitive)


@dataclass(frozen=True, slots=True)
class FaultMatch(_HitChecks):
    """One truth fault and the detector faults that match it.

    Attributes:
        truth: The perfect auditor's fault record.
        hits: Detector faults on its primitive in its window (see the module's doc).
        elsewhere: Without hits, detector faults on other GoTo primitives in the same window.
        reference_ns: When a detector can first be expected to raise it
            (:func:`rule_reference_ns`); None when not computed. [ns]
        true_rule_ns: When the primitive's rule fires on the true motion (:func:`true_rule_ns`);
            None when it does not (or for a /timeout). [ns]
    """

    truth: TruthFault
    hits: tuple[FaultRecord, ...]
    elsewhere: tuple[FaultRecord, ...] = ()
    reference_ns: int | None = None
    true_rule_ns: int | None = None

    @property
    def key(self) -> str:
        """``cause:primitive``, as ``KNOWN_GAPS`` of the tests names it."""
        return f"{self.truth.cause}:{self.truth.primitive}"

    @property
    def coverage(self) -> str:
        """``found``, ``missed`` or ``wrong_source:<the hits' sources>`` (persistence aside)."""
        if not self.hits:
            return "missed"
        if self.source_ok:
            return "found"
        return "wrong_source:" + ",".join(sorted({d.source.value for d in self.hits}))

    @property
    def status(self) -> Status:
        """Found, or the first criterion it fails: primitive, source, persistence."""
        if not self.hits:
            return "wrong_primitive" if self.elsewhere else "missed"
        return self.hit_status()

    @property
    def delay_ns(self) -> int | None:
        """The earliest hit's ``raised_ns`` past :attr:`reference_ns`; None without either."""
        first = earliest_raise_ns(self.hits)
        if first is None or self.reference_ns is None:
            return None
        return first - self.reference_ns


def _goto_faults(faults: Sequence[FaultRecord]) -> list[FaultRecord]:
    return [d for d in faults if d.skill == GOTO_SKILL]


def match_faults(sim: SimResult, faults: Sequence[FaultRecord]) -> tuple[FaultMatch, ...]:
    """Match every truth fault of ``sim`` with the detector faults, in the truth's order."""
    gotos = {g.index: g for g in sim.gotos}
    ours = _goto_faults(faults)
    out = []
    for truth in sim.expected.faults:
        goto = gotos[truth.goto]
        hits = _hits(truth, goto, ours)
        elsewhere: list[FaultRecord] = []
        if not hits and truth.cause != "timeout":
            elsewhere = [
                d for d in _goto_window(ours, truth, goto, None) if d.primitive != truth.primitive
            ]
        out.append(FaultMatch(truth, tuple(hits), tuple(elsewhere), rule_reference_ns(sim, truth)))
    return tuple(out)


def coverage(sim: SimResult, faults: Sequence[FaultRecord]) -> dict[str, str]:
    """``cause:primitive`` -> :attr:`FaultMatch.coverage`.

    A key that several truth faults share (a fault clipped to two GoTos, the /timeout of each
    GoTo) holds the last one's: :func:`match_faults` has them all.
    """
    return {m.key: m.coverage for m in match_faults(sim, faults)}


def false_alarms(sim: SimResult, faults: Sequence[FaultRecord]) -> tuple[FaultRecord, ...]:
    """Detector faults on GoTo primitives (not /timeout) that no truth fault explains."""
    gotos = {g.index: g for g in sim.gotos}
    alarms = []
    for d in _goto_faults(faults):
        if d.rule == "timeout":
            continue
        explained = any(
            explains(
                d,
                skill=GOTO_SKILL,
                primitive=truth.primitive,
                onset_ns=truth.raised_ns,
                hi_ns=_hi_ns(truth, gotos[truth.goto]),
            )
            for truth in sim.expected.faults
        )
        if not explained:
            alarms.append(d)
    return tuple(alarms)


def on_true_motion(sim: SimResult, d: FaultRecord) -> bool:
    """Whether the paper's rule also raises a GoTo detection on the true motion.

    Its rule fires on the simulator's true state in a window that ends while the detection is
    active (from one window before its raise): the motion really was impaired, by the
    environment (a gust holding a Rotation back) if no injected fault explains it.
    """
    goto = next((g for g in sim.gotos if g.start_ns <= d.raised_ns <= g.end_ns), None)
    if goto is None or d.rule == "timeout":
        return False
    window = rule_window_ns(goto, d.primitive)
    hi = d.cleared_ns if d.cleared_ns is not None else goto.end_ns
    return true_rule_fires_ns(sim, goto, d.primitive, d.raised_ns - window, hi) is not None


def missed_unknown(
    sim: SimResult, unknown: Sequence[Unknown]
) -> tuple[tuple[str, int, int, int], ...]:
    """The truth's UNKNOWN intervals (primitive, goto, start, end) no detector UNKNOWN overlaps."""
    return tuple(
        (primitive, goto, lo, hi)
        for primitive, goto, lo, hi in sim.expected.unknown
        if not _overlapped(unknown, GOTO_SKILL, primitive, lo, hi)
    )
