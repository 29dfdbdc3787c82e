name: thruster_loss
description: The right thruster dies on the second GoTo's line; the boat circles, times out and is aborted.
summary: >-
  From 4 s into the second GoTo's LINE the right thruster delivers nothing. The left one alone
  turns the boat to starboard whatever the controller asks, so it circles and never closes on
  the goal: a permanent hardware fault of Line. At the GoTo's /timeout every primitive is
  permanent, GoTo reaches 96 (Fatal) and the supervisor aborts (single-skill Fatal guard); the
  robot aborts the GoTo 5 s later.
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
  - id: LOSS
    target: thruster.right
    mode: loss
    goto: 2
    phase: line
    start_s: 4.0
    expect:
      affects: [line]
      note: the left thruster alone turns the boat in circles
