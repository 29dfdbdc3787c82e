# Clearpath Husky A200 on an outdoor drive (robot_localization's test1.bag): one GNSS receiver,
# one IMU and the wheel odometry of the velocity controller, and no mission events, so every
# skill runs over the whole recording (active: always). The factors follow the paper's method
# (section 3.2), each choice justified beside it; every threshold has its physical reason. The
# task's Fault Supervision runs Figure 5 over the sum S of the two skills (MODEL.md, multi-skill).
#
# A silence is not taken for safety: the GNSS watchdog turns a fix that stops into a fault, a
# fix that keeps coming but stops moving while the wheels drive is a fault too, and every
# other rule marks its primitive UNKNOWN wherever an input is more than three periods
# old. A topic the recording never had is missing data (UNKNOWN), not a silence.
name: husky
description: >-
  Clearpath Husky A200 (skid-steer UGV, about 50 kg, top speed 1.0 m/s), outdoor GNSS drive:
  Localization (the GNSS fix, and the yaw rate of the IMU against the wheel odometry) and Drive
  (the speed the wheel odometry measures against the rated top speed). Topic names are those
  of robot_localization's test1.bag.

signals:
  gps:
    topic: /fix
    type: sensor_msgs/msg/NavSatFix
    period_s: 0.4 # 2.5 Hz receiver
    fields: {lat_deg: latitude, lon_deg: longitude, alt_m: altitude, status: status.status}
  imu:
    topic: /imu/data
    type: sensor_msgs/msg/Imu
    period_s: 0.0333 # 30 Hz
    # The IMU is mounted with its y axis up (gravity reads +9.8 m/s² on linear_acceleration.y
    # at rest, about 0 on z), so the yaw rate is angular_velocity.y: it matches the odometry's
    # yaw rate with a gain of 1.01 (correlation 0.87), while angular_velocity.z does not
    # (correlation -0.01). Its orientation quaternion is not planar, so no yaw_rad from it.
    fields: {wz_radps: angular_velocity.y}
  odom:
    topic: /husky_velocity_controller/odom
    type: nav_msgs/msg/Odometry
    period_s: 0.1 # 10 Hz
    fields: {vx_mps: twist.twist.linear.x, wz_radps: twist.twist.angular.z}

# Units that stand in for each other; chi of a fault follows how many are still healthy. The
# GNSS receiver and the drive train have no second unit.
resources:
  yaw_rate:
    units: [imu, odom]
    need: 1 # robot_localization's filter keeps the heading from either the gyro or the wheels

tasks:
  - name: outdoor_drive
    skills: [localization, drive]

