name: paper-cut-in
description: >
  The speed-shaping paper's experiment (Mizushima et al., IFAC 2019, Sec. 4, Fig. 9-10): the
  ego decelerates from 40 km/h toward a red light when a vehicle braking at -1.47 m/s^2 cuts
  in ahead. PD (eq. 17), MPC without penalty (hard constraints only), MPC with constant slack
  and with multiple slack (proposed). The last agent repeats MPC without penalty with the
  hard deceleration limit tightened to the comfort value -0.981 m/s^2: the paper reports it
  has no solution during the cut-in (see its fallbacks here, its solver_failures in
  summary.json and episodes.csv); as in the paper it then brakes within its hard limit
  (safety.emergency_brake: false), where the other MPC agents would brake at the vehicle's
  full authority (emergency_brakes).
scenarios: [cut-in]
randomized: false
agents:
  - pd
  - mpc-no-penalty
  - speed-shaping-mpc-constant-slack
  - speed-shaping-mpc
  - {agent: mpc-no-penalty, label: mpc-no-penalty-amin-0.981,
     config: {mpc: {a_min_mps2: -0.981}, safety: {emergency_brake: false}}}
episodes: 1
seed: 0
