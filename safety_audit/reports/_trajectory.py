"""The robot's path for the report: odometry and GNSS tracks in metres east and north.

The tracks are read from the signal frames the audit extracted, by their columns: a frame with
``x_m`` and ``y_m`` is a planar pose (odometry, in its own local frame), a frame with
``lat_deg`` and ``lon_deg`` is a GNSS fix. Fixes are projected about the first finite fix of
the first GNSS signal in profile order (the origin the generic monitors use, see
:func:`~safety_audit.detectors.rules.latlon_to_local`); a recording carries no datum of its
odometry frame, so the GNSS tracks are then shifted to start where the odometry is at that
fix's time. A sensor that jumps shows as a track that leaves the others.

Tracks are thinned to at most :data:`MAX_POINTS` points each for the figure; the travelled
distance is measured on the full-rate track.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from safety_audit.detectors.rules import latlon_to_local
from safety_audit.tables import Table, as_numbers

__all__ = ["MAX_POINTS", "MapMarker", "TrackView", "TrajectoryView", "trajectory"]

MAX_POINTS = 1500
"""Points per track kept for the map (every n-th sample; the distance uses them all)."""

GAP_FACTOR = 5.0
"""A pause longer than this many median sample periods breaks a track's line."""

Floats = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TrackView:
    """One sensor's path, thinned for the map.

    Attributes:
        signal: The profile's signal name (``odom``, ``gps1``...).
        topic: Its topic in the recording (untrusted text).
        kind: ``odometry`` (a planar pose) or ``gnss`` (a projected fix).
        t_s: Sample times since the recording start. [s]
        east_m: East offsets; NaN breaks the line (no fix, or a gap). [m]
        north_m: North offsets. [m]
    """

    signal: str
    topic: str
    kind: str
    t_s: tuple[float, ...]
    east_m: tuple[float, ...]
    north_m: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class MapMarker:
    """An event placed on the path, where the reference track was at its time.

    Attributes:
        kind: ``mode`` (the supervisor entered ``label``) or ``fault`` (fault ``label`` rose).
        t_s: When. [s]
        east_m: East. [m]
        north_m: North. [m]
        label: Mode name, or fault id.
        colour_key: Mode name, or the fault's level name.
    """

    kind: str
    t_s: float
    east_m: float
    north_m: float
    label: str
    colour_key: str


@dataclass(frozen=True, slots=True)
class TrajectoryView:
    """The map of the mission.

    Attributes:
        tracks: Odometry first, then GNSS, each in profile order.
        markers: Mode changes then fault onsets, by time.
        reference: The signal the markers are placed on ('' without any track).
        note: How the frames were aligned, one sentence.
    """

    tracks: tuple[TrackView, ...]
    markers: tuple[MapMarker, ...]
    reference: str
    note: str


@dataclass(frozen=True, slots=True)
class _Track:
    """A full-rate track: log times [ns], east and north [m]."""

    signal: str
    topic: str
    kind: str
    t_ns: npt.NDArray[np.int64]
    east: Floats
    north: Floats


def _first_fix(frame: Table) -> tuple[int, float, float] | None:
    lat = np.asarray(frame["lat_deg"], dtype=np.float64)
    lon = np.asarray(frame["lon_deg"], dtype=np.float64)
    ok = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon))
    if len(ok) == 0:
        return None
    k = int(ok[0])
    return int(frame.t_ns[k]), float(lat[k]), float(lon[k])


def _full_tracks(
    frames: Mapping[str, Table], topics: Mapping[str, str]
) -> tuple[list[_Track], str]:
    """Every odometry and GNSS track at full rate, GNSS aligned to the odometry."""
    odometry: list[_Track] = []
    gnss: list[tuple[str, Table]] = []
    for name, frame in frames.items():
        if len(frame) == 0:
            continue
        if "x_m" in frame and "y_m" in frame and name in topics:
            odometry.append(
                _Track(
                    name,
                    topics[name],
                    "odometry",
                    frame.t_ns,
                    as_numbers(frame["x_m"]),
                    as_numbers(frame["y_m"]),
                )
            )
        elif "lat_deg" in frame and "lon_deg" in frame and name in topics:
            gnss.append((name, frame))
    # A goal topic is a planar pose too but not the robot's path: the densest planar track is
    # the odometry, the rest are not drawn.
    odometry.sort(key=lambda tr: -len(tr.t_ns))
    odometry = odometry[:1]
    note = ""
    origin = next((fix for _, frame in gnss if (fix := _first_fix(frame)) is not None), None)
    tracks = list(odometry)
    if origin is not None:
        t0, lat0, lon0 = origin
        de, dn = 0.0, 0.0
        where = "its first fix"
        if odometry and _finite(odometry[0]).any():
            de = _at(odometry[0], odometry[0].east, t0)
            dn = _at(odometry[0], odometry[0].north, t0)
            where = f"the position of {odometry[0].signal} at that time"
        first = next(name for name, frame in gnss if _first_fix(frame) is not None)
        note = (
            f"GNSS fixes projected about the first fix of {first} "
            f"({lat0:.7f}, {lon0:.7f} deg), placed at {where}."
        )
        for name, frame in gnss:
            lat = as_numbers(frame["lat_deg"])
            lon = as_numbers(frame["lon_deg"])
            east, north = latlon_to_local(lat, lon, lat0, lon0)
            tracks.append(
                _Track(
                    name,
                    topics[name],
                    "gnss",
                    frame.t_ns,
                    np.asarray(east + de, dtype=np.float64),
                    np.asarray(north + dn, dtype=np.float64),
                )
            )
    elif odometry:
        note = f"Positions of {odometry[0].signal} in its own frame."
    return tracks, note


