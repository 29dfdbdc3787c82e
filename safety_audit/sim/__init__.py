"""Deterministic simulation of Zarco doing one GoTo, written as a recording the audit can read.

Zarco is a 1.5 m, 50 kg catamaran with two thrusters in differential configuration. The
simulation runs the onboard GoTo skill (Rotation, Line, Rotation, with AccelerationControl in
parallel) in closed loop over surge and yaw dynamics, injects the scenario's thruster faults,
samples every sensor with seeded noise and writes the topics of the Zarco profile.

Scenarios:

* ``nominal``: a clean GoTo of about 94 s against a 0.15 m/s river current; no GoTo rule
  fires and skill_end is ``success``.
* ``thruster_intermittent``: the paper's worked example. The right thruster surges (feedback
  about 1 whatever the command) in ROT1 and along the line, and cuts out (feedback about 0)
  along the line, a few seconds at a time. Rotation, Line and AccelerationControl faults come
  and go, the GoTo passes its 120 s timeout, and the robot aborts it 7 s later.

Conventions of the recording: frame ``map`` is local ENU with its origin at the start
(41.14 N, 8.61 W); log time is simulated time from ``LOG_START_NS``; header stamps trail log
time by a fixed per-sensor latency (IMU 10 ms, odometry 20 ms, GNSS 50 ms, battery 20 ms,
heartbeat 30 ms); covariances are zero. The odometry twist is over the ground in the body frame
(with the current, ``linear.y`` is not zero); the IMU's linear acceleration is the body-frame
kinematic acceleration plus gravity on z; the compass is magnetic (declination 1.2 deg west).

Example:
    >>> from pathlib import Path
    >>> from safety_audit.sim import simulate
    >>> result = simulate("nominal", Path("zarco_nominal.mcap"))  # doctest: +SKIP
    >>> result.skill_result  # doctest: +SKIP
    'success'
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Literal

import numpy as np

from safety_audit.errors import ConfigError
from safety_audit.sim._engine import run
from safety_audit.sim._recording import (
    LOG_START_NS,
    STEP_NS,
    TOPICS,
    build_messages,
    write_bag,
    write_mcap,
)
from safety_audit.sim._scenarios import SCENARIO_SPECS
from safety_audit.sim._sensors import GNSS_ORIGIN_LAT_DEG, GNSS_ORIGIN_LON_DEG, measure

__all__ = [
    "LOG_START_NS",
    "SCENARIOS",
    "TOPICS",
    "FaultInterval",
    "PhaseInterval",
    "SimResult",
    "simulate",
]

SCENARIOS: tuple[str, ...] = ("nominal", "thruster_intermittent")
"""Names :func:`simulate` accepts."""


@dataclass(frozen=True, slots=True)
class FaultInterval:
    """One injected fault: the ground truth an audit is checked against.

    Attributes:
        kind: ``cutout`` (the thruster delivers nothing whatever the command) or ``surge`` (it
            runs at full forward thrust whatever the command).
        thruster: ``left`` or ``right``.
        start_ns: Log time the fault begins. [ns]
        end_ns: Log time it clears. [ns]
        phase: GoTo phase (``rot1``, ``line``, ``rot2``) when it begins.
        affects: The GoTo primitives whose detector rules it is designed to trip (the seed-0
            recording trips each of them within P1 of the fault's end).
    """

    kind: str
    thruster: str
    start_ns: int
    end_ns: int
    phase: str
    affects: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class PhaseInterval:
    """One phase of the GoTo as the onboard controller ran it.

    Attributes:
        phase: ``rot1``, ``line`` or ``rot2``.
        start_ns: Log time of the odometry sample that entered it (skill_start for ROT1). [ns]
        end_ns: Log time of the sample that left it, or of skill_end. [ns]
    """

    phase: str
    start_ns: int
    end_ns: int


@dataclass(frozen=True, slots=True)
class SimResult:
    """What :func:`simulate` wrote, with the ground truth.

    Attributes:
        scenario: Scenario name.
        seed: Noise seed.
        path: The recording (an .mcap file or a rosbag2 directory).
        format: ``mcap`` or ``ros2``.
        start_ns: Log time of the first message. [ns]
        end_ns: Log time of the last message. [ns]
        faults: Injected fault intervals, in time order (empty when nominal).
        skill_start_ns: skill_start log time. [ns]
        skill_end_ns: skill_end log time. [ns]
        skill_result: skill_end result (``success`` or ``aborted``).
        phases: The GoTo phases as the controller ran them.
        goal_xy_m: Goal position in ``map``. [m]
        goal_theta_deg: Goal ENU yaw. [deg]
        origin_lat_lon_deg: Geodetic position of the ``map`` origin. [deg]
        message_counts: Messages written per topic.
    """

    scenario: str
    seed: int
    path: Path
    format: str
    start_ns: int
    end_ns: int
    faults: tuple[FaultInterval, ...]
    skill_start_ns: int
    skill_end_ns: int
    skill_result: str
    phases: tuple[PhaseInterval, ...]
    goal_xy_m: tuple[float, float]
    goal_theta_deg: float
    origin_lat_lon_deg: tuple[float, float]
    message_counts: Mapping[str, int]


def _t_ns(step: int) -> int:
    return LOG_START_NS + step * STEP_NS


def simulate(
    scenario: str, out: Path, *, seed: int = 0, fmt: Literal["mcap", "ros2"] = "mcap"
) -> SimResult:
    """Simulate one scenario and write it as a recording.

    Args:
        scenario: One of :data:`SCENARIOS`.
        out: Output path: an .mcap file (overwritten) or, for ``ros2``, a bag directory that
            must not exist yet. Missing parent directories are created.
        seed: Seed of all noise; the same seed always writes the same recording.
        fmt: ``mcap`` for one MCAP file, ``ros2`` for a rosbag2 directory with sqlite3 storage.

    Returns:
        The recording's time span and the injected faults.

    Raises:
        ConfigError: Unknown scenario or format, or the bag directory exists already.
    """
    if scenario not in SCENARIOS:
        raise ConfigError(f"scenario must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
    spec = SCENARIO_SPECS[scenario]
    if fmt not in ("mcap", "ros2"):
        raise ConfigError(f"fmt must be 'mcap' or 'ros2', got {fmt!r}")
    out = Path(out)
    if fmt == "ros2" and out.exists():
        raise ConfigError(f"{out} exists already; rosbag2 bags are written to a new directory")

    seq_odom, seq_env, seq_sensors = np.random.SeedSequence(seed).spawn(3)
    traj = run(spec, np.random.default_rng(seq_odom), np.random.default_rng(seq_env))
    meas = measure(traj, seq_sensors)
    messages = build_messages(traj, meas, spec.goal)

    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "mcap":
        metadata = {"scenario": scenario, "seed": str(seed), "generator": "safety_audit.sim"}
        write_mcap(out, messages, metadata)
    else:
        write_bag(out, messages)

    counts = dict.fromkeys(TOPICS, 0)
    for msg in messages:
        counts[msg.topic] += 1
    phase_at: list[tuple[int, int, str]] = [(a, b, p.value) for p, a, b in traj.phases]
    faults = tuple(
        FaultInterval(
            kind=episode.kind,
            thruster=episode.thruster,
            start_ns=_t_ns(start),
            end_ns=_t_ns(end),
            phase=next((p for a, b, p in phase_at if a <= start < b), "none"),
            affects=episode.affects,
        )
        for episode, start, end in traj.episodes
    )
    return SimResult(
        scenario=scenario,
        seed=seed,
        path=out,
        format=fmt,
        start_ns=messages[0].log_time_ns,
        end_ns=messages[-1].log_time_ns,
        faults=faults,
        skill_start_ns=_t_ns(traj.skill_start_step),
        skill_end_ns=_t_ns(traj.skill_end_step),
        skill_result=traj.result,
        phases=tuple(PhaseInterval(p, _t_ns(a), _t_ns(b)) for a, b, p in phase_at),
        goal_xy_m=(spec.goal.x_m, spec.goal.y_m),
        goal_theta_deg=math.degrees(spec.goal.theta_rad),
        origin_lat_lon_deg=(GNSS_ORIGIN_LAT_DEG, GNSS_ORIGIN_LON_DEG),
        message_counts=MappingProxyType(counts),
    )
