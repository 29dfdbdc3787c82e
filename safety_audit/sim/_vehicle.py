"""Zarco's surge and yaw dynamics, and its two thrusters.

Zarco is a 1.5 m, 50 kg catamaran pushed by two fixed thrusters in differential configuration.
The model keeps surge speed ``u`` and yaw rate ``r`` (no sway: the hulls resist it strongly and
the thrusters cannot excite it), with linear plus quadratic drag on both:

    m_u du/dt = T_l + T_r - X_u u - X_uu |u| u + f_u
    I_z dr/dt = a (T_r - T_l) - N_r r - N_rr |r| r + n_r

where ``a`` is the lateral arm of each thruster (the right one at y = -a pushes the bow left,
positive yaw in ENU) and ``f_u``, ``n_r`` are slow wave and wind disturbances. ``u`` is the
speed through the water; a uniform river current adds to it over the ground. Each thruster
follows its set-point with a first-order lag. Numbers are plausible for the real vehicle, not
identified from it: both thrusters at full give a top speed of 1.5 m/s.

Wind (:func:`wind_load`) pushes on the hulls and the electronics box above the water: a surge
force along the apparent wind's body-x component, a yaw moment of the usual sin(2 gamma) shape in
the apparent wind angle gamma (it turns the bow into a wind from ahead: the windage sits aft),
and a leeway drift downwind of a small fraction of the wind speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

__all__ = ["VehicleParams", "VehicleState", "step", "wind_load"]


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Physical constants of the simulated Zarco.

    Attributes:
        mass_surge_kg: Mass plus surge added mass. [kg]
        inertia_yaw_kgm2: Yaw inertia plus added inertia. [kg m^2]
        drag_lin_surge_nspm: Linear surge drag X_u. [N s/m]
        drag_quad_surge_ns2pm2: Quadratic surge drag X_uu. [N s^2/m^2]
        drag_lin_yaw_nms: Linear yaw drag N_r. [N m s]
        drag_quad_yaw_nms2: Quadratic yaw drag N_rr. [N m s^2]
        thruster_arm_m: Lateral distance of each thruster from the centre line. [m]
        thrust_max_n: Thrust of one thruster at a normalised command of 1. [N]
        thruster_tau_s: Time constant of a thruster's response. [s]
        wind_surge_nspm2: Surge force per squared apparent wind speed, ½ ρ C A. [N s^2/m^2]
        wind_yaw_nms2pm2: Yaw moment per product of the apparent wind's body components.
            [N m s^2/m^2]
        leeway: Downwind drift over the ground per wind speed. [1]
    """

    mass_surge_kg: float = 55.0
    inertia_yaw_kgm2: float = 15.0
    drag_lin_surge_nspm: float = 17.5
    drag_quad_surge_ns2pm2: float = 10.0
    drag_lin_yaw_nms: float = 6.0
    drag_quad_yaw_nms2: float = 8.0
    thruster_arm_m: float = 0.35
    thrust_max_n: float = 24.375
    thruster_tau_s: float = 0.1
    wind_surge_nspm2: float = 0.17
    wind_yaw_nms2pm2: float = 0.05
    leeway: float = 0.02

    def surge_drag_n(self, u_mps: float) -> float:
        """Surge drag in newtons at speed ``u_mps``, signed like the speed."""
        return self.drag_lin_surge_nspm * u_mps + self.drag_quad_surge_ns2pm2 * abs(u_mps) * u_mps

    def yaw_drag_nm(self, r_radps: float) -> float:
        """Yaw drag moment in newton metres at rate ``r_radps``, signed like the rate."""
        return self.drag_lin_yaw_nms * r_radps + self.drag_quad_yaw_nms2 * abs(r_radps) * r_radps


class VehicleState(NamedTuple):
    """Kinematic and actuator state (a NamedTuple: it is made twice per 10 ms step).

    Attributes:
        x_m: East position in ``map``. [m]
        y_m: North position in ``map``. [m]
        yaw_rad: ENU yaw (0 east, counter-clockwise), unwrapped. [rad]
        u_mps: Surge speed through the water. [m/s]
        r_radps: Yaw rate. [rad/s]
        thrust_left: Delivered thrust of the left thruster, normalised. [1]
        thrust_right: Delivered thrust of the right thruster, normalised. [1]
        du_mps2: Surge acceleration over the last step. [m/s^2]
    """

    x_m: float
    y_m: float
    yaw_rad: float
    u_mps: float = 0.0
    r_radps: float = 0.0
    thrust_left: float = 0.0
    thrust_right: float = 0.0
    du_mps2: float = 0.0


