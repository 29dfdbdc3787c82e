"""The generic safety rules of a profile, run over a skill's executions.

A primitive declares ``monitors`` in the profile (limit, floor, rate, trend, watchdog,
cross_check, distance_check, tracking, frozen); this module reads each monitor's inputs from the
signals, runs its rule from :mod:`safety_audit.detectors.rules` over the execution, and turns
every episode into a fault: raised when the rule confirmed it, cleared when it healed, with the
monitor's source, permanent once it has lasted ``permanent_after_s``, and the unit of a
resource it takes out. χ over time then follows the healthy units of the primitive's resources
(:func:`resource_chi`).

Missing data is not safety: where a monitor's input is silent or unusable, the primitive is
UNKNOWN over exactly that stretch, unless a fault it raised covers it (a watchdog turns a
silence into a fault; the scorer keeps a known fault known).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from safety_audit.detectors import rules
from safety_audit.detectors._records import FaultRecord, SkillRun, Unknown
from safety_audit.domains import Availability, FaultSource, Persistence
from safety_audit.profile import MonitorSpec, PrimitiveSpec, Profile, ResourceSpec, SignalSpec
from safety_audit.tables import Table, as_numbers

__all__ = ["WATCHDOG_FACTOR", "monitor_faults", "resource_chi"]

Ints = npt.NDArray[np.int64]
Floats = npt.NDArray[np.float64]

WATCHDOG_FACTOR = 3.0
"""Periods without a message that make a silence, where a watchdog does not set ``factor``."""
_MAX_AGE_S = 1.0
"""Oldest sample a two-source rule compares with, where the profile does not set it. [s]"""
_NS = 1_000_000_000


def _series(
    frame: Table, column: str, origin: tuple[float, float] | None = None
) -> tuple[Ints, Floats]:
    """A column of a signal's frame as times and float values, derived columns computed."""
    t = frame.t_ns
    if column == "accel_mps2":
        return t, _derivative(t, np.asarray(frame["vx_mps"], dtype=np.float64))
    if column in ("east_m", "north_m"):
        _, east, north = _planar(frame, origin)
        return t, east if column == "east_m" else north
    if column == "yaw_rad":
        qz = np.asarray(frame["qz"], dtype=np.float64)
        qw = np.asarray(frame["qw"], dtype=np.float64)
        yaw = 2.0 * np.arctan2(qz, qw)  # in (-2 pi, 2 pi]: wrapped below
        return t, np.asarray((yaw + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)
    if column == "yaw_from_heading_rad":
        heading = np.asarray(frame["heading_deg"], dtype=np.float64)
        yaw = np.radians(90.0 - heading)
        return t, np.asarray((yaw + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)
    return t, as_numbers(frame[column])


_DERIVATIVE_NS = 500_000_000
"""Span of the centred difference that turns a speed into an acceleration. [ns]"""


def _derivative(t: Ints, v: Floats) -> Floats:
    """dv/dt by a centred difference over ``_DERIVATIVE_NS``; NaN where under 40 % is there."""
    if len(t) < 2:
        return np.full(len(t), np.nan)
    half = _DERIVATIVE_NS // 2
    lo = np.searchsorted(t, t - half, side="left")
    hi = np.searchsorted(t, t + half, side="right") - 1
    dt = (t[hi] - t[lo]) / 1e9
    ok = dt >= 0.4 * _DERIVATIVE_NS / 1e9  # one-sided at the ends and beside gaps
    with np.errstate(divide="ignore", invalid="ignore"):
        out = (v[hi] - v[lo]) / dt
    return np.asarray(np.where(ok, out, np.nan), dtype=np.float64)


def _planar(frame: Table, origin: tuple[float, float] | None) -> tuple[Ints, Floats, Floats]:
    """East and north metres of a fix (lat/lon about ``origin``) or a planar pose (x/y)."""
    t = frame.t_ns
    if "lat_deg" in frame and "lon_deg" in frame:
        lat = np.asarray(frame["lat_deg"], dtype=np.float64)
        lon = np.asarray(frame["lon_deg"], dtype=np.float64)
        if origin is None:
            return t, np.full(len(t), np.nan), np.full(len(t), np.nan)
        east, north = rules.latlon_to_local(lat, lon, origin[0], origin[1])
        return t, east, north
    return t, np.asarray(frame["x_m"], dtype=np.float64), np.asarray(frame["y_m"], dtype=np.float64)


def _origin(frames: Mapping[str, Table], names: Sequence[str]) -> tuple[float, float] | None:
    """The first finite latitude/longitude of the first of ``names`` that has one."""
    for name in names:
        frame = frames.get(name)
        if frame is None or "lat_deg" not in frame or "lon_deg" not in frame:
            continue
        lat = np.asarray(frame["lat_deg"], dtype=np.float64)
        lon = np.asarray(frame["lon_deg"], dtype=np.float64)
        ok = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon))
        if len(ok):
            return float(lat[ok[0]]), float(lon[ok[0]])
    return None


