name: gps_no_fix_under_deck
description: Both GNSS receivers lose their fix under the bridge deck; dead reckoning ends a GoTo 2 m off.
summary: >-
  On the third GoTo's LINE, under the deck, both receivers report no fix (status -1) for 16 s.
  The fusion dead-reckons and drifts 0.15 m/s off the truth, so Zarco "arrives" at the
  station while it is about 2 m from it, and the odometry snaps back when the fix returns in
  ROT2. A perfect auditor, with the fixes before and after, sees the GoTo end outside its
  tolerance: an intermittent hardware fault of Line, 36 (Weak): Fault Mode, held, no abort.
  The GoTo rules trust the odometry and see nothing.
seed: 0
mission:
  start: {x_m: 0.0, y_m: 0.0, yaw_deg: 60.0}
  goto: {timeout_s: 60.0}
  waypoints:
    - {name: pier1_west, x_m: 18.0, y_m: 0.0, theta_deg: 0.0}
    - {name: pier2_west, x_m: 18.0, y_m: 18.0, theta_deg: 0.0}
    - {name: under_span, x_m: 25.0, y_m: 9.0, theta_deg: -90.0}
onboard:
  abort_after_timeout_s: 5.0
environment:
  current_mps: {east: -0.15, north: 0.0}
sensors:
  odometry: {dr_drift_mps: 0.15}
faults:
  - id: DECK
    target: gps
    mode: no_fix
    goto: 3
    phase: line
    start_s: 3.0
    duration_s: 16.0
    expect:
      affects: [line]
      note: the GoTo ends where the drifting odometry says, about 2 m from its station
