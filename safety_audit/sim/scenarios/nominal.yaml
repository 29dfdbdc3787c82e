# The skeleton's clean GoTo: one leg of 68.9 m on the Douro against the current.
name: nominal
description: One clean GoTo of about 94 s against a 0.15 m/s river current; no rule fires.
summary: >-
  ROT1 turns about 74 deg clockwise, LINE drives 68.9 m east-north-east against the current,
  ROT2 turns about 49 deg back; skill_end success well inside timeout_s. No fault, no abort:
  the supervisor stays in Normal Mode.
seed: 0
mission:
  start: {x_m: 0.0, y_m: 0.0, yaw_deg: 100.0}
  waypoints:
    - {x_m: 62.0, y_m: 30.0, theta_deg: 75.0}
environment:
  # The Douro flows west to the sea: against the GoTo's line, which heads east-north-east.
  current_mps: {east: -0.15, north: 0.0}
