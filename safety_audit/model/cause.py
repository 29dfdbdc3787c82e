"""Which fault gives a score, factor by factor: R = Υ × (χ + ψ) as it was computed (MODEL.md 4.2).

A fault's score changes over its life where it turns permanent (``permanent_ns``) and where the
redundancy left changes χ (``chi_steps``). Each stretch between those changes is a *piece*; the
timeline scores every piece once, here, and keeps the piece that gives each R with the factors
that made it, so the explanation of a score is the computation itself and never a second one.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from safety_audit.detectors import FaultRecord
from safety_audit.domains import (
    Availability,
    Extent,
    FaultSource,
    Occurrence,
    Persistence,
    Severity,
)
from safety_audit.model.score import Level, leite2018_score, levels_of
from safety_audit.profile import PrimitiveSpec

__all__ = ["Cause", "fault_chi", "fault_peak", "fault_pieces", "fault_score"]

_FACTORS = ("severity", "extent", "availability", "persistence", "occurrence")


@dataclass(frozen=True, slots=True)
class Cause:
    """One fault's score over one piece of its life, with the factors that gave it (Eq. 1-3).

    ``score == upsilon * (chi + psi)`` exactly: the three terms are the ones Eq. (1) multiplied,
    coefficients applied, in the same order.

    Attributes:
        fault_id: The fault record's id.
        skill: Its skill.
        primitive: Its primitive.
        rule: The detector rule that raised it.
        source: Hardware, software or unknown.
        start_ns: Start of the piece (the fault raised, turned permanent, or χ changed). [ns]
        end_ns: End of the piece, or None while it is active at the end of the recording. [ns]
        severity: The primitive's Severity, as scored.
        extent: The primitive's Extent, as scored.
        availability: χ over the piece (explicit, from the redundancy left, or from the
            primitive's table).
        persistence: Persistence over the piece (intermittent until it turned permanent).
        occurrence: The occurrence the scores used (declared, or observed).
        upsilon: Υ = Severity × Extent, coefficients applied.
        chi: χ, coefficient applied.
        psi: ψ = Persistence × Occurrence, coefficients applied.
        score: Υ × (χ + ψ).
        level: The level of ``score`` under the cut points the scores used.
    """

    fault_id: str
    skill: str
    primitive: str
    rule: str
    source: FaultSource
    start_ns: int
    end_ns: int | None
    severity: Severity
    extent: Extent
    availability: Availability
    persistence: Persistence
    occurrence: Occurrence
    upsilon: float
    chi: float
    psi: float
    score: float
    level: Level

    @property
    def from_availability(self) -> float:
        """The part of the score that χ contributes: Υ × χ."""
        return self.upsilon * self.chi

    @property
    def from_persistence(self) -> float:
        """The part of the score that ψ contributes: Υ × Persistence × Occurrence."""
        return self.upsilon * self.psi


def fault_chi(fault: FaultRecord, primitive: PrimitiveSpec) -> Availability:
    """χ of a fault, by MODEL.md's precedence.

    1. An explicit χ on the fault record.
    2. Otherwise the primitive's ``chi_by_source`` for the fault's source.
    3. Otherwise Singular, the conservative choice (an unknown source, or a source the profile
       does not list).
    """
    if fault.chi is not None:
        return fault.chi
    return primitive.chi_by_source.get(fault.source, Availability.SINGULAR)


def fault_score(
    fault: FaultRecord, primitive: PrimitiveSpec, coefficients: dict[str, float] | None = None
) -> float:
    """Score of one active fault on its primitive (MODEL.md 4.2)."""
    return leite2018_score(
        int(primitive.severity),
        int(primitive.extent),
        int(fault_chi(fault, primitive)),
        int(fault.persistence),
        int(primitive.occurrence),
        coefficients=coefficients,
    )


def _cause(
    fault: FaultRecord,
    primitive: PrimitiveSpec,
    span: tuple[int, int | None],
    chi: Availability,
    persistence: Persistence,
    coefficients: Mapping[str, float] | None,
    cutpoints: tuple[float, float, float, float],
) -> Cause:
    """Score one piece with :func:`leite2018_score` and keep its terms beside the score."""
    value = leite2018_score(
        int(primitive.severity),
        int(primitive.extent),
        int(chi),
        int(persistence),
        int(primitive.occurrence),
        coefficients=dict(coefficients) if coefficients else None,
    )
    k = dict.fromkeys(_FACTORS, 1.0)
    if coefficients:
        k.update({name: float(coefficients.get(name, 1.0)) for name in _FACTORS})
    # The same products, in the same order, as leite2018_score: Υ (χ + ψ) is the score exactly.
    upsilon = (float(primitive.severity) * k["severity"]) * (float(primitive.extent) * k["extent"])
    chi_term = float(chi) * k["availability"]
    psi = float(persistence) * float(primitive.occurrence) * k["persistence"] * k["occurrence"]
    return Cause(
        fault_id=fault.id,
        skill=fault.skill,
        primitive=fault.primitive,
        rule=fault.rule,
        source=fault.source,
        start_ns=span[0],
        end_ns=span[1],
        severity=primitive.severity,
        extent=primitive.extent,
        availability=Availability(int(chi)),
        persistence=Persistence(int(persistence)),
        occurrence=primitive.occurrence,
        upsilon=upsilon,
        chi=chi_term,
        psi=psi,
        score=float(value),
        level=Level(int(levels_of([value], cutpoints)[0])),
    )


def fault_pieces(
    fault: FaultRecord,
    primitive: PrimitiveSpec,
    coefficients: Mapping[str, float] | None,
    cutpoints: tuple[float, float, float, float],
) -> list[Cause]:
    """The fault's score as pieces, in time order; empty when it cleared as it was raised.

    The score changes where the fault turns permanent (``permanent_ns``) and where the
    redundancy left changes χ (``chi_steps``).

    Args:
        fault: The fault record.
        primitive: Its primitive, with the factors the scores use.
        coefficients: The scoring coefficients, or None when all are 1.
        cutpoints: The level cut points.
    """
    cuts = {fault.raised_ns}
    if fault.permanent_ns is not None and fault.persistence is Persistence.PERMANENT:
        cuts.add(fault.permanent_ns)
    cuts.update(t for t, _ in fault.chi_steps)
    starts = sorted(
        c
        for c in cuts
        if c >= fault.raised_ns and (fault.cleared_ns is None or c < fault.cleared_ns)
    )
    pieces: list[Cause] = []
    for i, start in enumerate(starts):
        end = starts[i + 1] if i + 1 < len(starts) else fault.cleared_ns
        persistence = fault.persistence
        if fault.permanent_ns is not None and start < fault.permanent_ns:
            persistence = Persistence.INTERMITTENT
        chi = fault_chi(fault, primitive)
        for t, step in fault.chi_steps:
            if t <= start:
                chi = step
        pieces.append(
            _cause(fault, primitive, (start, end), chi, persistence, coefficients, cutpoints)
        )
    return pieces


def fault_peak(
    fault: FaultRecord,
    primitive: PrimitiveSpec,
    coefficients: Mapping[str, float] | None,
    cutpoints: tuple[float, float, float, float],
    pieces: list[Cause] | None = None,
) -> Cause:
    """The fault at its worst: its highest piece, the first on a tie.

    A fault that cleared as it was raised has no piece; it is then scored as recorded (its
    persistence and χ), over no time.

    Args:
        fault: The fault record.
        primitive: Its primitive, with the factors the scores use.
        coefficients: The scoring coefficients, or None when all are 1.
        cutpoints: The level cut points.
        pieces: Its :func:`fault_pieces` under the same arguments, when already computed.
    """
    if pieces is None:
        pieces = fault_pieces(fault, primitive, coefficients, cutpoints)
    if not pieces:
        span = (fault.raised_ns, fault.cleared_ns)
        chi = fault_chi(fault, primitive)
        return _cause(fault, primitive, span, chi, fault.persistence, coefficients, cutpoints)
    best = max(range(len(pieces)), key=lambda i: (pieces[i].score, -i))
    return pieces[best]
