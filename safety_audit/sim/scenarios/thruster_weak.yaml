name: thruster_weak
description: Weed on the right propeller takes 40 % of its thrust for the whole mission; degraded, not failed.
summary: >-
  The right thruster delivers 60 % of its command from the start (weed round the propeller).
  Its feedback departs from the command whenever it is asked for more than about 0.5, but the
  controller's feedback makes up for it: the GoTos are slower to turn one way and complete. No
  primitive's service is lost, so a perfect auditor raises no fault (it would note the
  degraded thruster); no abort.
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
  - id: WEED
    target: thruster.right
    mode: gain
    params: {gain: 0.6}
    start_s: 0.0
    expect:
      note: the right thruster delivers 60 % of its command
