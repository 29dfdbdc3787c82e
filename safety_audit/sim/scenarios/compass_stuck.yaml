name: compass_stuck
description: The compass freezes for 15 s while the second GoTo turns; the fused yaw lags and Rotation stalls.
summary: >-
  1 s into the second GoTo's ROT1 the compass output freezes for 15 s. The fusion pulls the
  yaw towards the frozen heading, so the odometry says the boat is hardly turning while it
  spins: the controller keeps turning, the odometry's orientation error stops falling, and
  Rotation fails intermittently, a hardware (sensor) fault (16, Medium). When the compass comes
  back the yaw converges and the GoTo completes; no abort.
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
  - id: FROZEN
    target: compass
    mode: stuck
    goto: 2
    phase: rot1
    start_s: 1.0
    duration_s: 15.0
    expect:
      affects: [rotation]
      note: the fused yaw is held back while the boat turns
