name: thruster_stuck
description: The right thruster's drive sticks in full reverse while the second GoTo turns; Rotation stalls.
summary: >-
  1 s into the second GoTo's ROT1, a left turn, the right thruster's drive sticks in full
  reverse for 5 s whatever its command. The left thruster alone cannot turn the boat to port
  against it: the orientation error stops falling, and both thrusters pulling astern throw the
  boat back harder than a_max for 3 s. Intermittent hardware faults of Rotation (16) and
  AccelerationControl (60, Serious): Fault Mode, Assessment, a reconfiguration. The drive
  recovers and the GoTo completes; no abort.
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
  - id: STUCK
    target: thruster.right
    mode: stuck
    params: {value: -1.0}
    goto: 2
    phase: rot1
    start_s: 1.0
    duration_s: 5.0
    expect:
      affects: [rotation, acceleration_control]
      note: the drive sticks in full reverse during a turn to port
