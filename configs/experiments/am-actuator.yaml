name: am-actuator
description: >
  The AM paper's claim (Babu et al., ACC 2019): with the identified first-order actuator model
  the MPC keeps larger inter-vehicle margins and overshoots its speed less than without one.
  Both agents drive the same lagged ego (velocity commands through a first-order speed lag,
  tau 0.5 s), on the randomized variants of the AM paper's scenarios, 50 seeds each.
scenarios: [lane-change, rear-approach, leader-braking, overtaking]
randomized: true
agents: [am-mpc, am-mpc-no-actuator]
episodes: 50
seed: 0
env:
  action: {mode: velocity}
  ego: {actuator: {model: first_order, tau_s: 0.5}}
