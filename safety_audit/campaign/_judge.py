"""Judging one injected copy's audit against what its probe expected.

The audit comes back as the batch's JSON result; its fault records are matched with the one
matcher (`safety_audit.sim.compare.window_hits`): a fault on the expected primitive raised from
the fault's start to its end plus the rule's window and a slack, and not cleared before it
began. A fault the untouched recording raises too (same rule, raised within half a second) is
the background's, not the probe's. A gated rule (``frozen``) that did not raise while its
reference stood still over the fault is said to have judged nothing, not to have missed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from safety_audit.campaign._plan import Expected, Motion, Probe, moving_spans
from safety_audit.detectors import FaultRecord
from safety_audit.domains import FaultSource, Persistence
from safety_audit.sim.compare import window_hits

__all__ = ["SLACK_S", "Outcome", "faults_of", "judge"]

SLACK_S = 2.0
"""Seconds past the rule's own window a detection still counts as in time. [s]"""

_NS = 1_000_000_000
_SAME_NS = 500_000_000


@dataclass(frozen=True, slots=True)
class Outcome:
    """What one expected monitor did with one probe.

    Attributes:
        expected: The monitor.
        status: ``detected`` (within its window plus `SLACK_S`), ``late``, ``unknown`` (the
            primitive was marked not assessable over the fault instead), ``missed``, or
            ``not_injected``.
        delay_s: The first matching raise after the fault's start, or None. [s]
        rules: The rules of the matching faults (the expected monitor's, or others').
        sources: The sources they gave.
        persistences: The persistences they gave (``intermittent``, ``permanent``).
        truth_persistence: What the fault should be given: permanent when it lasts the
            monitor's ``permanent_after_s``, else intermittent.
        reason: Why it was missed, late or unknown; ``""`` when detected.
    """

    expected: Expected
    status: str
    delay_s: float | None
    rules: tuple[str, ...]
    sources: tuple[str, ...]
    persistences: tuple[str, ...]
    truth_persistence: str
    reason: str = ""

    @property
    def seen(self) -> bool:
        """Detected, late or not, or marked UNKNOWN: the profile did not stay silent."""
        return self.status in ("detected", "late", "unknown")

    @property
    def source_ok(self) -> bool:
        """Whether some matching fault gave the injected source (hardware)."""
        return "hardware" in self.sources

    @property
    def persistence_ok(self) -> bool:
        """Whether some matching fault gave the truth's persistence."""
        return self.truth_persistence in self.persistences


def faults_of(doc: Mapping[str, Any]) -> list[FaultRecord]:
    """The fault records of a JSON result, times in ns since the recording's start."""
    out = []
    for f in doc.get("faults", []):
        cleared = f.get("cleared_t_s")
        out.append(
            FaultRecord(
                id=str(f["id"]),
                skill=str(f["skill"]),
                primitive=str(f["primitive"]),
                rule=str(f["rule"]),
                persistence=Persistence[str(f["persistence"]).upper()],
                source=FaultSource(str(f["source"])),
                raised_ns=round(float(f["raised_t_s"]) * _NS),
                cleared_ns=None if cleared is None else round(float(cleared) * _NS),
                unit=f.get("unit"),
            )
        )
    return out


def _background(d: FaultRecord, baseline: Sequence[FaultRecord]) -> bool:
    return any(
        b.skill == d.skill
        and b.primitive == d.primitive
        and b.rule == d.rule
        and abs(b.raised_ns - d.raised_ns) <= _SAME_NS
        for b in baseline
    )


def _unknown_over(doc: Mapping[str, Any], skill: str, primitive: str, lo: float, hi: float) -> bool:
    return any(
        u.get("skill") == skill
        and u.get("primitive") == primitive
        and float(u["start_t_s"]) < hi
        and float(u["end_t_s"]) > lo
        for u in doc.get("unknown", [])
    )


def _still(exp: Expected, lo_s: float, hi_s: float, motion: Motion | None) -> str:
    """Why a gated monitor judged nothing over ``[lo_s, hi_s]``, or ``""`` when it could.

    It could where its reference moved for its window at a stretch somewhere in the fault;
    ``""`` too when the gate or the reference is not known.
    """
    gate = exp.gate
    if gate is None or motion is None or gate.reference not in motion:
        return ""
    t, v = motion[gate.reference]
    for a, b in moving_spans(t, v, gate):
        if min(b, hi_s) - max(a, lo_s) >= exp.window_s:
            return ""
    return (
        f"its reference {gate.reference} was still over the fault (|value| under "
        f"{gate.min_motion:g}, or a gap, within every {exp.window_s:.2f} s): {exp.monitor} "
        f"({exp.rule}) judges nothing while it is still"
    )


