# idm: highway-env's IDM constants (IDMVehicle) on the ego, through the same action space as
# every other agent: a = 3 m/s^2, b = 5 m/s^2, T = 1.5 s, s0 = 10 m (5 m + a car length),
# delta = 4. Lane changes by gap acceptance toward the task lane (agents/baselines/follower.py).
accel_max_mps2: 3.0
comfort_decel_mps2: 5.0
time_headway_s: 1.5
min_gap_m: 10.0
delta: 4.0
