# Joint-MPC baseline: the same model, costs, constraints and tolerance as am-mpc, but both
# controls optimized at once by sequential convex programming (trust regions on both), with
# the first-order actuator model identified from a step response of the env.
# [paper] dt, horizon, v_max, a_min, a_max, range_m; everything else is [ours].
name: joint-mpc
method: joint              # joint SCP baseline: v_c and theta_dd together
dt_s: 0.1                  # [paper] MPC step [s]
horizon: 50                # [paper] N
slack_structure: per_step  # per_step [paper] | per_family [ours]: one slack per family over the horizon
                           # | per_block [ours]: one per family and block of slack_blocks steps
slack_blocks: 5            # blocks of per_block (10 steps = 1 s each at N = 50)
actuator:
  model: identified        # none | first_order | identified (fit tau, dead time at first reset)
  tau_s: 0.5               # used by first_order, and by identified when no env is available
  dead_time_s: 0.0
limits:
  v_max_mps: 25.0          # [paper]
  a_min_mps2: -6.0         # [paper]
  a_max_mps2: 4.0          # [paper]
  curvature_max_1pm: 0.15  # |theta_d| <= kappa v (highway-env bicycle at 45 deg: 0.18 1/m)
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
  command_step: 0.5        # ((v_c[0] - last command) / dt)^2: the lag turns a command step into an acceleration step (tuned on seeds 0-9)
  goal_x: 0.005            # eq. (8)
  goal_y: 2.0              # eq. (8)
  goal_heading: 50.0       # eq. (8)
  goal_accel_mps2: 1.0
  slack: 10000.0           # w_theta = w_v
  road_slack: 10000.0
obstacles:
  max_count: 6
  range_m: 70.0            # [paper] perception range
  prediction: constant_acceleration  # from the observed speed and realised acceleration, until stop; or constant_velocity
  margin_long_m: 1.0
  margin_lat_m: 0.3
  headway_s: 0.6
  road_margin_m: 0.0
  stop_margin_m: 0.5       # front bumper this far behind a red stop line
iteration:
  max_iterations: 6
  epsilon: 0.001           # relative change of both layer costs
  heading_trust_rad: 0.1
  velocity_trust_mps: 3.0  # joint only
  stop_when_collision_free: false  # true: also stop once collision free (paper's loop clause)
  lane_change_start: true  # [ours] braking/accelerating harder than the trigger: also solve from a lane-change guess, keep the lower J
  lane_change_trigger_mps2: 1.0
  lane_change_offset_m: 4.0  # one lane width
  solver: fast             # fast (persistent QP, agents.qp) | cvxpy (problem.solve, checks)
  backend: clarabel        # clarabel | piqp | dense | dense+clarabel | piqp+clarabel
  max_solver_iterations: 50
sysid:
  step_mps: 0.5
  settle_steps: 30
  record_steps: 40
  env_id: null             # env to copy for identification; null: info["env_id"] if given
  env_config: null
  seed: 0
task:
  return_clear_behind_m: 15.0
  return_clear_ahead_m: 30.0
  reached_tolerance_m: 1.0
  corridor: road           # road (all lanes) | task_lanes (current, target, return lanes only)
safety:
  emergency_brake: true    # no solution, no usable fallback plan: brake at the action space's minimum, keep the lane (agents/safety.py)
