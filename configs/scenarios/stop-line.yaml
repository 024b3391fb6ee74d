# stop-line: CC alone (speed-shaping paper). Cruise at the 40 km/h limit toward a red light,
# stop at the line; the light turns green at 25 s and the ego accelerates back to the limit.
scenario: stop-line
duration_s: 40.0
event_time_from: stop_line.green_after_s    # overshoot/oscillation measured from the switch to green (the re-acceleration)
road: {lanes: 2, lane_width_m: 4.0, length_m: 800.0, speed_limit_mps: 11.11}
stop_line: {enabled: true, x_m: 150.0, red: true, green_after_s: 25.0}
ego:
  lane: 0
  x_m: 0.0
  speed_mps: 11.11
  actuator: {model: first_order, tau_s: 0.5}
vehicles: []
randomization:
  - {key: stop_line.x_m, low: 120.0, high: 200.0}
  - {key: stop_line.green_after_s, low: 22.0, high: 30.0}
  - {key: ego.speed_mps, low: 9.0, high: 11.11}
