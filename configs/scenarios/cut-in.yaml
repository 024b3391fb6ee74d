# cut-in: the speed-shaping paper's experiment (Mizushima et al., IFAC 2019, Sec. 4, Fig. 8-10).
# Ego at 40 km/h toward a red light; its CC target decelerates at -0.981 m/s^2 to stop at the
# line. A vehicle in lane 1, braking at -1.47 m/s^2 to stop 2 m before the line, cuts into the
# ego lane at t = 11.0 s. Stopping 5 m behind it then needs about -1.3 m/s^2 (constant
# deceleration from the moment it overlaps the ego lane): more than the comfort -0.981, less
# than the hard limit -1.96. tests/test_scenarios.py checks that window for the default and
# for the randomized ranges.
scenario: cut-in
duration_s: 30.0
event_time_from: vehicles.0.lane_changes.0.t_s    # overshoot/oscillation measured from the cut-in (follows the randomized draw)
road: {lanes: 2, lane_width_m: 4.0, length_m: 600.0, speed_limit_mps: 11.11}
stop_line: {enabled: true, x_m: 180.0, red: true, green_after_s: null}
ego:
  lane: 0
  x_m: 0.0
  speed_mps: 11.11            # 40 km/h
  actuator: {model: first_order, tau_s: 0.5, dead_time_s: 0.0,
             accel_limits_mps2: [-6.0, 4.0], jerk_limits_mps3: [-50.0, 50.0]}
  steering: {tau_s: 0.1, rate_limit_radps: 1.0}
vehicles:
  - lane: 1                   # the cut-in vehicle
    x_m: 17.0
    speed_mps: 11.11
    stop_at_x_m: 178.0        # front bumper 2 m before the line
    stop_decel_mps2: -1.47
    lane_changes: [{t_s: 11.0, to_lane: 0}]
randomization:
  - {key: vehicles.0.x_m, low: 15.0, high: 19.0}
  - {key: vehicles.0.lane_changes.0.t_s, low: 10.6, high: 11.6}
  - {key: vehicles.0.stop_decel_mps2, low: -1.6, high: -1.35}
  - {key: vehicles.0.stop_at_x_m, low: 176.5, high: 179.0}
