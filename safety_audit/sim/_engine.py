"""The closed loop: vehicle, GoTo controller, onboard fusion, injected faults and the mission.

Time advances in 10 ms steps (the IMU period); every other rate is a multiple of it. The loop
produces the true state at every step, the odometry the controller saw, the thruster commands
and the mission events; the sensors are sampled from the true state afterwards.

The mission runs its GoTos in order: ``mission_start`` 1 s after the recording starts, the first
``skill_start`` (and its goal) 2 s after it, each later one ``dwell_s`` after the previous
``skill_end``. A GoTo that the robot aborts ends the mission. ``mission_end`` follows the last
``skill_end`` by 1 s and the recording stops 2 s later.

The published odometry is the truth, 20 ms old, plus the fusion's own slow drift and noise. A
sensor fault enters it the way an onboard filter would let it in:

* with no GNSS fix at all the position dead-reckons, drifting at ``dr_drift_mps`` in a seeded
  direction, and is pulled back (time constant ``gps_tau_s``) once a fix returns;
* a receiver that jumps is rejected while the other still has a fix and agrees with the fused
  position; alone, or when both jump, the fused position follows it;
* the fused yaw follows the compass through a complementary filter (``compass_tau_s``) around
  the gyro, so a compass bias becomes a yaw bias, a stuck compass holds the yaw back while the
  boat turns, and a gyro bias leaves a standing yaw error; without the IMU the yaw follows the
  compass alone and the yaw rate is differenced from it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from safety_audit.sim._goto import (
    ControllerGains,
    ControllerState,
    Misbehaviour,
    OdomSample,
    Phase,
    command,
    update_phase,
    wrap_rad,
)
from safety_audit.sim._scenarios import FaultSpec, Scenario, Waypoint
from safety_audit.sim._vehicle import VehicleParams, VehicleState, step, wind_load

__all__ = [
    "CMD_EVERY",
    "DT_S",
    "ODOM_EVERY",
    "ODOM_LATENCY_STEPS",
    "FaultOccurrence",
    "GotoRun",
    "Trajectory",
    "run",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

DT_S = 0.01
"""Simulation step, the IMU period. [s]"""
SUBSTEPS = 2
"""Integration substeps per simulation step."""
_PROGRESS_EVERY = 1000
"""Steps between two calls of ``run``'s ``on_step`` (10 s of mission)."""
ODOM_EVERY = 2
"""Odometry every 2 steps: 50 Hz."""
CMD_EVERY = 5
"""Thruster commands every 5 steps: 20 Hz."""
ODOM_LATENCY_STEPS = 2
"""The published odometry describes the state 20 ms before its log time."""

MISSION_START_STEP = 100
"""mission_start 1 s after the recording starts."""
SKILL_START_STEP = 200
"""The first skill_start (and its goal) 2 s after the recording starts."""
MISSION_END_AFTER_STEPS = 100
"""mission_end 1 s after the last skill_end."""
RECORDING_END_AFTER_STEPS = 200
"""The recording stops 2 s after mission_end."""
HARD_LIMIT_FACTOR = 2.0
"""A skill still running after this many timeouts is stopped ("aborted") whatever happens."""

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
IMU_LOST_RATE_NOISE_RADPS = 0.02
"""Noise of a yaw rate differenced from the compass, while the IMU is silent. [rad/s]"""
IMU_LOST_YAW_TAU_S = 0.2
"""Without the gyro, the fused yaw follows the compass with this time constant. [s]"""
BATTERY_FILTER_TAU_S = 0.5
"""The drives see the pack voltage through this low-pass. [s]"""

# Published odometry resolutions, powers of two so the values compress.
_RES_POS_M = 2.0**-14
_RES_QUAT = 2.0**-20
_RES_SPEED_MPS = 2.0**-12
_RES_RATE_RADPS = 2.0**-15

_GPS_TARGETS = {0: ("gps1", "gps"), 1: ("gps2", "gps")}
_FUSION_TARGETS = ("gps1", "gps2", "gps", "compass", "imu")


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
class FaultOccurrence:
    """One occurrence of a declared fault, placed on the simulation's steps.

    Attributes:
        fault: The declared fault.
        index: 0-based occurrence number.
        start_step: First step it is active.
        end_step: First step it is no longer active; None when it lasts to the end.
    """

    fault: FaultSpec
    index: int
    start_step: int
    end_step: int | None

    def active(self, k: int) -> bool:
        """Whether the occurrence is active at step ``k``."""
        return self.start_step <= k and (self.end_step is None or k < self.end_step)


