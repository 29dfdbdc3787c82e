"""The one place where report numbers become text, and where times become report seconds.

Every float the report shows goes through :func:`fmt`, so the same number always prints the
same way (a habit of deterministic reports: coverage.py formats every percentage with one
function). Times are stored in the report data as seconds since the recording's first message
(log time), computed by :func:`seconds_since` and nowhere else.
"""

from __future__ import annotations

import math

from safety_audit.domains import Availability, Extent, Occurrence, Persistence, Severity

__all__ = [
    "MISSING",
    "SCORE_PLACES_REAL",
    "TIME_PLACES",
    "display",
    "factor_label",
    "fmt",
    "seconds_since",
]

TIME_PLACES = 3
"""Decimal places of every time shown in the report (1 ms). [s]"""

SCORE_PLACES_REAL = 2
"""Decimal places of scores when coefficients make them real numbers; integer scores show 0."""

MISSING = "\N{EM DASH}"
"""What an absent value (an open interval's end, a missing outcome) prints as."""


def seconds_since(t_ns: int, start_ns: int) -> float:
    """Return a log time as seconds since the recording start.

    Args:
        t_ns: The time. [ns]
        start_ns: The recording's first message, log time. [ns]

    Returns:
        The offset. [s]
    """
    return (t_ns - start_ns) / 1e9


def fmt(value: float | None, places: int = TIME_PLACES) -> str:
    """Format a number with a fixed number of decimals.

    Args:
        value: The number; None prints as an em dash and NaN as ``UNKNOWN``.
        places: Decimal places.

    Returns:
        The text, never ``-0.000``.
    """
    if value is None:
        return MISSING
    if math.isnan(value):
        return "UNKNOWN"
    text = f"{value:.{places}f}"
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    return text


def display(value: float | int | str | tuple[float, ...] | None, places: int = TIME_PLACES) -> str:
    """Format an evidence or parameter value: floats through :func:`fmt`, the rest as text."""
    if value is None:
        return MISSING
    if isinstance(value, tuple):
        return "[" + ", ".join(display(v, places) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return fmt(value, places)
    return str(value)


_FACTORS: dict[str, type[Severity | Extent | Availability | Persistence | Occurrence]] = {
    "severity": Severity,
    "extent": Extent,
    "availability": Availability,
    "persistence": Persistence,
    "occurrence": Occurrence,
}


def factor_label(kind: str, value: int) -> str:
    """Name a factor's value as the paper does (``catastrophic``, ``singular``, ``very low``).

    Args:
        kind: ``severity``, ``extent``, ``availability``, ``persistence`` or ``occurrence``.
        value: The factor's value.

    Returns:
        The lower-case name, or the number itself when it is no value of that factor.
    """
    domain = _FACTORS.get(kind)
    try:
        return str(value) if domain is None else domain(value).name.lower().replace("_", " ")
    except ValueError:
        return str(value)
