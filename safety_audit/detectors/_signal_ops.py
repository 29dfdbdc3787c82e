"""Vectorised helpers the rules share: episodes of a condition, lags, trailing means."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "episodes",
    "lagged",
    "time_above",
    "trailing_mean",
    "unwrap",
    "window_extrema",
    "wrap_deg",
]

Ints = npt.NDArray[np.int64]
Floats = npt.NDArray[np.float64]
Bools = npt.NDArray[np.bool_]


def episodes(mask: Bools) -> list[tuple[int, int]]:
    """Return [start, stop) index pairs of each run of True in ``mask``."""
    if len(mask) == 0:
        return []
    padded = np.concatenate([[False], mask.astype(np.bool_), [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def lagged(t_ns: Ints, values: Floats, lag_ns: int) -> Floats:
    """Return ``values`` at ``t - lag`` by linear interpolation (NaN before the first sample)."""
    shifted = t_ns - lag_ns
    out = np.interp(shifted.astype(np.float64), t_ns.astype(np.float64), values)
    return np.where(shifted < t_ns[0], np.nan, out) if len(t_ns) else out


def trailing_mean(t_ns: Ints, values: Floats, window_ns: int) -> Floats:
    """Mean of the samples in (t - window, t] for each sample time t."""
    if len(values) == 0:
        return values
    csum = np.concatenate([[0.0], np.cumsum(values)])
    first = np.searchsorted(t_ns, t_ns - window_ns, side="right")
    last = np.arange(1, len(values) + 1)
    return np.asarray((csum[last] - csum[first]) / (last - first), dtype=np.float64)


def time_above(t_ns: Ints, mask: Bools, start_ns: int, stop_ns: int) -> float:
    """Return the seconds within [start, stop] during which ``mask`` holds, sample-and-hold."""
    if len(t_ns) < 2:
        return 0.0
    widths = np.diff(t_ns, append=t_ns[-1])
    inside = (t_ns >= start_ns) & (t_ns <= stop_ns) & mask
    return float(widths[inside].sum()) / 1e9


def wrap_deg(angle_deg: Floats) -> Floats:
    """Wrap angles in degrees to (-180, 180]."""
    wrapped = (angle_deg + 180.0) % 360.0 - 180.0
    return np.asarray(np.where(wrapped == -180.0, 180.0, wrapped), dtype=np.float64)


def window_extrema(values: Floats, lo: Ints, hi: Ints) -> tuple[Floats, Floats]:
    """Minimum and maximum of ``values[lo[i] : hi[i] + 1]`` for each i, by a sparse table.

    Level k of the table holds the extrema of every run of 2^k samples, and a window is the
    union of two overlapping runs of its level: O(n log n) work in log2(n) numpy passes, no
    loop over the samples. Every window must be non-empty (``0 <= lo <= hi < len(values)``);
    NaN values propagate.
    """
    low, high = np.full(len(lo), np.nan), np.full(len(lo), np.nan)
    if len(lo) == 0:
        return low, high
    level = np.floor(np.log2(hi - lo + 1)).astype(np.int64)
    mins = maxs = np.asarray(values, dtype=np.float64)
    for k in range(int(level.max()) + 1):
        step = 1 << k
        if k:  # runs of 2^k from two runs of 2^(k-1)
            half = step >> 1
            mins = np.minimum(mins[:-half], mins[half:])
            maxs = np.maximum(maxs[:-half], maxs[half:])
        at = np.flatnonzero(level == k)
        second = hi[at] - step + 1
        low[at] = np.minimum(mins[lo[at]], mins[second])
        high[at] = np.maximum(maxs[lo[at]], maxs[second])
    return low, high


def unwrap(x: Floats, period: float) -> Floats:
    """An angle made continuous, NaN samples left NaN.

    Each finite sample's step from the finite one before it is wrapped into
    ``[-period/2, period/2)`` and summed from the first finite sample.
    """
    out = np.full(len(x), np.nan)
    ok = np.flatnonzero(np.isfinite(x))
    if len(ok):
        half = period / 2.0
        steps = (np.diff(x[ok]) + half) % period - half
        out[ok] = x[ok[0]] + np.concatenate([[0.0], np.cumsum(steps)])
    return out