@dataclass(frozen=True, slots=True)
class GotoRun:
    """One GoTo as the onboard controller ran it.

    Attributes:
        index: 0-based position in the mission.
        waypoint: Its goal and parameters.
        start_step: Step of its skill_start (and goal).
        end_step: Step of its skill_end.
        result: ``success`` or ``aborted``.
        phases: (phase, first step, step of the switch out), in order.
    """

    index: int
    waypoint: Waypoint
    start_step: int
    end_step: int
    result: str
    phases: tuple[tuple[Phase, int, int], ...]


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
        drift_east_mps: Current plus wind leeway over the ground, east, at each step. [m/s]
        drift_north_mps: North. [m/s]
        odom_steps: Steps at which odometry was published.
        odom: Published odometry, one row per odometry step: x, y, qz, qw, then the twist over
            the ground in the body frame u, v, r.
        cmd_steps: Steps at which thruster commands were published.
        cmd: Published commands, one row per command step: left, right.
        events: (step, JSON text) of every mission event, in time order.
        goals: (step, goal) published at each skill_start.
        runs: The GoTos that started, in order.
        occurrences: Every fault occurrence that began before the last skill_end.
        compass_fault_deg: What the compass faults add to the heading reading, per step (held
            between compass samples). [deg]
        heartbeat_steps: Steps at which a ground-station heartbeat arrived.
        hold_steps: Steps at which the robot held its thrusters off for want of the link.
        undervoltage: Per step, True while the drives were cut out by the pack voltage.
        battery_ocv_drop_v: Per step, the open-circuit drop of an injected sag. [V]
        battery_r_factor: Per step, the internal resistance factor of an injected sag. [1]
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
    drift_east_mps: FloatArray
    drift_north_mps: FloatArray
    odom_steps: IntArray
    odom: FloatArray
    cmd_steps: IntArray
    cmd: FloatArray
    events: tuple[tuple[int, str], ...]
    goals: tuple[tuple[int, Waypoint], ...]
    runs: tuple[GotoRun, ...]
    occurrences: tuple[FaultOccurrence, ...]
    compass_fault_deg: FloatArray
    heartbeat_steps: IntArray
    hold_steps: IntArray
    undervoltage: BoolArray
    battery_ocv_drop_v: FloatArray
    battery_r_factor: FloatArray

    @property
    def skill_end_step(self) -> int:
        """Step of the last skill_end (-1 when no GoTo ended)."""
        return self.runs[-1].end_step if self.runs else -1


def _event(event: str, task: str, **extra: object) -> str:
    body: dict[str, object] = {"event": event, "task": task}
    if event.startswith("skill_"):
        body["skill"] = SKILL
    body.update(extra)
    return json.dumps(body)


def _abort_steps(waypoint: Waypoint, abort_after_timeout_s: float | None) -> int:
    timeout_steps = round(waypoint.params.timeout_s / DT_S)
    if abort_after_timeout_s is not None:
        return timeout_steps + round(abort_after_timeout_s / DT_S)
    return round(HARD_LIMIT_FACTOR * waypoint.params.timeout_s / DT_S)


