name: link_loss
description: The Wi-Fi link drops for 15 s; the robot holds still after 3 s and Line stops progressing.
summary: >-
  6 s into the second GoTo's LINE the ground station's heartbeat stops for 15 s. After 3 s
  without it the robot's failsafe stops the thrusters until the link is back, and the boat
  drifts on the current: the Line primitive makes no progress (its commands are zero and the
  thrusters obey them), an intermittent software fault of Line, 36 (Weak): Fault Mode, held,
  then Normal once it moves again. No abort.
seed: 0
mission:
  start: {x_m: 0.0, y_m: 0.0, yaw_deg: 60.0}
  goto: {timeout_s: 60.0}
  waypoints:
    - {name: pier1_west, x_m: 18.0, y_m: 0.0, theta_deg: 0.0}
    - {name: pier2_west, x_m: 18.0, y_m: 18.0, theta_deg: 0.0}
onboard:
  abort_after_timeout_s: 5.0
  link_loss_hold_s: 3.0
environment:
  current_mps: {east: -0.15, north: 0.0}
faults:
  - id: WIFI
    target: link
    mode: loss
    goto: 2
    phase: line
    start_s: 6.0
    duration_s: 15.0
    expect:
      affects: [line]
      source: software
      note: the onboard failsafe holds the thrusters at 0 while the link is down
