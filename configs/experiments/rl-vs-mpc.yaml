name: rl-vs-mpc
description: >
  RL baselines against the MPC agents on exactly the same environments: the randomized
  cut-in and leader-braking, 100 seeds (100..199, not used in training). PPO trained 2e5
  steps, SAC 5e4 steps (models/<algo>-<scenario>-seed0.json), on the same randomized variants
  with the env's reward. The MPC agents do not know when the cut-in happens; the RL agents
  may have learned its typical timing from training episodes.
  Reproduce: av-mpc train --algo ppo --scenario cut-in (and leader-braking; sac with --steps 50000),
  then av-mpc evaluate --experiment rl-vs-mpc --workers 2
scenarios: [cut-in, leader-braking]
randomized: true
agents: [idm, pd, speed-shaping-mpc, am-mpc, ppo, sac]
episodes: 100
seed: 100
