"""Generic safety rules on sampled signals: vectorised, profile-free numerics.

Every rule takes numpy arrays: ``t_ns`` (int64 log times in nanoseconds, sorted ascending) and
float64 values, where NaN marks a sample as unusable. A rule turns its inputs into a per-sample
condition and hands it to :func:`episodes`, which applies debounce (``confirm``) and hysteresis
(``heal``) and returns the :class:`Episode` list. Nothing here knows about skills, primitives or
profiles; the callers map episodes to faults and :func:`unknown_intervals` to UNKNOWN intervals.

Inputs at different rates are aligned by the caller with :func:`hold` (zero-order hold with a
maximum age), except in :func:`cross_check`, :func:`distance_check`, :func:`tracking` and
:func:`frozen`, which do it themselves.

Samples are only ever looped over in numpy; the Python loops run over runs of the condition or
over episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safety_audit.detectors._signal_ops import Bools, Floats, Ints, unwrap, window_extrema

__all__ = [
    "Episode",
    "cross_check",
    "distance_check",
    "episodes",
    "floor",
    "frozen",
    "hold",
    "latlon_to_local",
    "limit",
    "rate_of_change",
    "tracking",
    "trend",
    "unknown_intervals",
    "watchdog",
]

_NS = 1_000_000_000

_WGS84_A = 6_378_137.0
"""WGS84 semi-major axis. [m]"""
_WGS84_E2 = 6.694_379_990_14e-3
"""WGS84 first eccentricity squared. [-]"""


@dataclass(frozen=True, slots=True)
class Episode:
    """One raised-then-healed (or still active) episode of a condition.

    Attributes:
        start_ns: When the fault was confirmed: the time of the first bad sample at which the
            condition had held for ``confirm`` (see :func:`episodes`). [ns]
        end_ns: When healing was confirmed: the time of the first good sample at which the
            condition had been false for ``heal``; None when still active at the last sample. [ns]
        onset_ns: The first bad sample of the streak that raised it. [ns]
        peak: The worst value of the rule's monitored quantity over the episode's bad samples;
            each rule documents its quantity and unit. 0.0 when :func:`episodes` is given no
            severity.
    """

    start_ns: int
    end_ns: int | None
    onset_ns: int
    peak: float


# --- helpers -------------------------------------------------------------------------------


def _ns(seconds: float, name: str) -> int:
    """Seconds to integer nanoseconds; a negative or non-finite duration is an error."""
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"{name} must be a finite duration >= 0 s, got {seconds!r}")
    return round(seconds * _NS)


def _times(t_ns: Ints, name: str = "t_ns") -> Ints:
    t = np.asarray(t_ns, dtype=np.int64)
    if t.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional")
    if len(t) > 1 and bool(np.any(t[1:] < t[:-1])):
        raise ValueError(f"{name} must be sorted ascending")
    return t


def _values(x: Floats, n: int, name: str) -> Floats:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != (n,):
        raise ValueError(f"{name} has shape {arr.shape}, expected ({n},) like its times")
    return arr


def _wrapped(d: Floats, period: float | None) -> Floats:
    """Differences wrapped into [-period/2, period/2) when ``period`` is given."""
    if period is None:
        return d
    if not period > 0:
        raise ValueError(f"wrap must be a period > 0, got {period!r}")
    half = period / 2.0
    return np.asarray((d + half) % period - half, dtype=np.float64)


def _gap_ns(max_gap_s: float | None) -> int | None:
    return None if max_gap_s is None else _ns(max_gap_s, "max_gap_s")


def _debounced(
    t: Ints,
    bad: Bools,
    valid: Bools,
    severity: Floats,
    *,
    confirm_s: float,
    heal_s: float,
    max_gap_s: float | None,
) -> list[Episode]:
    """:func:`episodes` with a rule's durations in seconds, as every rule here calls it."""
    return episodes(
        t,
        bad,
        confirm_ns=_ns(confirm_s, "confirm_s"),
        heal_ns=_ns(heal_s, "heal_s"),
        valid=valid,
        severity=severity,
        max_gap_ns=_gap_ns(max_gap_s),
    )


