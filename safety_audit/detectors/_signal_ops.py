"""Vectorised helpers the rules share: episodes of a condition, lags, trailing means."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["episodes", "lagged", "time_above", "trailing_mean", "wrap_deg"]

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
