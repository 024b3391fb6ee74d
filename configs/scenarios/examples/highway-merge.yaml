# highway-merge (example: a scenario from YAML alone, no Python). Three lanes; the ego starts
# in lane 2, which ends 160 m ahead (a vehicle stands there, the end of the merge lane), and is
# asked to merge into lane 1 at 25 m/s through background traffic driven by highway-env's
# IDM/MOBIL (`traffic`). Run it with
#   av-mpc evaluate --scenario configs/scenarios/examples/highway-merge.yaml --agent idm --agent am-mpc
# or register it in code, from any directory:
#   av_mpc_env.register_scenario(av_mpc_env.config_path("scenarios") / "examples" / "highway-merge.yaml")
scenario: highway-merge
duration_s: 20.0
road: {lanes: 3, lane_width_m: 4.0, length_m: 1200.0, speed_limit_mps: 30.0}
ego:
  lane: 2
  x_m: 0.0
  speed_mps: 22.0
  actuator: {model: first_order, tau_s: 0.5}
vehicles:
  - {lane: 2, x_m: 160.0, speed_mps: 0.0}     # the end of the merge lane
traffic:
  count: 6                                     # IDM/MOBIL vehicles in lanes 0-2
  x_range_m: [-60.0, 260.0]
  speed_range_mps: [20.0, 26.0]
  min_spacing_m: 30.0
task: {target_lane: 1, desired_speed_mps: 25.0}
randomization:                                 # the -randomized variant draws these per reset
  - {key: vehicles.0.x_m, low: 130.0, high: 200.0}
  - {key: ego.speed_mps, low: 19.0, high: 25.0}
