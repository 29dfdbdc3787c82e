name: bridge_windy
description: The bridge inspection on a gusty day; 7 m/s wind, 0.3 m/s current, choppy water.
summary: >-
  A west-south-westerly of 7 m/s with 2 m/s gusts pushes Zarco downwind and turns it; the
  current is twice the usual and the waves stronger, and one heartbeat in twenty is lost. The
  controller copes: every GoTo reaches its station, no rule fires, no abort.
seed: 11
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
environment:
  current_mps: {east: -0.3, north: 0.05}
  wind: {speed_mps: 7.0, from_deg: 250.0, gust_std_mps: 2.0, gust_tau_s: 6.0}
  waves: {surge_std_n: 3.0, yaw_std_nm: 0.8, tau_s: 3.0}
sensors:
  heartbeat: {loss_prob: 0.05}
