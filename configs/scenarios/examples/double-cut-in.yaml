# double-cut-in (example: a scenario from YAML alone, no Python). Two lanes, no stop line; the
# ego cruises at 20 m/s while two slower vehicles from the adjacent lane cut in ahead of it,
# one after the other (at 4 s and 10 s), each closer than a comfortable time gap.
#   av-mpc evaluate --scenario configs/scenarios/examples/double-cut-in.yaml --agent idm --agent am-mpc
scenario: double-cut-in
duration_s: 20.0
event_time_from: vehicles.0.lane_changes.0.t_s  # overshoot/oscillation measured from the first cut-in (its drawn time)
road: {lanes: 2, lane_width_m: 4.0, length_m: 1000.0, speed_limit_mps: 25.0}
ego:
  lane: 0
  x_m: 0.0
  speed_mps: 20.0
  actuator: {model: first_order, tau_s: 0.5}
vehicles:
  - lane: 1                                    # first cut-in
    x_m: 30.0
    speed_mps: 18.0
    lane_changes: [{t_s: 4.0, to_lane: 0}]
  - lane: 1                                    # second cut-in, slower
    x_m: 150.0
    speed_mps: 14.0
    lane_changes: [{t_s: 10.0, to_lane: 0}]
task: {desired_speed_mps: 20.0}
randomization:
  - {key: vehicles.0.x_m, low: 25.0, high: 40.0}
  - {key: vehicles.0.lane_changes.0.t_s, low: 3.5, high: 5.0}
  - {key: vehicles.1.x_m, low: 130.0, high: 170.0}
  - {key: vehicles.1.lane_changes.0.t_s, low: 9.0, high: 11.0}
