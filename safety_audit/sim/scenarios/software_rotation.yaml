name: software_rotation
description: Software faults stall Rotation in the first GoTo and reverse it in the second; Medium only.
summary: >-
  1 s into the first GoTo's ROT1 the Rotation controller outputs no yaw rate for 7 s (a stalled
  task), and 1 s into the second GoTo's ROT1 its yaw-rate reference takes the wrong sign for
  6 s (a sign error in a code path). The thrusters obey; the orientation error stops falling,
  then grows: intermittent software faults of Rotation, which has a second algorithm (chi
  Eminent): 12, Medium. The supervisor stays in Normal Mode; no abort.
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
  - id: STALL
    target: software.rotation
    mode: stall
    goto: 1
    phase: rot1
    start_s: 1.0
    duration_s: 7.0
    expect:
      affects: [rotation]
      note: Rotation outputs no yaw-rate reference
  - id: SIGN
    target: software.rotation
    mode: reverse
    goto: 2
    phase: rot1
    start_s: 1.0
    duration_s: 6.0
    expect:
      affects: [rotation]
      note: the yaw-rate reference has the wrong sign
