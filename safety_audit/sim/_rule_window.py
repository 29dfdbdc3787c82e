"""The paper's GoTo rules judged on the simulator's true motion, and the windows they allow.

Part of :mod:`safety_audit.sim.compare`, which re-exports these names.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from safety_audit.sim import GotoTruth, SimResult
from safety_audit.sim._truth import TruthFault

RULE_SLACK_NS = 1_000_000_000
"""How much later than the rule's own window a detection may come. [ns]"""

ROTATION_PHASES = {"line": ("line",), "rotation": ("rot1", "rot2")}
"""The GoTo phases each phase-bound primitive's rule runs in."""


def _wrap(angle: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return np.asarray((angle + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def rule_window_ns(goto: GotoTruth, primitive: str) -> int:
    """The window of the paper's rule of a GoTo primitive: P1 for Line and Rotation, else P2."""
    key = "p1_s" if primitive in ROTATION_PHASES else "p2_s"
    return round(goto.params[key] * 1e9)


def true_rule_fires_ns(
    sim: SimResult, goto: GotoTruth, primitive: str, lo_ns: int, hi_ns: int
) -> int | None:
    """When the paper's rule of a GoTo primitive first fires on the true motion, or None.

    The rule is judged as a perfect auditor would, on the simulator's true state: Line when the
    distance to the goal has not decreased by 0.05 m over P1 (and is beyond the tolerance),
    Rotation when the heading error has not decreased by 1 deg over P1 (beyond the tolerance),
    both only in their own phases and from P1 into them; AccelerationControl when the
    horizontal acceleration (a 20-step moving mean) stays above ``a_max`` for longer than P2.
    Only firings whose window ends in ``[lo_ns, hi_ns + window]`` count.
    """
    track, t = sim.track, sim.track.t_ns
    window_ns = rule_window_ns(goto, primitive)
    if primitive in ROTATION_PHASES:
        gx, gy = goto.goal_xy_m
        if primitive == "line":
            distance = np.hypot(gx - track.x_m, gy - track.y_m)
        bearing = np.arctan2(gy - track.y_m, gx - track.x_m)
        first: int | None = None
        for phase in goto.phases:
            if phase.phase not in ROTATION_PHASES[primitive]:
                continue
            now = np.flatnonzero(
                (t >= max(phase.start_ns + window_ns, lo_ns))
                & (t <= min(phase.end_ns, hi_ns + window_ns))
            )
            back = np.searchsorted(t, t[now] - window_ns)
            if primitive == "line":
                stuck = (distance[now] > distance[back] - 0.05) & (
                    distance[now] > goto.params["tolerance_m"]
                )
            else:
                target = bearing if phase.phase == "rot1" else math.radians(goto.goal_theta_deg)
                error = np.abs(_wrap(target - track.yaw_rad))
                stuck = (error[now] > error[back] - math.radians(1.0)) & (
                    error[now] > math.radians(goto.params["tolerance_deg"])
                )
            hit = np.flatnonzero(stuck)
            if len(hit):
                at = int(t[now[hit[0]]])
                first = at if first is None else min(first, at)
        return first
    a_h = np.hypot(track.du_mps2, track.centripetal_mps2)
    smooth = np.convolve(a_h, np.ones(20) / 20)[: len(t)]
    above = (t >= goto.start_ns) & (t <= goto.end_ns) & (smooth > goto.params["a_max_mps2"])
    edges = np.flatnonzero(np.diff(np.concatenate([[0], above.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if t[b - 1] - t[a] > window_ns and t[a] <= hi_ns + window_ns and t[b - 1] >= lo_ns:
            return max(int(t[a]) + window_ns, lo_ns)
    return None


def true_rule_ns(sim: SimResult, truth: TruthFault) -> int | None:
    """When the truth's primitive's rule first fires on the true motion over the truth's span.

    None for a /timeout, and where the paper's rule never fires on the true motion: a sensor
    fault (only the sensed state is wrong), or a motion fault too weak at this seed to stop the
    progress the rule measures.
    """
    if truth.cause == "timeout":
        return None
    goto = next(g for g in sim.gotos if g.index == truth.goto)
    hi = truth.cleared_ns if truth.cleared_ns is not None else goto.end_ns
    return true_rule_fires_ns(sim, goto, truth.primitive, truth.raised_ns, hi)


def rule_reference_ns(sim: SimResult, truth: TruthFault) -> int:
    """The earliest a detector on the truth's primitive can be expected to raise it.

    A /timeout at its own time. Otherwise when the primitive's rule first fires on the true
    motion (:func:`true_rule_fires_ns`), for a fault of the motion itself (a thruster, the
    software, the link's failsafe, the battery); when the true motion does not show it (a
    sensor fault: only the sensed state is wrong), one window after the primitive can first see
    it: the truth's raise, or the start of the primitive's next phase. A detection is late when
    it comes more than :data:`RULE_SLACK_NS` after this.
    """
    goto = next(g for g in sim.gotos if g.index == truth.goto)
    if truth.cause == "timeout":
        return truth.raised_ns
    hi = truth.cleared_ns if truth.cleared_ns is not None else goto.end_ns
    fires = true_rule_ns(sim, truth)
    if fires is not None:
        return fires
    onset = truth.raised_ns
    phases = ROTATION_PHASES.get(truth.primitive)
    if phases is not None:
        starts = [
            p.start_ns
            for p in goto.phases
            if p.phase in phases and p.end_ns > truth.raised_ns and p.start_ns <= hi
        ]
        onset = max(onset, min(starts, default=onset))
    return onset + rule_window_ns(goto, truth.primitive)
