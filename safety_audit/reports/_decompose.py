"""Why a skill reached its worst score: R at that moment split into the paper's factors.

At the first moment a skill's R reaches its maximum, R is the score of one active fault of the
primitive giving R (Eq. 1): R = Υ × (χ + ψ) with Υ = Severity × Extent and
ψ = Persistence × Occurrence (Eq. 2, 3). The model keeps, for every R, the fault piece that gives
it with the factors it was scored with (:class:`safety_audit.model.Cause`): the persistence the
fault had then (intermittent until it turned permanent), the χ of the redundancy left then, and
the occurrence the scores used (declared or observed). This module only lays them out for the
report; it scores nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from safety_audit.model import Cause

__all__ = ["Decomposition", "decomposition"]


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


def decomposition(cause: Cause, t_s: float) -> Decomposition:
    """Lay out the fault piece that gives R at a moment.

    Args:
        cause: The piece, as the timeline carries it for that moment.
        t_s: The moment, since the recording start. [s]
    """
    return Decomposition(
        t_s=t_s,
        score=cause.score,
        primitive=cause.primitive,
        fault_id=cause.fault_id,
        rule=cause.rule,
        source=cause.source.value,
        severity=int(cause.severity),
        extent=int(cause.extent),
        availability=int(cause.availability),
        persistence=int(cause.persistence),
        occurrence=int(cause.occurrence),
        upsilon=cause.upsilon,
        chi_term=cause.chi,
        psi=cause.psi,
    )
