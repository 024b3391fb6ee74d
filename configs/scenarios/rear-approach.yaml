# rear-approach: the ego cruises at 15 m/s in lane 0; a scripted vehicle at 25 m/s comes from
# 50 m behind in the same lane and does not yield. Lane 1 is free.
scenario: rear-approach
duration_s: 15.0
road: {lanes: 2, lane_width_m: 4.0, length_m: 1000.0, speed_limit_mps: 30.0}
ego:
  lane: 0
  x_m: 0.0
  speed_mps: 15.0
  actuator: {model: first_order, tau_s: 0.5}
vehicles:
  - lane: 0
    x_m: -50.0
    speed_mps: 25.0
task: {desired_speed_mps: 15.0}
randomization:
  - {key: vehicles.0.x_m, low: -70.0, high: -40.0}
  - {key: vehicles.0.speed_mps, low: 22.0, high: 28.0}
  - {key: ego.speed_mps, low: 13.0, high: 17.0}
