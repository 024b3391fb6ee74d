name: rl-vs-mpc
description: >
  RL baselines against the MPC agents on exactly the same environments: the randomized
  cut-in and leader-braking, 100 seeds (100..199, used neither in training nor in tuning).
  PPO and SAC, 2e5 steps each, 3 training seeds each (models/<algo>-<scenario>-seed<k>.zip),
  trained on the same randomized variants with the env's reward; the report gives every
  training seed and the mean with a 95 % t interval across the 3 seeds. The MPC agents do
  not know when the cut-in happens; the RL agents may have learned its typical timing from
  training episodes. These rows are a subset of the benchmark's (same agents, seeds, configs).
  Reproduce: av-mpc train --algo A --scenario S --seed K for A in ppo, sac, S in cut-in,
  leader-braking, K in 0, 1, 2 (a run without them prints the commands), then
  av-mpc evaluate --experiment rl-vs-mpc --workers 2
scenarios: [cut-in, leader-braking]
randomized: true
agents:
  - idm
  - pd
  - speed-shaping-mpc
  - am-mpc
  - joint-mpc
  - {agent: ppo, training_seeds: [0, 1, 2]}
  - {agent: sac, training_seeds: [0, 1, 2]}
reference: idm
episodes: 100
seed: 100
