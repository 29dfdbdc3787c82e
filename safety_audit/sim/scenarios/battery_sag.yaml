name: battery_sag
description: A failing cell sags the pack under load; the drives keep cutting out and the GoTo times out.
summary: >-
  From the second GoTo's start a cell of the lead-acid pack fails: the open-circuit voltage
  drops by 2.1 V and the internal resistance grows twelvefold. Under thrust the pack falls below
  the drives' 21 V cut-off, both thrusters cut out, the voltage recovers, they restart a second
  later, and so on: they deliver thrust a fifth of the time. The boat crawls towards the goal,
  but the distance still falls over every P1 window, so the paper's rules, applied even to the
  true motion, raise nothing until the /timeout makes every primitive permanent: 96 (Fatal),
  abort. The cause shows only in evidence no GoTo rule reads: the pack voltage under the
  cut-off and the thruster feedback departing from its command.
seed: 0
mission:
  start: {x_m: 0.0, y_m: 0.0, yaw_deg: 60.0}
  goto: {timeout_s: 60.0}
  waypoints:
    - {name: pier1_west, x_m: 18.0, y_m: 0.0, theta_deg: 0.0}
    - {name: pier2_west, x_m: 18.0, y_m: 18.0, theta_deg: 0.0}
onboard:
  abort_after_timeout_s: 5.0
environment:
  current_mps: {east: -0.15, north: 0.0}
faults:
  - id: CELL
    target: battery
    mode: sag
    params: {ocv_drop_v: 2.1, resistance_factor: 12.0}
    goto: 2
    start_s: 0.0
    expect:
      note: under-voltage cut-outs of both drives; no primitive's rule holds before the timeout