def _gap_s(spec: SignalSpec) -> float | None:
    return None if spec.period_s is None else spec.period_s * WATCHDOG_FACTOR


def _run_rule(
    mon: MonitorSpec,
    frames: Mapping[str, Table],
    signals: Mapping[str, SignalSpec],
    start_ns: int,
    stop_ns: int,
    origin: tuple[float, float] | None,
) -> tuple[list[rules.Episode], list[tuple[int, int, str]]]:
    """Episodes of one monitor over [start, stop], and where its inputs were unusable.

    ``origin`` is the recording's first fix, which east and north metres are measured from.
    """
    p = mon.params
    timing = {"confirm_s": mon.confirm_s, "heal_s": mon.heal_s}
    blind: list[tuple[int, int, str]] = []
    cut: dict[str, Table] = {}
    for role, (sig, _column) in mon.refs.items():
        frame = frames.get(sig)
        cut[role] = frame.between(start_ns, stop_ns) if frame is not None else Table.empty()
    if mon.rule == "watchdog":
        sig = mon.refs["signal"][0]
        period = signals[sig].period_s
        assert period is not None  # the profile checks it
        whole = frames.get(sig)
        if whole is None or len(whole) == 0:
            # A topic the recording never had is missing data, not a silence: UNKNOWN.
            return [], [(start_ns, stop_ns, f"no {sig} data for {mon.name}")]
        t = cut["signal"].t_ns
        factor = p.get("factor", WATCHDOG_FACTOR)
        found = rules.watchdog(t, period_s=period, factor=factor, start_ns=start_ns, end_ns=stop_ns)
        return found, blind

    def series(role: str) -> tuple[Ints, Floats]:
        sig, column = mon.refs[role]
        frame = cut[role]
        if len(frame) == 0:
            blind.append((start_ns, stop_ns, f"no {sig} data for {mon.name}"))
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        t, x = _series(frame, column, origin)
        seen = set(blind)  # two columns of one signal (frozen's x and y) are unusable once
        blind.extend(
            b for b in _blind(t, x, signals[sig], start_ns, stop_ns, mon.name) if b not in seen
        )
        return t, x

    if mon.rule in ("limit", "floor", "rate", "trend"):
        sig = mon.refs["x"][0]
        t, x = series("x")
        gap = _gap_s(signals[sig])
        if mon.rule == "limit":
            found = rules.limit(t, x, lo=p.get("lo"), hi=p.get("hi"), max_gap_s=gap, **timing)
        elif mon.rule == "floor":
            found = rules.floor(t, x, minimum=p["minimum"], max_gap_s=gap, **timing)
        elif mon.rule == "rate":
            found = rules.rate_of_change(
                t, x, max_rate=p["max_rate"], wrap=p.get("wrap"), max_gap_s=gap, **timing
            )
        else:
            found = rules.trend(
                t,
                x,
                window_s=p["window_s"],
                margin=p["margin"],
                floor=p.get("floor"),
                max_gap_s=gap,
                **timing,
            )
        return found, blind
    max_age = p.get("max_age_s", _MAX_AGE_S)
    if mon.rule == "frozen":
        t, x = series("x")
        y = series("y")[1] if "y" in mon.refs else None
        tr, ref = series("reference")
        found = rules.frozen(
            t,
            x,
            tr,
            ref,
            window_s=p["window_s"],
            tolerance=p["tolerance"],
            min_motion=p["min_motion"],
            max_age_s=max_age,
            y=y,
            wrap=p.get("wrap"),
            max_gap_s=_gap_s(signals[mon.refs["x"][0]]),
            **timing,
        )
        return found, blind
    if mon.rule == "distance_check":
        names = [mon.refs["a"][0], mon.refs["b"][0]]
        ta, xa, ya = _planar(cut["a"], origin) if len(cut["a"]) else _empty3()
        tb, xb, yb = _planar(cut["b"], origin) if len(cut["b"]) else _empty3()
        for name, t, x in ((names[0], ta, xa), (names[1], tb, xb)):
            if len(t) == 0:
                blind.append((start_ns, stop_ns, f"no {name} data for {mon.name}"))
            else:
                blind.extend(_blind(t, x, signals[name], start_ns, stop_ns, mon.name))
        found = rules.distance_check(
            ta, xa, ya, tb, xb, yb, tolerance=p["tolerance_m"], max_age_s=max_age, **timing
        )
        return found, blind
    first, second = ("a", "b") if mon.rule == "cross_check" else ("command", "feedback")
    ta, a = series(first)
    tb, b = series(second)
    if mon.rule == "cross_check":
        found = rules.cross_check(
            ta, a, tb, b, tolerance=p["tolerance"], max_age_s=max_age, wrap=p.get("wrap"), **timing
        )
    else:
        found = rules.tracking(
            ta,
            a,
            tb,
            b,
            tolerance=p["tolerance"],
            max_age_s=max_age,
            min_command=p.get("min_command"),
            **timing,
        )
    return found, blind


