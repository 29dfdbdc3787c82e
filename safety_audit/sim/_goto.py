"""The onboard GoTo skill: Rotation, Line, Rotation, with AccelerationControl in parallel.

The phase rule is the one the audit's detectors reconstruct, evaluated on every published
odometry sample with the published values (yaw from the odometry quaternion):

* ROT1 -> LINE the first time |wrap(bearing to goal - yaw)| <= tolerance_deg;
* LINE -> ROT2 the first time the distance to the goal <= tolerance_m;
* ROT2 -> DONE (skill_end "success") the first time |wrap(goal theta - yaw)| <= tolerance_deg.

Commands are computed at the thruster command rate from the latest odometry sample.
AccelerationControl ramps the speed and yaw-rate references, caps the centripetal acceleration
and limits how fast each thruster command may change, so the nominal horizontal acceleration
stays well below a_max.

A software fault makes one primitive's controller misbehave while the thrusters obey it
(:class:`Misbehaviour`): Rotation can stall (no yaw-rate reference) or turn the wrong way; Line
can stall (no speed or yaw-rate reference, so the boat drifts) or veer (steer to a bearing
offset from the goal's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum
from typing import NamedTuple

from safety_audit.sim._vehicle import VehicleParams

__all__ = [
    "ControllerGains",
    "ControllerState",
    "GoToParams",
    "Goal",
    "Misbehaviour",
    "OdomSample",
    "Phase",
    "command",
    "distance_m",
    "orientation_error_rad",
    "update_phase",
    "wrap_rad",
]


class Phase(Enum):
    """Phases of the GoTo skill."""

    ROT1 = "rot1"
    """Rotate in place towards the bearing to the goal."""
    LINE = "line"
    """Drive towards the goal."""
    ROT2 = "rot2"
    """Rotate in place to the goal orientation."""
    DONE = "done"
    """The goal pose is reached."""


class Misbehaviour(Enum):
    """A software fault of one primitive's controller."""

    ROTATION_STALL = "rotation.stall"
    """Rotation outputs no yaw-rate reference: the boat stops turning."""
    ROTATION_REVERSE = "rotation.reverse"
    """Rotation's yaw-rate reference has the wrong sign: the boat turns away from its target."""
    LINE_STALL = "line.stall"
    """Line outputs no speed and no yaw-rate reference: the boat drifts."""
    LINE_VEER = "line.veer"
    """Line steers to the bearing to the goal plus an offset."""


@dataclass(frozen=True, slots=True)
class GoToParams:
    """Parameters of one GoTo, as the skill_start event publishes them.

    Attributes:
        tolerance_m: Distance at which the goal position counts as reached. [m]
        tolerance_deg: Orientation error at which a rotation counts as done. [deg]
        vn_mps: Nominal cruise speed. [m/s]
        timeout_s: Skill time after which the audit makes every fault permanent. [s]
        p1_s: Window of the Line and Rotation progress rules. [s]
        p2_s: How long the horizontal acceleration may exceed a_max. [s]
        a_max_mps2: Horizontal acceleration limit. [m/s^2]
    """

    tolerance_m: float = 1.0
    tolerance_deg: float = 5.0
    vn_mps: float = 1.0
    timeout_s: float = 120.0
    p1_s: float = 5.0
    p2_s: float = 2.0
    a_max_mps2: float = 0.5

    def as_event_params(self) -> dict[str, float]:
        """The ``params`` object of the skill_start event, in the recording's key order."""
        return {
            "tolerance_m": self.tolerance_m,
            "tolerance_deg": self.tolerance_deg,
            "vn_mps": self.vn_mps,
            "timeout_s": self.timeout_s,
            "p1_s": self.p1_s,
            "p2_s": self.p2_s,
            "a_max_mps2": self.a_max_mps2,
        }


@dataclass(frozen=True, slots=True)
class Goal:
    """Goal pose in ``map``.

    Attributes:
        x_m: East. [m]
        y_m: North. [m]
        theta_rad: ENU yaw to finish with. [rad]
    """

    x_m: float
    y_m: float
    theta_rad: float


