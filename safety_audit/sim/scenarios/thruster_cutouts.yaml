name: thruster_cutouts
description: A loose connector cuts the left thruster out twice for 8 s on the first line; Line stalls.
summary: >-
  On the first GoTo's LINE, heading east against the current, the left thruster's connector
  works loose: two cut-outs of 8 s, about 14 s apart (jittered by up to 1 s). Each time the
  controller has to throttle the good thruster back to keep its heading, the current holds the
  boat and the distance to the goal stops falling: an intermittent hardware fault of Line, 36
  (Weak): Fault Mode, held, and back to Normal between cut-outs. The GoTo completes; no abort.
  Shorter cut-outs (6 s or less) only slow the boat down: the distance keeps falling over
  every P1 window, so neither the rule nor a perfect auditor would call Line faulty.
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
  - id: CONNECTOR
    target: thruster.left
    mode: cutout
    goto: 1
    phase: line
    start_s: 4.0
    duration_s: 8.0
    repeat: {count: 2, every_s: 14.0, jitter_s: 1.0}
    expect:
      affects: [line]
      note: each cut-out slews the boat off its line
