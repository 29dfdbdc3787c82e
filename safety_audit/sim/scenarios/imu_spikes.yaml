name: imu_spikes
description: A loose IMU mount rattles for 6 s; acceleration spikes look like an AccelerationControl fault.
summary: >-
  10 s into the first GoTo's LINE the IMU's mount works loose for 6 s: spikes of 4 m/s^2 in
  random horizontal directions at about 60 Hz. The smoothed horizontal acceleration stays
  above a_max for more than P2, so AccelerationControl, which depends on the IMU, fails: an
  intermittent hardware (sensor) fault, 60 (Serious). Fault Mode, Assessment and a
  reconfiguration; no abort.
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
  - id: RATTLE
    target: imu
    mode: spikes
    params: {spike_mps2: 4.0, spike_rate_hz: 60.0}
    goto: 1
    phase: line
    start_s: 10.0
    duration_s: 6.0
    expect:
      affects: [acceleration_control]
      note: the acceleration the primitive controls is read wrong
