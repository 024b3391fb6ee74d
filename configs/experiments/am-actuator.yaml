name: am-actuator
description: >
  The AM paper's claim (Babu et al., ACC 2019): with the identified first-order actuator model
  the MPC keeps larger inter-vehicle margins and overshoots its speed less than without one.
  Both agents drive the same lagged ego (velocity commands through a first-order speed lag,
  tau 0.5 s), on the randomized variants of the AM paper's scenarios, 50 seeds each.
  With the whole road as corridor the two agents can choose different manoeuvres (e.g. brake
  vs. swerve when the leader brakes); the "in lane" columns restrict both to the task's lanes
  (task.corridor: task_lanes) on leader-braking and rear-approach, so that both must brake or
  accelerate in their lane and the comparison is between like manoeuvres.
scenarios: [lane-change, rear-approach, leader-braking, overtaking]
randomized: true
agents:
  - am-mpc
  - am-mpc-no-actuator
  - {agent: am-mpc, label: am-mpc in lane, config: {task: {corridor: task_lanes}},
     scenarios: [leader-braking, rear-approach]}
  - {agent: am-mpc-no-actuator, label: am-mpc-no-actuator in lane,
     config: {task: {corridor: task_lanes}}, scenarios: [leader-braking, rear-approach]}
episodes: 50
seed: 100
env:
  action: {mode: velocity}
  ego: {actuator: {model: first_order, tau_s: 0.5}}