def step(
    params: VehicleParams,
    state: VehicleState,
    setpoint_left: float,
    setpoint_right: float,
    disturbance_surge_n: float,
    disturbance_yaw_nm: float,
    dt_s: float,
    current_mps: tuple[float, float] = (0.0, 0.0),
    substeps: int = 1,
) -> VehicleState:
    """Advance the vehicle (exact thruster lag, semi-implicit Euler for the hull).

    Args:
        params: Vehicle constants.
        state: State at the start of the step.
        setpoint_left: Normalised thrust the left thruster is driving towards. [1]
        setpoint_right: Normalised thrust the right thruster is driving towards. [1]
        disturbance_surge_n: External surge force over the step. [N]
        disturbance_yaw_nm: External yaw moment over the step. [N m]
        dt_s: Length of one substep. [s]
        current_mps: Water current over the ground, east and north. [m/s]
        substeps: Substeps of ``dt_s`` to take with the same inputs.

    Returns:
        The state at the end of the last substep.
    """
    # Plain floats in the loop: this runs twice per 10 ms of every mission.
    alpha = 1.0 - math.exp(-dt_s / params.thruster_tau_s)
    thrust_max_n = params.thrust_max_n
    x_m, y_m, yaw_rad, u_mps, r_radps, thrust_left, thrust_right, du_mps2 = state
    current_e, current_n = current_mps
    for _ in range(substeps):
        thrust_left = thrust_left + alpha * (setpoint_left - thrust_left)
        thrust_right = thrust_right + alpha * (setpoint_right - thrust_right)
        force_left_n = thrust_left * thrust_max_n
        force_right_n = thrust_right * thrust_max_n
        surge_drag_n = (
            params.drag_lin_surge_nspm * u_mps + params.drag_quad_surge_ns2pm2 * abs(u_mps) * u_mps
        )
        surge_n = force_left_n + force_right_n - surge_drag_n + disturbance_surge_n
        du_mps2 = surge_n / params.mass_surge_kg
        yaw_drag_nm = (
            params.drag_lin_yaw_nms * r_radps + params.drag_quad_yaw_nms2 * abs(r_radps) * r_radps
        )
        yaw_nm = (
            params.thruster_arm_m * (force_right_n - force_left_n)
            - yaw_drag_nm
            + disturbance_yaw_nm
        )
        dr_radps2 = yaw_nm / params.inertia_yaw_kgm2
        u_mps = u_mps + du_mps2 * dt_s
        r_radps = r_radps + dr_radps2 * dt_s
        yaw_rad = yaw_rad + r_radps * dt_s
        x_m = x_m + (u_mps * math.cos(yaw_rad) + current_e) * dt_s
        y_m = y_m + (u_mps * math.sin(yaw_rad) + current_n) * dt_s
    return VehicleState(x_m, y_m, yaw_rad, u_mps, r_radps, thrust_left, thrust_right, du_mps2)


def wind_load(
    params: VehicleParams,
    state: VehicleState,
    wind_mps: tuple[float, float],
    current_mps: tuple[float, float],
) -> tuple[float, float]:
    """Surge force and yaw moment of the wind on the vehicle.

    Args:
        params: Vehicle constants.
        state: Current state.
        wind_mps: True wind velocity (where the air goes), east and north. [m/s]
        current_mps: Water current over the ground, east and north. [m/s]

    Returns:
        Surge force [N] and yaw moment [N m].
    """
    c, s = math.cos(state.yaw_rad), math.sin(state.yaw_rad)
    ground_e = state.u_mps * c + current_mps[0]
    ground_n = state.u_mps * s + current_mps[1]
    rel_e, rel_n = wind_mps[0] - ground_e, wind_mps[1] - ground_n
    rel_x = rel_e * c + rel_n * s
    rel_y = -rel_e * s + rel_n * c
    speed = math.hypot(rel_x, rel_y)
    return params.wind_surge_nspm2 * speed * rel_x, params.wind_yaw_nms2pm2 * rel_x * rel_y