class OdomSample(NamedTuple):
    """The fused estimate the controller sees, exactly as published on the odometry topic.

    Attributes:
        x_m: East. [m]
        y_m: North. [m]
        yaw_rad: ENU yaw recovered from the published quaternion, in (-pi, pi]. [rad]
        u_mps: Body-frame surge speed. [m/s]
        r_radps: Yaw rate. [rad/s]
    """

    x_m: float
    y_m: float
    yaw_rad: float
    u_mps: float
    r_radps: float


@dataclass(frozen=True, slots=True)
class ControllerGains:
    """Tuning of the GoTo controller and of AccelerationControl.

    Attributes:
        rot_gain_1ps: Yaw-rate reference per radian of orientation error. [1/s]
        rot_rate_max_radps: Largest yaw-rate reference. [rad/s]
        yaw_accel_max_radps2: Ramp limit of the yaw-rate reference. [rad/s^2]
        heading_slow_rad: Heading error at which LINE stops driving forward. [rad]
        accel_max_mps2: Ramp limit of the speed reference. [m/s^2]
        decel_mps2: Deceleration of the approach profile. [m/s^2]
        stop_fraction: The approach profile reaches zero speed at this fraction of the
            distance tolerance. [1]
        centripetal_max_mps2: Cap on speed times yaw-rate reference. [m/s^2]
        speed_gain_1ps: Surge speed feedback gain. [1/s]
        rate_gain_1ps: Yaw-rate feedback gain. [1/s]
        cmd_slew_per_s: Largest change of a normalised thruster command per second. [1/s]
    """

    rot_gain_1ps: float = 0.6
    rot_rate_max_radps: float = 0.3
    yaw_accel_max_radps2: float = 0.15
    heading_slow_rad: float = math.radians(35.0)
    accel_max_mps2: float = 0.12
    decel_mps2: float = 0.12
    stop_fraction: float = 0.5
    centripetal_max_mps2: float = 0.1
    speed_gain_1ps: float = 0.8
    rate_gain_1ps: float = 1.5
    cmd_slew_per_s: float = 0.8


@dataclass(frozen=True, slots=True)
class ControllerState:
    """What the controller carries from one command tick to the next.

    Attributes:
        phase: Current phase.
        u_ref_mps: Ramped surge speed reference. [m/s]
        r_ref_radps: Ramped yaw-rate reference. [rad/s]
        cmd_left: Last left thruster command, normalised. [1]
        cmd_right: Last right thruster command, normalised. [1]
    """

    phase: Phase = Phase.ROT1
    u_ref_mps: float = 0.0
    r_ref_radps: float = 0.0
    cmd_left: float = 0.0
    cmd_right: float = 0.0


