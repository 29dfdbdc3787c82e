"""The scenarios: one inspection mission with one GoTo, nominal or with a faulty thruster."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from safety_audit.sim._goto import Goal, GoToParams

__all__ = ["SCENARIO_SPECS", "FaultEpisode", "ScenarioSpec"]

FaultKind = Literal["cutout", "surge"]
Thruster = Literal["left", "right"]


@dataclass(frozen=True, slots=True)
class FaultEpisode:
    """One injected thruster misbehaviour.

    Attributes:
        kind: ``cutout`` (the thruster delivers nothing whatever the command) or ``surge`` (it
            runs at full forward thrust whatever the command).
        thruster: Which thruster misbehaves.
        start_s: Start, in seconds after skill_start. [s]
        duration_s: How long it lasts. [s]
        affects: The GoTo primitives whose rules it is meant to trip.
    """

    kind: FaultKind
    thruster: Thruster
    start_s: float
    duration_s: float
    affects: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class ScenarioSpec:
    """Everything that tells one scenario from another.

    Attributes:
        name: Scenario name.
        goal: Goal pose of the GoTo.
        start_yaw_rad: Initial ENU yaw at the map origin. [rad]
        params: GoTo parameters.
        current_mps: River current over the ground, east and north. [m/s]
        episodes: Injected thruster faults, in time order.
        abort_after_timeout_s: When set, the onboard robot aborts the skill this long after
            timeout_s of skill time. [s]
    """

    name: str
    goal: Goal
    start_yaw_rad: float
    params: GoToParams
    current_mps: tuple[float, float] = (0.0, 0.0)
    episodes: tuple[FaultEpisode, ...] = ()
    abort_after_timeout_s: float | None = None


_GOAL = Goal(x_m=62.0, y_m=30.0, theta_rad=math.radians(75.0))
_START_YAW_RAD = math.radians(100.0)
_CURRENT_MPS = (-0.15, 0.0)
"""The Douro flows west to the sea: against the GoTo's line, which heads east-north-east."""

# The paper's worked example: the right thruster of Zarco fails intermittently. A surge in
# ROT1 spins the boat the wrong way (Rotation stalls); along the line, cut-outs leave the boat
# drifting back on the current (Line) and surges throw it into a fast turn off the line (Line,
# and AccelerationControl from the centripetal acceleration). Each episode clears by itself.
_ROT = ("rotation",)
_LINE = ("line",)
_LINE_ACC = ("line", "acceleration_control")
_THRUSTER_EPISODES = (
    FaultEpisode("surge", "right", 4.0, 3.5, _ROT),
    FaultEpisode("cutout", "right", 22.0, 8.0, _LINE),
    FaultEpisode("surge", "right", 36.0, 6.0, _LINE_ACC),
    FaultEpisode("cutout", "right", 52.0, 8.0, _LINE),
    FaultEpisode("surge", "right", 66.0, 6.0, _LINE_ACC),
    FaultEpisode("cutout", "right", 82.0, 8.0, _LINE),
    FaultEpisode("surge", "right", 96.0, 6.0, _LINE_ACC),
)

SCENARIO_SPECS: dict[str, ScenarioSpec] = {
    "nominal": ScenarioSpec(
        name="nominal",
        goal=_GOAL,
        start_yaw_rad=_START_YAW_RAD,
        params=GoToParams(),
        current_mps=_CURRENT_MPS,
    ),
    "thruster_intermittent": ScenarioSpec(
        name="thruster_intermittent",
        goal=_GOAL,
        start_yaw_rad=_START_YAW_RAD,
        params=GoToParams(),
        current_mps=_CURRENT_MPS,
        episodes=_THRUSTER_EPISODES,
        abort_after_timeout_s=7.0,
    ),
}
