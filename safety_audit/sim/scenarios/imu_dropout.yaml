name: imu_dropout
description: The IMU goes silent for 10 s on the first GoTo's line; AccelerationControl cannot be assessed.
summary: >-
  8 s into the first GoTo's LINE the IMU stops publishing for 10 s. The fusion steers on the
  compass alone meanwhile and the GoTo completes, but AccelerationControl has no input: a
  perfect auditor reports it UNKNOWN over the gap (never High), no fault and no abort.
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
  - id: SILENT
    target: imu
    mode: dropout
    goto: 1
    phase: line
    start_s: 8.0
    duration_s: 10.0
    expect:
      note: no IMU data, so AccelerationControl is UNKNOWN over the gap
