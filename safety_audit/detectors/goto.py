"""The paper's GoTo rules (§4; MODEL.md 4.3), rebuilt from a recording.

GoTo runs Rotation, Line, Rotation with AccelerationControl in parallel. The phases are
reconstructed with the controller's own one-shot switching: Rotation until the heading first
points at the goal (within the orientation tolerance), Line until the distance first falls within
the position tolerance, then Rotation to the goal's orientation.

- Distance not decreasing within P1 s during Line: intermittent fault on Line.
- Orientation error not decreasing within P1 s during a Rotation: intermittent fault on Rotation.
- Horizontal acceleration above the maximum for more than P2 s: intermittent fault on
  AccelerationControl.
- Skill time beyond /timeout: every primitive permanent (``timeout_scope = all``), or only the
  ones with an active fault (``active_only``).

A fault's source is hardware when a thruster's feedback departs from its command in the window
before the fault, software when both follow their commands, and unknown when the thruster data is
missing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from safety_audit.detectors._records import FaultRecord, SkillRun, Unknown
from safety_audit.detectors._signal_ops import (
    Bools,
    Floats,
    Ints,
    episodes,
    lagged,
    trailing_mean,
    wrap_deg,
)
from safety_audit.domains import FaultSource, Persistence
from safety_audit.profile import DetectorParams, Profile
from safety_audit.tables import Table

__all__ = [
    "ACC_SMOOTHING_S",
    "FaultDraft",
    "GotoRules",
    "goto_faults",
    "sort_key",
    "to_record",
]

ACC_SMOOTHING_S = 0.2
"""Trailing mean over the IMU's horizontal acceleration, so one noisy sample is not a fault. [s]"""

_NS = 1_000_000_000


@dataclass(frozen=True, slots=True)
class FaultDraft:
    """A fault before it gets its id."""

    primitive: str
    rule: str
    persistence: Persistence
    source: FaultSource
    raised_ns: int
    cleared_ns: int | None
    evidence: dict[str, float | int | str]


_POSE = ("x_m", "y_m", "qz", "qw")
_ACCEL = ("ax_mps2", "ay_mps2")
_THRUST = ("left", "right")


def _lacks(frame: Table | None, columns: tuple[str, ...], prefix: str) -> list[str]:
    """Columns GoTo's rules read that a frame present in the recording does not have."""
    if frame is None:
        return []  # absent altogether: the callers say so
    return [prefix + c for c in columns if c not in frame]


def _yaw_deg(qz: Floats, qw: Floats) -> Floats:
    """Return the yaw in degrees (ENU) of a rotation about z from its quaternion."""
    return np.asarray(np.degrees(2.0 * np.arctan2(qz, qw)), dtype=np.float64)


class _Track:
    """A frame's log times and the float columns GoTo reads, as numpy arrays, taken once.

    A run's window is a slice of these (the same samples `Table.rows` would give), so the
    rules of each run index no table.
    """

    def __init__(self, t_ns: Ints, columns: dict[str, Floats]) -> None:
        self.t_ns = t_ns
        self.columns = columns

    @staticmethod
    def of(frame: Table | None, columns: tuple[str, ...]) -> _Track | None:
        """The track of a frame (None for none), with those of ``columns`` it has."""
        if frame is None:
            return None
        t_ns = frame.t_ns
        values = {c: np.asarray(frame[c], dtype=np.float64) for c in columns if c in frame}
        return _Track(t_ns, values)

    def window(self, start_ns: int, stop_ns: int) -> _Track:
        """The samples logged in [start, stop)."""
        lo, hi = (int(i) for i in np.searchsorted(self.t_ns, [start_ns, stop_ns], side="left"))
        return _Track(self.t_ns[lo:hi], {c: v[lo:hi] for c, v in self.columns.items()})

    def __len__(self) -> int:
        return len(self.t_ns)

    def __getitem__(self, column: str) -> Floats:
        return self.columns[column]