def _blind(
    t: Ints, x: Floats, spec: SignalSpec, start_ns: int, stop_ns: int, monitor: str
) -> list[tuple[int, int, str]]:
    """Where a signal is unusable (NaN or silent beyond three periods) within [start, stop].

    The first message is allowed the same three periods from the start as any other silence,
    so a skill that starts with the recording is not UNKNOWN before its inputs' first samples.
    """
    if spec.period_s is None:
        return []
    grace_ns = round(spec.period_s * WATCHDOG_FACTOR * _NS)
    out: list[tuple[int, int, str]] = []
    for lo, hi in rules.unknown_intervals(
        t,
        np.isfinite(x),
        period_s=spec.period_s,
        factor=WATCHDOG_FACTOR,
        start_ns=start_ns,
        end_ns=stop_ns,
    ):
        first = lo
        if lo == start_ns and len(t) and t[0] - start_ns <= grace_ns:
            first = int(t[0])  # the first sample came in time: usable from it on
        if hi > first:
            out.append((first, hi, f"{spec.name} unusable for {monitor}"))
    return out


def _empty3() -> tuple[Ints, Floats, Floats]:
    return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)


def monitor_faults(
    run: SkillRun,
    stop_ns: int,
    frames: Mapping[str, Table],
    profile: Profile,
    *,
    recording_end_ns: int,
) -> tuple[list[FaultRecord], list[Unknown]]:
    """Run every monitor of the run's skill over the run.

    Args:
        run: The skill execution.
        stop_ns: When it stopped (its end, or the recording's end). [ns]
        frames: Signal frames by name.
        profile: The profile (monitors, signals).
        recording_end_ns: The recording's end: a fault still active there stays open. [ns]

    Returns:
        Fault records with empty ids (:func:`~safety_audit.detectors.detect` numbers them) and
        UNKNOWN intervals where a monitor could not see.
    """
    faults: list[FaultRecord] = []
    unknown: list[Unknown] = []
    fixes = sorted(
        n for n, spec in profile.signals.items() if {"lat_deg", "lon_deg"} <= set(spec.fields)
    )
    origin = _origin(frames, fixes)
    for prim in profile.skills[run.skill].primitives:
        covered: list[tuple[int, int]] = []
        blind_all: list[tuple[int, int, str]] = []
        for mon in prim.monitors:
            found, blind = _run_rule(mon, frames, profile.signals, run.start_ns, stop_ns, origin)
            blind_all.extend(blind)
            for n, ep in enumerate(found, start=1):
                record = _record(run, prim, mon, ep, n, stop_ns, recording_end_ns)
                faults.append(record)
                end = record.cleared_ns if record.cleared_ns is not None else stop_ns
                covered.append((ep.onset_ns, end))
        for lo, hi, reason in blind_all:
            for a, b in _minus((lo, hi), covered):
                unknown.append(Unknown(run.skill, prim.name, a, b, reason))
    return faults, unknown