def judge(
    probe: Probe,
    doc: Mapping[str, Any],
    baseline: Sequence[FaultRecord],
    motion: Motion | None = None,
) -> tuple[tuple[Outcome, ...], tuple[str, ...]]:
    """Each expected monitor's outcome, and the faults a control (or nobody) expected.

    Args:
        probe: The probe.
        doc: The copy's JSON result.
        baseline: The untouched recording's faults.
        motion: The untouched recording's references of gated monitors (times since its
            start [s]), or None: not known.

    Returns:
        The outcomes in the probe's order, and ``skill.primitive/rule`` of every fault in the
        probe's window that no expected monitor explains and the background does not raise.
    """
    fault = probe.fault
    faults = [d for d in faults_of(doc) if d.rule != "timeout" and not _background(d, baseline)]
    start_ns = round(fault.start_s * _NS)
    explained: set[str] = set()
    outcomes = []
    for exp in probe.expected:
        budget_s = exp.window_s + SLACK_S
        hits = window_hits(
            faults,
            skill=exp.skill,
            primitive=exp.primitive,
            lo_ns=start_ns,
            hi_ns=round((fault.end_s + budget_s) * _NS),
            onset_ns=start_ns,
        )
        explained.update(d.id for d in hits)
        persistent = exp.permanent_after_s is not None and fault.duration_s >= exp.permanent_after_s
        truth_persistence = "permanent" if persistent else "intermittent"
        rules = tuple(sorted({d.rule for d in hits}))
        sources = tuple(sorted({d.source.value for d in hits}))
        persistences = tuple(sorted({d.persistence.name.lower() for d in hits}))
        if hits:
            delay = (min(d.raised_ns for d in hits) - start_ns) / _NS
            if delay <= budget_s:
                status, reason = "detected", ""
            else:
                status = "late"
                reason = f"raised {delay:.2f} s after the start, past its window {budget_s:.2f} s"
            if exp.rule != "goto" and exp.monitor not in rules:
                reason = (reason + "; " if reason else "") + (
                    f"raised by {', '.join(rules)}, not by {exp.monitor}"
                )
                still = _still(exp, fault.start_s, fault.end_s, motion)
                reason += f" ({still})" if still else ""
            outcomes.append(
                Outcome(exp, status, delay, rules, sources, persistences, truth_persistence, reason)
            )
            continue
        lo, hi = fault.start_s, fault.end_s + budget_s
        if _unknown_over(doc, exp.skill, exp.primitive, lo, hi):
            reason = "the primitive was UNKNOWN (not assessable) over the fault, not raised"
            outcomes.append(Outcome(exp, "unknown", None, (), (), (), truth_persistence, reason))
            continue
        elsewhere = sorted(
            {
                f"{d.skill}.{d.primitive}/{d.rule}"
                for d in faults
                if start_ns <= d.raised_ns <= round(hi * _NS)
            }
        )
        still = _still(exp, fault.start_s, fault.end_s, motion)
        if still:
            reason = still
            if elsewhere:
                reason += f"; raised only elsewhere: {', '.join(elsewhere)[:200]}"
        elif elsewhere:
            reason = f"raised only elsewhere: {', '.join(elsewhere)[:200]}"
        elif exp.rule == "goto":
            reason = (
                f"no GoTo fault on {exp.primitive}: the skill was not in the phase its rule "
                "watches, or the fault did not stop its progress"
            )
        else:
            reason = (
                f"{exp.monitor} ({exp.rule}) did not raise within {budget_s:.2f} s of the end: "
                f"the {fault.kind} stayed inside its threshold on this background"
            )
        outcomes.append(Outcome(exp, "missed", None, (), (), (), truth_persistence, reason))
    end_ns = round((fault.end_s + SLACK_S) * _NS)
    others = tuple(
        sorted(
            {
                f"{d.skill}.{d.primitive}/{d.rule}"
                for d in faults
                if d.id not in explained and start_ns <= d.raised_ns <= end_ns
            }
        )
    )
    return tuple(outcomes), others
