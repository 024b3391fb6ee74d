# PD baseline of the speed-shaping paper, eq. (17), on the same CC/ACC reference.
name: pd
k_p: 4.0                  # Table 1
k_d: 0.1
horizon_s: 7.0            # reference grid (same as the MPC)
n_steps: 30
reference:
  a_r_mps2: -0.981         # CC constant deceleration to the stop line, eq. (3)-(4)
  a_accel_mps2: 0.981      # CC acceleration to the cruise speed (not given in the paper)
  v_bar_stop_mps: 0.1389   # 0.5 km/h velocity limit at the stop line while red
  stop_zone_m: 2.0
  stop_margin_m: 0.5       # target stop point behind the distance limit (not in the paper)
  t_thw_s: 3.3             # ACC, eq. (5)
  t_ttc_s: 0.3
  ds_bar_m: 5.0
  k_s: 0.4                 # ACC, eq. (6)
  k_v: 0.35
  d_bar_gap_m: 5.0         # d_bar_acc: 5 m behind the leader's rear bumper
  leader_prediction: constant_acceleration   # or constant_velocity
actuator_tau_s: 0.5         # lag of the ego's acceleration actuator to compensate; 0 disables
lane_keeping: true
