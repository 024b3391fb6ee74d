name: ood-scenarios
description: 'Generalisation beyond the randomization ranges: the agents of lag-robustness
  (nominal lag, tau 0.5 s, no dead time) on the randomized cut-in, leader-braking
  and rear-approach with one or two scenario parameters swept beyond the ranges the
  randomized variants draw (and so beyond what PPO was trained on); the other ranges
  are still drawn per seed. One in-range value per axis is the reference. Ranges of
  the randomized variants (configs/scenarios/*.yaml): cut-in lane-change time 10.6..11.6
  s, cutter deceleration -1.6..-1.35 m/s^2; leader deceleration -6..-4 m/s^2, leader
  start 30..45 m ahead; rear car speed 22..28 m/s. ppo-dr was trained over tau 0.1..1.0
  s and dead time 0..0.3 s at the in-range scenario parameters. Seeds 100..119 in
  every cell (3480 episodes). The speed-shaping agents solve on the dense+clarabel
  chain (verified against Clarabel in closed loop, benchmarks/backend_closed_loop.py;
  about a fifth of Clarabel''s step time). Reproduce: av-mpc evaluate --experiment
  ood-scenarios --workers 2

  '
scenarios:
- cut-in
- leader-braking
- rear-approach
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
  cells: {}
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
  cells: {}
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
  cells: {}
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
  rear-approach:
    env.vehicles.0.speed_mps:
    - 18.0
    - 25.0
    - 34.0
scenario_files: {}
reference: null