class _Thrust:
    """Thruster feedback against the command in force: computed once per recording."""

    def __init__(self, frames: Mapping[str, Table]) -> None:
        cmd, fb = frames.get("thrust_cmd"), frames.get("thrust_fb")
        self.available = (
            cmd is not None
            and fb is not None
            and len(cmd) > 1
            and len(fb) > 1
            and not _lacks(cmd, _THRUST, "thrust_cmd.")
            and not _lacks(fb, _THRUST, "thrust_fb.")
        )
        self.t_ns: Ints = np.zeros(0, dtype=np.int64)
        self.dev: Floats = np.zeros(0)
        self.widths: Ints = np.zeros(0, dtype=np.int64)
        self.sorted = True
        if cmd is None or fb is None or not self.available:
            return
        t_cmd = cmd.t_ns
        t_fb = fb.t_ns
        # Compare each feedback sample with the command in force at its time (zero-order hold).
        at = np.clip(np.searchsorted(t_cmd, t_fb, side="right") - 1, 0, len(t_cmd) - 1)
        dev = np.zeros(len(t_fb))
        for side in ("left", "right"):
            c = np.asarray(cmd[side], dtype=np.float64)[at]
            f = np.asarray(fb[side], dtype=np.float64)
            dev = np.fmax(dev, np.abs(f - c))
        self.t_ns, self.dev = t_fb, dev
        self.sorted = bool(np.all(t_fb[1:] >= t_fb[:-1]))
        self.widths = np.diff(t_fb, append=t_fb[-1])  # sample-and-hold, as `time_above`

    def span(self, start_ns: int, stop_ns: int) -> slice | Bools:
        """The feedback samples logged in [start, stop]: a slice when the times are sorted."""
        if self.sorted:
            lo = int(np.searchsorted(self.t_ns, start_ns, side="left"))
            hi = int(np.searchsorted(self.t_ns, stop_ns, side="right"))
            return slice(lo, max(lo, hi))
        return (self.t_ns >= start_ns) & (self.t_ns <= stop_ns)


class _Source:
    """Decides hardware or software from thruster command against feedback."""

    def __init__(self, thrust: _Thrust, params: DetectorParams) -> None:
        self.params = params
        self.thrust = thrust
        self.available = thrust.available

    def decide(self, start_ns: int, stop_ns: int) -> tuple[FaultSource, dict[str, float | str]]:
        """Source of a fault raised at ``stop_ns`` whose window began at ``start_ns``."""
        if not self.available:
            return FaultSource.UNKNOWN, {"source_reason": "no thruster command and feedback"}
        thrust = self.thrust
        inside = thrust.span(start_ns, stop_ns)
        dev = thrust.dev[inside]
        if len(dev) < 2:
            return FaultSource.UNKNOWN, {"source_reason": "thruster data missing in the window"}
        departed = dev > self.params.thrust_tolerance
        # `time_above` over the window: the held widths of the samples inside it. [ns]
        seconds = float(thrust.widths[inside][departed].sum()) / 1e9
        evidence: dict[str, float | str] = {
            "thrust_max_deviation": float(dev.max()),
            "thrust_departed_s": seconds,
        }
        if seconds >= self.params.thrust_min_s:
            evidence["source_reason"] = "thruster feedback departed from its command"
            return FaultSource.HARDWARE, evidence
        evidence["source_reason"] = "thrusters followed their commands"
        return FaultSource.SOFTWARE, evidence


def _healed(
    runs: list[tuple[int, int]], t_ns: Ints, active: np.ndarray, heal_ns: int
) -> list[tuple[int, int]]:
    """Join [start, stop) index runs separated by less than ``heal_ns`` within an active phase."""
    if heal_ns <= 0 or len(runs) < 2:
        return runs
    out = [runs[0]]
    for a, b in runs[1:]:
        pa, pb = out[-1]
        if t_ns[a] - t_ns[pb] < heal_ns and bool(active[pb:a].all()):
            out[-1] = (pa, b)
        else:
            out.append((a, b))
    return out


