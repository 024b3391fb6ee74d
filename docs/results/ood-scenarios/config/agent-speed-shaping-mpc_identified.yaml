name: speed-shaping-mpc
mpc:
  horizon_s: 7.0
  n_steps: 30
  a_max_mps2: 1.471
  a_min_mps2: -1.96
  a_s_max_mps2: 0.981
  a_s_min_mps2: -0.981
  u_s_max_mps3: 0.909
  u_s_min_mps3: -1.25
  u_max_mps3: 5.0
  u_min_mps3: -5.0
  v_min_mps: 0.0
  q_diag:
  - 0.002
  - 0.05
  - 1.0
  r: 0.005
  q_a: 600.0
  q_u: 900.0
  backend: fast
  solver: dense+clarabel
reference:
  a_r_mps2: -0.981
  a_accel_mps2: 0.981
  v_bar_stop_mps: 0.1389
  stop_zone_m: 2.0
  stop_margin_m: 0.5
  t_thw_s: 3.3
  t_ttc_s: 0.3
  ds_bar_m: 5.0
  k_s: 0.4
  k_v: 0.35
  d_bar_gap_m: 5.0
  leader_prediction: constant_acceleration
actuator:
  model: identified
  tau_s: 0.5
  dead_time_s: 0.0
  compensate_dead_time: true
sysid:
  step_mps2: 0.5
  settle_steps: 30
  record_steps: 40
  env_id: null
  env_config: null
  seed: 0
  step_mps: 0.5
fallback_max_age_steps: 10
lane_keeping: true
standstill_speed_mps: 0.5
safety:
  emergency_brake: true
actuator_tau_s: null