def hold(t_src: Ints, x_src: Floats, t_dst: Ints, max_age_ns: int | None) -> Floats:
    """Align a signal onto other timestamps by zero-order hold.

    Each destination time takes the latest source sample at or before it. The result is NaN
    before the first source sample, where that sample is older than ``max_age_ns``, and where the
    sample itself is NaN (an unusable sample is not replaced by an older one).

    Args:
        t_src: Source sample times, sorted. [ns]
        x_src: Source values.
        t_dst: Times to align onto (any order). [ns]
        max_age_ns: Oldest usable sample age; None for no limit. [ns]

    Returns:
        Source values at ``t_dst``, float64, NaN where unavailable.
    """
    ts = _times(t_src, "t_src")
    xs = _values(x_src, len(ts), "x_src")
    td = np.asarray(t_dst, dtype=np.int64)
    if len(ts) == 0:
        return np.full(td.shape, np.nan)
    at = np.searchsorted(ts, td, side="right") - 1
    safe = np.clip(at, 0, len(ts) - 1)
    ok = at >= 0
    if max_age_ns is not None:
        ok &= (td - ts[safe]) <= max_age_ns
    return np.asarray(np.where(ok, xs[safe], np.nan), dtype=np.float64)


# --- the core: debounce and hysteresis -------------------------------------------------------


def episodes(
    t_ns: Ints,
    bad: Bools,
    *,
    confirm_ns: int,
    heal_ns: int,
    valid: Bools | None = None,
    end_ns: int | None = None,
    severity: Floats | None = None,
    max_gap_ns: int | None = None,
) -> list[Episode]:
    """Turn a per-sample condition into episodes with debounce and hysteresis.

    Each sample is *bad* (``valid & bad``), *good* (``valid & ~bad``) or *invalid*. A *streak*
    is a maximal run of consecutive samples in the same state; a gap between consecutive samples
    longer than ``max_gap_ns`` also ends a streak. Durations are measured between sample times,
    never extrapolated past a sample:

    - Raise: while no episode is active, a bad streak whose onset is at ``t0`` raises at the
      first of its samples at a time ``>= t0 + confirm_ns``; ``start_ns`` is that sample's time
      and ``onset_ns`` is ``t0``. With ``confirm_ns = 0`` one bad sample raises (start = onset).
      A bad streak shorter than ``confirm_ns`` raises nothing, so one noisy sample with
      ``confirm_ns > 0`` never raises.
    - Heal: while an episode is active, a good streak whose first sample is at ``g0`` heals at
      the first of its samples at a time ``>= g0 + heal_ns``; ``end_ns`` is that sample's time.
      With ``heal_ns = 0`` the first good sample heals. Once healed, a new bad streak may raise.
    - Invalid samples neither raise nor heal and interrupt the streak in progress: a bad streak
      cut by an invalid sample before its confirmation starts over, and good samples on either
      side of an invalid one do not add up to healing. An active episode stays active across
      invalid samples.
    - First sample: history before it is unknown, so a streak starting at the first sample has
      its onset at the first sample's time (nothing is assumed about earlier samples).
    - Last sample: an episode not healed by the last sample (the last one at or before
      ``end_ns`` when given) has ``end_ns = None``; a bad streak still short of ``confirm_ns``
      there raises nothing.

    Args:
        t_ns: Sample times, sorted ascending (ties allowed). [ns]
        bad: Condition per sample.
        confirm_ns: How long the condition must hold to raise. [ns]
        heal_ns: How long it must be false to heal. [ns]
        valid: Usable samples; default all.
        end_ns: End of the observation: later samples are ignored. [ns]
        severity: Monitored quantity per sample; an episode's ``peak`` is its maximum over the
            episode's bad samples (NaN values ignored). Without it ``peak`` is 0.0.
        max_gap_ns: Longest gap between consecutive samples inside one streak; None for no
            limit. [ns]

    Returns:
        Episodes in time order; disjoint, each ``start_ns - onset_ns >= confirm_ns``.
    """
    if confirm_ns < 0 or heal_ns < 0:
        raise ValueError("confirm_ns and heal_ns must be >= 0")
    t = _times(t_ns)
    n = len(t)
    is_bad = np.asarray(bad, dtype=np.bool_)
    if is_bad.shape != (n,):
        raise ValueError(f"bad has shape {is_bad.shape}, expected ({n},)")
    ok = np.ones(n, dtype=np.bool_) if valid is None else np.asarray(valid, dtype=np.bool_)
    if ok.shape != (n,):
        raise ValueError(f"valid has shape {ok.shape}, expected ({n},)")
    sev = None if severity is None else _values(severity, n, "severity")
    if end_ns is not None:
        n = int(np.searchsorted(t, end_ns, side="right"))
        t, is_bad, ok = t[:n], is_bad[:n], ok[:n]
        sev = None if sev is None else sev[:n]
    if n == 0:
        return []

    # 0 invalid, 1 bad, 2 good; streaks are runs of one state.
    state = np.where(ok, np.where(is_bad, 1, 2), 0).astype(np.int8)
    cut = state[1:] != state[:-1]
    if max_gap_ns is not None:
        cut |= np.diff(t) > max_gap_ns
    run_start = np.concatenate([[0], np.flatnonzero(cut) + 1])
    run_stop = np.append(run_start[1:], n)
    kind = state[run_start]
    length_ns = t[run_stop - 1] - t[run_start]
    raising = np.flatnonzero((kind == 1) & (length_ns >= confirm_ns))
    healing = np.flatnonzero((kind == 2) & (length_ns >= heal_ns))
    counted = ok & is_bad

    def peak(lo: int, hi: int) -> float:
        if sev is None:
            return 0.0
        worst = float(np.fmax.reduce(sev[lo:hi][counted[lo:hi]], initial=-np.inf))
        return worst if worst > -np.inf else math.nan

    out: list[Episode] = []
    k = 0
    while k < len(raising):  # one iteration per episode
        r = int(raising[k])
        onset = int(run_start[r])
        start = max(onset, int(np.searchsorted(t, t[onset] + confirm_ns, side="left")))
        j = int(np.searchsorted(healing, r, side="right"))
        if j == len(healing):
            out.append(Episode(int(t[start]), None, int(t[onset]), peak(onset, n)))
            break
        h = int(healing[j])
        first_good = int(run_start[h])
        end = max(first_good, int(np.searchsorted(t, t[first_good] + heal_ns, side="left")))
        out.append(Episode(int(t[start]), int(t[end]), int(t[onset]), peak(onset, end)))
        k = int(np.searchsorted(raising, h, side="right"))
    return out


