"""Deterministic simulation of Zarco missions with fault injection, and their ground truth.

Zarco is a 1.5 m, 50 kg catamaran with two thrusters in differential configuration. The
simulation runs a mission of GoTo skills (each Rotation, Line, Rotation, with
AccelerationControl in parallel) in closed loop over surge and yaw dynamics with current, wind
and waves; the onboard fusion turns GNSS, IMU and compass into the odometry the controller uses;
the scenario's faults hit thrusters, sensors, battery, link or the controller's software. Every
sensor is sampled at its own rate, latency, noise and bias, and the topics of the Zarco profile
are written as MCAP, a ROS 2 bag or a ROS 1 bag, with identical content.

Scenarios are YAML files (``docs/simulator.md``); the shipped ones are listed by
:func:`list_scenarios`. Among them:

* ``nominal``: one clean GoTo of about 94 s against a 0.15 m/s river current.
* ``thruster_intermittent``: the paper's worked example. The right thruster surges and cuts out
  a few seconds at a time; the GoTo passes its 120 s timeout and the robot aborts it 7 s later.
* ``bridge_inspection``: four GoTos between the piers of a bridge, nominal.

Conventions of the recording: frame ``map`` is local ENU with its origin at 41.14 N, 8.61 W;
log time is simulated time from ``LOG_START_NS``; header stamps trail log time by each sensor's
latency (IMU 10 ms, odometry 20 ms, GNSS 50 ms, battery 20 ms, heartbeat 30 ms by default);
covariances are zero. The odometry twist is over the ground in the body frame (with current or
wind, ``linear.y`` is not zero); the IMU's linear acceleration is the body-frame kinematic
acceleration plus gravity on z; the compass is magnetic (declination 1.2 deg west).

Example:
    >>> from pathlib import Path
    >>> from safety_audit.sim import simulate, write_truth
    >>> result = simulate("bridge_inspection", Path("bridge.mcap"))  # doctest: +SKIP
    >>> [g.result for g in result.gotos]  # doctest: +SKIP
    ['success', 'success', 'success', 'success']
    >>> write_truth(result, Path("bridge.truth.json"))  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Literal, overload

import numpy as np
import numpy.typing as npt

from safety_audit.errors import ConfigError
from safety_audit.sim._engine import MISSION_START_STEP, FaultOccurrence, GotoRun, Trajectory, run
from safety_audit.sim._recording import (
    LOG_START_NS,
    MODE_TOPIC,
    STEP_NS,
    TOPICS,
    Message,
    build_messages,
    topics_of,
    write_mcap,
    write_ros1,
    write_ros2,
)
from safety_audit.sim._scenarios import (
    FaultSpec,
    Scenario,
    list_scenarios,
    load_scenario,
    parse_scenario,
    scenario_names,
)
from safety_audit.sim._sensors import (
    GNSS_ORIGIN_LAT_DEG,
    GNSS_ORIGIN_LON_DEG,
    Measurements,
    measure,
)
from safety_audit.sim._truth import Outcome, onboard_profile, perfect_audit

__all__ = [
    "FORMATS",
    "LOG_START_NS",
    "MODE_TOPIC",
    "SCENARIOS",
    "TOPICS",
    "FaultInterval",
    "Format",
    "GotoTruth",
    "Outcome",
    "PhaseInterval",
    "ProgressCallback",
    "Scenario",
    "SimResult",
    "Simulation",
    "Track",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
    "run_scenario",
    "scenario_names",
    "simulate",
    "truth_document",
    "truth_path",
    "write_recording",
    "write_truth",
]

Format = Literal["mcap", "ros2", "ros1"]
ProgressCallback = Callable[[str, int, int], None]
"""Told (stage, done, total) now and then by :func:`simulate`, for a progress bar."""
FORMATS: tuple[Format, ...] = ("mcap", "ros2", "ros1")
"""Output formats :func:`simulate` writes."""

SCENARIOS: tuple[str, ...] = scenario_names()
"""Names of the shipped scenarios."""

TRUTH_SCHEMA = "safety-audit/sim-truth"
TRUTH_SCHEMA_VERSION = 1
_MODE_EVERY_STEPS = 100
"""The onboard supervisor publishes its mode at 1 Hz, and at once when it changes."""

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class PhaseInterval:
    """One phase of a GoTo as the onboard controller ran it.

    Attributes:
        phase: ``rot1``, ``line`` or ``rot2``.
        start_ns: Log time of the odometry sample that entered it (skill_start for ROT1). [ns]
        end_ns: Log time of the sample that left it, or of skill_end. [ns]
    """

    phase: str
    start_ns: int
    end_ns: int


@dataclass(frozen=True, slots=True)
class GotoTruth:
    """One GoTo of the mission, as it ran.

    Attributes:
        index: 0-based position in the mission.
        waypoint: Waypoint name ('' when unnamed).
        goal_xy_m: Goal position in ``map``. [m]
        goal_theta_deg: Goal ENU yaw. [deg]
        params: The skill_start parameters.
        start_ns: skill_start log time. [ns]
        end_ns: skill_end log time. [ns]
        timeout_at_ns: skill_start plus timeout_s. [ns]
        result: ``success`` or ``aborted``.
        phases: The phases as the controller ran them.
        arrival_error_m: True distance to the goal when LINE ended (the controller took the
            goal as reached); None when LINE never ended. [m]
        final_error_m: True distance to the goal at skill_end (ROT2 turns on the spot, so the
            current may have carried the boat on). [m]
        heading_error_deg: True final yaw minus the goal's, wrapped, at skill_end. [deg]
    """

    index: int
    waypoint: str
    goal_xy_m: tuple[float, float]
    goal_theta_deg: float
    params: Mapping[str, float]
    start_ns: int
    end_ns: int
    timeout_at_ns: int
    result: str
    phases: tuple[PhaseInterval, ...]
    arrival_error_m: float | None
    final_error_m: float
    heading_error_deg: float


@dataclass(frozen=True, slots=True)
class FaultInterval:
    """One injected fault occurrence: the ground truth an audit is checked against.

    Attributes:
        id: Occurrence id: the fault's id, with ``.n`` for the n-th of a repeated fault.
        fault: The declared fault.
        start_ns: Log time it begins. [ns]
        end_ns: Log time it clears; None when it lasts to the end of the recording. [ns]
        goto: 0-based GoTo running when it begins; None between GoTos.
        phase: GoTo phase when it begins (``rot1``, ``line``, ``rot2``, or ``none``).
        observable: Where the fault shows in the recording, one phrase each.
    """

    id: str
    fault: FaultSpec
    start_ns: int
    end_ns: int | None
    goto: int | None
    phase: str
    observable: tuple[str, ...]

    @property
    def affects(self) -> tuple[str, ...]:
        """GoTo primitives whose service the fault impairs."""
        return self.fault.affects


@dataclass(frozen=True, slots=True)
class Track:
    """The true state at every simulation step, for physical checks.

    Attributes:
        t_ns: Log time of each step. [ns]
        x_m: East in ``map``. [m]
        y_m: North. [m]
        yaw_rad: ENU yaw, unwrapped. [rad]
        u_mps: Surge speed through the water. [m/s]
        r_radps: Yaw rate. [rad/s]
        sog_mps: Speed over the ground. [m/s]
        du_mps2: Surge acceleration. [m/s^2]
        centripetal_mps2: u r, the body-y acceleration. [m/s^2]
        thrust_left: Delivered thrust, normalised. [1]
        thrust_right: Delivered thrust, normalised. [1]
        undervoltage: True where the drives were cut out by the pack voltage.
    """

    t_ns: IntArray
    x_m: FloatArray
    y_m: FloatArray
    yaw_rad: FloatArray
    u_mps: FloatArray
    r_radps: FloatArray
    sog_mps: FloatArray
    du_mps2: FloatArray
    centripetal_mps2: FloatArray
    thrust_left: FloatArray
    thrust_right: FloatArray
    undervoltage: BoolArray


@dataclass(frozen=True, slots=True)
class SimResult:
    """What :func:`simulate` wrote, with the ground truth.

    Attributes:
        scenario: The scenario.
        seed: Noise seed.
        path: The recording (an .mcap file, a rosbag2 directory or a ROS 1 .bag file).
        format: ``mcap``, ``ros2`` or ``ros1``.
        start_ns: Log time of the first message. [ns]
        end_ns: Log time of the last message. [ns]
        mission_result: ``success`` when every GoTo succeeded, else ``aborted``.
        gotos: The GoTos that ran.
        faults: Injected fault occurrences, in time order (empty when nominal).
        expected: What a perfect auditor finds, scored and replayed with the shipped profile.
        onboard_modes: (log time [ns], mode) the onboard supervisor recorded (empty when not).
        onboard_differs: Whether the onboard supervisor's modes differ from ``expected``'s.
        origin_lat_lon_deg: Geodetic position of the ``map`` origin. [deg]
        message_counts: Messages written per topic.
        track: The true state.
    """

    scenario: Scenario
    seed: int
    path: Path
    format: str
    start_ns: int
    end_ns: int
    mission_result: str
    gotos: tuple[GotoTruth, ...]
    faults: tuple[FaultInterval, ...]
    expected: Outcome
    onboard_modes: tuple[tuple[int, str], ...]
    onboard_differs: bool
    origin_lat_lon_deg: tuple[float, float]
    message_counts: Mapping[str, int]
    track: Track


def _t_ns(step: int) -> int:
    return LOG_START_NS + step * STEP_NS


def _observable(fault: FaultSpec, scenario: Scenario) -> tuple[str, ...]:
    target, mode, p = fault.target, fault.mode, fault.params
    if target.startswith("thruster."):
        side = target.removeprefix("thruster.")
        return (f"{side} thruster feedback departs from its command",)
    if target in ("gps1", "gps2", "gps"):
        topics = (
            ["/zarco/gps1/fix", "/zarco/gps2/fix"] if target == "gps" else [f"/zarco/{target}/fix"]
        )
        both = target == "gps"
        if mode == "dropout":
            out = [f"no messages on {t}" for t in topics]
        elif mode == "no_fix":
            out = [f"status -1 and NaN position on {t}" for t in topics]
        else:
            east, north = p["offset_east_m"], p["offset_north_m"]
            out = [f"fixes on {t} offset by ({east:g}, {north:g}) m east, north" for t in topics]
        if both and mode != "jump":
            out.append("odometry dead-reckons: it drifts from the fixes and snaps back after")
        elif both:
            out.append("odometry follows the jump")
        return tuple(out)
    if target == "compass":
        if mode == "bias":
            return (f"compass heading {p['bias_deg']:g} deg off the IMU's yaw and the odometry's",)
        if mode == "stuck":
            return ("compass heading constant while the IMU's yaw rate is not", "odometry yaw lags")
        return (f"compass heading noise of {p['noise_deg']:g} deg against the IMU's yaw",)
    if target == "imu":
        if mode == "dropout":
            return ("no messages on /zarco/imu/data",)
        if mode == "bias":
            return (
                f"IMU acceleration offset ({p['accel_bias_x_mps2']:g}, "
                f"{p['accel_bias_y_mps2']:g}) m/s^2 and yaw rate offset "
                f"{p['gyro_bias_z_radps']:g} rad/s against the odometry",
            )
        return (
            f"horizontal acceleration spikes of {p['spike_mps2']:g} m/s^2 at about "
            f"{p['spike_rate_hz']:g} Hz on /zarco/imu/data",
        )
    if target == "battery":
        return (
            "battery voltage lower for the same current (open-circuit drop "
            f"{p['ocv_drop_v']:g} V, resistance x{p['resistance_factor']:g})",
            "both thrusters cut out while the pack is below "
            f"{scenario.sensors.battery.cutoff_v:g} V",
        )
    if target == "link":
        out = ["no messages on /zarco/gcs/heartbeat"]
        if scenario.onboard.link_loss_hold_s is not None:
            hold = scenario.onboard.link_loss_hold_s
            out.append(f"thruster commands 0 from {hold:g} s after the last heartbeat")
        return tuple(out)
    primitive = target.removeprefix("software.")
    return (f"thrusters follow their commands while {primitive} misbehaves ({mode})",)


def _phase_at(traj: Trajectory, step: int) -> tuple[int | None, str]:
    for goto in traj.runs:
        if goto.start_step <= step < goto.end_step or (
            step == goto.end_step and goto.result == "aborted"
        ):
            for phase, a, b in goto.phases:
                if a <= step < b:
                    return goto.index, phase.value
            return goto.index, goto.phases[-1][0].value if goto.phases else "none"
    return None, "none"


def _wrap_deg(angle_deg: float) -> float:
    return (angle_deg + 180.0) % 360.0 - 180.0


def _modes_to_publish(outcome: Outcome, n_steps: int) -> list[tuple[int, str]]:
    changes = [((t - LOG_START_NS) // STEP_NS, mode.value) for t, mode in outcome.modes()]
    steps = set(range(MISSION_START_STEP, n_steps, _MODE_EVERY_STEPS))
    steps.update(s for s, _ in changes if MISSION_START_STEP <= s < n_steps)
    out = []
    for s in sorted(steps):
        current = "NORMAL"
        for at, mode in changes:
            if at <= s:
                current = mode
        out.append((s, current))
    return out


@dataclass(frozen=True, slots=True)
class Simulation:
    """A simulated mission in memory, before it is written in some format.

    Attributes:
        scenario: The scenario.
        seed: Noise seed.
        trajectory: The closed loop's output.
        measurements: The sensors' output.
        expected: What a perfect auditor finds, scored and replayed with the shipped profile.
        onboard_modes: (step, mode) the onboard supervisor records (empty when it does not).
        onboard_differs: Whether those modes differ from ``expected``'s.
    """

    scenario: Scenario
    seed: int
    trajectory: Trajectory
    measurements: Measurements
    expected: Outcome
    onboard_modes: tuple[tuple[int, str], ...]
    onboard_differs: bool


def run_scenario(
    scenario: str | Path | Scenario,
    *,
    seed: int | None = None,
    progress: ProgressCallback | None = None,
) -> Simulation:
    """Simulate a scenario in memory.

    Args:
        scenario: A shipped scenario's name, the path of a scenario file, or a scenario.
        seed: Seed of all noise (the scenario's own when None).
        progress: Called now and then with ``("simulating", steps done, most steps)``.

    Returns:
        The simulation, ready for :func:`write_recording`.

    Raises:
        ConfigError: Unknown or invalid scenario, or a negative seed.
    """
    spec = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    seed = spec.seed if seed is None else seed
    if seed < 0:
        raise ConfigError(f"seed must be >= 0, got {seed}")
    seq_odom, seq_env, seq_sensors, seq_faults = np.random.SeedSequence(seed).spawn(4)
    on_step = None if progress is None else functools.partial(progress, "simulating")
    traj = run(
        spec,
        np.random.default_rng(seq_odom),
        np.random.default_rng(seq_env),
        np.random.default_rng(seq_faults),
        on_step=on_step,
    )
    meas = measure(traj, spec.sensors, seq_sensors)
    end_ns = _t_ns(traj.n_steps - 1)
    task = spec.mission.task
    expected = perfect_audit(traj.runs, traj.occurrences, task, LOG_START_NS, end_ns, STEP_NS)
    modes: list[tuple[int, str]] = []
    differs = False
    if spec.onboard.publish_mode:
        onboard = perfect_audit(
            traj.runs,
            traj.occurrences,
            task,
            LOG_START_NS,
            end_ns,
            STEP_NS,
            onboard_profile(spec.onboard),
            apply_timeout=not spec.onboard.ignore_timeout,
        )
        modes = _modes_to_publish(onboard, traj.n_steps)
        differs = _modes_to_publish(expected, traj.n_steps) != modes
    return Simulation(spec, seed, traj, meas, expected, tuple(modes), differs)


def write_recording(
    sim: Simulation,
    out: Path,
    fmt: Format = "mcap",
    *,
    compress: bool = False,
    progress: ProgressCallback | None = None,
) -> SimResult:
    """Write a simulation as a recording.

    Args:
        sim: What :func:`run_scenario` returned.
        out: Output path: an .mcap file or a ROS 1 .bag file (either overwritten), or, for
            ``ros2``, a bag directory that must not exist yet. Missing parent directories are
            created.
        fmt: ``mcap`` (one MCAP file), ``ros2`` (a rosbag2 directory with sqlite3 storage) or
            ``ros1`` (a ROS 1 bag).
        compress: For bags, compress as the ROS tools can: the ROS 2 storage file with zstd,
            the ROS 1 chunks with LZ4. MCAP chunks are always zstd-compressed.
        progress: Called now and then with ``("writing", messages written, messages)``.

    Returns:
        The recording's time span and the ground truth.

    Raises:
        ConfigError: Unknown format, or the output path is taken by the wrong kind of entry.
    """
    if fmt not in FORMATS:
        raise ConfigError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    out = Path(out)
    if fmt == "ros2" and out.exists():
        raise ConfigError(f"{out} exists already; rosbag2 bags are written to a new directory")
    if fmt != "ros2" and out.is_dir():
        raise ConfigError(f"{out} is a directory; {fmt} recordings are single files")
    spec, traj = sim.scenario, sim.trajectory
    topics = topics_of(spec.onboard.publish_mode)
    messages = build_messages(
        traj, sim.measurements, sim.onboard_modes, ros_version=1 if fmt == "ros1" else 2
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    written = messages if progress is None else _Counted(messages, progress)
    # Written in a private folder beside the output and renamed into place only when whole: a
    # full disk or a crash leaves no half-written recording (a bag directory is renamed whole).
    with _staged(out) as staged:
        if fmt == "mcap":
            metadata = {
                "scenario": spec.name,
                "seed": str(sim.seed),
                "generator": "safety_audit.sim",
            }
            write_mcap(staged, written, metadata, topics)
        elif fmt == "ros2":
            write_ros2(staged, written, topics, compress=compress)
        else:
            write_ros1(staged, written, topics, compress=compress)

    counts = dict.fromkeys(topics, 0)
    for msg in messages:
        counts[msg.topic] += 1
    return SimResult(
        scenario=spec,
        seed=sim.seed,
        path=out,
        format=fmt,
        start_ns=messages[0].log_time_ns,
        end_ns=messages[-1].log_time_ns,
        mission_result=(
            "success"
            if len(traj.runs) == len(spec.mission.gotos)
            and all(g.result == "success" for g in traj.runs)
            else "aborted"
        ),
        gotos=tuple(_goto_truth(traj, g) for g in traj.runs),
        faults=tuple(_fault_interval(traj, spec, o) for o in traj.occurrences),
        expected=sim.expected,
        onboard_modes=tuple((_t_ns(s), m) for s, m in sim.onboard_modes),
        onboard_differs=sim.onboard_differs,
        origin_lat_lon_deg=(GNSS_ORIGIN_LAT_DEG, GNSS_ORIGIN_LON_DEG),
        message_counts=MappingProxyType(counts),
        track=_track(traj),
    )


class _Counted(Sequence[Message]):
    """The messages, telling ``progress`` every few thousand that a writer has taken."""

    _EVERY = 5000

    def __init__(self, messages: Sequence[Message], progress: ProgressCallback) -> None:
        self._messages = messages
        self._progress = progress

    def __len__(self) -> int:
        return len(self._messages)

    @overload
    def __getitem__(self, index: int) -> Message: ...
    @overload
    def __getitem__(self, index: slice) -> Sequence[Message]: ...
    def __getitem__(self, index: int | slice) -> Message | Sequence[Message]:
        return self._messages[index]

    def __iter__(self) -> Iterator[Message]:
        total = len(self._messages)
        for i, msg in enumerate(self._messages):
            if i % self._EVERY == 0:
                self._progress("writing", i, total)
            yield msg
        self._progress("writing", total, total)


@contextlib.contextmanager
def _staged(out: Path) -> Iterator[Path]:
    """A path in a new private folder beside ``out``, renamed onto ``out`` when the block ends.

    The files written there are fsync-ed first. On any failure the folder is removed and
    nothing is left at ``out``.

    Raises:
        OutputError: The recording could not be written; the message names it.
    """
    import shutil  # noqa: PLC0415
    import tempfile  # noqa: PLC0415

    from safety_audit.errors import OutputError  # noqa: PLC0415

    try:
        folder = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    except OSError as err:
        raise OutputError(f"{out}: could not write: {err.strerror or err}") from err
    try:
        staged = folder / out.name
        yield staged
        for file in [staged, *staged.rglob("*")] if staged.is_dir() else [staged]:
            if file.is_file():
                with file.open("rb") as fh:
                    os.fsync(fh.fileno())
        os.replace(staged, out)
    except OSError as err:
        raise OutputError(f"{out}: could not write: {err.strerror or err}") from err
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def simulate(
    scenario: str | Path | Scenario,
    out: Path,
    *,
    seed: int | None = None,
    fmt: Format = "mcap",
    compress: bool = False,
    progress: ProgressCallback | None = None,
) -> SimResult:
    """Simulate one scenario and write it as a recording.

    The same as :func:`write_recording` of :func:`run_scenario`.

    Args:
        scenario: A shipped scenario's name, the path of a scenario file, or a scenario.
        out: Output path (see :func:`write_recording`).
        seed: Seed of all noise (the scenario's own when None); the same seed always writes the
            same recording.
        fmt: ``mcap``, ``ros2`` or ``ros1``.
        compress: Compress bags (see :func:`write_recording`).
        progress: Called now and then with (stage, done, total): ``simulating`` steps, then
            ``writing`` messages; for a progress bar.

    Returns:
        The recording's time span and the ground truth.

    Raises:
        ConfigError: Unknown or invalid scenario, unknown format, or the bag directory exists
            already.
    """
    if fmt not in FORMATS:
        raise ConfigError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    out = Path(out)
    if fmt == "ros2" and out.exists():
        raise ConfigError(f"{out} exists already; rosbag2 bags are written to a new directory")
    sim = run_scenario(scenario, seed=seed, progress=progress)
    return write_recording(sim, out, fmt, compress=compress, progress=progress)


def _goto_truth(traj: Trajectory, goto: GotoRun) -> GotoTruth:
    goal = goto.waypoint.goal
    k = goto.end_step
    # LINE ended where ROT2 began, if it ever did.
    line_end = next((a for p, a, _ in goto.phases if p.value == "rot2"), None)
    arrival = None
    if line_end is not None:
        arrival = math.hypot(goal.x_m - traj.x_m[line_end], goal.y_m - traj.y_m[line_end])
    return GotoTruth(
        index=goto.index,
        waypoint=goto.waypoint.name,
        goal_xy_m=(goal.x_m, goal.y_m),
        goal_theta_deg=math.degrees(goal.theta_rad),
        params=MappingProxyType(goto.waypoint.params.as_event_params()),
        start_ns=_t_ns(goto.start_step),
        end_ns=_t_ns(goto.end_step),
        timeout_at_ns=_t_ns(goto.start_step) + round(goto.waypoint.params.timeout_s * 1e9),
        result=goto.result,
        phases=tuple(PhaseInterval(p.value, _t_ns(a), _t_ns(b)) for p, a, b in goto.phases),
        arrival_error_m=arrival,
        final_error_m=math.hypot(goal.x_m - traj.x_m[k], goal.y_m - traj.y_m[k]),
        heading_error_deg=_wrap_deg(math.degrees(float(traj.yaw_rad[k]) - goal.theta_rad)),
    )


def _fault_interval(traj: Trajectory, scenario: Scenario, occ: FaultOccurrence) -> FaultInterval:
    fault = occ.fault
    goto, phase = _phase_at(traj, occ.start_step)
    end = occ.end_step
    return FaultInterval(
        id=fault.id if fault.count == 1 else f"{fault.id}.{occ.index + 1}",
        fault=fault,
        start_ns=_t_ns(occ.start_step),
        end_ns=None if end is None or end >= traj.n_steps else _t_ns(end),
        goto=goto,
        phase=phase,
        observable=_observable(fault, scenario),
    )


def _track(traj: Trajectory) -> Track:
    c, s = np.cos(traj.yaw_rad), np.sin(traj.yaw_rad)
    ve = traj.u_mps * c + traj.drift_east_mps
    vn = traj.u_mps * s + traj.drift_north_mps
    return Track(
        t_ns=LOG_START_NS + np.arange(traj.n_steps, dtype=np.int64) * STEP_NS,
        x_m=traj.x_m,
        y_m=traj.y_m,
        yaw_rad=traj.yaw_rad,
        u_mps=traj.u_mps,
        r_radps=traj.r_radps,
        sog_mps=np.hypot(ve, vn),
        du_mps2=traj.du_mps2,
        centripetal_mps2=traj.u_mps * traj.r_radps,
        thrust_left=traj.thrust_left,
        thrust_right=traj.thrust_right,
        undervoltage=traj.undervoltage,
    )


# --- the ground-truth document ----------------------------------------------------------------


def truth_path(recording: Path) -> Path:
    """Where the ground truth of a recording goes: beside it, ``<stem>.truth.json``."""
    recording = Path(recording)
    stem = recording.stem if recording.suffix in (".mcap", ".bag") else recording.name
    return recording.with_name(f"{stem}.truth.json")


def truth_document(result: SimResult, recording: str | None = None) -> dict[str, object]:
    """The ground truth of a simulated recording as plain JSON values.

    Times are seconds since the recording's first message (log time), rounded to the
    millisecond; every simulated instant lies on the 10 ms grid, so nothing is lost. The
    format is documented in ``docs/simulator.md``.

    Args:
        result: What :func:`simulate` returned.
        recording: The recording's name as written into the document (the file name by
            default).

    Returns:
        The document.
    """
    t0 = result.start_ns

    def s(t_ns: int | None) -> float | None:
        return None if t_ns is None else round((t_ns - t0) / 1e9, 3)

    spec = result.scenario
    exp = result.expected
    task = exp.replay.tasks[0]
    first_abort = next((tr for tr in task.transitions if tr.dst.value == "ABORT"), None)
    worst = exp.timeline.worst_level("goto")
    return {
        "schema": TRUTH_SCHEMA,
        "schema_version": TRUTH_SCHEMA_VERSION,
        "recording": recording if recording is not None else result.path.name,
        "format": result.format,
        "scenario": spec.name,
        "description": spec.description,
        "scenario_sha256": spec.sha256,
        "seed": result.seed,
        "generator": "safety_audit.sim",
        "times": "seconds since the recording's first message (log time)",
        "start_log_time_ns": result.start_ns,
        "duration_s": s(result.end_ns),
        "origin_lat_lon_deg": list(result.origin_lat_lon_deg),
        "task": spec.mission.task,
        "mission_result": result.mission_result,
        "gotos": [
            {
                "index": g.index,
                "waypoint": g.waypoint,
                "goal": {
                    "x_m": g.goal_xy_m[0],
                    "y_m": g.goal_xy_m[1],
                    "theta_deg": round(g.goal_theta_deg, 6),
                },
                "params": dict(g.params),
                "start_s": s(g.start_ns),
                "end_s": s(g.end_ns),
                "timeout_at_s": s(g.timeout_at_ns),
                "result": g.result,
                "phases": [
                    {"phase": p.phase, "start_s": s(p.start_ns), "end_s": s(p.end_ns)}
                    for p in g.phases
                ],
                "arrival_error_m": (
                    round(g.arrival_error_m, 3) if g.arrival_error_m is not None else None
                ),
                "final_error_m": round(g.final_error_m, 3),
                "heading_error_deg": round(g.heading_error_deg, 2),
            }
            for g in result.gotos
        ],
        "injected_faults": [
            {
                "id": f.id,
                "target": f.fault.target,
                "mode": f.fault.mode,
                "params": {k: v for k, v in f.fault.params.items() if not math.isnan(v)},
                "start_s": s(f.start_ns),
                "end_s": s(f.end_ns),
                "goto": f.goto,
                "phase": f.phase,
                "affects": list(f.affects),
                "persistence": f.fault.persistence,
                "source": f.fault.source,
                "observable": list(f.observable),
                "note": f.fault.note,
            }
            for f in result.faults
        ],
        "expected": {
            "profile": "safety_audit/profiles/zarco.yaml (shipped)",
            "aborted": first_abort is not None,
            "abort_at_s": s(first_abort.t_ns) if first_abort is not None else None,
            "abort_guard": first_abort.guard.value if first_abort is not None else None,
            "final_mode": task.final_mode.value,
            "fault_mode_entered": any(tr.dst.value == "FAULT" for tr in task.transitions),
            "worst_level": worst.name if worst is not None else "UNKNOWN",
            "goto_max_risk": exp.goto_max_risk,
            "modes": [{"t_s": s(t), "mode": m.value} for t, m in exp.modes()],
            "faults": [
                {
                    "primitive": f.primitive,
                    "goto": f.goto,
                    "raised_s": s(f.raised_ns),
                    "cleared_s": s(f.cleared_ns),
                    "persistence": f.persistence,
                    "source": f.source,
                    "cause": f.cause,
                }
                for f in exp.faults
            ],
            "unknown": [
                {"primitive": p, "goto": g, "start_s": s(a), "end_s": s(b)}
                for p, g, a, b in exp.unknown
            ],
            "summary": spec.summary,
        },
        "onboard_supervisor": {
            "recorded": spec.onboard.publish_mode,
            "topic": MODE_TOPIC if spec.onboard.publish_mode else None,
            "thresholds": dict(spec.onboard.supervisor),
            "ignores_timeout": spec.onboard.ignore_timeout,
            "differs_from_expected": result.onboard_differs,
            "mode_changes": _changes(result.onboard_modes, s),
        },
        "message_counts": dict(result.message_counts),
    }


def _changes(
    modes: tuple[tuple[int, str], ...], s: Callable[[int | None], float | None]
) -> list[dict[str, float | str | None]]:
    out: list[dict[str, float | str | None]] = []
    last = None
    for t_ns, mode in modes:
        if mode != last:
            out.append({"t_s": s(t_ns), "mode": mode})
            last = mode
    return out


def write_truth(result: SimResult, path: Path, recording: str | None = None) -> None:
    """Write :func:`truth_document` as indented JSON (overwritten)."""
    text = json.dumps(truth_document(result, recording), indent=2, allow_nan=False) + "\n"
    from safety_audit.outputs import write_text  # noqa: PLC0415 - atomic, never truncated

    write_text(path, text)
