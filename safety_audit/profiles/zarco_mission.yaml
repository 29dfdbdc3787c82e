# Zarco ASV on a whole bridge-inspection mission: GoTo, and the skills it rests on all the
# time: Localization, Communication and Energy. GoTo's factors are the paper's (section 4);
# the others follow its method (section 3.2), each choice justified beside it. The task's Fault
# Supervision runs Figure 5 over the sum S of the four skills' scores (MODEL.md, multi-skill).
name: zarco_mission
description: >-
  INESC TEC Zarco autonomous surface vehicle, bridge-inspection mission: GoTo (Rotation, Line,
  Rotation, AccelerationControl), Localization (two GNSS receivers, IMU and compass),
  Communication (the ground-station link) and Energy (the battery and the thruster drives).

signals:
  gps1:
    topic: /zarco/gps1/fix
    type: sensor_msgs/msg/NavSatFix
    period_s: 0.1
    fields: {lat_deg: latitude, lon_deg: longitude, alt_m: altitude, status: status.status}
  gps2:
    topic: /zarco/gps2/fix
    type: sensor_msgs/msg/NavSatFix
    period_s: 0.1
    fields: {lat_deg: latitude, lon_deg: longitude, alt_m: altitude, status: status.status}
  imu:
    topic: /zarco/imu/data
    type: sensor_msgs/msg/Imu
    period_s: 0.01
    fields:
      qz: orientation.z
      qw: orientation.w
      ax_mps2: linear_acceleration.x
      ay_mps2: linear_acceleration.y
      az_mps2: linear_acceleration.z
      wz_radps: angular_velocity.z
  compass:
    topic: /zarco/compass/heading
    type: std_msgs/msg/Float64
    period_s: 0.05
    fields: {heading_deg: data}
  odom:
    topic: /zarco/odom
    type: nav_msgs/msg/Odometry
    period_s: 0.02
    fields:
      x_m: pose.pose.position.x
      y_m: pose.pose.position.y
      qz: pose.pose.orientation.z
      qw: pose.pose.orientation.w
      vx_mps: twist.twist.linear.x
      wz_radps: twist.twist.angular.z
  thrust_cmd:
    topic: /zarco/thrusters/cmd
    type: std_msgs/msg/Float64MultiArray
    period_s: 0.05
    fields: {left: "data[0]", right: "data[1]"}
  thrust_fb:
    topic: /zarco/thrusters/feedback
    type: std_msgs/msg/Float64MultiArray
    period_s: 0.05
    fields: {left: "data[0]", right: "data[1]"}
  battery:
    topic: /zarco/battery
    type: sensor_msgs/msg/BatteryState
    period_s: 1.0
    fields: {voltage_v: voltage, current_a: current, percentage: percentage}
  goal:
    topic: /zarco/mission/goal
    type: geometry_msgs/msg/PoseStamped
    fields: {x_m: pose.position.x, y_m: pose.position.y, qz: pose.orientation.z, qw: pose.orientation.w}
  events:
    topic: /zarco/mission/events
    type: std_msgs/msg/String
    fields: {text: data}
  supervisor_mode:
    topic: /zarco/supervisor/mode
    type: std_msgs/msg/String
    required: false
    fields: {mode: data}
  heartbeat:
    topic: /zarco/gcs/heartbeat
    type: std_msgs/msg/Header
    period_s: 1.0
    required: false
    fields: {frame_id: frame_id}

# Units that stand in for each other; chi of a fault follows how many are still healthy.
resources:
  gnss:
    units: [gps1, gps2]
    need: 1 # either receiver alone keeps the position (the fusion takes the other)
  heading:
    units: [compass, imu]
    need: 1 # the fusion keeps the yaw from either
  drives:
    units: [left, right]
    need: 2 # a differential-thrust boat cannot steer on one thruster

tasks:
  - name: inspection
    skills: [goto, localization, communication, energy]