# --- rules ---------------------------------------------------------------------------------


def limit(
    t_ns: Ints,
    x: Floats,
    *,
    lo: float | None = None,
    hi: float | None = None,
    confirm_s: float,
    heal_s: float,
    max_gap_s: float | None = None,
) -> list[Episode]:
    """Episodes of a value outside ``[lo, hi]``.

    A sample exactly on a bound is inside. NaN samples are invalid (see :func:`episodes`).

    Args:
        t_ns: Sample times. [ns]
        x: Values.
        lo: Lower bound, or None for none.
        hi: Upper bound, or None for none.
        confirm_s: Debounce. [s]
        heal_s: Hysteresis. [s]
        max_gap_s: Longest gap inside one streak; None for no limit. [s]

    Returns:
        Episodes; ``peak`` is the worst excess beyond the bound crossed (``lo - x`` or
        ``x - hi``, > 0), in the unit of ``x``.
    """
    if lo is None and hi is None:
        raise ValueError("limit needs lo, hi or both")
    if lo is not None and hi is not None and lo > hi:
        raise ValueError(f"lo {lo} is above hi {hi}")
    t = _times(t_ns)
    v = _values(x, len(t), "x")
    below = np.full(len(t), -np.inf) if lo is None else lo - v
    above = np.full(len(t), -np.inf) if hi is None else v - hi
    excess = np.maximum(below, above)  # NaN only where x is NaN
    return _debounced(
        t,
        excess > 0,
        np.isfinite(v),
        excess,
        confirm_s=confirm_s,
        heal_s=heal_s,
        max_gap_s=max_gap_s,
    )


def floor(
    t_ns: Ints,
    x: Floats,
    *,
    minimum: float,
    confirm_s: float,
    heal_s: float,
    max_gap_s: float | None = None,
) -> list[Episode]:
    """Episodes of a value (a battery charge, say) below ``minimum``: :func:`limit` with ``lo``.

    Returns:
        Episodes; ``peak`` is the worst shortfall ``minimum - x`` (> 0), in the unit of ``x``.
    """
    return limit(t_ns, x, lo=minimum, confirm_s=confirm_s, heal_s=heal_s, max_gap_s=max_gap_s)


