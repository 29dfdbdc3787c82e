name: compass_bias
description: A steel pier biases the compass by 25 deg; the GoTos end facing the wrong way, unseen by the rules.
summary: >-
  From the start the compass reads 25 deg more than the true heading (the magnetic field of a
  steel pier, or a bad calibration). The fusion trusts it, so the odometry's yaw is 25 deg off
  the truth: Zarco sails curved paths and ends every GoTo facing 25 deg away from the pier
  while the odometry says it is aligned. A perfect auditor, comparing the compass with the
  IMU's own yaw and the GNSS track, finds a permanent hardware fault of Rotation (24, Weak) in
  every GoTo: Fault Mode while each runs, held (24 is not above Zmin), Normal again between
  them; no abort. The GoTo rules read the odometry and see nothing.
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
  - id: MAG
    target: compass
    mode: bias
    params: {bias_deg: 25.0}
    start_s: 0.0
    expect:
      affects: [rotation]
      note: every rotation ends 25 deg off its target
