scenario: leader-braking
simulation_frequency: 50
policy_frequency: 10
duration_s: 20.0
event_time_s: 0.0
event_time_from: vehicles.0.timeline.0.t_s
road:
  lanes: 2
  lane_width_m: 4.0
  length_m: 1000.0
  speed_limit_mps: 25.0
stop_line:
  enabled: false
  x_m: 200.0
  red: true
  green_after_s: null
ego:
  lane: 0
  x_m: 0.0
  speed_mps: 20.0
  actuator:
    model: first_order
    tau_s: 0.5
    dead_time_s: 0.0
    accel_limits_mps2:
    - -6.0
    - 4.0
    jerk_limits_mps3:
    - -50.0
    - 50.0
    speed_loop_gain_1ps: 1.0
  steering:
    tau_s: 0.1
    rate_limit_radps: 1.0
vehicles:
- lane: 0
  x_m: 35.0
  speed_mps: 20.0
  timeline:
  - t_s: 5.0
    accel_mps2: -6.0
    until_speed_mps: 8.0
  lane_changes: []
  stop_at_x_m: null
  stop_decel_mps2: -1.47
  actuator:
    model: ideal
    tau_s: 0.5
    dead_time_s: 0.0
    accel_limits_mps2:
    - -6.0
    - 4.0
    jerk_limits_mps3:
    - -50.0
    - 50.0
    speed_loop_gain_1ps: 1.0
traffic:
  count: 0
  x_range_m:
  - -100.0
  - 300.0
  speed_range_mps:
  - 15.0
  - 25.0
  min_spacing_m: 25.0
  actuator:
    model: ideal
    tau_s: 0.5
    dead_time_s: 0.0
    accel_limits_mps2:
    - -6.0
    - 4.0
    jerk_limits_mps3:
    - -50.0
    - 50.0
    speed_loop_gain_1ps: 1.0
action:
  mode: acceleration
  lateral: true
  accel_range_mps2:
  - -6.0
  - 4.0
  speed_range_mps:
  - 0.0
  - 30.0
  max_steering_rad: 0.785
observation:
  type: kinematics
  vehicles_count: 8
  perception_range_m: 150.0
metrics:
  comfort_accel_mps2:
  - -0.981
  - 0.981
  comfort_jerk_mps3:
  - -1.25
  - 0.909
  hard_accel_mps2:
  - -1.96
  - 1.471
  gap_cap_m: 200.0
  ttc_cap_s: 100.0
  sign_change_deadband_mps2: 0.05
  overshoot_min_step_mps: 0.5
  trace: true
reward:
  speed: 0.1
  collision: 10.0
  comfort: 0.05
  jerk: 0.01
  overrun: 1.0
  offroad: 5.0
  lane: 0.05
  band_samples: last
task:
  target_lane: null
  return_lane: null
  desired_speed_mps: 20.0
randomized: true
randomization:
- key: vehicles.0.x_m
  low: 30.0
  high: 45.0
  integer: false
- key: vehicles.0.timeline.0.t_s
  low: 3.0
  high: 7.0
  integer: false
- key: vehicles.0.timeline.0.accel_mps2
  low: -6.0
  high: -4.0
  integer: false
- key: vehicles.0.timeline.0.until_speed_mps
  low: 0.0
  high: 12.0
  integer: false
render:
  screen_width: 900
  screen_height: 200
  scaling: 6.0
  centering_position:
  - 0.35
  - 0.5
