"""The paper's scoring equations as pure, vectorised functions (MODEL.md 4.2, 4.5).

Reference:
    A. Leite, A. Pinto, A. Matos, "A Safety Monitoring Model for a Faulty Mobile Robot",
    Robotics 7(3), 32, 2018. doi:10.3390/robotics7030032. Eq. (1)-(3), Tables 1-3.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from enum import IntEnum
from itertools import product
from typing import overload

import numpy as np
import numpy.typing as npt

from safety_audit.domains import (
    Availability,
    Extent,
    Occurrence,
    Persistence,
    Severity,
)
from safety_audit.errors import ScoringError

__all__ = [
    "DEFAULT_CUTPOINTS",
    "Level",
    "leite2018_psi",
    "leite2018_score",
    "level_of",
    "levels_of",
    "reachable_scores",
]

DEFAULT_CUTPOINTS: tuple[float, float, float, float] = (5, 20, 42, 60)
"""Upper bounds of High, Medium, Weak and Serious (paper §3.2): 0-5, 6-20, 21-42, 43-60, 61-120."""

FloatArray = npt.NDArray[np.float64]
_Factor = int | npt.NDArray[np.int64] | npt.NDArray[np.float64] | Sequence[int]


class Level(IntEnum):
    """The five safety levels of paper §3.2, with their codes 0-4."""

    HIGH = 0
    """Negligible risk; with the E8 decision, also "no active fault"."""
    MEDIUM = 1
    """Failures detected; service delivered by adapting sub-objective parameters."""
    WEAK = 2
    """Service delivered through an alternative, possibly degraded, sub-objective."""
    SERIOUS = 3
    """Service cannot be delivered; other modules can continue the mission."""
    FATAL = 4
    """Service cannot be delivered; the mission must stop."""

    def __str__(self) -> str:
        """The level's name (``HIGH``), for people; ``int()`` and comparisons keep the code."""
        return self.name

    def __format__(self, spec: str) -> str:
        """The name, as `str` (``:>8`` pads it); a numeric format (``:d``, ``:.1f``) the code."""
        if spec and spec[-1] in "bcdoxXneEfFgG%":
            return format(int(self), spec)
        return format(self.name, spec)


def _check(name: str, values: npt.NDArray[np.float64], domain: Iterable[int]) -> None:
    allowed = sorted(int(v) for v in domain)
    bad = ~np.isin(values, allowed)
    if bad.any():
        first = values[bad].flat[0]
        listed = ", ".join(str(v) for v in allowed)
        msg = f"{name} must be one of {listed}, got {first:g}"
        raise ScoringError(msg)


def leite2018_psi(persistence: _Factor, occurrence: _Factor) -> FloatArray:
    """Quality assessment ψ = Persistence × Occurrence, Eq. (2).

    Computed, never read from Table 1: the table's High/Permanent row prints 5 where Eq. (2)
    gives 6 (erratum E1).

    Args:
        persistence: 1 intermittent, 2 permanent (0 for none). [1]
        occurrence: 1 to 4. [1]

    Returns:
        ψ, broadcast over the inputs.

    Raises:
        ScoringError: A value lies outside its domain.
    """
    p = np.asarray(persistence, dtype=np.float64)
    o = np.asarray(occurrence, dtype=np.float64)
    _check("persistence", p, Persistence)
    _check("occurrence", o, Occurrence)
    return np.asarray(p * o, dtype=np.float64)


