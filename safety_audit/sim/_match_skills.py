"""Matching the truth of the skills that run all the time beside GoTo (``zarco_mission``).

Part of :mod:`safety_audit.sim.compare`, which re-exports these names; its module doc gives the
rules.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from safety_audit.detectors import FaultRecord, Unknown
from safety_audit.profile import Profile
from safety_audit.sim import SimResult
from safety_audit.sim._match import (
    _HitChecks,
    _overlapped,
    explains,
    monitor_lag_ns,
    window_hits,
)
from safety_audit.sim._match_goto import GOTO_SKILL
from safety_audit.sim._truth import Outcome, SkillFault, perfect_audit_for

SkillStatus = Literal["found", "missed", "wrong_unit", "wrong_persistence", "wrong_source"]
"""How one truth fault on a skill that runs all the time fared."""


def truth_for(sim: SimResult, profile: Profile) -> Outcome:
    """The truth an audit with ``profile`` is judged against.

    ``sim.expected`` (the shipped GoTo-only profile's) when the profile has the GoTo skill
    alone; else :func:`~safety_audit.sim._truth.perfect_audit_for` with that profile.
    """
    if set(profile.skills) == {GOTO_SKILL}:
        return sim.expected
    return perfect_audit_for(sim, profile)


def _skill_hi_ns(truth: SkillFault, end_ns: int, lag_ns: int) -> int:
    return (truth.cleared_ns if truth.cleared_ns is not None else end_ns) + lag_ns


@dataclass(frozen=True, slots=True)
class SkillFaultMatch(_HitChecks):
    """One truth fault on a skill that runs all the time and the detector faults that match it.

    Attributes:
        truth: The perfect auditor's fault record.
        hits: Detector faults on its primitive in its window with its unit (see the module's
            doc).
        other_units: Without hits, detector faults on its primitive in its window with another
            unit (or with a unit where the truth has none, or none where it has one).
        lag_ns: The primitive's monitor lag the window allows after the truth clears. [ns]
    """

    truth: SkillFault
    hits: tuple[FaultRecord, ...]
    other_units: tuple[FaultRecord, ...] = ()
    lag_ns: int = 0

    @property
    def key(self) -> str:
        """``cause:skill.primitive[unit]``, as ``KNOWN_GAPS_MISSION`` of the tests names it."""
        t = self.truth
        unit = f"[{t.unit}]" if t.unit is not None else ""
        return f"{t.cause}:{t.skill}.{t.primitive}{unit}"

    @property
    def status(self) -> SkillStatus:
        """Found, or the first criterion it fails: unit, source, persistence."""
        if not self.hits:
            return "wrong_unit" if self.other_units else "missed"
        return self.hit_status()

    @property
    def coverage(self) -> str:
        """The status, with what the detectors said instead after a colon.

        ``found``, ``missed``, ``wrong_unit:<the units found, none for no unit>``,
        ``wrong_source:<the hits' sources>`` or ``wrong_persistence:<the hits' persistences>``.
        """
        status = self.status
        if status == "wrong_unit":
            units = sorted({d.unit or "none" for d in self.other_units})
            return "wrong_unit:" + ",".join(units)
        if status == "wrong_source":
            return "wrong_source:" + ",".join(sorted({d.source.value for d in self.hits}))
        if status == "wrong_persistence":
            found = sorted({d.persistence.name.lower() for d in self.hits})
            return "wrong_persistence:" + ",".join(found)
        return status

    @property
    def delay_ns(self) -> int | None:
        """The latency past the primitive's monitor lag (its rules' window); None without hits."""
        latency = self.latency_ns
        return None if latency is None else latency - self.lag_ns


def match_skill_faults(
    sim: SimResult, faults: Sequence[FaultRecord], profile: Profile
) -> tuple[SkillFaultMatch, ...]:
    """Match every truth fault of ``sim.expected.skill_faults`` with the detector faults."""
    out = []
    for truth in sim.expected.skill_faults:
        lag = monitor_lag_ns(profile, truth.skill, truth.primitive)
        hi = _skill_hi_ns(truth, sim.end_ns, lag)
        window = window_hits(
            faults,
            skill=truth.skill,
            primitive=truth.primitive,
            lo_ns=None,
            hi_ns=hi,
            onset_ns=truth.raised_ns,
        )
        hits = tuple(d for d in window if d.unit == truth.unit)
        others = () if hits else tuple(d for d in window if d.unit != truth.unit)
        out.append(SkillFaultMatch(truth, hits, others, lag))
    return tuple(out)


def skill_coverage(
    sim: SimResult, faults: Sequence[FaultRecord], profile: Profile
) -> dict[str, str]:
    """``cause:skill.primitive[unit]`` -> :attr:`SkillFaultMatch.coverage`."""
    return {m.key: m.coverage for m in match_skill_faults(sim, faults, profile)}


def skill_false_alarms(
    sim: SimResult, faults: Sequence[FaultRecord], profile: Profile
) -> tuple[FaultRecord, ...]:
    """Detector faults on the primitives the truth judges beyond GoTo that none explains."""
    judged = set(sim.expected.judged)
    alarms = []
    for d in faults:
        if (d.skill, d.primitive) not in judged:
            continue
        lag = monitor_lag_ns(profile, d.skill, d.primitive)
        explained = any(
            (d.unit is None or truth.unit is None or d.unit == truth.unit)
            and explains(
                d,
                skill=truth.skill,
                primitive=truth.primitive,
                onset_ns=truth.raised_ns,
                hi_ns=_skill_hi_ns(truth, sim.end_ns, lag),
            )
            for truth in sim.expected.skill_faults
        )
        if not explained:
            alarms.append(d)
    return tuple(alarms)


def missed_skill_unknown(
    sim: SimResult, unknown: Sequence[Unknown]
) -> tuple[tuple[str, str, int, int], ...]:
    """The truth's UNKNOWN (skill, primitive, start, end) beyond GoTo no detector one overlaps."""
    return tuple(
        (skill, primitive, lo, hi)
        for skill, primitive, lo, hi in sim.expected.skill_unknown
        if not _overlapped(unknown, skill, primitive, lo, hi)
    )