def trend(
    t_ns: Ints,
    err: Floats,
    *,
    window_s: float,
    margin: float,
    confirm_s: float = 0.0,
    heal_s: float = 0.0,
    floor: float | None = None,
    max_gap_s: float | None = None,
) -> list[Episode]:
    """Episodes of an error that has not decreased by ``margin`` over ``window_s`` (paper's P1).

    At each sample time t the error a window earlier, ``before``, is the latest sample at or
    before ``t - window`` (a sample exactly one window earlier counts). The sample is bad when
    ``err(t) > before - margin`` and, with ``floor``, ``err(t) > floor`` (still outside the
    tolerance). Samples with ``err <= floor`` are good whatever their history; other samples are
    invalid without a full window of history (``t - window`` before the first sample) or where
    ``err(t)`` or ``before`` is NaN. Across a gap in the data ``before`` is older than a window,
    so the comparison spans more than ``window_s``.

    Args:
        t_ns: Sample times. [ns]
        err: Error (a distance, an angle...), larger is worse.
        window_s: Look-back window, the paper's P1. [s]
        margin: Decrease expected over the window, in the unit of ``err``.
        confirm_s: Debounce. [s]
        heal_s: Hysteresis. [s]
        floor: Error at or below which the sample is good (the tolerance); None for none.
        max_gap_s: Longest gap inside one streak; None for no limit. [s]

    Returns:
        Episodes; ``peak`` is the maximum of ``err(t) - (before - margin)`` (> 0), in the unit of
        ``err``.
    """
    window_ns = _ns(window_s, "window_s")
    if window_ns == 0:
        raise ValueError("window_s must be > 0")
    t = _times(t_ns)
    e = _values(err, len(t), "err")
    at = np.searchsorted(t, t - window_ns, side="right") - 1
    history = at >= 0
    before = np.where(history, e[np.clip(at, 0, None)], np.nan)
    excess = e - (before - margin)
    within = np.zeros(len(t), dtype=np.bool_) if floor is None else e <= floor
    valid = np.isfinite(e) & (within | np.isfinite(before))
    bad = ~within & (excess > 0)
    return _debounced(
        t, bad, valid, excess, confirm_s=confirm_s, heal_s=heal_s, max_gap_s=max_gap_s
    )


def rate_of_change(
    t_ns: Ints,
    x: Floats,
    *,
    max_rate: float,
    confirm_s: float,
    heal_s: float,
    wrap: float | None = None,
    max_gap_s: float | None = None,
) -> list[Episode]:
    """Episodes of a value changing faster than ``max_rate`` (jumps, glitches).

    The rate at sample i is ``|x[i] - x[i-1]| / (t[i] - t[i-1])``, the difference wrapped into
    ``[-wrap/2, wrap/2)`` for angles. The first sample, a sample next to a NaN and a sample with
    the same time as its predecessor have no rate (invalid). A jump is one fast sample, so
    detect jumps with ``confirm_s = 0``.

    Args:
        t_ns: Sample times. [ns]
        x: Values.
        max_rate: Largest allowed rate. [unit of x / s]
        confirm_s: Debounce. [s]
        heal_s: Hysteresis. [s]
        wrap: Period of an angle (``2π`` or ``360``), None for a plain value.
        max_gap_s: Longest gap inside one streak; None for no limit. [s]

    Returns:
        Episodes; ``peak`` is the largest ``|dx/dt|``. [unit of x / s]
    """
    t = _times(t_ns)
    v = _values(x, len(t), "x")
    if len(t) < 2:
        rate = np.full(len(t), np.nan)
    else:
        dt_s = np.diff(t).astype(np.float64) / _NS
        dx = np.abs(_wrapped(np.diff(v), wrap))
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(dt_s > 0, dx / dt_s, np.nan)
        rate = np.concatenate([[np.nan], step])
    valid = np.isfinite(rate)
    return _debounced(
        t,
        valid & (rate > max_rate),
        valid,
        rate,
        confirm_s=confirm_s,
        heal_s=heal_s,
        max_gap_s=max_gap_s,
    )