class _Faults:
    """The scenario's faults, placed on steps as their reference instants happen."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        self.faults = scenario.faults
        # Drawn up front, in declaration order, so no draw depends on how the mission unfolds.
        self.jitter_s = [
            rng.uniform(-f.jitter_s, f.jitter_s, f.count) if f.jitter_s > 0 else np.zeros(f.count)
            for f in self.faults
        ]
        self.occurrences: list[FaultOccurrence] = []
        self.active: list[FaultOccurrence] = []

    def reference(self, k: int, goto: int, phase: Phase | None) -> None:
        """Place the faults whose reference is GoTo ``goto`` (1-based) at ``phase``."""
        name = phase.value if phase is not None else None
        for fault, jitter in zip(self.faults, self.jitter_s, strict=True):
            if fault.goto != goto or fault.phase != name:
                continue
            for i in range(fault.count):
                start = k + round((fault.start_s + i * fault.every_s + float(jitter[i])) / DT_S)
                end = None if fault.duration_s is None else start + round(fault.duration_s / DT_S)
                self.occurrences.append(FaultOccurrence(fault, i, start, end))

    def at(self, k: int) -> list[FaultOccurrence]:
        """Occurrences active at step ``k``, in declaration order."""
        self.active = [o for o in self.occurrences if o.active(k)]
        return self.active


class _Fusion:
    """The onboard filter's reaction to its sensors' faults: extra odometry errors."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        spec = scenario.sensors.odometry
        self.spec = spec
        self.rng = rng
        self.compass_latency = round(scenario.sensors.compass.latency_ms / 10.0)
        self.compass_every = round(100.0 / scenario.sensors.compass.rate_hz)
        self.pos_err = [0.0, 0.0]
        self.yaw_err = 0.0
        self.dr_vel: tuple[float, float] | None = None
        self.compass_err_deg = 0.0
        self.stuck_heading: dict[int, float] = {}
        self.gps_alpha = 1.0 - math.exp(-ODOM_EVERY * DT_S / spec.gps_tau_s)
        self.compass_alpha = 1.0 - math.exp(-ODOM_EVERY * DT_S / spec.compass_tau_s)
        self.lost_alpha = 1.0 - math.exp(-ODOM_EVERY * DT_S / IMU_LOST_YAW_TAU_S)

    def compass(self, active: list[FaultOccurrence], heading_deg: float) -> float:
        """Return what the active faults add to a compass reading, in degrees."""
        err = 0.0
        for occ in active:
            fault = occ.fault
            if fault.target != "compass":
                continue
            if fault.mode == "bias":
                err += fault.params["bias_deg"]
            elif fault.mode == "noise":
                err += fault.params["noise_deg"] * float(self.rng.standard_normal())
            else:  # stuck: the reading the compass froze at
                frozen = self.stuck_heading.setdefault(id(occ), heading_deg)
                err += (frozen - heading_deg + 180.0) % 360.0 - 180.0
        self.compass_err_deg = err
        return err

    def odometry(self, active: list[FaultOccurrence]) -> tuple[float, float, float, float]:
        """Advance the filter by one odometry period; return the extra x, y, yaw, r errors."""
        offsets = [[0.0, 0.0], [0.0, 0.0]]
        valid = [True, True]
        gyro_bias = 0.0
        imu_ok = True
        for occ in active:
            fault = occ.fault
            for receiver, targets in _GPS_TARGETS.items():
                if fault.target in targets:
                    if fault.mode in ("dropout", "no_fix"):
                        valid[receiver] = False
                    elif fault.mode == "jump":
                        offsets[receiver][0] += fault.params["offset_east_m"]
                        offsets[receiver][1] += fault.params["offset_north_m"]
            if fault.target == "imu":
                if fault.mode == "dropout":
                    imu_ok = False
                elif fault.mode == "bias":
                    gyro_bias += fault.params["gyro_bias_z_radps"]
        dt_s = ODOM_EVERY * DT_S
        accepted = [offsets[i] for i in (0, 1) if valid[i]]
        if not accepted:
            if self.dr_vel is None:
                angle = float(self.rng.uniform(-math.pi, math.pi))
                speed = self.spec.dr_drift_mps
                self.dr_vel = (speed * math.cos(angle), speed * math.sin(angle))
            self.pos_err[0] += self.dr_vel[0] * dt_s
            self.pos_err[1] += self.dr_vel[1] * dt_s
        else:
            self.dr_vel = None
            if len(accepted) == 2 and math.dist(*accepted) > self.spec.jump_gate_m:
                # Keep the receiver that agrees with the prediction; reject the other.
                accepted = [min(accepted, key=lambda o: math.dist(o, self.pos_err))]
            target_e = sum(o[0] for o in accepted) / len(accepted)
            target_n = sum(o[1] for o in accepted) / len(accepted)
            self.pos_err[0] += (target_e - self.pos_err[0]) * self.gps_alpha
            self.pos_err[1] += (target_n - self.pos_err[1]) * self.gps_alpha
        # The innovation is an angle: wrapped, so a reading across north is not a full turn.
        innovation = wrap_rad(-math.radians(self.compass_err_deg) - self.yaw_err)
        if imu_ok:
            self.yaw_err += gyro_bias * dt_s + innovation * self.compass_alpha
            extra_rate = gyro_bias
        else:
            self.yaw_err += innovation * self.lost_alpha
            extra_rate = IMU_LOST_RATE_NOISE_RADPS * float(self.rng.standard_normal())
        return self.pos_err[0], self.pos_err[1], self.yaw_err, extra_rate


