name: ood-scenarios-rl-seeds
description: 'The ood-scenarios cells (cut-in and leader-braking parameters swept
  beyond the randomized variants'' ranges, nominal lag, held-out seeds 100..119 in
  every cell) for PPO and PPO-DR at training seeds 1 and 2: one trained model is one
  sample, and ood-scenarios runs training seed 0 only. The models are the committed
  ones (models/ppo-S-seedK.zip from rl-vs-mpc, models/ppo-dr-S-seedK.zip from lag-robustness-rl-seeds;
  av-mpc train --algo ppo [--config ppo-dr] --scenario S --seed K). Reproduce: av-mpc
  evaluate --experiment ood-scenarios-rl-seeds --workers 2 (1440 episodes).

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
sweep: {}
scenario_sweeps:
  cut-in:
    env.vehicles.0.lane_changes.0.t_s:
    - 9.0
    - 11.1
    - 13.0
    env.vehicles.0.stop_decel_mps2:
    - -1.0
    - -1.47
    - -2.5
  leader-braking:
    env.vehicles.0.timeline.0.accel_mps2:
    - -3.0
    - -5.0
    - -8.0
    env.vehicles.0.x_m:
    - 20.0
    - 37.5
    - 60.0
scenario_files: {}
reference: null