skills:
  goto:
    essential: true
    # Defaults for recordings whose skill_start event lacks them.
    params:
      tolerance_m: 1.0
      tolerance_deg: 5.0
      vn_mps: 1.0
      timeout_s: 120.0
      p1_s: 5.0
      p2_s: 2.0
      a_max_mps2: 0.5
    primitives:
      # Paper §4: Line never fails but has one implementation.
      line:
        severity: 6
        extent: 2
        occurrence: 1
        chi_by_source: {hardware: 2, software: 2}
        resources: [drives] # shared with energy.drives: declared once
        inputs: [odom, goal]
      # Rarely fails; two interchangeable algorithms.
      rotation:
        severity: 2
        extent: 2
        occurrence: 2
        chi_by_source: {hardware: 2, software: 1}
        resources: [drives] # shared with energy.drives: declared once
        inputs: [odom, goal]
      # A new feature, cross-checked by several algorithms.
      acceleration_control:
        severity: 6
        extent: 2
        occurrence: 3
        chi_by_source: {hardware: 2, software: 0}
        resources: [drives] # shared with energy.drives: declared once
        inputs: [imu]

  localization:
    essential: true
    active: always
    primitives:
      # Position: losing it near the piers is catastrophic (6) and propagates to navigation,
      # the paper's own example of an external fault (2). Receivers rarely fail (Low, 2). One
      # receiver lost leaves one (Eminent): 36, Weak, no abort; both lost is Singular: 48, and
      # 72 (Fatal, abort) once permanent.
      gnss:
        severity: 6
        extent: 2
        occurrence: 2
        chi_by_source: {hardware: 2, software: 2}
        resources: [gnss]
        feeds: [goto.line] # the position GoTo's Line reads is fused from it
        monitors:
          - {rule: watchdog, name: gps1_silent, signal: gps1, unit: gnss.gps1, permanent_after_s: 30}
          - {rule: watchdog, name: gps2_silent, signal: gps2, unit: gnss.gps2, permanent_after_s: 30}
          # NavSatFix status -1 is STATUS_NO_FIX.
          - {rule: limit, name: gps1_no_fix, x: gps1.status, lo: 0, confirm_s: 1.0, heal_s: 1.0,
             unit: gnss.gps1, permanent_after_s: 30}
          - {rule: limit, name: gps2_no_fix, x: gps2.status, lo: 0, confirm_s: 1.0, heal_s: 1.0,
             unit: gnss.gps2, permanent_after_s: 30}
          # A fix that moves faster than 5 m/s has jumped: the boat makes 1.5 m/s at most and
          # the receivers' noise is centimetres. The jump and the return are one episode (5 s).
          - {rule: rate, name: gps1_jump_east, x: gps1.east_m, max_rate: 5.0, heal_s: 5.0,
             unit: gnss.gps1}
          - {rule: rate, name: gps1_jump_north, x: gps1.north_m, max_rate: 5.0, heal_s: 5.0,
             unit: gnss.gps1}
          - {rule: rate, name: gps2_jump_east, x: gps2.east_m, max_rate: 5.0, heal_s: 5.0,
             unit: gnss.gps2}
          - {rule: rate, name: gps2_jump_north, x: gps2.north_m, max_rate: 5.0, heal_s: 5.0,
             unit: gnss.gps2}
          # A fix that keeps coming but stands still while the boat makes way (a receiver
          # repeating its last solution): the odometry at 0.3 m/s or more for 5 s carries the
          # boat at least 1.5 m, and a nominal fix spans at least 2.9 m over any such window
          # (zarco_nominal), so one that stays within 0.5 m is frozen. A gap in the odometry
          # (over 0.06 s, three periods) or a boat at rest judges nothing.
          - {rule: frozen, name: gps1_frozen, x: gps1.east_m, y: gps1.north_m,
             reference: odom.vx_mps, min_motion: 0.3, window_s: 5.0, tolerance: 0.5,
             max_age_s: 0.06, heal_s: 1.0, unit: gnss.gps1, permanent_after_s: 30}
          - {rule: frozen, name: gps2_frozen, x: gps2.east_m, y: gps2.north_m,
             reference: odom.vx_mps, min_motion: 0.3, window_s: 5.0, tolerance: 0.5,
             max_age_s: 0.06, heal_s: 1.0, unit: gnss.gps2, permanent_after_s: 30}
          # Two receivers 1 m apart on one boat: more than 3 m between them is a bad fix,
          # and which one is wrong is not known (one of the two is lost).
          - {rule: distance_check, name: gps_disagree, a: gps1, b: gps2, tolerance_m: 3.0,
             max_age_s: 0.3, confirm_s: 0.5, heal_s: 2.0}
      # Heading: a wrong yaw turns every Rotation wrong (6, external 2); compasses near steel
      # piers are disturbed more often (High, 3). Compass against the IMU's own filtered yaw.
      heading:
        severity: 6
        extent: 2
        occurrence: 3
        chi_by_source: {hardware: 2, software: 2}
        resources: [heading]
        feeds: [goto.rotation] # the yaw GoTo's Rotation reads is fused from it
        monitors:
          - {rule: watchdog, name: compass_silent, signal: compass, unit: heading.compass,
             permanent_after_s: 30}
          - {rule: watchdog, name: imu_silent, signal: imu, unit: heading.imu,
             permanent_after_s: 30}
          # A compass that keeps publishing one heading while the gyro says the boat turns:
          # 0.05 rad/s (2.9°/s) for 2 s is at least 5.7° of turn, and a nominal compass spans
          # at least 12° over any such window (zarco_nominal), so one within 1° is frozen.
          # The gyro, not the odometry, is the reference: the odometry's yaw is fused from
          # this compass. A gap in the gyro (over 0.03 s) or a boat not turning judges nothing.
          # A reading stuck with noise on top (the simulator's compass_stuck spans 2.4° over
          # 2 s) is not frozen by this tolerance: compass_vs_imu finds it.
          - {rule: frozen, name: compass_frozen, x: compass.heading_deg, wrap: 360,
             reference: imu.wz_radps, min_motion: 0.05, window_s: 2.0, tolerance: 1.0,
             max_age_s: 0.03, heal_s: 1.0, unit: heading.compass, permanent_after_s: 30}
          # The fusion blends the compass with the gyro's yaw: when the two disagree it cannot
          # tell which is wrong, so the yaw it gives is wrong either way. The episode takes the
          # whole heading resource out (Singular), and Rotation, which reads that yaw, with it.
          - {rule: cross_check, name: compass_vs_imu, a: compass.yaw_from_heading_rad,
             b: imu.yaw_rad, tolerance: 0.26, wrap: 6.283185307179586, max_age_s: 0.2,
             confirm_s: 2.0, heal_s: 2.0, unit: heading, permanent_after_s: 30}
      # The IMU's accelerometer against the odometry's own speed change: AccelerationControl
      # reads it (external, 2), but the fusion leans on GNSS, so a wrong IMU is minor (2); no
      # second IMU (Singular). Nominal missions, wind included, stay within 0.25 m/s^2 of it.
      # Three samples in a row (20 ms at 100 Hz) confirm it, so a stray spike is not a fault.
      inertial:
        severity: 2
        extent: 2
        occurrence: 2
        chi_by_source: {hardware: 2, software: 2}
        feeds: [goto.acceleration_control] # AccelerationControl reads this IMU
        monitors:
          - {rule: cross_check, name: accel_vs_odometry, a: imu.ax_mps2, b: odom.accel_mps2,
             tolerance: 0.5, max_age_s: 0.05, confirm_s: 0.02, heal_s: 1.0}
  communication:
    essential: true
    active: always
    primitives:
      # The ground-station link: the onboard failsafe holds the thrusters when it is lost, so
      # the loss itself is minor (2) but it stops the running skill (external, 2). Wi-Fi under
      # a bridge drops now and then (High, 3). No second link: Singular.
      link:
        severity: 2
        extent: 2
        occurrence: 3
        chi_by_source: {hardware: 2, software: 2}
        monitors:
          - {rule: watchdog, name: heartbeat_lost, signal: heartbeat, factor: 3,
             permanent_after_s: 60}
  energy:
    essential: true
    active: always
    primitives:
      # The pack: one pack, no spare (Singular); a dead pack near a bridge is catastrophic (6)
      # and stops everything (2); packs rarely fail (Very low, 1). The drives cut out under
      # 21 V; below 22 V under load the mission is running on its margin.
      battery:
        severity: 6
        extent: 2
        occurrence: 1
        chi_by_source: {hardware: 2}
        monitors:
          - {rule: floor, name: under_voltage, x: battery.voltage_v, minimum: 22.0,
             heal_s: 10.0, permanent_after_s: 30}
      # The drives: each follows its command or it does not (the driver's feedback); both are
      # needed to steer, so one departing is Singular. Extent 2: GoTo fails with it.
      drives:
        severity: 6
        extent: 2
        occurrence: 2
        chi_by_source: {hardware: 2}
        resources: [drives]
        monitors:
          - {rule: tracking, name: left_departs, command: thrust_cmd.left,
             feedback: thrust_fb.left, tolerance: 0.2, max_age_s: 0.2, confirm_s: 0.5,
             heal_s: 1.0, unit: drives.left}
          - {rule: tracking, name: right_departs, command: thrust_cmd.right,
             feedback: thrust_fb.right, tolerance: 0.2, max_age_s: 0.2, confirm_s: 0.5,
             heal_s: 1.0, unit: drives.right}
          # A weak drive (a fouled propeller) delivers the same fraction of every command, so
          # its absolute departure stays inside 0.2 at small commands and the fault would come
          # and go with the manoeuvre: judged relative to commands of at least 0.3, it stays.
          - {rule: tracking, name: left_weak, command: thrust_cmd.left,
             feedback: thrust_fb.left, tolerance: 0.2, min_command: 0.1, max_age_s: 0.2,
             confirm_s: 1.0, heal_s: 1.0, unit: drives.left}
          - {rule: tracking, name: right_weak, command: thrust_cmd.right,
             feedback: thrust_fb.right, tolerance: 0.2, min_command: 0.1, max_age_s: 0.2,
             confirm_s: 1.0, heal_s: 1.0, unit: drives.right}

# ZZcrit above Zcrit, as MODEL.md's multi-skill cases: one skill at Fatal aborts on its own;
# the sum aborts when several are badly degraded together.
supervisor:
  zcrit: 61
  zzcrit: 100
  zmin: 42
  xcrit: 20
  ycrit: 11
  w: 1
  abort_on_exhausted: false
  threshold_mode: absolute
  reconfig_policy: auto
  settle_s: 10.0
  unknown_policy: hold

model:
  cutpoints: [5, 20, 42, 60]
  timeout_scope: all

detectors:
  goto:
    distance_margin_m: 0.05
    orientation_margin_deg: 1.0
    thrust_tolerance: 0.2
    thrust_min_s: 0.5
    # A P1 rule that lapses for under a second has not recovered: one fault, not a string of
    # them (a lost thruster makes Line flicker at the odometry's resolution).
    heal_s: 1.0