skills:
  localization:
    essential: true
    active: always
    primitives:
      # The absolute position. A wrong fix walks the fused pose off the path, so it propagates
      # to navigation, the paper's own example of an external fault (2). A 50 kg robot at
      # 1 m/s off its path costs about what the drive is worth, not orders of magnitude more:
      # Minor (2). A standalone single-frequency receiver's solution jumps now and then
      # (multipath, re-convergence; test1.bag has such jumps): High (3). One receiver, but the
      # filter dead-reckons on the IMU and the wheels through a GNSS fault, so the pose stays
      # available with loss of quality: Eminent (1). Intermittent 4×(1+3) = 16 (Medium),
      # permanent 4×(1+6) = 28 (Weak).
      gnss:
        severity: 2
        extent: 2
        occurrence: 3
        chi_by_source: {hardware: 1, software: 1}
        monitors:
          # The receiver stops: three epochs (1.2 s) without a fix.
          - {rule: watchdog, name: fix_silent, signal: gps, permanent_after_s: 30}
          # NavSatFix status -1 is STATUS_NO_FIX.
          - {rule: limit, name: no_fix, x: gps.status, lo: 0, confirm_s: 1.0, heal_s: 1.0,
             permanent_after_s: 30}
          # The robot cannot rise or sink faster than it drives: 1.0 m/s at most, even
          # straight up, so 0.4 m per 0.4 s epoch. This receiver's altitude (0.1 m steps) also
          # wanders between epochs: outside its collapse (40-61 s in test1.bag) its largest
          # step is 0.8 m (2.0 m/s, at 73 s). A step over 0.8 m in one epoch is the vertical
          # solution jumping: 2.1 m/s, over twice the top speed (0.8 m over the shortest epoch,
          # 0.388 s, is 2.06 m/s; 0.9 m over the longest, 0.412 s, is 2.18 m/s). One jump is
          # one sample (confirm 0); the altitude is trusted again after 5 s (12 epochs)
          # without one.
          - {rule: rate, name: altitude_jump, x: gps.alt_m, max_rate: 2.1, heal_s: 5.0}
          # The same for the position, east and north: 5 m/s is five times the top speed and
          # above this receiver's epoch-to-epoch noise (at most 2.8 m/s north in test1.bag).
          - {rule: rate, name: north_jump, x: gps.north_m, max_rate: 5.0, heal_s: 5.0}
          - {rule: rate, name: east_jump, x: gps.east_m, max_rate: 5.0, heal_s: 5.0}
          # A fix that keeps coming but stands still while the wheels drive (a receiver or a
          # driver repeating its last solution) is seen by none of the rules above until it
          # jumps back. Wheels at 0.3 m/s or more for 5 s carry the robot at least 1.5 m; on
          # test1.bag the fix spans at least 1.87 m over any such window, so one that stays
          # within 0.5 m (its bounding box's diagonal) is frozen. A gap in the odometry
          # (over 0.3 s, three periods) or a robot standing still judges nothing.
          - {rule: frozen, name: fix_frozen, x: gps.east_m, y: gps.north_m,
             reference: odom.vx_mps, min_motion: 0.3, window_s: 5.0, tolerance: 0.5,
             max_age_s: 0.3, heal_s: 1.0, permanent_after_s: 30}
      # The yaw rate: the gyro against the wheels. A wrong yaw rate turns the fused heading,
      # which every later position inherits (external, 2); the heading drifts rather than
      # jumps, so Minor (2). Skid-steer wheels slip in turns, but on this drive the two agree
      # (gain 1.01) and differ by more than 0.1 rad/s only in spells under 1 s as turns start
      # and end: Low (2). The filter keeps the heading from either source, and a disagreement
      # does not say which one is wrong: one of the two is lost, Eminent: 4×(1+2) = 12
      # (Medium).
      heading_rate:
        severity: 2
        extent: 2
        occurrence: 2
        chi_by_source: {hardware: 2, software: 2}
        resources: [yaw_rate]
        monitors:
          # 0.2 rad/s (11°/s) held for 1 s is 11° of heading lost in a second. In this
          # drive's turns the two never differ by 0.1 rad/s for a full second (peaks of
          # 0.39 rad/s last under 0.5 s), so twice that, held, is beyond wheel slip. The gyro
          # (held at most 0.1 s, three IMU periods) is compared at each odometry sample.
          - {rule: cross_check, name: gyro_vs_wheels, a: odom.wz_radps, b: imu.wz_radps,
             tolerance: 0.2, max_age_s: 0.1, confirm_s: 1.0, heal_s: 1.0}
  drive:
    essential: true
    active: always
    primitives:
      # The speed limit: Clearpath rates the Husky at 1.0 m/s, and the velocity controller
      # caps its command there (this drive cruises at 1.00 m/s, 1.017 at most). Wheels over
      # 1.1 m/s for half a second mean the speed is no longer controlled (runaway, slipping
      # wheels or a wrong encoder): a 50 kg robot out of speed control near people is
      # Catastrophic (6), and everything downstream moves with it (external, 2); the
      # controller's limit rarely fails (Very low, 1). One drive train: Singular (2).
      # Intermittent 12×(2+1) = 36 (Weak), permanent after 10 s 12×(2+2) = 48 (Serious).
      speed:
        severity: 6
        extent: 2
        occurrence: 1
        chi_by_source: {hardware: 2, software: 2}
        monitors:
          - {rule: limit, name: over_speed, x: odom.vx_mps, lo: -1.1, hi: 1.1, confirm_s: 0.5,
             heal_s: 1.0, permanent_after_s: 10}

# ZZcrit above Zcrit, as MODEL.md's multi-skill cases: one skill at Fatal aborts on its own;
# the sum aborts when both are badly degraded together. With these factors no skill reaches
# Fatal (the worst is 48, a permanent over-speed) and S tops at 28 + 48 = 76, so the replay
# never aborts: it enters Fault Mode above 20 and asks for a reconfiguration above 42.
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
