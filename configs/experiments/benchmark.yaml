name: benchmark
description: >
  The comparison: every agent on every scenario's randomized variant, 100 seeds each (the
  same seeds for all agents). The speed-shaping family is longitudinal (it keeps its lane),
  so on lane-change and overtaking it does not perform the task. RL agents run only where a
  model was trained (models/<algo>-<scenario>-seed0.zip; train with `av-mpc train`).
  Reproduce with: av-mpc evaluate --experiment benchmark --workers 2
scenarios: [cut-in, stop-line, leader-braking, lane-change, rear-approach, overtaking]
randomized: true
agents:
  - idm
  - pd
  - mpc-no-penalty
  - speed-shaping-mpc-constant-slack
  - speed-shaping-mpc
  - am-mpc
  - am-mpc-no-actuator
  - joint-mpc
  - {agent: ppo, scenarios: [cut-in, leader-braking]}
  - {agent: sac, scenarios: [cut-in, leader-braking]}
episodes: 100
seed: 0