class _Battery:
    """The pack as the thruster drives see it, and their under-voltage cut-out."""

    def __init__(self, scenario: Scenario) -> None:
        self.spec = scenario.sensors.battery
        self.soc = self.spec.start_soc
        self.current_a = self.spec.hotel_a
        self.alpha = 1.0 - math.exp(-DT_S / BATTERY_FILTER_TAU_S)
        self.locked = False
        self.locked_until = 0
        self.restart_steps = round(self.spec.restart_s / DT_S)

    def can_cut_out(self, n_steps: int) -> bool:
        """Whether a healthy pack could fall below the cut-off within ``n_steps`` at full load."""
        spec = self.spec
        worst_a = spec.hotel_a + 2.0 * spec.full_thrust_a
        floor_soc = max(0.0, self.soc - worst_a * n_steps * DT_S / 3600.0 / spec.capacity_ah)
        lowest_v = spec.ocv_empty_v + spec.ocv_span_v * floor_soc - spec.resistance_ohm * worst_a
        return lowest_v < spec.cutoff_v

    def advance(self, k: int, state: VehicleState, r_factor: float, drop_v: float) -> bool:
        """Advance one step; return whether the drives are cut out."""
        spec = self.spec
        load = abs(state.thrust_left) ** 1.5 + abs(state.thrust_right) ** 1.5
        current_a = spec.hotel_a + spec.full_thrust_a * load
        self.soc -= current_a * DT_S / 3600.0 / spec.capacity_ah
        self.current_a += (current_a - self.current_a) * self.alpha
        ocv = spec.ocv_empty_v + spec.ocv_span_v * max(self.soc, 0.0) - drop_v
        volts = ocv - spec.resistance_ohm * r_factor * self.current_a
        if not self.locked and volts < spec.cutoff_v:
            self.locked, self.locked_until = True, k + self.restart_steps
        elif self.locked and k >= self.locked_until and volts > spec.restart_v:
            self.locked = False
        return self.locked


def _misbehaviour(active: list[FaultOccurrence]) -> tuple[Misbehaviour | None, float]:
    for occ in active:
        fault = occ.fault
        if fault.target.startswith("software."):
            value = Misbehaviour(f"{fault.target.removeprefix('software.')}.{fault.mode}")
            return value, math.radians(fault.params.get("offset_deg", 0.0))
    return None, 0.0


def _setpoints(
    active: list[FaultOccurrence],
    cmd_left: float,
    cmd_right: float,
    state: VehicleState,
    stuck: dict[int, float],
) -> tuple[float, float]:
    left, right = cmd_left, cmd_right
    for occ in active:
        fault = occ.fault
        if not fault.target.startswith("thruster."):
            continue
        is_left = fault.target == "thruster.left"
        own = left if is_left else right
        if fault.mode in ("cutout", "loss"):
            forced = 0.0
        elif fault.mode == "surge":
            forced = 1.0
        elif fault.mode == "gain":
            forced = own * fault.params["gain"]
        else:  # stuck at the given value, or at what it delivered when it stuck
            value = fault.params["value"]
            delivered = state.thrust_left if is_left else state.thrust_right
            forced = stuck.setdefault(id(occ), delivered if math.isnan(value) else value)
        if is_left:
            left = forced
        else:
            right = forced
    return left, right


