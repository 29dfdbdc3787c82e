name: imu_bias
description: The IMU's accelerometer drifts by 0.6 m/s^2 for 15 s; AccelerationControl reads a false excess.
summary: >-
  Along the second GoTo's LINE the accelerometer's x axis is offset by 0.6 m/s^2 for 15 s (a
  thermal drift), and its gyro by 0.01 rad/s. The measured horizontal acceleration is above
  a_max all that time: AccelerationControl fails, an intermittent hardware (sensor) fault, 60
  (Serious). Fault Mode, Assessment and a reconfiguration; no abort.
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
  - id: DRIFT
    target: imu
    mode: bias
    params: {accel_bias_x_mps2: 0.6, gyro_bias_z_radps: 0.01}
    goto: 2
    phase: line
    start_s: 3.0
    duration_s: 15.0
    expect:
      affects: [acceleration_control]
      note: the measured acceleration is offset by 0.6 m/s^2
