name: onboard_misconfigured
description: Line veers for 8 s and the model enters Fault Mode, but the onboard supervisor (Xcrit 40) stays Normal.
summary: >-
  The software fault of software_line (Line steers 110 deg off for 8 s, 36, Weak) with the
  onboard supervisor's mode recorded on /zarco/supervisor/mode. The onboard supervisor was
  deployed with Xcrit 40 instead of 20, so it stays in Normal Mode while the model (and the
  shipped profile) enters Fault Mode and holds: the recorded and recomputed modes disagree
  from the fault's start until it clears.
seed: 0
mission:
  start: {x_m: 0.0, y_m: 0.0, yaw_deg: 60.0}
  goto: {timeout_s: 60.0}
  waypoints:
    - {name: pier1_west, x_m: 18.0, y_m: 0.0, theta_deg: 0.0}
    - {name: pier2_west, x_m: 18.0, y_m: 18.0, theta_deg: 0.0}
onboard:
  abort_after_timeout_s: 5.0
  supervisor: {publish_mode: true, xcrit: 40}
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
