"""An independent reading of a simulated Zarco recording, with the audit's GoTo rules.

Decodes the MCAP with the mcap reader and the rosbags typestore (not with the simulator's own
code), rebuilds the GoTo phases with the controller's switching rule from the odometry, and
applies the Line, Rotation and AccelerationControl rules and the source rule with numpy and
pandas. It is a test oracle for the simulator, not the audit's detector.

Conventions chosen here that a detector must also choose:

* a progress rule is evaluated at an odometry sample only once the sample P1 seconds earlier
  lies in the same phase (the first P1 seconds of a phase cannot raise it);
* "the sample at t - P1" is the latest odometry sample at or before t - P1;
* the smoothed a_h is the trailing 0.2 s mean of sqrt(ax^2 + ay^2), the window closed on the
  right; an AccelerationControl fault is raised once a_h has stayed above a_max for more than P2
  and clears at the first sample back at or below it;
* the source is hardware when some thruster departs (|feedback - cmd| > 0.2) on consecutive
  command samples spanning at least 0.5 s within [raise - window, raise].
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from safety_audit.sim import SimResult, simulate

FloatArray = npt.NDArray[np.float64]
TS = get_typestore(Stores.ROS2_HUMBLE)
THRUST_TOLERANCE = 0.2
THRUST_MIN_S = 0.5
DISTANCE_MARGIN_M = 0.05
ORIENTATION_MARGIN_DEG = 1.0
SMOOTH_S = 0.2

Messages = dict[str, list[tuple[int, Any]]]
"""Decoded messages by topic: (log time in ns, message) in log-time order."""


def read_messages(path: Path) -> Messages:
    """Every message of an MCAP file, decoded, by topic, in log-time order."""
    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with path.open("rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            assert schema is not None, channel.topic
            out[channel.topic].append(
                (message.log_time, TS.deserialize_cdr(message.data, schema.name))
            )
    return dict(out)


@dataclass(frozen=True)
class Interval:
    """A fault: raised at ``start_s`` and cleared at ``end_s`` (None: still active at the end)."""

    rule: str
    start_s: float
    end_s: float | None
    source: str = "software"

    def duration_s(self, end_of_skill_s: float) -> float:
        return (self.end_s if self.end_s is not None else end_of_skill_s) - self.start_s


@dataclass(frozen=True)
class Audit:
    """The oracle's findings; times in seconds since the first message."""

    t0_ns: int
    events: list[tuple[float, dict[str, Any]]]
    params: dict[str, float]
    skill_start_s: float
    skill_end_s: float
    result: str
    phases: list[tuple[str, float, float]]
    faults: list[Interval]
    max_ah_mps2: float
    final_distance_m: float
    line_min_progress_m: float
    rotation_min_progress_deg: float

    def of(self, rule: str) -> list[Interval]:
        return [f for f in self.faults if f.rule == rule]


def _min_or_inf(values: FloatArray) -> float:
    return float(values.min()) if len(values) else math.inf