def _trend_faults(
    t_ns: Ints,
    error: Floats,
    active: np.ndarray,
    phase_start_ns: Ints,
    p1_ns: int,
    margin: float,
    primitive: str,
    rule: str,
    unit: str,
    phase_end_ns: Ints,
    source: _Source,
    heal_ns: int = 0,
) -> list[FaultDraft]:
    """Faults where ``error`` has not fallen by ``margin`` over the last P1 seconds.

    A lapse shorter than ``heal_ns`` inside the phase does not clear the fault: the episodes
    on either side of it are one fault (hysteresis, so a rule flickering at a sample's
    resolution is not a string of faults).
    """
    before = lagged(t_ns, error, p1_ns)
    full_window = (t_ns - p1_ns) >= phase_start_ns
    stuck = active & full_window & ~np.isnan(before) & (error > before - margin)
    drafts = []
    for a, b in _healed(episodes(stuck), t_ns, active, heal_ns):
        raised = int(t_ns[a])
        cleared = int(t_ns[b]) if b < len(t_ns) and active[b] else int(phase_end_ns[b - 1])
        src, src_evidence = source.decide(raised - p1_ns, raised)
        evidence: dict[str, float | int | str] = {
            f"error_{unit}": float(error[a]),
            f"error_{unit}_p1_before": float(before[a]),
            f"margin_{unit}": margin,
            "p1_s": p1_ns / _NS,
            **src_evidence,
        }
        drafts.append(
            FaultDraft(primitive, rule, Persistence.INTERMITTENT, src, raised, cleared, evidence)
        )
    return drafts


def goto_faults(
    run: SkillRun,
    run_stop_ns: int,
    frames: dict[str, Table],
    profile: Profile,
) -> tuple[list[FaultDraft], list[Unknown]]:
    """Rebuild the faults of one GoTo execution.

    Args:
        run: The execution, with resolved parameters.
        run_stop_ns: Its end, or the recording's end while it was still running. [ns]
        frames: The recording's signal frames.
        profile: Detector settings.

    Returns:
        Fault drafts (ids are assigned by the caller) and UNKNOWN intervals.
    """
    return GotoRules(frames)(run, run_stop_ns, profile)


class GotoRules:
    """GoTo's rules bound to one recording's frames (`goto_faults` for each of its runs).

    What does not depend on the run is taken once: the thruster deviation over the whole
    recording and the arrays of the frames the rules read. Each run then reads slices of them.
    """

    def __init__(self, frames: Mapping[str, Table]) -> None:
        self.thrust = _Thrust(frames)
        odom, goal, imu = frames.get("odom"), frames.get("goal"), frames.get("imu")
        self.pose_gaps = _lacks(odom, _POSE, "odom.") + _lacks(goal, _POSE, "goal.")
        self.imu_gaps = _lacks(imu, _ACCEL, "imu.")
        # Taken only where the rules will read them (a frame lacking a column is UNKNOWN).
        self.odom = _Track.of(odom, _POSE) if not self.pose_gaps else None
        self.goal = _Track.of(goal, _POSE) if not self.pose_gaps else None
        self.imu = _Track.of(imu, _ACCEL) if not self.imu_gaps else None

    def __call__(
        self, run: SkillRun, run_stop_ns: int, profile: Profile
    ) -> tuple[list[FaultDraft], list[Unknown]]:
        """Rebuild the faults of one GoTo execution (see `goto_faults`)."""
        params = profile.detectors.get(run.skill, DetectorParams())
        p = run.params
        tol_m, tol_deg = p["tolerance_m"], p["tolerance_deg"]
        p1_ns, p2_ns = int(p["p1_s"] * _NS), int(p["p2_s"] * _NS)
        source = _Source(self.thrust, params)
        drafts: list[FaultDraft] = []
        unknown: list[Unknown] = []

        odom = self.odom
        goal = None
        gaps = self.pose_gaps
        if not gaps:
            goal = _goal(self.goal, run.start_ns, run_stop_ns)
        if gaps:
            reason = "the profile maps no column " + ", ".join(gaps) + " that GoTo's rules read"
            for prim in ("line", "rotation"):
                unknown.append(Unknown(run.skill, prim, run.start_ns, run_stop_ns, reason))
        elif odom is not None and goal is not None:
            drafts += _motion_faults(
                odom.window(run.start_ns, run_stop_ns + 1),
                goal,
                tol_m,
                tol_deg,
                p1_ns,
                params,
                source,
            )
        else:
            missing = "odom data" if odom is None else "goal for this run"
            for prim in ("line", "rotation"):
                reason = f"no {missing}"
                unknown.append(Unknown(run.skill, prim, run.start_ns, run_stop_ns, reason))

        imu = self.imu
        imu_gaps = self.imu_gaps
        if imu_gaps:
            reason = "the profile maps no column " + ", ".join(imu_gaps) + " that GoTo's rules read"
            unknown.append(
                Unknown(run.skill, "acceleration_control", run.start_ns, run_stop_ns, reason)
            )
        elif imu is not None:
            drafts += _acceleration_faults(
                imu.window(run.start_ns, run_stop_ns + 1),
                p["a_max_mps2"],
                p2_ns,
                run_stop_ns,
                source,
            )
        else:
            unknown.append(
                Unknown(run.skill, "acceleration_control", run.start_ns, run_stop_ns, "no imu data")
            )

        drafts += _timeout_faults(run, run_stop_ns, drafts, profile)
        return drafts, unknown


