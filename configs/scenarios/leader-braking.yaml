# leader-braking (AM paper, Fig. 8): follow a leader at 20 m/s with a 1.5 s time gap (30 m
# bumper to bumper); at 5 s the leader brakes at -6 m/s^2 down to 8 m/s.
scenario: leader-braking
duration_s: 20.0
event_time_from: vehicles.0.timeline.0.t_s    # overshoot/oscillation measured from the leader's braking (follows the randomized draw)
road: {lanes: 2, lane_width_m: 4.0, length_m: 1000.0, speed_limit_mps: 25.0}
ego:
  lane: 0
  x_m: 0.0
  speed_mps: 20.0
  actuator: {model: first_order, tau_s: 0.5}
vehicles:
  - lane: 0
    x_m: 35.0
    speed_mps: 20.0
    timeline: [{t_s: 5.0, accel_mps2: -6.0, until_speed_mps: 8.0}]
task: {desired_speed_mps: 20.0}
randomization:
  - {key: vehicles.0.x_m, low: 30.0, high: 45.0}
  - {key: vehicles.0.timeline.0.t_s, low: 3.0, high: 7.0}
  - {key: vehicles.0.timeline.0.accel_mps2, low: -6.0, high: -4.0}
  - {key: vehicles.0.timeline.0.until_speed_mps, low: 0.0, high: 12.0}