def watchdog(
    t_ns: Ints,
    *,
    period_s: float,
    factor: float = 3.0,
    start_ns: int,
    end_ns: int,
) -> list[Episode]:
    """Silences: stretches of ``[start_ns, end_ns]`` without a message for over factor·period.

    Only messages inside the window count; the window start acts as the first message (the
    watchdog starts expecting messages there). A silence from ``a`` (the last message, or the
    window start) to ``b`` (the next message, or the window end) is one when ``b - a >
    factor·period``. It becomes detectable, and so starts, at ``a + factor·period``.

    Args:
        t_ns: Message times, sorted. [ns]
        period_s: Nominal message period. [s]
        factor: How many periods without a message make a silence. [-]
        start_ns: Window start. [ns]
        end_ns: Window end. [ns]

    Returns:
        Episodes: ``onset_ns`` = ``a``, ``start_ns`` = ``a + factor·period``, ``end_ns`` = the
        next message, or None when silent to ``end_ns``; ``peak`` is the silence length so far
        (``b - a``). [s]
    """
    if end_ns < start_ns:
        raise ValueError("end_ns is before start_ns")
    if not factor > 0:
        raise ValueError("factor must be > 0")
    allowed_ns = _ns(period_s * factor, "period_s * factor")
    t = _times(t_ns)
    lo = int(np.searchsorted(t, start_ns, side="left"))
    hi = int(np.searchsorted(t, end_ns, side="right"))
    anchors = np.concatenate([[start_ns], t[lo:hi], [end_ns]]).astype(np.int64)
    gaps = np.diff(anchors)
    silent = np.flatnonzero(gaps > allowed_ns)
    out: list[Episode] = []
    last = len(anchors) - 2  # the gap that reaches end_ns
    for i in silent:
        a, b = int(anchors[i]), int(anchors[i + 1])
        out.append(Episode(a + allowed_ns, None if i == last else b, a, (b - a) / _NS))
    return out


def cross_check(
    t_a: Ints,
    a: Floats,
    t_b: Ints,
    b: Floats,
    *,
    tolerance: float,
    confirm_s: float,
    heal_s: float,
    max_age_s: float,
    wrap: float | None = None,
    max_gap_s: float | None = None,
) -> list[Episode]:
    """Episodes of two sources of one quantity disagreeing by more than ``tolerance``.

    ``b`` is aligned onto ``a``'s timestamps with :func:`hold` (latest ``b`` sample at or before
    each ``a`` sample); samples where that ``b`` sample is older than ``max_age_s``, is missing
    or either value is NaN are invalid.

    Args:
        t_a: Times of the reference source; the rule is evaluated at them. [ns]
        a: Reference values.
        t_b: Times of the other source. [ns]
        b: Other values.
        tolerance: Largest allowed ``|a - b|``, in the unit of the values.
        confirm_s: Debounce. [s]
        heal_s: Hysteresis. [s]
        max_age_s: Oldest usable ``b`` sample. [s]
        wrap: Period of an angle (``2π`` or ``360``): the difference is wrapped.
        max_gap_s: Longest gap inside one streak; None for no limit. [s]

    Returns:
        Episodes; ``peak`` is the largest ``|a - b|``.
    """
    t = _times(t_a, "t_a")
    va = _values(a, len(t), "a")
    vb = hold(t_b, b, t, _ns(max_age_s, "max_age_s"))
    diff = np.abs(_wrapped(va - vb, wrap))
    return _exceeds(t, diff, tolerance, confirm_s, heal_s, max_gap_s)


def distance_check(
    t_a: Ints,
    xa: Floats,
    ya: Floats,
    t_b: Ints,
    xb: Floats,
    yb: Floats,
    *,
    tolerance: float,
    confirm_s: float,
    heal_s: float,
    max_age_s: float,
    max_gap_s: float | None = None,
) -> list[Episode]:
    """Episodes of two position sources more than ``tolerance`` apart (Euclidean).

    Alignment and validity are those of :func:`cross_check`. Give both positions in one local
    metric frame, e.g. GNSS through :func:`latlon_to_local`.

    Args:
        t_a: Times of the reference source. [ns]
        xa: Reference x. [m]
        ya: Reference y. [m]
        t_b: Times of the other source. [ns]
        xb: Other x. [m]
        yb: Other y. [m]
        tolerance: Largest allowed distance. [m]
        confirm_s: Debounce. [s]
        heal_s: Hysteresis. [s]
        max_age_s: Oldest usable ``b`` sample. [s]
        max_gap_s: Longest gap inside one streak; None for no limit. [s]

    Returns:
        Episodes; ``peak`` is the largest distance. [m]
    """
    t = _times(t_a, "t_a")
    tb = _times(t_b, "t_b")
    age_ns = _ns(max_age_s, "max_age_s")
    dx = _values(xa, len(t), "xa") - hold(tb, xb, t, age_ns)
    dy = _values(ya, len(t), "ya") - hold(tb, yb, t, age_ns)
    return _exceeds(t, np.hypot(dx, dy), tolerance, confirm_s, heal_s, max_gap_s)


