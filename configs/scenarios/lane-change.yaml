# lane-change with rear approach (AM paper, Fig. 6-7): three lanes; the ego (lane 1, 20 m/s)
# is asked to move to lane 2, where a vehicle at 27 m/s comes from 40 m behind and enters the
# collision range during the manoeuvre.
scenario: lane-change
duration_s: 15.0
road: {lanes: 3, lane_width_m: 4.0, length_m: 1000.0, speed_limit_mps: 30.0}
ego:
  lane: 1
  x_m: 0.0
  speed_mps: 20.0
  actuator: {model: first_order, tau_s: 0.5}
vehicles:
  - lane: 2
    x_m: -40.0
    speed_mps: 27.0
task: {target_lane: 2, desired_speed_mps: 20.0}
randomization:
  - {key: vehicles.0.x_m, low: -60.0, high: -25.0}
  - {key: vehicles.0.speed_mps, low: 24.0, high: 30.0}
  - {key: ego.speed_mps, low: 17.0, high: 22.0}
