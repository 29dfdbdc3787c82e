"""Why a skill reached its worst score: R at that moment split into the paper's factors.

At the first moment a skill's R reaches its maximum, R is the score of one active fault of the
primitive giving R (Eq. 1): R = Υ × (χ + ψ) with Υ = Severity × Extent and
ψ = Persistence × Occurrence (Eq. 2, 3). The factors are taken as the scoring took them at that
moment: the persistence the fault had then (intermittent until it turned permanent), the χ of
the redundancy left then, and the occurrence the scores used (declared or observed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from safety_audit.detectors._records import FaultRecord
from safety_audit.domains import Availability, Persistence
from safety_audit.model.score import leite2018_score
from safety_audit.model.timeline import fault_chi
from safety_audit.profile import PrimitiveSpec

__all__ = ["Decomposition", "decompose"]

_TOLERANCE = 1e-9
"""How closely the recomputed score must match R (they come from the same formula)."""


@dataclass(frozen=True, slots=True)
class Decomposition:
    """A skill's R at its worst moment, factor by factor (MODEL.md 4.2).

    Attributes:
        t_s: The first moment R reached its maximum, since the recording start. [s]
        score: R there.
        primitive: The primitive giving R.
        fault_id: The fault whose score R is.
        rule: The rule that raised it.
        source: ``hardware``, ``software`` or ``unknown``.
        severity: Severity factor (0, 2 or 6).
        extent: Extent factor (1 or 2).
        availability: χ then (0 redundant, 1 eminent, 2 singular).
        persistence: Persistence then (1 intermittent, 2 permanent).
        occurrence: Occurrence the scores used (1 to 4).
        upsilon: Υ = Severity × Extent, coefficients applied.
        chi_term: χ, coefficient applied.
        psi: ψ = Persistence × Occurrence, coefficients applied.
    """

    t_s: float
    score: float
    primitive: str
    fault_id: str
    rule: str
    source: str
    severity: int
    extent: int
    availability: int
    persistence: int
    occurrence: int
    upsilon: float
    chi_term: float
    psi: float

    @property
    def from_availability(self) -> float:
        """The part of R that χ contributes: Υ × χ."""
        return self.upsilon * self.chi_term

    @property
    def from_persistence(self) -> float:
        """The part of R that ψ contributes: Υ × Persistence × Occurrence."""
        return self.upsilon * self.psi


def _state_at(fault: FaultRecord, primitive: PrimitiveSpec, t_ns: int) -> tuple[int, int]:
    """χ and persistence of an active fault at a time, as the timeline scores it."""
    persistence = fault.persistence
    if fault.permanent_ns is not None and t_ns < fault.permanent_ns:
        persistence = Persistence.INTERMITTENT
    chi: Availability = fault_chi(fault, primitive)
    for t, step in fault.chi_steps:
        if t <= t_ns:
            chi = step
    return int(chi), int(persistence)


def decompose(
    faults: Sequence[FaultRecord],
    primitive: PrimitiveSpec,
    t_ns: int,
    t_s: float,
    score: float,
    coefficients: Mapping[str, float] | None,
) -> Decomposition | None:
    """Split R at ``t_ns`` into the factors of the fault that gives it.

    Args:
        faults: The faults of the skill's primitive that gives R (any order).
        primitive: That primitive, with the factors the scores used.
        t_ns: The moment. [ns]
        t_s: The same moment since the recording start. [s]
        score: R at that moment.
        coefficients: The scoring coefficients, or None when all are 1.

    Returns:
        The decomposition, or None when no active fault there scores R (which the timeline
        rules out; the report then shows no decomposition rather than a wrong one).
    """
    k = dict.fromkeys(("severity", "extent", "availability", "persistence", "occurrence"), 1.0)
    if coefficients:
        k.update({name: float(value) for name, value in coefficients.items() if name in k})
    best: Decomposition | None = None
    for fault in sorted(faults, key=lambda f: (f.raised_ns, f.id)):
        if fault.raised_ns > t_ns or (fault.cleared_ns is not None and fault.cleared_ns <= t_ns):
            continue
        chi, persistence = _state_at(fault, primitive, t_ns)
        value = leite2018_score(
            int(primitive.severity),
            int(primitive.extent),
            chi,
            persistence,
            int(primitive.occurrence),
            coefficients=coefficients,
        )
        if abs(value - score) > _TOLERANCE * max(1.0, abs(score)):
            continue
        best = Decomposition(
            t_s=t_s,
            score=score,
            primitive=primitive.name,
            fault_id=fault.id,
            rule=fault.rule,
            source=fault.source.value,
            severity=int(primitive.severity),
            extent=int(primitive.extent),
            availability=chi,
            persistence=persistence,
            occurrence=int(primitive.occurrence),
            upsilon=int(primitive.severity) * k["severity"] * int(primitive.extent) * k["extent"],
            chi_term=chi * k["availability"],
            psi=persistence * k["persistence"] * int(primitive.occurrence) * k["occurrence"],
        )
        break
    return best
