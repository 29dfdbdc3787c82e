# The paper's worked example (Leite, Pinto and Matos 2018, section 4): the right thruster of
# Zarco fails intermittently. A surge in ROT1 spins the boat the wrong way (Rotation stalls);
# along the line, cut-outs leave the boat drifting back on the current (Line) and surges throw
# it into a fast turn off the line (Line, and AccelerationControl from the centripetal
# acceleration). Each episode clears by itself.
name: thruster_intermittent
description: The paper's worked example; the right thruster surges and cuts out, the GoTo times out and is aborted.
summary: >-
  The supervisor enters Fault Mode on the intermittent hardware faults, reconfigures (the
  paper's software reconfiguration halves vn), and aborts once the GoTo's /timeout makes its
  primitives permanent and GoTo reaches 96 (Fatal): single-skill Fatal guard.
seed: 0
mission:
  start: {x_m: 0.0, y_m: 0.0, yaw_deg: 100.0}
  waypoints:
    - {x_m: 62.0, y_m: 30.0, theta_deg: 75.0}
onboard:
  abort_after_timeout_s: 7.0
environment:
  current_mps: {east: -0.15, north: 0.0}
faults:
  - id: S1
    target: thruster.right
    mode: surge
    start_s: 4.0
    duration_s: 3.5
    expect: {affects: [rotation], note: full forward thrust in ROT1 spins the boat the wrong way}
  - id: C1
    target: thruster.right
    mode: cutout
    start_s: 22.0
    duration_s: 8.0
    expect: {affects: [line], note: the boat stalls and drifts back on the current}
  - id: S2
    target: thruster.right
    mode: surge
    start_s: 36.0
    duration_s: 6.0
    expect: {affects: [line, acceleration_control], note: a fast turn off the line}
  - id: C2
    target: thruster.right
    mode: cutout
    start_s: 52.0
    duration_s: 8.0
    expect: {affects: [line]}
  - id: S3
    target: thruster.right
    mode: surge
    start_s: 66.0
    duration_s: 6.0
    expect: {affects: [line, acceleration_control]}
  - id: C3
    target: thruster.right
    mode: cutout
    start_s: 82.0
    duration_s: 8.0
    expect: {affects: [line]}
  - id: S4
    target: thruster.right
    mode: surge
    start_s: 96.0
    duration_s: 6.0
    expect: {affects: [line, acceleration_control]}