def _finite(track: _Track) -> npt.NDArray[np.bool_]:
    return np.asarray(np.isfinite(track.east) & np.isfinite(track.north), dtype=np.bool_)


def _at(track: _Track, values: Floats, t_ns: int) -> float:
    """The track's value at a time, linearly between samples, clamped at its ends."""
    ok = _finite(track)
    return float(np.interp(float(t_ns), track.t_ns[ok].astype(np.float64), values[ok]))


def path_length_m(east: Floats, north: Floats) -> float:
    """Return the length of a path over its consecutive finite samples, in metres."""
    step = np.hypot(np.diff(east), np.diff(north))
    return float(np.nansum(step)) if len(step) else 0.0


def _thin(track: _Track, start_ns: int) -> TrackView:
    n = len(track.t_ns)
    stride = max(1, math.ceil(n / MAX_POINTS))
    keep = np.arange(0, n, stride)
    if n and keep[-1] != n - 1:
        keep = np.append(keep, n - 1)
    t = track.t_ns[keep]
    east = track.east[keep].copy()
    north = track.north[keep].copy()
    if n > 1:
        period = float(np.median(np.diff(track.t_ns)))
        limit = max(GAP_FACTOR * period, 2.0 * stride * period)
        gaps = np.flatnonzero(np.diff(t) > limit)
        # A NaN after each point that precedes a gap breaks the line there.
        t_f = np.insert(t.astype(np.float64), gaps + 1, np.nan)
        east = np.insert(east, gaps + 1, np.nan)
        north = np.insert(north, gaps + 1, np.nan)
        times = np.where(np.isnan(t_f), np.nan, (t_f - start_ns) / 1e9)
    else:
        times = (t.astype(np.float64) - start_ns) / 1e9
    return TrackView(
        signal=track.signal,
        topic=track.topic,
        kind=track.kind,
        t_s=tuple(np.round(times, 3).tolist()),
        east_m=tuple(np.round(east, 3).tolist()),
        north_m=tuple(np.round(north, 3).tolist()),
    )


def trajectory(
    frames: Mapping[str, Table],
    topics: Mapping[str, str],
    start_ns: int,
    modes: Sequence[tuple[float, str]],
    faults: Sequence[tuple[float, str, str]],
) -> tuple[TrajectoryView, float | None, str]:
    """Build the map and measure the distance travelled.

    Args:
        frames: The audit's signal frames, by signal name, in profile order.
        topics: Topic of each signal.
        start_ns: Recording start. [ns]
        modes: (t [s], mode entered) of each mode change, by time.
        faults: (t [s], fault id, level name) of each fault onset, by time.

    Returns:
        The map, the distance along the reference track [m] (None without a track), and the
        reference's name.
    """
    full, note = _full_tracks(frames, topics)
    reference = next((tr for tr in full if _finite(tr).any()), None)
    markers: list[MapMarker] = []
    distance: float | None = None
    if reference is not None:
        ok = _finite(reference)
        distance = round(path_length_m(reference.east[ok], reference.north[ok]), 3)

        def place(t_s: float) -> tuple[float, float]:
            t_ns = start_ns + round(t_s * 1e9)
            return (
                round(_at(reference, reference.east, t_ns), 3),
                round(_at(reference, reference.north, t_ns), 3),
            )

        for t_s, mode in modes:
            east, north = place(t_s)
            markers.append(MapMarker("mode", t_s, east, north, mode, mode))
        for t_s, fault_id, level in faults:
            east, north = place(t_s)
            markers.append(MapMarker("fault", t_s, east, north, fault_id, level))
    view = TrajectoryView(
        tracks=tuple(_thin(tr, start_ns) for tr in full),
        markers=tuple(markers),
        reference="" if reference is None else reference.signal,
        note=note,
    )
    return view, distance, "" if reference is None else reference.signal
