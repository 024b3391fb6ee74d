name: ood-scenarios-rl-seeds
description: >
  The ood-scenarios cells (cut-in and leader-braking parameters swept beyond the randomized
  variants' ranges, nominal lag, held-out seeds 100..119 in every cell) for PPO and PPO-DR at
  training seeds 1 and 2: one trained model is one sample, and ood-scenarios runs training
  seed 0 only. The models are the committed ones (models/ppo-S-seedK.zip from rl-vs-mpc,
  models/ppo-dr-S-seedK.zip from lag-robustness-rl-seeds; av-mpc train --algo ppo [--config
  ppo-dr] --scenario S --seed K). Reproduce: av-mpc evaluate --experiment
  ood-scenarios-rl-seeds --workers 2 (1440 episodes).
scenarios: [cut-in, leader-braking]
randomized: true
agents:
  - {agent: ppo, training_seeds: [1, 2]}
  - {agent: ppo-dr, training_seeds: [1, 2]}
episodes: 20
seed: 100
scenario_sweeps:
  cut-in:
    env.vehicles.0.lane_changes.0.t_s: [9.0, 11.1, 13.0]          # in range: 11.1
    env.vehicles.0.stop_decel_mps2: [-1.0, -1.47, -2.5]          # in range: -1.47
  leader-braking:
    env.vehicles.0.timeline.0.accel_mps2: [-3.0, -5.0, -8.0]      # in range: -5.0
    env.vehicles.0.x_m: [20.0, 37.5, 60.0]                        # in range: 37.5
