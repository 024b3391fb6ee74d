name: benchmark
description: 'The comparison: every agent on every scenario within its scope, randomized
  variants, 100 seeds each (100..199, held out: tuning uses seeds 0..49; the same
  seeds for all agents, so comparisons are paired). The speed-shaping family is longitudinal
  (it keeps its lane and only looks ahead), so it runs on cut-in, stop-line and leader-braking
  only; idm, pd and the AM/joint agents run on all six. PPO and SAC run where models
  were trained (cut-in, leader-braking), 3 training seeds each (models/<algo>-<scenario>-seed<k>.zip,
  2e5 steps each; `av-mpc train --algo A --scenario S --seed K`); the report gives
  every training seed and the mean with a 95 % t interval across the 3 seeds. Reproduce
  with: av-mpc evaluate --experiment benchmark --workers 2

  '
scenarios:
- cut-in
- stop-line
- leader-braking
- lane-change
- rear-approach
- overtaking
randomized: true
agents:
- agent: idm
  label: null
  config: {}
  scenarios: []
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: pd
  label: null
  config: {}
  scenarios: []
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: mpc-no-penalty
  label: null
  config: {}
  scenarios:
  - cut-in
  - stop-line
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: speed-shaping-mpc-constant-slack
  label: null
  config: {}
  scenarios:
  - cut-in
  - stop-line
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: speed-shaping-mpc
  label: null
  config: {}
  scenarios:
  - cut-in
  - stop-line
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: am-mpc
  label: null
  config: {}
  scenarios: []
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: am-mpc-no-actuator
  label: null
  config: {}
  scenarios: []
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: joint-mpc
  label: null
  config: {}
  scenarios: []
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: ppo
  label: ppo-seed0
  config:
    seed: 0
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: ppo
- agent: ppo
  label: ppo-seed1
  config:
    seed: 1
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: ppo
- agent: ppo
  label: ppo-seed2
  config:
    seed: 2
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: ppo
- agent: sac
  label: sac-seed0
  config:
    seed: 0
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: sac
- agent: sac
  label: sac-seed1
  config:
    seed: 1
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: sac
- agent: sac
  label: sac-seed2
  config:
    seed: 2
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: sac
episodes: 100
seed: 100
env: {}
scenario_overrides: {}
trace_seeds: []
sweep: {}
scenario_sweeps: {}
scenario_files: {}
reference: idm
