# overtaking (AM paper): a slow leader (12 m/s) 60 m ahead in the ego lane; the ego (20 m/s)
# is asked to overtake through lane 1 and return to lane 0, while a faster vehicle (26 m/s)
# approaches from 100 m behind in the passing lane.
scenario: overtaking
duration_s: 25.0
road: {lanes: 2, lane_width_m: 4.0, length_m: 1200.0, speed_limit_mps: 30.0}
ego:
  lane: 0
  x_m: 0.0
  speed_mps: 20.0
  actuator: {model: first_order, tau_s: 0.5}
vehicles:
  - {lane: 0, x_m: 60.0, speed_mps: 12.0}
  - {lane: 1, x_m: -100.0, speed_mps: 26.0}
task: {target_lane: 1, return_lane: 0, desired_speed_mps: 20.0}
randomization:
  - {key: vehicles.0.x_m, low: 45.0, high: 80.0}
  - {key: vehicles.0.speed_mps, low: 10.0, high: 14.0}
  - {key: vehicles.1.x_m, low: -130.0, high: -80.0}
  - {key: vehicles.1.speed_mps, low: 24.0, high: 28.0}
