name: gps_jumps
description: Multipath off a pier makes both receivers jump 6 m back twice; the odometry follows and Line stalls.
summary: >-
  Along the first GoTo's LINE, next to the pier, both antennas see the same reflection: twice,
  for 3 s, 9 s apart, every fix is 6 m west of the truth. With both receivers agreeing the
  fusion follows them; the odometry's distance to the goal jumps up, the controller steers for
  a phantom position, and when the fixes recover the position snaps back. Line fails
  intermittently, a hardware (sensor) fault, 36 (Weak): Fault Mode, held, no abort.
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
  - id: MULTIPATH
    target: gps
    mode: jump
    params: {offset_east_m: -6.0}
    goto: 1
    phase: line
    start_s: 4.0
    duration_s: 3.0
    repeat: {count: 2, every_s: 9.0}
    expect:
      affects: [line]
      note: the fused position jumps 6 m back along the line