def tracking(
    t_cmd: Ints,
    cmd: Floats,
    t_fb: Ints,
    fb: Floats,
    *,
    tolerance: float,
    confirm_s: float,
    heal_s: float,
    max_age_s: float,
    max_gap_s: float | None = None,
    min_command: float | None = None,
) -> list[Episode]:
    """Episodes of an actuator's feedback departing from its command.

    Evaluated at the feedback times against the command in force (the latest command at or
    before each feedback sample, no older than ``max_age_s``): :func:`cross_check` with the
    feedback as reference.

    With ``min_command`` the departure is relative, ``|fb - cmd| / |cmd|``, and judged only
    where ``|cmd| >= min_command``: a gain fault (a fouled propeller delivering 60 % of every
    command) departs by the same fraction at every command, where the absolute departure
    stays inside any useful tolerance at small commands and the fault would come and go with
    the command. Samples with a smaller command are invalid: they neither raise nor heal, so an
    episode lasts across the idle moments between manoeuvres.

    Args:
        t_cmd: Command times. [ns]
        cmd: Commands.
        t_fb: Feedback times. [ns]
        fb: Feedback, in the unit of the command.
        tolerance: Largest allowed ``|fb - cmd|``.
        confirm_s: Debounce. [s]
        heal_s: Hysteresis. [s]
        max_age_s: Oldest usable command; commands published only on change need a large one.
            [s]
        max_gap_s: Longest gap inside one streak; None for no limit. [s]
        min_command: Smallest ``|cmd|`` judged, for a relative departure; None for absolute.

    Returns:
        Episodes; ``peak`` is the largest ``|fb - cmd|`` (its fraction of ``|cmd|`` with
        ``min_command``).
    """
    if min_command is not None:
        if not min_command > 0.0:
            msg = f"min_command must be > 0, got {min_command}"
            raise ValueError(msg)
        t = _times(t_fb, "t_fb")
        vf = _values(fb, len(t), "fb")
        vc = hold(t_cmd, cmd, t, _ns(max_age_s, "max_age_s"))
        judged = np.abs(vc) >= min_command  # NaN compares False: no command, not judged
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(judged, np.abs(vf - vc) / np.abs(vc), np.nan)
        return _exceeds(t, ratio, tolerance, confirm_s, heal_s, max_gap_s)
    return cross_check(
        t_fb,
        fb,
        t_cmd,
        cmd,
        tolerance=tolerance,
        confirm_s=confirm_s,
        heal_s=heal_s,
        max_age_s=max_age_s,
        max_gap_s=max_gap_s,
    )


def _exceeds(
    t: Ints,
    quantity: Floats,
    tolerance: float,
    confirm_s: float,
    heal_s: float,
    max_gap_s: float | None,
) -> list[Episode]:
    """Episodes of ``quantity > tolerance``, NaN invalid, ``peak`` = its maximum."""
    valid = np.isfinite(quantity)
    return _debounced(
        t,
        valid & (quantity > tolerance),
        valid,
        quantity,
        confirm_s=confirm_s,
        heal_s=heal_s,
        max_gap_s=max_gap_s,
    )