def _wrap(angle: FloatArray) -> FloatArray:
    return np.asarray((angle + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def _runs(flag: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) indices of every run of True."""
    padded = np.concatenate([[False], flag, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _intervals(
    t_s: FloatArray, active: npt.NDArray[np.bool_], valid_end_s: float
) -> list[tuple[float, float | None]]:
    out: list[tuple[float, float | None]] = []
    for first, last in _runs(active):
        cleared = float(t_s[last + 1]) if last + 1 < len(t_s) else None
        if cleared is not None and cleared > valid_end_s:
            cleared = None
        out.append((float(t_s[first]), cleared))
    return out


def audit(msgs: Messages) -> Audit:
    """Apply the rules to the (single) GoTo of a decoded recording."""
    t0_ns = min(v[0][0] for v in msgs.values())

    def sec(t_ns: int) -> float:
        return (t_ns - t0_ns) / 1e9

    events = [(sec(t), json.loads(m.data)) for t, m in msgs["/zarco/mission/events"]]
    start = next(e for e in events if e[1]["event"] == "skill_start")
    end = next(e for e in events if e[1]["event"] == "skill_end")
    params = {k: float(v) for k, v in start[1]["params"].items()}
    skill_start_s, skill_end_s = start[0], end[0]
    goal_msg = msgs["/zarco/mission/goal"][0][1].pose
    gx, gy = goal_msg.position.x, goal_msg.position.y
    gtheta = 2.0 * math.atan2(goal_msg.orientation.z, goal_msg.orientation.w)

    odom_t = np.array([sec(t) for t, _ in msgs["/zarco/odom"]])
    ox = np.array([m.pose.pose.position.x for _, m in msgs["/zarco/odom"]])
    oy = np.array([m.pose.pose.position.y for _, m in msgs["/zarco/odom"]])
    oqz = np.array([m.pose.pose.orientation.z for _, m in msgs["/zarco/odom"]])
    oqw = np.array([m.pose.pose.orientation.w for _, m in msgs["/zarco/odom"]])
    yaw = 2.0 * np.arctan2(oqz, oqw)
    dist = np.hypot(gx - ox, gy - oy)
    bearing = np.arctan2(gy - oy, gx - ox)
    e_bearing = np.abs(_wrap(bearing - yaw))
    e_theta = np.abs(_wrap(gtheta - yaw))

    tol_m, tol_rad = params["tolerance_m"], math.radians(params["tolerance_deg"])
    p1_s, p2_s, a_max = params["p1_s"], params["p2_s"], params["a_max_mps2"]

    # Phases with the controller's one-shot rule, on the odometry samples of the skill.
    phase_of = np.full(len(odom_t), "", dtype=object)
    phases: list[tuple[str, float, float]] = []
    phase, phase_start = "rot1", skill_start_s
    in_skill = (odom_t >= skill_start_s) & (odom_t <= skill_end_s)
    for i in np.flatnonzero(in_skill):
        switch = (
            (phase == "rot1" and e_bearing[i] <= tol_rad)
            or (phase == "line" and dist[i] <= tol_m)
            or (phase == "rot2" and e_theta[i] <= tol_rad)
        )
        if switch:
            phases.append((phase, phase_start, float(odom_t[i])))
            phase, phase_start = (
                {"rot1": "line", "line": "rot2", "rot2": "done"}[phase],
                float(odom_t[i]),
            )
        phase_of[i] = phase
        if phase == "done":
            break
    if phase != "done":
        phases.append((phase, phase_start, skill_end_s))

    # Sample at or before t - P1.
    back = np.searchsorted(odom_t, odom_t - p1_s + 1e-9, side="right") - 1
    back_ok = back >= 0
    back = np.maximum(back, 0)
    same_phase = back_ok & (phase_of[back] == phase_of) & (phase_of != "")

    cmd_t = np.array([sec(t) for t, _ in msgs["/zarco/thrusters/cmd"]])
    cmd = np.array([m.data for _, m in msgs["/zarco/thrusters/cmd"]])
    fb_t = np.array([sec(t) for t, _ in msgs["/zarco/thrusters/feedback"]])
    fb = np.array([m.data for _, m in msgs["/zarco/thrusters/feedback"]])
    assert np.array_equal(cmd_t, fb_t)
    departs = (np.abs(fb - cmd) > THRUST_TOLERANCE).any(axis=1)

    def source(raised_s: float, window_s: float) -> str:
        sel = (cmd_t >= raised_s - window_s) & (cmd_t <= raised_s)
        idx = np.flatnonzero(sel)
        period_s = float(np.median(np.diff(cmd_t)))
        for first, last in _runs(departs[idx]):
            if cmd_t[idx[last]] - cmd_t[idx[first]] + period_s >= THRUST_MIN_S:
                return "hardware"
        return "software"

    line_eval = same_phase & (phase_of == "line") & (dist > tol_m)
    rot_eval = same_phase & np.isin(phase_of, ["rot1", "rot2"])
    faults: list[Interval] = []
    line_active = (
        same_phase & (phase_of == "line") & (dist > tol_m) & (dist > dist[back] - DISTANCE_MARGIN_M)
    )
    margin = math.radians(ORIENTATION_MARGIN_DEG)
    e_phase = np.where(phase_of == "rot2", e_theta, e_bearing)
    rot_active = (
        same_phase
        & np.isin(phase_of, ["rot1", "rot2"])
        & (e_phase > tol_rad)
        & (e_phase > e_phase[back] - margin)
    )
    for rule, active in (("line", line_active), ("rotation", rot_active)):
        for a, b in _intervals(odom_t, active, skill_end_s):
            faults.append(Interval(rule, a, b, source(a, p1_s)))

    imu = msgs["/zarco/imu/data"]
    imu_t_ns = np.array([t for t, _ in imu], dtype=np.int64)
    ah = np.array([math.hypot(m.linear_acceleration.x, m.linear_acceleration.y) for _, m in imu])
    series = pd.Series(ah, index=pd.to_datetime(imu_t_ns, unit="ns"))
    smooth = series.rolling(pd.Timedelta(seconds=SMOOTH_S)).mean().to_numpy()
    imu_t = (imu_t_ns - t0_ns) / 1e9
    during = (imu_t >= skill_start_s) & (imu_t <= skill_end_s)
    above = during & (smooth > a_max)
    for first, last in _runs(above):
        if imu_t[last] - imu_t[first] > p2_s:
            raised = int(np.searchsorted(imu_t, imu_t[first] + p2_s, side="right"))
            cleared = float(imu_t[last + 1]) if last + 1 < len(imu_t) else None
            if cleared is not None and cleared > skill_end_s:
                cleared = None
            faults.append(
                Interval(
                    "acceleration_control",
                    float(imu_t[raised]),
                    cleared,
                    source(float(imu_t[raised]), p2_s),
                )
            )
    faults.sort(key=lambda f: (f.start_s, f.rule))
    final = np.flatnonzero(odom_t <= skill_end_s)[-1]
    return Audit(
        t0_ns=t0_ns,
        events=events,
        params=params,
        skill_start_s=skill_start_s,
        skill_end_s=skill_end_s,
        result=str(end[1]["result"]),
        phases=phases,
        faults=faults,
        max_ah_mps2=float(np.nanmax(np.where(during, smooth, np.nan))),
        final_distance_m=float(dist[final]),
        line_min_progress_m=_min_or_inf((dist[back] - dist)[line_eval]),
        rotation_min_progress_deg=_min_or_inf(
            np.degrees(e_phase[back] - e_phase)[rot_eval & (e_phase > tol_rad)]
        ),
    )


@dataclass(frozen=True)
class Run:
    """One simulated recording, what the simulator says about it, and what the oracle finds."""

    path: Path
    result: SimResult
    audit: Audit
    messages: Messages

    def rec_s(self, t_ns: int) -> float:
        """Seconds since the recording start of a log time."""
        return (t_ns - self.audit.t0_ns) / 1e9


def simulate_and_audit(path: Path, scenario: str, seed: int = 0) -> Run:
    """Simulate a scenario into ``path`` and read it back."""
    result = simulate(scenario, path, seed=seed)
    messages = read_messages(path)
    return Run(path, result, audit(messages), messages)