def _minus(span: tuple[int, int], covered: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """Parts of ``span`` outside every covered interval."""
    pieces = [span]
    for c_lo, c_hi in covered:
        nxt: list[tuple[int, int]] = []
        for lo, hi in pieces:
            if c_hi <= lo or c_lo >= hi:
                nxt.append((lo, hi))
                continue
            if c_lo > lo:
                nxt.append((lo, c_lo))
            if c_hi < hi:
                nxt.append((c_hi, hi))
        pieces = nxt
    return [(lo, hi) for lo, hi in pieces if hi > lo]


def _record(
    run: SkillRun,
    prim: PrimitiveSpec,
    mon: MonitorSpec,
    ep: rules.Episode,
    episode: int,
    stop_ns: int,
    recording_end_ns: int,
) -> FaultRecord:
    cleared = ep.end_ns
    if cleared is None and stop_ns < recording_end_ns:
        cleared = stop_ns  # the skill stopped running: so did its fault
    lasted_ns = (cleared if cleared is not None else recording_end_ns) - ep.start_ns
    persistence, permanent_ns = Persistence.INTERMITTENT, None
    if mon.permanent_after_s is not None:
        after_ns = round(mon.permanent_after_s * _NS)
        if lasted_ns >= after_ns:
            persistence, permanent_ns = Persistence.PERMANENT, ep.start_ns + after_ns
    evidence: dict[str, float | int | str] = {
        "onset_ns": ep.onset_ns,
        "peak": ep.peak if math.isfinite(ep.peak) else str(ep.peak),
        "inputs": ", ".join(f"{s}.{c}" if c else s for s, c in mon.refs.values()),
        "source_from": f"the profile's monitor {mon.name} ({mon.rule})",
    }
    evidence.update({k: float(v) for k, v in mon.params.items()})
    return FaultRecord(
        id="",
        skill=run.skill,
        primitive=prim.name,
        rule=mon.name,
        persistence=persistence,
        source=mon.source,
        raised_ns=ep.start_ns,
        cleared_ns=cleared,
        evidence=evidence,
        permanent_ns=permanent_ns,
        unit=mon.unit,
        episode=episode,
    )


def _availability(healthy: int, resource: ResourceSpec) -> Availability:
    if healthy > resource.need:
        return Availability.REDUNDANT
    if healthy == resource.need:
        return Availability.EMINENT
    return Availability.SINGULAR


def resource_chi(faults: Sequence[FaultRecord], profile: Profile) -> list[FaultRecord]:
    """Give every fault on a primitive with resources its χ over time.

    A fault with a ``unit`` takes that unit out while it is active; one whose unit is a bare
    resource name takes all its units out (the compass and the IMU's yaw disagree, and the
    fused yaw, made from both, is wrong whichever of them is). One without (two receivers
    disagree, and which one is wrong is not known) counts as one unit lost, unless a unit of the
    resource is already out, which explains it (the second receiver jumps, so the two disagree).

    At every moment a fault is active, its χ is the worst, over the primitive's resources that
    have lost a unit (all of them, for a fault without a unit), of: Redundant while more than
    ``need`` units are healthy, Eminent at exactly ``need``, Singular below. A resource that has
    lost nothing takes nothing away: a single power pack listed beside four motors does not make
    the loss of one motor Eminent.

    A software fault keeps its primitive's ``chi_by_source``: it takes no unit away (Rotation's
    two algorithms are its redundancy, not the thrusters).

    Returns:
        The faults, in the same order, with ``chi_steps`` set where the primitive has resources.
    """
    outages: dict[str, list[tuple[int, int, str]]] = {}
    never = np.iinfo(np.int64).max
    for f in faults:
        if f.unit is not None:
            res, dot, unit = f.unit.partition(".")
            end = never if f.cleared_ns is None else f.cleared_ns
            # A bare resource name: every unit of it is out (what they make together is lost).
            units = (unit,) if dot else profile.resources[res].units
            outages.setdefault(res, []).extend((f.raised_ns, end, u) for u in units)
    out: list[FaultRecord] = []
    for f in faults:
        prim = _primitive(profile, f)
        if prim is None or not prim.resources or f.source is FaultSource.SOFTWARE:
            out.append(f)  # a software fault takes no unit of hardware away
            continue
        end = never if f.cleared_ns is None else f.cleared_ns
        times = {f.raised_ns}
        for res in prim.resources:
            for lo, hi, _ in outages.get(res, []):
                times.update(t for t in (lo, hi) if f.raised_ns < t < end)
        steps: list[tuple[int, Availability]] = []
        for t in sorted(times):
            worst = Availability.REDUNDANT
            for res in prim.resources:
                spec = profile.resources[res]
                down = {u for lo, hi, u in outages.get(res, []) if lo <= t < hi}
                if not down and f.unit is not None:
                    continue  # nothing of this resource is lost: it takes nothing away
                # A fault with a unit is among the outages. One without says that some unit is
                # bad: one already down explains it, else it takes out one.
                lost = len(down) if f.unit is not None else max(len(down), 1)
                worst = max(worst, _availability(len(spec.units) - lost, spec))
            if not steps or steps[-1][1] != worst:
                steps.append((t, worst))
        out.append(dataclasses.replace(f, chi_steps=tuple(steps)))
    return out


def _primitive(profile: Profile, f: FaultRecord) -> PrimitiveSpec | None:
    skill = profile.skills.get(f.skill)
    if skill is None:
        return None
    try:
        return skill.primitive(f.primitive)
    except KeyError:
        return None
