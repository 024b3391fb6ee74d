name: am-mpc
method: am
dt_s: 0.1
horizon: 50
slack_structure: per_step
slack_blocks: 5
actuator:
  model: first_order
  tau_s: 0.5
  dead_time_s: 0.0
limits:
  v_max_mps: 25.0
  a_min_mps2: -6.0
  a_max_mps2: 4.0
  curvature_max_1pm: 0.15
  yaw_rate_max_radps: 0.5
  yaw_accel_max_radps2: 1.0
cost:
  lateral_y: 0.5
  heading: 20.0
  yaw_rate: 20.0
  yaw_accel: 5.0
  speed: 0.5
  accel: 0.5
  jerk: 0.5
  command_rate: 0.02
  command_step: 0.5
  goal_x: 0.005
  goal_y: 2.0
  goal_heading: 50.0
  goal_accel_mps2: 1.0
  slack: 10000.0
  road_slack: 10000.0
obstacles:
  max_count: 6
  range_m: 70.0
  prediction: constant_acceleration
  margin_long_m: 1.0
  margin_lat_m: 0.3
  headway_s: 0.6
  road_margin_m: 0.0
  stop_margin_m: 0.5
  compact_rows: true
iteration:
  max_iterations: 6
  epsilon: 0.001
  heading_trust_rad: 0.1
  velocity_trust_mps: 3.0
  stop_when_collision_free: false
  lane_change_start: true
  lane_change_trigger_mps2: 1.0
  lane_change_offset_m: 4.0
  solver: fast
  backend: clarabel
  max_solver_iterations: 50
  convergence: step
sysid:
  step_mps: 0.5
  settle_steps: 30
  record_steps: 40
  env_id: null
  env_config: null
  seed: 0
  step_mps2: 0.5
task:
  return_clear_behind_m: 15.0
  return_clear_ahead_m: 30.0
  reached_tolerance_m: 1.0
  corridor: task_lanes
safety:
  emergency_brake: true