def _goal(goal: _Track | None, start_ns: int, stop_ns: int) -> tuple[float, float, float] | None:
    """The goal in force for a run: the last one published up to one second after its start."""
    if goal is None or len(goal) == 0:
        return None
    candidates = np.flatnonzero(goal.t_ns <= min(start_ns + _NS, stop_ns))
    if len(candidates) == 0:
        return None
    i = int(candidates[-1])
    theta = float(_yaw_deg(goal["qz"][i : i + 1], goal["qw"][i : i + 1])[0])
    return float(goal["x_m"][i]), float(goal["y_m"][i]), theta


def _motion_faults(
    odom: _Track,
    goal: tuple[float, float, float],
    tol_m: float,
    tol_deg: float,
    p1_ns: int,
    params: DetectorParams,
    source: _Source,
) -> list[FaultDraft]:
    if len(odom) < 2:
        return []
    t = odom.t_ns
    x, y = odom["x_m"], odom["y_m"]
    yaw = _yaw_deg(odom["qz"], odom["qw"])
    gx, gy, gtheta = goal
    distance = np.hypot(gx - x, gy - y)
    bearing = np.degrees(np.arctan2(gy - y, gx - x))
    bearing_error = np.abs(wrap_deg(bearing - yaw))
    final_error = np.abs(wrap_deg(gtheta - yaw))

    # One-shot phase switching, as the onboard controller does it.
    aligned = np.flatnonzero(bearing_error <= tol_deg)
    line_start = int(aligned[0]) if len(aligned) else len(t)
    arrived = np.flatnonzero((distance <= tol_m) & (np.arange(len(t)) >= line_start))
    rot2_start = int(arrived[0]) if len(arrived) else len(t)
    idx = np.arange(len(t))
    rot1, line, rot2 = idx < line_start, (idx >= line_start) & (idx < rot2_start), idx >= rot2_start

    end = t[-1]

    def bounds(mask: np.ndarray) -> tuple[Ints, Ints]:
        on = np.flatnonzero(mask)
        if len(on) == 0:
            return np.full(len(t), end), np.full(len(t), end)
        first, last = int(on[0]), int(on[-1])
        stop = t[last + 1] if last + 1 < len(t) else end
        return np.full(len(t), t[first]), np.full(len(t), stop)

    drafts: list[FaultDraft] = []
    line_start_ns, line_end_ns = bounds(line)
    drafts += _trend_faults(
        t,
        distance,
        line & (distance > tol_m),
        line_start_ns,
        p1_ns,
        params.distance_margin_m,
        "line",
        "p1_distance",
        "m",
        line_end_ns,
        source,
        round(params.heal_s * _NS),
    )
    orientation = np.where(rot1, bearing_error, final_error)
    for phase in (rot1, rot2):
        start_ns, end_ns = bounds(phase)
        drafts += _trend_faults(
            t,
            orientation,
            phase & (orientation > tol_deg),
            start_ns,
            p1_ns,
            params.orientation_margin_deg,
            "rotation",
            "p1_orientation",
            "deg",
            end_ns,
            source,
            round(params.heal_s * _NS),
        )
    return drafts