@overload
def leite2018_score(
    severity: int,
    extent: int,
    availability: int,
    persistence: int,
    occurrence: int,
    *,
    coefficients: Mapping[str, float] | None = None,
) -> float: ...
@overload
def leite2018_score(
    severity: _Factor,
    extent: _Factor,
    availability: _Factor,
    persistence: _Factor,
    occurrence: _Factor,
    *,
    coefficients: Mapping[str, float] | None = None,
) -> float | FloatArray: ...
def leite2018_score(
    severity: _Factor,
    extent: _Factor,
    availability: _Factor,
    persistence: _Factor,
    occurrence: _Factor,
    *,
    coefficients: Mapping[str, float] | None = None,
) -> float | FloatArray:
    """Safety state of one fault: Υ × (χ + ψ), Eq. (1) with Eq. (2) and (3).

    score = (Severity × Extent) × (Availability + Persistence × Occurrence)

    Valid for an *active* fault (Persistence ≥ 1). A primitive without an active fault scores 0
    by decision E8 of MODEL.md; callers apply that, not this function. With Persistence = 0 this
    function returns Υ × χ, which is what the naive formula gives.

    Args:
        severity: 0 absence, 2 minor, 6 catastrophic. [1]
        extent: 1 isolated, 2 external. [1]
        availability: χ, 0 redundant, 1 eminent, 2 singular. [1]
        persistence: 1 intermittent, 2 permanent. [1]
        occurrence: 1 very low to 4 relatively high. [1]
        coefficients: Optional per-factor multipliers (paper §3.2 allows them), keys
            ``severity``, ``extent``, ``availability``, ``persistence``, ``occurrence``; all 1
            (the default) reproduces the paper exactly.

    Returns:
        The score, 0 to 120 with unit coefficients; a float for scalar inputs, else an array.

    Raises:
        ScoringError: A factor lies outside its domain (for example Severity = 3).
    """
    s = np.asarray(severity, dtype=np.float64)
    e = np.asarray(extent, dtype=np.float64)
    c = np.asarray(availability, dtype=np.float64)
    _check("severity", s, Severity)
    _check("extent", e, Extent)
    _check("availability", c, Availability)
    psi = leite2018_psi(persistence, occurrence)
    if coefficients:
        k = {name: float(coefficients.get(name, 1.0)) for name in _COEFFICIENTS}
        s, e, c = s * k["severity"], e * k["extent"], c * k["availability"]
        psi = psi * k["persistence"] * k["occurrence"]
    out = np.asarray(s * e * (c + psi), dtype=np.float64)
    if out.ndim == 0:
        return float(out)
    return out


_COEFFICIENTS = ("severity", "extent", "availability", "persistence", "occurrence")


def levels_of(
    scores: npt.ArrayLike, cutpoints: Sequence[float] = DEFAULT_CUTPOINTS
) -> npt.NDArray[np.int8]:
    """Map scores to level codes 0-4 (MODEL.md 4.5); NaN (UNKNOWN) maps to -1.

    level = HIGH if x ≤ c0, MEDIUM if x ≤ c1, WEAK if x ≤ c2, SERIOUS if x ≤ c3, else FATAL.
    For integer scores and the default cut points these are exactly the paper's ranges; for
    real scores (coefficients ≠ 1) the bands extend them without gaps.

    Args:
        scores: Safety-state values. [1]
        cutpoints: Four strictly increasing upper bounds.

    Raises:
        ScoringError: The cut points are not four strictly increasing numbers.
    """
    cuts = np.asarray(cutpoints, dtype=np.float64)
    if cuts.shape != (4,) or not np.all(np.diff(cuts) > 0):
        msg = f"cutpoints must be four strictly increasing numbers, got {list(cutpoints)}"
        raise ScoringError(msg)
    x = np.asarray(scores, dtype=np.float64)
    codes = np.searchsorted(cuts, x, side="left").astype(np.int8)
    return np.where(np.isnan(x), np.int8(-1), codes).astype(np.int8)


def level_of(score: float, cutpoints: Sequence[float] = DEFAULT_CUTPOINTS) -> Level:
    """Return the level of one known score.

    Raises:
        ScoringError: The score is NaN (UNKNOWN has no level) or the cut points are invalid.
    """
    code = int(levels_of([score], cutpoints)[0])
    if code < 0:
        msg = "an UNKNOWN score has no level"
        raise ScoringError(msg)
    return Level(code)


def reachable_scores(
    severity: Severity | None = None,
    extent: Extent | None = None,
    occurrence: Occurrence | None = None,
    availability: Iterable[Availability] | None = None,
    persistence: Iterable[Persistence] = (Persistence.INTERMITTENT, Persistence.PERMANENT),
) -> frozenset[float]:
    """Every score an active fault can take, given the factors that are fixed.

    A factor left as None ranges over its whole domain. With everything free this is the set of
    26 values of MODEL.md section 3; with a primitive's static factors it is the paper's
    Table 3 range as a set.
    """
    sev = [severity] if severity is not None else list(Severity)
    ext = [extent] if extent is not None else list(Extent)
    occ = [occurrence] if occurrence is not None else list(Occurrence)
    chi = list(availability) if availability is not None else list(Availability)
    values = {
        leite2018_score(int(s), int(e), int(c), int(p), int(o))
        for s, e, c, p, o in product(sev, ext, chi, persistence, occ)
    }
    return frozenset(values)
