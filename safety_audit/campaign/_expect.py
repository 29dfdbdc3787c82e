"""The expectation table: which fault kinds should raise which rule, and how hard to push.

One row per generic rule key of the profile (``MONITOR_RULES``, the keys ``profile/sections.py``
reads): the role the fault goes on, the kinds that should raise the rule, and for each kind the
PARAMs that push the signal past the monitor's own threshold. A rule key the table does not
know (a rule added after it) is planned as "no expectation": listed, not guessed at. The GoTo
primitives (``inputs:`` and no monitor) have their own rows, keyed by primitive name.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from safety_audit.profile import DERIVED_COLUMNS, MONITOR_RULES, MonitorSpec, Profile

__all__ = [
    "CONTROL_KINDS",
    "EXPECTATIONS",
    "GOTO_EXPECTATIONS",
    "Expectation",
    "GotoExpectation",
    "expectation",
    "to_field_units",
]

Params = Callable[[MonitorSpec, str], tuple[float, ...] | None]
"""PARAMs of one kind for a monitor, given the column the fault lands on; None: cannot plan."""

METRES_PER_DEG = 111_320.0
"""Metres of latitude per degree (a longitude degree is shorter: this is the smaller step). [m]"""


@dataclass(frozen=True, slots=True)
class Expectation:
    """What should raise one rule.

    Attributes:
        role: The monitor role the fault goes on (``x``, ``feedback``, ``signal``...).
        kinds: Per fault kind that should raise it, how its PARAMs follow from the monitor.
        window: The rule's own window from the monitor's values: how long after the fault
            begins it may take to raise. [s]
        note: Why these kinds.
    """

    role: str
    kinds: Mapping[str, Params]
    window: Callable[[MonitorSpec, float], float]
    note: str


@dataclass(frozen=True, slots=True)
class GotoExpectation:
    """What should raise a GoTo primitive (the paper's P1/P2 rules, no monitor).

    Attributes:
        signal: The input the fault goes on.
        field: Its field, or None for every mapped field.
        kind: The fault kind.
        param: The skill parameter whose multiple is the PARAM (``a_max_mps2``), or None.
        window_param: The skill parameter that is the rule's window (``p1_s``).
        at_start: Inject at the skill's start (a Rotation is only at its ends).
        note: Why.
    """

    signal: str
    field: str | None
    kind: str
    param: str | None
    window_param: str
    at_start: bool
    note: str


def _outside(mon: MonitorSpec, column: str) -> tuple[float, ...] | None:
    """A value beyond the limit's bound: one below ``lo`` (or ``minimum``), else above ``hi``."""
    del column
    lo = mon.params.get("lo", mon.params.get("minimum"))
    hi = mon.params.get("hi")
    if lo is not None:
        return (lo - max(1.0, 0.5 * abs(lo)),)
    if hi is not None:
        return (hi + max(1.0, 0.5 * abs(hi)),)
    return None


def _nothing(mon: MonitorSpec, column: str) -> tuple[float, ...] | None:
    del mon, column
    return ()


def _zero(mon: MonitorSpec, column: str) -> tuple[float, ...] | None:
    del mon, column
    return (0.0,)


def _rate_step(mon: MonitorSpec, column: str) -> tuple[float, ...] | None:
    """A one-sample step of ten times the rate limit over a second, in the column's unit."""
    return (10.0 * mon.params["max_rate"],)


def _over_tolerance(key: str) -> Params:
    def params(mon: MonitorSpec, column: str) -> tuple[float, ...] | None:
        del column
        return (3.0 * mon.params[key],)

    return params


def _gain(mon: MonitorSpec, column: str) -> tuple[float, ...] | None:
    """A gain that takes the feedback well past the tracking tolerance (thrust at 45 %)."""
    del column
    return (max(0.0, min(0.45, 1.0 - 3.0 * mon.params["tolerance"])),)


def _confirm(extra: Callable[[MonitorSpec, float], float]) -> Callable[[MonitorSpec, float], float]:
    def window(mon: MonitorSpec, period_s: float) -> float:
        return mon.confirm_s + extra(mon, period_s) + period_s

    return window


def _no_extra(mon: MonitorSpec, period_s: float) -> float:
    del mon, period_s
    return 0.0


def _max_age(mon: MonitorSpec, period_s: float) -> float:
    del period_s
    return mon.params.get("max_age_s", 0.0)


def _trend_window(mon: MonitorSpec, period_s: float) -> float:
    del period_s
    return mon.params["window_s"]


def _watchdog_window(mon: MonitorSpec, period_s: float) -> float:
    return (mon.params.get("factor", 3.0) + 1.0) * period_s


EXPECTATIONS: Mapping[str, Expectation] = {
    "watchdog": Expectation(
        "signal",
        {"dropout": _nothing},
        _watchdog_window,
        "a silence is what a watchdog sees; a value kind keeps the messages coming",
    ),
    "limit": Expectation(
        "x",
        {"stuck": _outside, "invalid": _nothing},
        _confirm(_no_extra),
        "a value held beyond a bound; invalid (-1 on an integer status, NaN on a float: "
        "UNKNOWN, which counts as seen)",
    ),
    "floor": Expectation(
        "x",
        {"stuck": _outside, "invalid": _nothing},
        _confirm(_no_extra),
        "a value held below the floor; invalid as for limit",
    ),
    "rate": Expectation(
        "x",
        {"jump": _rate_step},
        _confirm(_no_extra),
        "a step faster than the rate limit",
    ),
    "trend": Expectation(
        "x",
        {"stuck": _nothing, "stale": _nothing},
        _trend_window,
        "an error that stops decreasing over the window",
    ),
    "cross_check": Expectation(
        "a",
        {"bias": _over_tolerance("tolerance"), "jump": _over_tolerance("tolerance")},
        _confirm(_max_age),
        "one of the two moved off the other by three tolerances",
    ),
    "distance_check": Expectation(
        "a",
        {"bias": _over_tolerance("tolerance_m"), "jump": _over_tolerance("tolerance_m")},
        _confirm(_max_age),
        "one fix moved off the other by three tolerances",
    ),
    "tracking": Expectation(
        "feedback",
        {"scale": _gain, "stuck": _zero},
        _confirm(_max_age),
        "feedback that no longer follows its command",
    ),
    "frozen": Expectation(
        "x",
        {"stuck": _nothing, "stale": _nothing},
        lambda mon, period_s: mon.params.get("window_s", 0.0) + mon.confirm_s + period_s,
        "a value that stops changing while its reference moves",
    ),
}
"""Per rule key: the kinds that should raise it. ``frozen`` is the frozen-value rule."""

GOTO_EXPECTATIONS: Mapping[str, GotoExpectation] = {
    "line": GotoExpectation(
        "odom", None, "stuck", None, "p1_s", False, "a pose held: no progress within P1"
    ),
    "rotation": GotoExpectation(
        "odom", None, "stuck", None, "p1_s", True, "a pose held in a Rotation: P1"
    ),
    "acceleration_control": GotoExpectation(
        "imu", "ax_mps2", "bias", "a_max_mps2", "p2_s", False, "acceleration over a_max past P2"
    ),
}
"""Per GoTo primitive (``detectors/goto.py``): the fault that should raise it."""

CONTROL_KINDS = ("delay", "stale")
"""Kinds tried, in order, as the control of a signal: the first no reader expects."""


def expectation(rule: str) -> Expectation | None:
    """The row of a rule key; None for a key the table does not know (no expectation)."""
    return EXPECTATIONS.get(rule)


def to_field_units(column: str, field: str, value: float) -> float | None:
    """A step on ``column`` in the unit of ``field`` it is derived from; None: cannot convert.

    East and north metres come from degrees (a degree of latitude is 111 km; a longitude degree
    shorter, so the step in metres is at least the one asked); an ENU yaw from a compass
    heading in degrees. A quaternion's yaw and a differentiated speed are not planned.
    """
    if column == field:
        return value
    sources = DERIVED_COLUMNS.get(column, ())
    if field not in sources:
        return None
    if column in ("east_m", "north_m"):
        return value / METRES_PER_DEG
    if column == "yaw_from_heading_rad":
        return -value * 57.29577951308232  # heading is clockwise, ENU yaw counter-clockwise
    return None


def known_rules() -> tuple[str, ...]:
    """The rule keys the profile reads, in its order (for the table's completeness)."""
    return tuple(MONITOR_RULES)


def period_of(profile: Profile, signal: str) -> float:
    """A signal's period in seconds, or 1 s for an event topic."""
    return profile.signals[signal].period_s or 1.0
