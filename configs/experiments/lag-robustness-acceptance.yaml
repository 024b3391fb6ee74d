name: lag-robustness-acceptance
description: >
  The cells of lag-robustness that its acceptance criteria read, at 20 held-out seeds
  (100..119) per cell, for the two identified MPCs only (a lean check of the identification
  and dead-time compensation; the full grid of every agent is lag-robustness).
  speed-shaping-mpc identified (fits tau and the dead time at reset, plans over the dead time)
  on the randomized cut-in, true tau {0.1 .. 1.0} s x dead time {0 .. 0.3} s (20 cells);
  am-mpc identified in lane (velocity mode, task_lanes corridor) on the randomized
  leader-braking, tau {0.1 .. 0.75} s x dead time {0 .. 0.2} s (12 cells).
  Reproduce: av-mpc evaluate --experiment lag-robustness-acceptance --workers 2
scenarios: [cut-in, leader-braking]
randomized: true
agents:
  - {agent: speed-shaping-mpc, label: speed-shaping-mpc identified, config: {actuator: {model: identified}},
     scenarios: [cut-in]}
  - {agent: am-mpc, label: am-mpc identified, config: {task: {corridor: task_lanes}},
     env: {action: {mode: velocity}}, scenarios: [leader-braking]}
episodes: 20
seed: 100
scenario_sweeps:
  cut-in:
    env.ego.actuator.tau_s: [0.1, 0.25, 0.5, 0.75, 1.0]
    env.ego.actuator.dead_time_s: [0.0, 0.1, 0.2, 0.3]
  leader-braking:
    env.ego.actuator.tau_s: [0.1, 0.25, 0.5, 0.75]
    env.ego.actuator.dead_time_s: [0.0, 0.1, 0.2]
