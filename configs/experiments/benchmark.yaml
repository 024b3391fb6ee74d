name: benchmark
description: >
  The comparison: every agent on every scenario within its scope, randomized variants,
  100 seeds each (100..199, held out: tuning uses seeds 0..49; the same seeds for all
  agents, so comparisons are paired). The speed-shaping family is longitudinal
  (it keeps its lane and only looks ahead), so it runs on cut-in, stop-line and
  leader-braking only; idm, pd and the AM/joint agents run on all six. PPO and SAC run where
  models were trained (cut-in, leader-braking), 3 training seeds each (models/<algo>-<scenario>-seed<k>.zip,
  2e5 steps each; `av-mpc train --algo A --scenario S --seed K`); the report gives every
  training seed and the mean with a 95 % t interval across the 3 seeds.
  Reproduce with: av-mpc evaluate --experiment benchmark --workers 2
scenarios: [cut-in, stop-line, leader-braking, lane-change, rear-approach, overtaking]
randomized: true
agents:
  - idm
  - pd
  - {agent: mpc-no-penalty, scenarios: [cut-in, stop-line, leader-braking]}
  - {agent: speed-shaping-mpc-constant-slack, scenarios: [cut-in, stop-line, leader-braking]}
  - {agent: speed-shaping-mpc, scenarios: [cut-in, stop-line, leader-braking]}
  - am-mpc
  - am-mpc-no-actuator
  - joint-mpc
  - {agent: ppo, scenarios: [cut-in, leader-braking], training_seeds: [0, 1, 2]}
  - {agent: sac, scenarios: [cut-in, leader-braking], training_seeds: [0, 1, 2]}
reference: idm
episodes: 100
seed: 100