def run(
    scenario: Scenario,
    rng_odom: np.random.Generator,
    rng_env: np.random.Generator,
    rng_faults: np.random.Generator,
    vehicle: VehicleParams | None = None,
    gains: ControllerGains | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> Trajectory:
    """Run one scenario's closed loop from the recording start to its end.

    Args:
        scenario: The scenario.
        rng_odom: Noise of the published odometry.
        rng_env: Wave and wind disturbances.
        rng_faults: Fault jitter, the fusion's reaction to sensor faults, heartbeat losses.
        vehicle: Vehicle constants (defaults to Zarco's).
        gains: Controller tuning (defaults to the onboard one).
        on_step: Called now and then with (steps done, the most steps the mission can take),
            for a progress bar; the mission may end before the most.

    Returns:
        The trajectory and everything the robot published from the loop.
    """
    vehicle = vehicle or VehicleParams()
    gains = gains or ControllerGains()
    mission, onboard, env = scenario.mission, scenario.onboard, scenario.environment
    gotos = mission.gotos
    abort_steps = [_abort_steps(w, onboard.abort_after_timeout_s) for w in gotos]
    dwell_steps = round(mission.dwell_s / DT_S)
    max_steps = (
        SKILL_START_STEP
        + sum(abort_steps)
        + (len(gotos) - 1) * dwell_steps
        + MISSION_END_AFTER_STEPS
        + RECORDING_END_AFTER_STEPS
    )
    # Python lists, not arrays: the loop reads one value at a time.
    odom_errors: list[list[float]] = _odom_errors(rng_odom, max_steps // ODOM_EVERY + 1).tolist()
    phi = math.exp(-DT_S / env.wave_tau_s)
    env_noise: list[list[float]] = (
        rng_env.standard_normal((max_steps + 1, 2)) * math.sqrt(1.0 - phi * phi)
    ).tolist()
    wind = env.wind
    if wind is not None:
        wind_phi = math.exp(-DT_S / wind.gust_tau_s)
        gust_noise: list[float] = (
            rng_env.standard_normal(max_steps + 1) * math.sqrt(1.0 - wind_phi**2)
        ).tolist()
        from_rad = math.radians(wind.from_deg)
        wind_dir = (-math.sin(from_rad), -math.cos(from_rad))  # where the air goes, east/north
    faults = _Faults(scenario, rng_faults)
    heartbeat = scenario.sensors.heartbeat
    hb_every = round(100.0 / heartbeat.rate_hz)
    hb_draws = rng_faults.random(max_steps // hb_every + 1)
    fusion = _Fusion(scenario, rng_faults)
    fused = any(f.target in _FUSION_TARGETS for f in scenario.faults)
    battery = _Battery(scenario)
    # Without a sag a healthy pack never nears the cut-off in a mission: skip its bookkeeping.
    battery_live = battery.can_cut_out(max_steps) or any(
        f.target == "battery" for f in scenario.faults
    )
    hold_steps = round(onboard.link_loss_hold_s / DT_S) if onboard.link_loss_hold_s else None
    lag = ODOM_LATENCY_STEPS
    current = (env.current_east_mps, env.current_north_mps)
    current_e, current_n = current

    hist: list[tuple[float, ...]] = []  # the true state at each step, as (x, y, yaw, u, r, du,
    # thrust_left, thrust_right, drift_east, drift_north)
    compass_fault = np.zeros(max_steps + 1)
    undervoltage = np.zeros(max_steps + 1, dtype=bool)
    sag = np.zeros((max_steps + 1, 2))
    sag[:, 1] = 1.0
    odom_steps: list[int] = []
    odom_rows: list[tuple[float, float, float, float, float, float, float]] = []
    cmd_steps: list[int] = []
    cmd_rows: list[tuple[float, float]] = []
    events: list[tuple[int, str]] = []
    goals: list[tuple[int, Waypoint]] = []
    runs: list[GotoRun] = []
    phases: list[tuple[Phase, int, int]] = []
    heartbeats: list[int] = []
    holds: list[int] = []
    stuck: dict[int, float] = {}

    state = VehicleState(
        x_m=mission.start_x_m, y_m=mission.start_y_m, yaw_rad=mission.start_yaw_rad
    )
    ctrl = ControllerState()
    goto = -1  # index of the running (or last) GoTo
    run_start = phase_start = 0
    next_start: int | None = SKILL_START_STEP
    skill_active = False
    mission_done: int | None = None
    end_step = max_steps
    last_odom: OdomSample | None = None
    last_heartbeat = 0
    disturbance = (0.0, 0.0)
    gust = 0.0
    cmd_left = cmd_right = 0.0
    compass_every = fusion.compass_every

    def finish(k: int, result: str) -> None:
        nonlocal skill_active, next_start, mission_done
        skill_active = False
        if result == "aborted":  # a success has closed its last phase already
            phases.append((ctrl.phase, phase_start, k))
        events.append((k, _event("skill_end", mission.task, result=result)))
        runs.append(GotoRun(goto, gotos[goto], run_start, k, result, tuple(phases)))
        if result == "success" and goto + 1 < len(gotos):
            next_start = k + dwell_steps
        else:
            next_start, mission_done = None, k

    k = 0
    if on_step is not None:
        on_step(0, max_steps)
    while True:
        drift = current
        if wind is not None:
            gust = wind_phi * gust + wind.gust_std_mps * gust_noise[k]
            speed = max(0.0, wind.speed_mps + gust)
            wind_mps = (speed * wind_dir[0], speed * wind_dir[1])
            drift = (
                current_e + vehicle.leeway * wind_mps[0],
                current_n + vehicle.leeway * wind_mps[1],
            )
        hist.append(
            (
                state.x_m,
                state.y_m,
                state.yaw_rad,
                state.u_mps,
                state.r_radps,
                state.du_mps2,
                state.thrust_left,
                state.thrust_right,
                drift[0],
                drift[1],
            )
        )
        if k == MISSION_START_STEP:
            events.append((k, _event("mission_start", mission.task)))
        if not skill_active and next_start is not None and k >= next_start:
            goto += 1
            waypoint = gotos[goto]
            extra: dict[str, object] = {"params": waypoint.params.as_event_params()}
            if waypoint.name:
                extra["waypoint"] = waypoint.name
            events.append((k, _event("skill_start", mission.task, **extra)))
            goals.append((k, waypoint))
            skill_active, next_start = True, None
            run_start = phase_start = k
            phases = []
            ctrl = ControllerState()
            faults.reference(k, goto + 1, None)
            faults.reference(k, goto + 1, Phase.ROT1)
        if skill_active and k - run_start >= abort_steps[goto]:
            finish(k, "aborted")
            ctrl = replace(ctrl, cmd_left=0.0, cmd_right=0.0)
        active = faults.at(k) if faults.faults else []

        if k % hb_every == 0:
            lost = any(o.fault.target == "link" for o in active)
            if not lost and hb_draws[k // hb_every] >= heartbeat.loss_prob:
                heartbeats.append(k)
                last_heartbeat = k
        holding = hold_steps is not None and k - last_heartbeat > hold_steps
        if holding and skill_active:
            holds.append(k)

        if fused and k % compass_every == 0:
            src = max(k - fusion.compass_latency, 0)
            heading = 90.0 - math.degrees(hist[src][2])
            compass_fault[k] = fusion.compass(active, heading)
        elif fused:
            compass_fault[k] = compass_fault[k - 1] if k else 0.0

        if k % ODOM_EVERY == 0:
            past = hist[max(k - lag, 0)]
            x_m, y_m, yaw_rad, u_mps, r_radps = past[:5]
            err = odom_errors[k // ODOM_EVERY]
            if fused:
                ex, ey, eyaw, er = fusion.odometry(active)
                x_m, y_m, yaw_rad, r_radps = x_m + ex, y_m + ey, yaw_rad + eyaw, r_radps + er
            yaw_est = yaw_rad + err[2]
            qz, qw = math.sin(yaw_est / 2.0), math.cos(yaw_est / 2.0)
            if qw < 0.0:
                qz, qw = -qz, -qw
            # Twist over the ground in the body frame: speed through the water plus drift.
            drift_e, drift_n = past[8], past[9]
            c, s_ = math.cos(yaw_rad), math.sin(yaw_rad)
            u_ground = u_mps + drift_e * c + drift_n * s_
            v_ground = -drift_e * s_ + drift_n * c
            row = (
                _round(x_m + err[0], _RES_POS_M),
                _round(y_m + err[1], _RES_POS_M),
                _round(qz, _RES_QUAT),
                _round(qw, _RES_QUAT),
                _round(u_ground + err[3], _RES_SPEED_MPS),
                _round(v_ground + err[4], _RES_SPEED_MPS),
                _round(r_radps + err[5], _RES_RATE_RADPS),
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
                new_phase = update_phase(ctrl, last_odom, gotos[goto].goal, gotos[goto].params)
                if new_phase is not ctrl.phase:
                    phases.append((ctrl.phase, phase_start, k))
                    phase_start = k
                    ctrl = replace(ctrl, phase=new_phase)
                    if new_phase is Phase.DONE:
                        finish(k, "success")
                    else:
                        faults.reference(k, goto + 1, new_phase)
                        active = faults.at(k)

        if mission_done is not None and k == mission_done + MISSION_END_AFTER_STEPS:
            events.append((k, _event("mission_end", mission.task)))
            end_step = k + RECORDING_END_AFTER_STEPS

        if k % CMD_EVERY == 0:
            if skill_active and last_odom is not None and not holding:
                misbehaviour, veer_rad = _misbehaviour(active)
                ctrl = command(
                    ctrl,
                    last_odom,
                    gotos[goto].goal,
                    gotos[goto].params,
                    gains,
                    vehicle,
                    CMD_EVERY * DT_S,
                    misbehaviour,
                    veer_rad,
                )
                cmd_left, cmd_right = ctrl.cmd_left, ctrl.cmd_right
            else:
                if holding and skill_active:  # the references ramp up again from rest
                    ctrl = ControllerState(phase=ctrl.phase)
                cmd_left = cmd_right = 0.0
            cmd_steps.append(k)
            cmd_rows.append((cmd_left, cmd_right))

        if k >= end_step:
            break
        set_left, set_right = _setpoints(active, cmd_left, cmd_right, state, stuck)
        r_factor, drop_v = 1.0, 0.0
        for occ in active:
            if occ.fault.target == "battery":
                r_factor *= occ.fault.params["resistance_factor"]
                drop_v += occ.fault.params["ocv_drop_v"]
        if drop_v or r_factor != 1.0:
            sag[k] = (drop_v, r_factor)
        if battery_live and battery.advance(k, state, r_factor, drop_v):
            undervoltage[k] = True
            set_left = set_right = 0.0
        disturbance = (
            phi * disturbance[0] + env.wave_surge_std_n * env_noise[k][0],
            phi * disturbance[1] + env.wave_yaw_std_nm * env_noise[k][1],
        )
        surge_n, yaw_nm = disturbance
        if wind is not None:
            wind_surge_n, wind_yaw_nm = wind_load(vehicle, state, wind_mps, drift)
            surge_n, yaw_nm = surge_n + wind_surge_n, yaw_nm + wind_yaw_nm
        state = step(
            vehicle,
            state,
            set_left,
            set_right,
            surge_n,
            yaw_nm,
            dt_s=DT_S / SUBSTEPS,
            current_mps=drift,
            substeps=SUBSTEPS,
        )
        k += 1
        if on_step is not None and k % _PROGRESS_EVERY == 0:
            on_step(k, max_steps)

    n_steps = end_step + 1
    h = np.asarray(hist, dtype=np.float64)
    last_end = runs[-1].end_step if runs else -1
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
        drift_east_mps=h[:, 8].copy(),
        drift_north_mps=h[:, 9].copy(),
        odom_steps=np.asarray(odom_steps, dtype=np.int64),
        odom=np.asarray(odom_rows, dtype=np.float64),
        cmd_steps=np.asarray(cmd_steps, dtype=np.int64),
        cmd=np.asarray(cmd_rows, dtype=np.float64),
        events=tuple(events),
        goals=tuple(goals),
        runs=tuple(runs),
        occurrences=tuple(
            sorted(
                (o for o in faults.occurrences if o.start_step < last_end),
                key=lambda o: (o.start_step, scenario.faults.index(o.fault), o.index),
            )
        ),
        compass_fault_deg=compass_fault[:n_steps].copy(),
        heartbeat_steps=np.asarray(heartbeats, dtype=np.int64),
        hold_steps=np.asarray(holds, dtype=np.int64),
        undervoltage=undervoltage[:n_steps].copy(),
        battery_ocv_drop_v=sag[:n_steps, 0].copy(),
        battery_r_factor=sag[:n_steps, 1].copy(),
    )
