# Zarco ASV running the GoTo skill of Leite, Pinto and Matos (2018), section 4.
# Every static factor below is the paper's; each [S] choice is MODEL.md's default.
name: zarco
description: >-
  INESC TEC Zarco autonomous surface vehicle, bridge-inspection mission with one GoTo skill
  (Rotation, Line, Rotation, with AccelerationControl in parallel).

# Recording convention: topic, message type and the fields each signal needs. Field paths are
# attribute paths of the decoded ROS message; "data[0]" indexes an array.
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

tasks:
  - name: inspection
    skills: [goto]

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
        inputs: [odom, goal]
      # Rarely fails; two interchangeable algorithms.
      rotation:
        severity: 2
        extent: 2
        occurrence: 2
        chi_by_source: {hardware: 2, software: 1}
        inputs: [odom, goal]
      # A new feature, cross-checked by several algorithms.
      acceleration_control:
        severity: 6
        extent: 2
        occurrence: 3
        chi_by_source: {hardware: 2, software: 0}
        inputs: [imu]

supervisor:
  zcrit: 61
  zzcrit: 61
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