def _acceleration_faults(
    imu: _Track, a_max: float, p2_ns: int, run_stop_ns: int, source: _Source
) -> list[FaultDraft]:
    if len(imu) < 2:
        return []
    t = imu.t_ns
    horizontal = np.hypot(imu["ax_mps2"], imu["ay_mps2"])
    smooth = trailing_mean(t, horizontal, int(ACC_SMOOTHING_S * _NS))
    drafts = []
    for a, b in episodes(smooth > a_max):
        start = int(t[a])
        stop = int(t[b]) if b < len(t) else run_stop_ns
        if stop - start <= p2_ns:
            continue
        raised = start + p2_ns
        src, src_evidence = source.decide(start, raised)
        evidence: dict[str, float | int | str] = {
            "a_max_mps2": a_max,
            "a_peak_mps2": float(smooth[a:b].max()),
            "above_since_s": (raised - start) / _NS,
            "p2_s": p2_ns / _NS,
            **src_evidence,
        }
        cleared = stop if b < len(t) else None
        drafts.append(
            FaultDraft(
                "acceleration_control",
                "p2_acceleration",
                Persistence.INTERMITTENT,
                src,
                raised,
                cleared,
                evidence,
            )
        )
    return drafts


def _timeout_faults(
    run: SkillRun, run_stop_ns: int, drafts: list[FaultDraft], profile: Profile
) -> list[FaultDraft]:
    timeout_ns = int(run.params["timeout_s"] * _NS)
    at = run.start_ns + timeout_ns
    if run_stop_ns <= at:
        return []
    cleared = run.end_ns  # permanent until the skill stops; None while it still runs
    out = []
    for prim in profile.skills[run.skill].primitives:
        prior = [d for d in drafts if d.primitive == prim.name and d.raised_ns <= at]
        active = [d for d in prior if d.cleared_ns is None or d.cleared_ns > at]
        if profile.model.timeout_scope == "active_only" and not active:
            continue
        # A promoted primitive keeps its last fault's source; without one it is unknown (χ
        # Singular, MODEL.md 4.3).
        src = prior[-1].source if prior else FaultSource.UNKNOWN
        evidence: dict[str, float | int | str] = {
            "timeout_s": timeout_ns / _NS,
            "run_duration_s": (run_stop_ns - run.start_ns) / _NS,
            "source_reason": "source of the primitive's last fault"
            if prior
            else "no prior fault: source unknown",
        }
        out.append(
            FaultDraft(prim.name, "timeout", Persistence.PERMANENT, src, at, cleared, evidence)
        )
    return out


def sort_key(d: FaultDraft) -> tuple[int, str, str]:
    """Order of fault ids: raise time, then primitive, then rule."""
    return d.raised_ns, d.primitive, d.rule


def to_record(d: FaultDraft, fault_id: str, skill: str) -> FaultRecord:
    """Give a draft its id."""
    return FaultRecord(
        id=fault_id,
        skill=skill,
        primitive=d.primitive,
        rule=d.rule,
        persistence=d.persistence,
        source=d.source,
        raised_ns=d.raised_ns,
        cleared_ns=d.cleared_ns,
        evidence=d.evidence,
    )