def wrap_rad(angle_rad: float) -> float:
    """Wrap an angle in radians to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def distance_m(odom: OdomSample, goal: Goal) -> float:
    """Distance in metres from the odometry position to the goal position."""
    return math.hypot(goal.x_m - odom.x_m, goal.y_m - odom.y_m)


def _bearing_rad(odom: OdomSample, goal: Goal) -> float:
    return math.atan2(goal.y_m - odom.y_m, goal.x_m - odom.x_m)


def orientation_error_rad(phase: Phase, odom: OdomSample, goal: Goal) -> float:
    """Signed orientation error of a phase in radians: target minus odometry yaw, wrapped.

    The target is the bearing to the goal in ROT1 and LINE, the goal theta in ROT2 and DONE.
    """
    target_rad = goal.theta_rad if phase in (Phase.ROT2, Phase.DONE) else _bearing_rad(odom, goal)
    return wrap_rad(target_rad - odom.yaw_rad)


def update_phase(state: ControllerState, odom: OdomSample, goal: Goal, params: GoToParams) -> Phase:
    """Apply the one-shot switching rule to one odometry sample.

    Args:
        state: Controller state before the sample.
        odom: The published odometry sample.
        goal: Goal pose.
        params: Skill parameters.

    Returns:
        The phase after the sample (at most one transition per sample).
    """
    tolerance_rad = math.radians(params.tolerance_deg)
    if state.phase is Phase.ROT1:
        if abs(orientation_error_rad(Phase.ROT1, odom, goal)) <= tolerance_rad:
            return Phase.LINE
    elif state.phase is Phase.LINE:
        if distance_m(odom, goal) <= params.tolerance_m:
            return Phase.ROT2
    elif (
        state.phase is Phase.ROT2
        and abs(orientation_error_rad(Phase.ROT2, odom, goal)) <= tolerance_rad
    ):
        return Phase.DONE
    return state.phase


def _toward(value: float, target: float, max_step: float) -> float:
    return value + max(-max_step, min(max_step, target - value))


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def command(
    state: ControllerState,
    odom: OdomSample,
    goal: Goal,
    params: GoToParams,
    gains: ControllerGains,
    vehicle: VehicleParams,
    dt_s: float,
    misbehaviour: Misbehaviour | None = None,
    veer_rad: float = 0.0,
) -> ControllerState:
    """Compute the next thruster commands.

    Args:
        state: Controller state after the latest phase update.
        odom: Latest odometry sample.
        goal: Goal pose.
        params: Skill parameters.
        gains: Controller tuning.
        vehicle: The controller's model of the vehicle (drag and thrust feed-forward).
        dt_s: Time since the previous command tick. [s]
        misbehaviour: An active software fault, applied when its primitive is running.
        veer_rad: Bearing offset of :attr:`Misbehaviour.LINE_VEER`. [rad]

    Returns:
        The new state, whose ``cmd_left`` and ``cmd_right`` are the commands to publish.
    """
    if state.phase is Phase.DONE:
        return replace(state, u_ref_mps=0.0, r_ref_radps=0.0, cmd_left=0.0, cmd_right=0.0)

    rotating = state.phase in (Phase.ROT1, Phase.ROT2)
    error_rad = orientation_error_rad(state.phase, odom, goal)
    if misbehaviour is Misbehaviour.LINE_VEER and state.phase is Phase.LINE:
        error_rad = wrap_rad(error_rad + veer_rad)
    r_goal_radps = _clip(gains.rot_gain_1ps * error_rad, gains.rot_rate_max_radps)
    if state.phase is Phase.LINE:
        slow = max(0.0, 1.0 - abs(error_rad) / gains.heading_slow_rad)
        stop_m = gains.stop_fraction * params.tolerance_m
        approach_mps = math.sqrt(2.0 * gains.decel_mps2 * max(0.0, distance_m(odom, goal) - stop_m))
        u_goal_mps = min(params.vn_mps * slow, approach_mps)
    else:
        u_goal_mps = 0.0
    if misbehaviour is Misbehaviour.ROTATION_STALL and rotating:
        r_goal_radps = 0.0
    elif misbehaviour is Misbehaviour.ROTATION_REVERSE and rotating:
        r_goal_radps = -r_goal_radps
    elif misbehaviour is Misbehaviour.LINE_STALL and state.phase is Phase.LINE:
        u_goal_mps = r_goal_radps = 0.0

    # AccelerationControl: ramped references and a centripetal cap.
    u_ref_mps = _toward(state.u_ref_mps, u_goal_mps, gains.accel_max_mps2 * dt_s)
    r_cap_radps = gains.centripetal_max_mps2 / max(abs(odom.u_mps), abs(u_ref_mps), 0.3)
    r_goal_radps = _clip(r_goal_radps, r_cap_radps)
    r_ref_radps = _toward(state.r_ref_radps, r_goal_radps, gains.yaw_accel_max_radps2 * dt_s)

    force_n = vehicle.surge_drag_n(u_ref_mps) + vehicle.mass_surge_kg * (
        (u_ref_mps - state.u_ref_mps) / dt_s + gains.speed_gain_1ps * (u_ref_mps - odom.u_mps)
    )
    moment_nm = vehicle.yaw_drag_nm(r_ref_radps) + vehicle.inertia_yaw_kgm2 * (
        (r_ref_radps - state.r_ref_radps) / dt_s
        + gains.rate_gain_1ps * (r_ref_radps - odom.r_radps)
    )
    differential_n = moment_nm / vehicle.thruster_arm_m
    want_left = _clip((force_n - differential_n) / 2.0 / vehicle.thrust_max_n, 1.0)
    want_right = _clip((force_n + differential_n) / 2.0 / vehicle.thrust_max_n, 1.0)
    slew = gains.cmd_slew_per_s * dt_s
    return ControllerState(
        phase=state.phase,
        u_ref_mps=u_ref_mps,
        r_ref_radps=r_ref_radps,
        cmd_left=_toward(state.cmd_left, want_left, slew),
        cmd_right=_toward(state.cmd_right, want_right, slew),
    )
