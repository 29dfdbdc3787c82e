name: software_line
description: Software faults make Line veer 110 deg off, then stall; Fault Mode twice, no abort.
summary: >-
  5 s into the first GoTo's LINE the Line controller steers to the bearing of the goal plus
  110 deg for 8 s (a frame mix-up); 4 s into the second GoTo's LINE it outputs no speed and no
  yaw rate for 9 s (a stalled task), and the current carries the boat back. The thrusters obey
  both times: intermittent software faults of Line, 36 (Weak). The supervisor enters Fault
  Mode, assesses (36 is not above Zmin 42, so no reconfiguration) and holds; once each fault
  clears it returns to Normal. No abort.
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
  - id: VEER
    target: software.line
    mode: veer
    params: {offset_deg: 110.0}
    goto: 1
    phase: line
    start_s: 5.0
    duration_s: 8.0
    expect:
      affects: [line]
      note: Line steers to a bearing 110 deg off the goal's
  - id: STALL
    target: software.line
    mode: stall
    goto: 2
    phase: line
    start_s: 4.0
    duration_s: 9.0
    expect:
      affects: [line]
      note: Line outputs no speed and no yaw-rate reference
