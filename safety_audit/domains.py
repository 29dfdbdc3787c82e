"""The paper's factor domains as integer Enums (MODEL.md section 4.1), shared by every stage.

Every factor of Eq. (1)-(3) of Leite, Pinto and Matos (2018) takes one of a few integer values.
Anything else is rejected with a :class:`~safety_audit.errors.ScoringError` (or a
:class:`~safety_audit.errors.ConfigError` when it comes from a profile), never rounded.
"""

from __future__ import annotations

from enum import Enum, IntEnum
from typing import TypeVar

from safety_audit.errors import ScoringError

__all__ = [
    "Availability",
    "Extent",
    "FaultSource",
    "Occurrence",
    "Persistence",
    "Severity",
    "coerce",
]


class Persistence(IntEnum):
    """Temporal nature of a fault (paper §3.2)."""

    NONE = 0
    """No active fault. Not a paper value: a primitive with no fault scores 0 (erratum E8)."""
    INTERMITTENT = 1
    """Comes and goes, or clears by itself; includes transient faults."""
    PERMANENT = 2
    """Will not disappear without intervention; the GoTo /timeout makes every fault permanent."""


class Occurrence(IntEnum):
    """Confidence that the primitive delivers its service; static per primitive."""

    VERY_LOW = 1
    """There will be no service interruptions."""
    LOW = 2
    """Interruptions at a low frequency."""
    HIGH = 3
    """Interruptions at a medium frequency."""
    RELATIVELY_HIGH = 4
    """Interruptions at a high frequency."""


class Availability(IntEnum):
    """χ: how much a fault takes away the service, from the redundancy left; dynamic."""

    REDUNDANT = 0
    """The service stays available without loss of quality."""
    EMINENT = 1
    """The service stays available with loss of quality; one more failure removes it.

    The paper's word; "imminent" is almost certainly meant (erratum E12). The name is kept for
    traceability to the paper.
    """
    SINGULAR = 2
    """The fault removes the service."""


class Severity(IntEnum):
    """Functional severity of the harm a failure causes; static."""

    ABSENCE = 0
    """Normal functioning causes no harmful consequence."""
    MINOR = 2
    """Costs similar to the benefit of correct service."""
    CATASTROPHIC = 6
    """Costs orders of magnitude above the benefit of correct service."""


class Extent(IntEnum):
    """Whether a failure stays in its component or propagates; static."""

    ISOLATED = 1
    """Affects only the current component."""
    EXTERNAL = 2
    """Propagates to other components, with a global impact."""


class FaultSource(Enum):
    """Where a fault comes from; decides χ through the primitive's ``chi_by_source`` table."""

    HARDWARE = "hardware"
    """Actuators or sensors: the thruster feedback departs from its command, for example."""
    SOFTWARE = "software"
    """The controller misbehaves while the hardware obeys."""
    UNKNOWN = "unknown"
    """Not decidable from the recording; χ is Singular, the conservative choice."""


_E = TypeVar("_E", bound=IntEnum)


def coerce(enum: type[_E], value: object, what: str) -> _E:
    """Return ``value`` as a member of ``enum``, or raise a clear error.

    Args:
        enum: The domain.
        value: An integer, or a member of the domain.
        what: What the value is, for the error message (for example ``"line.severity"``).

    Raises:
        ScoringError: The value is not one of the domain's integers.
    """
    if isinstance(value, enum):
        return value
    if isinstance(value, bool) or not isinstance(value, int):
        allowed = ", ".join(str(int(m)) for m in enum)
        msg = f"{what} must be one of {allowed}, got {value!r}"
        raise ScoringError(msg)
    try:
        return enum(value)
    except ValueError:
        allowed = ", ".join(str(int(m)) for m in enum)
        msg = f"{what} must be one of {allowed}, got {value}"
        raise ScoringError(msg) from None
