"""The closed loop: vehicle, GoTo controller, injected thruster faults and the mission timeline.

Time advances in 10 ms steps (the IMU period); every other rate is a multiple of it. The loop
produces the true state at every step, the odometry the controller saw, the thruster commands
and the mission events; the other sensors are derived from the true state afterwards.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from safety_audit.sim._goto import (
    ControllerGains,
    ControllerState,
    OdomSample,
    Phase,
    command,
    update_phase,
)
from safety_audit.sim._scenarios import FaultEpisode, ScenarioSpec
from safety_audit.sim._vehicle import VehicleParams, VehicleState, step

__all__ = [
    "CMD_EVERY",
    "DT_S",
    "ODOM_EVERY",
    "ODOM_LATENCY_STEPS",
    "Trajectory",
    "run",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

DT_S = 0.01
"""Simulation step, the IMU period. [s]"""
SUBSTEPS = 2
"""Integration substeps per simulation step."""
ODOM_EVERY = 2
"""Odometry every 2 steps: 50 Hz."""
CMD_EVERY = 5
"""Thruster commands every 5 steps: 20 Hz."""
ODOM_LATENCY_STEPS = 2
"""The published odometry describes the state 20 ms before its log time."""

MISSION_START_STEP = 100
"""mission_start 1 s after the recording starts."""
SKILL_START_STEP = 200
"""skill_start (and the goal) 2 s after the recording starts."""
MISSION_END_AFTER_STEPS = 100
"""mission_end 1 s after skill_end."""
RECORDING_END_AFTER_STEPS = 200
"""The recording stops 2 s after mission_end."""
HARD_LIMIT_FACTOR = 2.0
"""A skill still running after this many timeouts is stopped ("aborted") whatever happens."""

TASK = "inspection"
SKILL = "goto"

# The fused estimate wanders slowly around the truth (an RTK-aided filter) with a little
# sample-to-sample noise on top.
ODOM_DRIFT_TAU_S = 3.0
ODOM_POS_DRIFT_M = 0.008
ODOM_YAW_DRIFT_RAD = math.radians(0.1)
ODOM_POS_NOISE_M = 0.001
ODOM_YAW_NOISE_RAD = math.radians(0.02)
ODOM_SPEED_NOISE_MPS = 0.005
ODOM_RATE_NOISE_RADPS = 0.002
DISTURBANCE_TAU_S = 4.0
DISTURBANCE_SURGE_STD_N = 1.0
DISTURBANCE_YAW_STD_NM = 0.25

# Published odometry resolutions, powers of two so the values compress.
_RES_POS_M = 2.0**-14
_RES_QUAT = 2.0**-20
_RES_SPEED_MPS = 2.0**-12
_RES_RATE_RADPS = 2.0**-15


def _round(value: float, resolution: float) -> float:
    return round(value / resolution) * resolution


def _odom_errors(rng: np.random.Generator, n: int) -> FloatArray:
    """Odometry errors per sample: columns x, y, yaw (slow drift plus noise), u, v, r (noise)."""
    dt_s = ODOM_EVERY * DT_S
    phi = math.exp(-dt_s / ODOM_DRIFT_TAU_S)
    gain = math.sqrt(1.0 - phi * phi)
    drive = rng.standard_normal((n, 3))
    drift = np.zeros((n, 3))
    drift[0] = drive[0]
    for i in range(1, n):
        drift[i] = phi * drift[i - 1] + gain * drive[i]
    white = rng.standard_normal((n, 6))
    scale_drift = np.array([ODOM_POS_DRIFT_M, ODOM_POS_DRIFT_M, ODOM_YAW_DRIFT_RAD])
    scale_white = np.array(
        [
            ODOM_POS_NOISE_M,
            ODOM_POS_NOISE_M,
            ODOM_YAW_NOISE_RAD,
            ODOM_SPEED_NOISE_MPS,
            ODOM_SPEED_NOISE_MPS,
            ODOM_RATE_NOISE_RADPS,
        ]
    )
    out: FloatArray = white * scale_white
    out[:, :3] += drift * scale_drift
    return out


@dataclass(frozen=True, slots=True)
class Trajectory:
    """What the closed loop produced, indexed by simulation step.

    Attributes:
        n_steps: Number of steps; step k is at k * DT_S after the recording start.
        x_m: True east position at each step. [m]
        y_m: True north position. [m]
        yaw_rad: True ENU yaw, unwrapped. [rad]
        u_mps: True surge speed through the water. [m/s]
        r_radps: True yaw rate. [rad/s]
        du_mps2: True surge acceleration. [m/s^2]
        thrust_left: Delivered left thrust, normalised. [1]
        thrust_right: Delivered right thrust, normalised. [1]
        odom_steps: Steps at which odometry was published.
        odom: Published odometry, one row per odometry step: x, y, qz, qw, then the twist over
            the ground in the body frame u, v, r.
        cmd_steps: Steps at which thruster commands were published.
        cmd: Published commands, one row per command step: left, right.
        events: (step, JSON text) of every mission event, in time order.
        skill_start_step: Step of skill_start.
        skill_end_step: Step of skill_end.
        result: skill_end result.
        phases: (phase, first step, step of the switch out) in order.
        episodes: (episode, start step, end step) of every injected fault that began.
    """

    n_steps: int
    x_m: FloatArray
    y_m: FloatArray
    yaw_rad: FloatArray
    u_mps: FloatArray
    r_radps: FloatArray
    du_mps2: FloatArray
    thrust_left: FloatArray
    thrust_right: FloatArray
    odom_steps: IntArray
    odom: FloatArray
    cmd_steps: IntArray
    cmd: FloatArray
    events: tuple[tuple[int, str], ...]
    skill_start_step: int
    skill_end_step: int
    result: str
    phases: tuple[tuple[Phase, int, int], ...]
    episodes: tuple[tuple[FaultEpisode, int, int], ...]


def _event(event: str, **extra: object) -> str:
    body: dict[str, object] = {"event": event, "task": TASK}
    if event.startswith("skill_"):
        body["skill"] = SKILL
    body.update(extra)
    return json.dumps(body)


def _episode_steps(spec: ScenarioSpec) -> list[tuple[FaultEpisode, int, int]]:
    out = []
    for episode in spec.episodes:
        start = SKILL_START_STEP + round(episode.start_s / DT_S)
        out.append((episode, start, start + round(episode.duration_s / DT_S)))
    return out


def _setpoints(
    episodes: list[tuple[FaultEpisode, int, int]], k: int, cmd_left: float, cmd_right: float
) -> tuple[float, float]:
    left, right = cmd_left, cmd_right
    for episode, start, end in episodes:
        if start <= k < end:
            forced = 0.0 if episode.kind == "cutout" else 1.0
            if episode.thruster == "left":
                left = forced
            else:
                right = forced
    return left, right


def run(
    spec: ScenarioSpec,
    rng_odom: np.random.Generator,
    rng_env: np.random.Generator,
    vehicle: VehicleParams | None = None,
    gains: ControllerGains | None = None,
) -> Trajectory:
    """Run one scenario's closed loop from the recording start to its end.

    Args:
        spec: The scenario.
        rng_odom: Noise of the published odometry.
        rng_env: Wave and wind disturbances.
        vehicle: Vehicle constants (defaults to Zarco's).
        gains: Controller tuning (defaults to the onboard one).

    Returns:
        The trajectory and everything the robot published from the loop.
    """
    vehicle = vehicle or VehicleParams()
    gains = gains or ControllerGains()
    params = spec.params
    goal = spec.goal
    timeout_steps = round(params.timeout_s / DT_S)
    if spec.abort_after_timeout_s is not None:
        abort_steps = timeout_steps + round(spec.abort_after_timeout_s / DT_S)
    else:
        abort_steps = round(HARD_LIMIT_FACTOR * params.timeout_s / DT_S)
    max_steps = SKILL_START_STEP + abort_steps + MISSION_END_AFTER_STEPS + RECORDING_END_AFTER_STEPS
    odom_errors = _odom_errors(rng_odom, max_steps // ODOM_EVERY + 1)
    phi = math.exp(-DT_S / DISTURBANCE_TAU_S)
    env_noise = rng_env.standard_normal((max_steps + 1, 2)) * math.sqrt(1.0 - phi * phi)
    episodes = _episode_steps(spec)
    lag = ODOM_LATENCY_STEPS
    current_e, current_n = spec.current_mps

    hist = np.zeros((max_steps + 1, 8))
    odom_steps: list[int] = []
    odom_rows: list[tuple[float, float, float, float, float, float, float]] = []
    cmd_steps: list[int] = []
    cmd_rows: list[tuple[float, float]] = []
    events: list[tuple[int, str]] = []
    phases: list[tuple[Phase, int, int]] = []

    state = VehicleState(x_m=0.0, y_m=0.0, yaw_rad=spec.start_yaw_rad)
    ctrl = ControllerState()
    phase_start = SKILL_START_STEP
    skill_active = False
    skill_end_step = -1
    end_step = max_steps
    result = ""
    last_odom: OdomSample | None = None
    disturbance = (0.0, 0.0)
    cmd_left = cmd_right = 0.0

    k = 0
    while True:
        hist[k] = (
            state.x_m,
            state.y_m,
            state.yaw_rad,
            state.u_mps,
            state.r_radps,
            state.du_mps2,
            state.thrust_left,
            state.thrust_right,
        )
        if k == MISSION_START_STEP:
            events.append((k, _event("mission_start")))
        if k == SKILL_START_STEP:
            events.append((k, _event("skill_start", params=params.as_event_params())))
            skill_active = True
        if skill_active and k - SKILL_START_STEP >= abort_steps:
            skill_active = False
            skill_end_step, result = k, "aborted"
            phases.append((ctrl.phase, phase_start, k))
            events.append((k, _event("skill_end", result=result)))
            ctrl = replace(ctrl, cmd_left=0.0, cmd_right=0.0)

        if k % ODOM_EVERY == 0:
            x_m, y_m, yaw_rad, u_mps, r_radps = (float(v) for v in hist[max(k - lag, 0), :5])
            err = odom_errors[k // ODOM_EVERY]
            yaw_est = yaw_rad + float(err[2])
            qz, qw = math.sin(yaw_est / 2.0), math.cos(yaw_est / 2.0)
            if qw < 0.0:
                qz, qw = -qz, -qw
            # Twist over the ground in the body frame: speed through the water plus current.
            c, s_ = math.cos(yaw_rad), math.sin(yaw_rad)
            u_ground = u_mps + current_e * c + current_n * s_
            v_ground = -current_e * s_ + current_n * c
            row = (
                _round(x_m + float(err[0]), _RES_POS_M),
                _round(y_m + float(err[1]), _RES_POS_M),
                _round(qz, _RES_QUAT),
                _round(qw, _RES_QUAT),
                _round(u_ground + float(err[3]), _RES_SPEED_MPS),
                _round(v_ground + float(err[4]), _RES_SPEED_MPS),
                _round(r_radps + float(err[5]), _RES_RATE_RADPS),
            )
            odom_steps.append(k)
            odom_rows.append(row)
            last_odom = OdomSample(
                x_m=row[0],
                y_m=row[1],
                yaw_rad=2.0 * math.atan2(row[2], row[3]),
                u_mps=row[4],
                r_radps=row[6],
            )
            if skill_active and ctrl.phase is not Phase.DONE:
                new_phase = update_phase(ctrl, last_odom, goal, params)
                if new_phase is not ctrl.phase:
                    phases.append((ctrl.phase, phase_start, k))
                    phase_start = k
                    ctrl = replace(ctrl, phase=new_phase)
                    if new_phase is Phase.DONE:
                        skill_active = False
                        skill_end_step, result = k, "success"
                        events.append((k, _event("skill_end", result=result)))

        if skill_end_step >= 0 and k == skill_end_step + MISSION_END_AFTER_STEPS:
            events.append((k, _event("mission_end")))
            end_step = k + RECORDING_END_AFTER_STEPS

        if k % CMD_EVERY == 0:
            if skill_active and last_odom is not None:
                ctrl = command(ctrl, last_odom, goal, params, gains, vehicle, CMD_EVERY * DT_S)
                cmd_left, cmd_right = ctrl.cmd_left, ctrl.cmd_right
            else:
                cmd_left = cmd_right = 0.0
            cmd_steps.append(k)
            cmd_rows.append((cmd_left, cmd_right))

        if k >= end_step:
            break
        set_left, set_right = _setpoints(episodes, k, cmd_left, cmd_right)
        disturbance = (
            phi * disturbance[0] + DISTURBANCE_SURGE_STD_N * float(env_noise[k, 0]),
            phi * disturbance[1] + DISTURBANCE_YAW_STD_NM * float(env_noise[k, 1]),
        )
        for _ in range(SUBSTEPS):
            state = step(
                vehicle,
                state,
                set_left,
                set_right,
                *disturbance,
                dt_s=DT_S / SUBSTEPS,
                current_mps=spec.current_mps,
            )
        k += 1

    n_steps = end_step + 1
    h = hist[:n_steps]
    return Trajectory(
        n_steps=n_steps,
        x_m=h[:, 0].copy(),
        y_m=h[:, 1].copy(),
        yaw_rad=h[:, 2].copy(),
        u_mps=h[:, 3].copy(),
        r_radps=h[:, 4].copy(),
        du_mps2=h[:, 5].copy(),
        thrust_left=h[:, 6].copy(),
        thrust_right=h[:, 7].copy(),
        odom_steps=np.asarray(odom_steps, dtype=np.int64),
        odom=np.asarray(odom_rows, dtype=np.float64),
        cmd_steps=np.asarray(cmd_steps, dtype=np.int64),
        cmd=np.asarray(cmd_rows, dtype=np.float64),
        events=tuple(events),
        skill_start_step=SKILL_START_STEP,
        skill_end_step=skill_end_step,
        result=result,
        phases=tuple(phases),
        episodes=tuple((e, s, t) for e, s, t in episodes if s < skill_end_step),
    )
