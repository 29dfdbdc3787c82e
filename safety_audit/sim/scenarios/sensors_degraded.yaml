name: sensors_degraded
description: Noisy compass, a receiver that drops out and one that jumps, stray IMU spikes; nothing a GoTo rule should see.
summary: >-
  Redundancy and filtering at work. The compass is noisy (6 deg) through both GoTos; gps1 drops
  out for 20 s and later gps2 has no fix for 5 s, the other receiver covering each time; gps2
  jumps 4 m three times while gps1 has a fix, so the fusion rejects the jumps; the IMU shows a
  spike every second or so. The odometry stays good, the GoTos
  complete, and no primitive's service is impaired: a perfect auditor notes the degraded
  sensors but raises no fault; no abort.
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
  - id: NOISE
    target: compass
    mode: noise
    params: {noise_deg: 6.0}
    start_s: 0.0
    expect: {note: "the fusion's low-pass keeps the yaw within a degree"}
  - id: GPS1_OUT
    target: gps1
    mode: dropout
    goto: 1
    phase: line
    start_s: 2.0
    duration_s: 20.0
    expect: {note: "gps2 alone keeps the position"}
  - id: GPS2_NOFIX
    target: gps2
    mode: no_fix
    goto: 2
    phase: rot1
    start_s: 1.0
    duration_s: 5.0
    expect: {note: "gps1 alone keeps the position"}
  - id: GPS2_JUMP
    target: gps2
    mode: jump
    params: {offset_east_m: 3.0, offset_north_m: -2.6}
    goto: 2
    phase: line
    start_s: 2.0
    duration_s: 2.0
    repeat: {count: 3, every_s: 6.0, jitter_s: 1.0}
    expect: {note: "gps1 disagrees with the jumps, so the fusion rejects them"}
  - id: SPIKES
    target: imu
    mode: spikes
    params: {spike_mps2: 3.0, spike_rate_hz: 1.0}
    start_s: 0.0
    expect: {note: "one spike is far too short to hold the smoothed acceleration above a_max"}
