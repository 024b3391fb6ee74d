name: lag-robustness-rl-seeds
description: 'The lag-robustness grid (the ego''s lag tau in {0.1 .. 1.0} s x dead
  time {0 .. 0.3} s, 20 cells, held-out seeds 100..119 in each) for PPO and PPO-DR
  at training seeds 1 and 2, on the randomized cut-in and leader-braking: one trained
  model is one sample, and the lag-robustness experiment runs training seed 0 only.
  Reproduce: av-mpc train --algo ppo --config ppo-dr --scenario S --seed K for S in
  cut-in, leader-braking and K in 1, 2 (the models are in models/; `ppo`''s seeds
  1 and 2 are the rl-vs-mpc ones), then av-mpc evaluate --experiment lag-robustness-rl-seeds
  --workers 2 (3200 episodes).

  '
scenarios:
- cut-in
- leader-braking
randomized: true
agents:
- agent: ppo
  label: ppo-seed1
  config:
    seed: 1
  scenarios: []
  env: {}
  cells: {}
  training_seeds: []
  group: ppo
- agent: ppo
  label: ppo-seed2
  config:
    seed: 2
  scenarios: []
  env: {}
  cells: {}
  training_seeds: []
  group: ppo
- agent: ppo-dr
  label: ppo-dr-seed1
  config:
    seed: 1
  scenarios: []
  env: {}
  cells: {}
  training_seeds: []
  group: ppo-dr
- agent: ppo-dr
  label: ppo-dr-seed2
  config:
    seed: 2
  scenarios: []
  env: {}
  cells: {}
  training_seeds: []
  group: ppo-dr
episodes: 20
seed: 100
env: {}
scenario_overrides: {}
trace_seeds: []
sweep:
  env.ego.actuator.tau_s:
  - 0.1
  - 0.25
  - 0.5
  - 0.75
  - 1.0
  env.ego.actuator.dead_time_s:
  - 0.0
  - 0.1
  - 0.2
  - 0.3
scenario_sweeps: {}
scenario_files: {}
reference: null
