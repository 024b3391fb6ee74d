name: lag-robustness
description: 'Actuator-lag robustness: every agent on the randomized cut-in, leader-braking
  and lane-change with the ego''s true lag tau in {0.1 .. 1.0} s and a dead time in
  {0 .. 0.3} s (20 cells), the same 20 held-out seeds (100..119) in every cell. "nominal"
  agents assume tau 0.5 s and no dead time; "identified" agents fit tau and the dead
  time at reset on a copy of the env (agents/actuator_id.py); the speed-shaping MPC
  then also plans over the dead time. The speed-shaping family, PD, IDM and PPO drive
  the acceleration-mode ego (acceleration commands through the lag); the AM agents
  command speeds (velocity mode: the lag acts on the speed, the AM paper''s setting,
  as in am-actuator) and keep to the task''s lanes (task_lanes), so that they must
  brake rather than swerve. The AM agents cost 3-5x an episode of the others, so they
  run 6 of the 20 cells (tau {0.1, 0.5, 1.0} s x dead time {0, 0.2} s, `cells:`);
  am-mpc''s acceptance cells are in lag-robustness-acceptance. The speed-shaping family
  and PD are longitudinal: they do not run on lane-change. PPO and PPO-DR run where
  a model was trained (models/<name>-<scenario>-seed0.zip): `ppo` at the nominal lag,
  `ppo-dr` with tau and the dead time drawn per training episode over the grid''s
  ranges (configs/agents/ppo-dr.yaml; av-mpc train --algo ppo --config ppo-dr --scenario
  cut-in). The speed-shaping agents solve on the dense+clarabel chain (verified against
  Clarabel in closed loop, benchmarks/backend_closed_loop.py; about a fifth of Clarabel''s
  step time). Reproduce: av-mpc evaluate --experiment lag-robustness --workers 2 (6280
  episodes; `--episodes 2` for a quick look: 628).

  '
scenarios:
- cut-in
- leader-braking
- lane-change
randomized: true
agents:
- agent: speed-shaping-mpc
  label: speed-shaping-mpc nominal
  config:
    mpc:
      solver: dense+clarabel
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: speed-shaping-mpc
  label: speed-shaping-mpc identified
  config:
    actuator:
      model: identified
    mpc:
      solver: dense+clarabel
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: am-mpc
  label: am-mpc nominal
  config:
    actuator:
      model: first_order
    task:
      corridor: task_lanes
  scenarios: []
  env:
    action:
      mode: velocity
  cells:
    env.ego.actuator.tau_s:
    - 0.1
    - 0.5
    - 1.0
    env.ego.actuator.dead_time_s:
    - 0.0
    - 0.2
  training_seeds: []
  group: null
- agent: am-mpc
  label: am-mpc identified
  config:
    task:
      corridor: task_lanes
  scenarios: []
  env:
    action:
      mode: velocity
  cells:
    env.ego.actuator.tau_s:
    - 0.1
    - 0.5
    - 1.0
    env.ego.actuator.dead_time_s:
    - 0.0
    - 0.2
  training_seeds: []
  group: null
- agent: joint-mpc
  label: joint-mpc identified
  config:
    task:
      corridor: task_lanes
  scenarios: []
  env:
    action:
      mode: velocity
  cells:
    env.ego.actuator.tau_s:
    - 0.1
    - 0.5
    - 1.0
    env.ego.actuator.dead_time_s:
    - 0.0
    - 0.2
  training_seeds: []
  group: null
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
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: ppo
  label: null
  config: {}
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: null
- agent: ppo-dr
  label: null
  config: {}
  scenarios:
  - cut-in
  - leader-braking
  env: {}
  cells: {}
  training_seeds: []
  group: null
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