def frozen(
    t_ns: Ints,
    x: Floats,
    t_ref: Ints,
    ref: Floats,
    *,
    window_s: float,
    tolerance: float,
    min_motion: float,
    confirm_s: float,
    heal_s: float,
    max_age_s: float,
    y: Floats | None = None,
    wrap: float | None = None,
    max_gap_s: float | None = None,
) -> list[Episode]:
    """Episodes of a value that keeps publishing but stops changing while a reference moves.

    At each sample time t the *window* is the samples from the latest one at or before
    ``t - window_s`` up to t, and the *spread* is ``max - min`` of ``x`` over it (with ``y``,
    the diagonal ``hypot`` of both spreads: a position's bounding box; with ``wrap``, of the
    unwrapped angle). The reference moves over the window when every reference sample from the
    latest at or before ``t - window_s`` to the latest at or before t has ``|ref| >=
    min_motion``. A sample is bad when the spread is ``<= tolerance`` and the reference moved,
    good when the spread is ``> tolerance`` (the value changed), and invalid otherwise: without
    a full window of history, with a NaN or (with ``max_gap_s``) a gap in the window, or, unless
    the value changed, with the reference still, NaN, older than ``max_age_s`` at t or with a
    gap longer than ``max_age_s`` in the window. A still or missing reference neither raises nor
    heals: it is never taken for "not moving, so all is well".

    Raise time: a value frozen from its sample at ``s`` is bad from the first sample at or
    after ``s + window_s`` (the window then lies inside the freeze), and raised ``confirm_s``
    later; so the delay from the freeze is ``window_s + confirm_s`` plus at most one period of
    ``x`` (two with ``confirm_s > 0``). ``onset_ns`` is the start of the first bad sample's
    window: within a period of when the value froze (or earlier, for a value that froze within
    ``tolerance`` of its last samples).

    Args:
        t_ns: Sample times of the watched value. [ns]
        x: The watched value (a coordinate, an angle...).
        t_ref: Sample times of the reference. [ns]
        ref: The reference: a speed or a rate whose magnitude says the value should change.
        window_s: How long the value must stay within ``tolerance``. [s]
        tolerance: Largest spread of a frozen value, in the unit of ``x``.
        min_motion: Smallest ``|ref|`` that counts as moving, in the unit of ``ref``.
        confirm_s: Debounce, after the window. [s]
        heal_s: Hysteresis. [s]
        max_age_s: Oldest usable reference sample, and longest gap between two. [s]
        y: A second coordinate sampled with ``x`` (a position's north beside its east).
        wrap: Period of an angle (``2π`` or ``360``) for ``x`` and ``y``.
        max_gap_s: Longest gap in ``x`` inside one window or streak; None for no limit. [s]

    Returns:
        Episodes; ``peak`` is the largest mean ``|ref|`` over a bad sample's window, in the unit
        of ``ref``: how fast the reference moved while the value stood still.
    """
    window_ns, age_ns = _ns(window_s, "window_s"), _ns(max_age_s, "max_age_s")
    if window_ns == 0 or not tolerance > 0 or not min_motion > 0:
        raise ValueError("window_s, tolerance and min_motion must be > 0")
    t, tr = _times(t_ns), _times(t_ref, "t_ref")
    cols = [_values(x, len(t), "x")] + ([] if y is None else [_values(y, len(t), "y")])
    cols = [c if wrap is None else unwrap(c, _period(wrap)) for c in cols]
    here = np.arange(len(t))
    first = np.searchsorted(t, t - window_ns, side="right") - 1
    lo = np.clip(first, 0, None)
    finite = np.logical_and.reduce([np.isfinite(c) for c in cols])
    covered = (first >= 0) & ~_any_in(~finite, lo, here)
    gap_ns = _gap_ns(max_gap_s)
    if gap_ns is not None:
        covered &= ~_any_in(np.append(False, np.diff(t) > gap_ns), lo + 1, here)
    spreads = [np.subtract(*window_extrema(np.where(finite, c, 0.0), lo, here)[::-1]) for c in cols]
    spread = np.hypot.reduce(spreads) if len(spreads) > 1 else spreads[0]
    r = np.abs(_values(ref, len(tr), "ref"))
    r_hi = np.clip(np.searchsorted(tr, t, side="right") - 1, 0, None)
    r_lo = np.searchsorted(tr, t - window_ns, side="right") - 1
    moved = r_lo >= 0  # a reference sample at or before the window's start
    r_lo = np.clip(r_lo, 0, None)
    motion = np.full(len(t), np.nan)
    if len(tr):  # every reference sample of the window fresh, finite and moving, no gap
        still = ~(r >= min_motion)
        moved &= (t - tr[r_hi]) <= age_ns
        moved &= ~_any_in(still, r_lo, r_hi)
        moved &= ~_any_in(np.append(False, np.diff(tr) > age_ns), r_lo + 1, r_hi)
        sums = np.concatenate([[0.0], np.cumsum(np.where(still, 0.0, r))])
        mean = (sums[r_hi + 1] - sums[r_lo]) / (r_hi - r_lo + 1)
        motion = np.where(moved, mean, np.nan)
    bad = covered & moved & (spread <= tolerance)
    valid = bad | (covered & (spread > tolerance))
    found = _debounced(
        t, bad, valid, motion, confirm_s=confirm_s, heal_s=heal_s, max_gap_s=max_gap_s
    )
    onsets = np.array([ep.onset_ns for ep in found], dtype=np.int64)
    froze = t[lo[np.searchsorted(t, onsets, side="left")]]
    return [
        Episode(ep.start_ns, ep.end_ns, int(at), ep.peak)
        for ep, at in zip(found, froze, strict=True)
    ]


def _period(wrap: float) -> float:
    if not wrap > 0:
        raise ValueError(f"wrap must be a period > 0, got {wrap!r}")
    return wrap


