# A bridge inspection on the Douro: the deck runs north-south at x = 24 m, with piers at
# y = -2 m and y = 16 m. Zarco stops at the west face of each pier, passes under the span
# between them and stops at the east face of the first pier, facing each pier in turn.
name: bridge_inspection
description: Four GoTos between the piers of a bridge against a 0.15 m/s current; nominal.
summary: >-
  Every GoTo reaches its station and turns to face the pier; no rule fires, the onboard
  supervisor records Normal Mode throughout and the model agrees: no fault, no abort.
seed: 0
mission:
  start: {x_m: 0.0, y_m: 0.0, yaw_deg: 60.0}
  goto: {timeout_s: 60.0}
  dwell_s: 2.0
  waypoints:
    - {name: pier1_west, x_m: 18.0, y_m: 0.0, theta_deg: 0.0}
    - {name: pier2_west, x_m: 18.0, y_m: 18.0, theta_deg: 0.0}
    - {name: under_span, x_m: 25.0, y_m: 9.0, theta_deg: -90.0}
    - {name: pier1_east, x_m: 32.0, y_m: 0.0, theta_deg: 180.0}
onboard:
  abort_after_timeout_s: 5.0
  supervisor: {publish_mode: true}
environment:
  current_mps: {east: -0.15, north: 0.0}