def _any_in(flag: Bools, lo: Ints, hi: Ints) -> Bools:
    """Whether ``flag`` holds anywhere in ``[lo[i], hi[i]]`` (empty where ``lo > hi``)."""
    counts = np.concatenate([[0], np.cumsum(flag, dtype=np.int64)])
    return np.asarray(counts[np.maximum(hi + 1, lo)] - counts[lo] > 0, dtype=np.bool_)


def latlon_to_local(
    lat_deg: Floats, lon_deg: Floats, lat0_deg: float, lon0_deg: float
) -> tuple[Floats, Floats]:
    """Project latitude and longitude onto a local east-north plane (equirectangular).

    ``east = N·cos(lat0)·Δlon`` and ``north = M·Δlat`` with the WGS84 prime-vertical (N) and
    meridional (M) radii at ``lat0``; the longitude difference is wrapped to [-180°, 180°). The
    scale is exact at the origin and off by about ``Δlat·tan(lat0)`` in east (a few 1e-4 over a
    few km at mid latitudes): fine within a few km of the origin, not for long distances or
    near the poles.

    Args:
        lat_deg: Latitudes. [deg]
        lon_deg: Longitudes. [deg]
        lat0_deg: Origin latitude. [deg]
        lon0_deg: Origin longitude. [deg]

    Returns:
        East and north offsets from the origin. [m]
    """
    phi0 = math.radians(lat0_deg)
    w = math.sqrt(1.0 - _WGS84_E2 * math.sin(phi0) ** 2)
    prime_vertical = _WGS84_A / w
    meridional = _WGS84_A * (1.0 - _WGS84_E2) / w**3
    dlat = np.asarray(lat_deg, dtype=np.float64) - lat0_deg
    dlon = _wrapped(np.asarray(lon_deg, dtype=np.float64) - lon0_deg, 360.0)
    east = np.radians(dlon) * prime_vertical * math.cos(phi0)
    north = np.radians(dlat) * meridional
    return np.asarray(east, dtype=np.float64), np.asarray(north, dtype=np.float64)


# --- missing data --------------------------------------------------------------------------


def unknown_intervals(
    t_ns: Ints,
    valid: Bools,
    *,
    period_s: float,
    factor: float,
    start_ns: int,
    end_ns: int,
) -> list[tuple[int, int]]:
    """Stretches of ``[start_ns, end_ns]`` over which an input is unusable.

    The input is usable at time τ when the latest sample at or before τ is valid and at most
    ``factor·period`` old. So it is unusable from an invalid sample (a NaN, say) to the next
    valid one, from ``factor·period`` after a sample to the next sample when silent, and
    before its first sample (pass samples before ``start_ns`` too, not a slice, to cover the
    window's start). Unlike :func:`watchdog`, the window start is not taken as a message.

    Args:
        t_ns: Sample times, sorted. [ns]
        valid: Usable samples (for example ``np.isfinite(x)``).
        period_s: Nominal sample period. [s]
        factor: Periods without a usable sample before the input counts as silent. [-]
        start_ns: Window start. [ns]
        end_ns: Window end. [ns]

    Returns:
        Disjoint ``(start, end)`` pairs in time order, ``start < end``, merged where they touch.
        [ns]
    """
    if end_ns < start_ns:
        raise ValueError("end_ns is before start_ns")
    if not factor > 0:
        raise ValueError("factor must be > 0")
    allowed_ns = _ns(period_s * factor, "period_s * factor")
    t = _times(t_ns)
    ok = np.asarray(valid, dtype=np.bool_)
    if ok.shape != t.shape:
        raise ValueError(f"valid has shape {ok.shape}, expected {t.shape}")
    if len(t) == 0:
        return [(start_ns, end_ns)] if end_ns > start_ns else []
    # Each sample decides [t[k], next sample); the last one decides up to end_ns.
    nxt = np.append(t[1:], max(end_ns, int(t[-1])))
    lo = np.where(ok, np.minimum(t + allowed_ns, nxt), t)
    lo = np.concatenate([[min(start_ns, int(t[0]))], lo])
    hi = np.concatenate([[t[0]], nxt])
    lo, hi = np.clip(lo, start_ns, end_ns), np.clip(hi, start_ns, end_ns)
    keep = hi > lo
    lo, hi = lo[keep], hi[keep]
    if len(lo) == 0:
        return []
    # Pieces are ordered and disjoint; merge those that touch.
    new = np.concatenate([[True], lo[1:] > hi[:-1]])
    starts = lo[new]
    stops = hi[np.append(np.flatnonzero(new)[1:] - 1, len(hi) - 1)]
    return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]
