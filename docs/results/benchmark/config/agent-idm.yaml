accel_max_mps2: 3.0
comfort_decel_mps2: 5.0
time_headway_s: 1.5
min_gap_m: 10.0
delta: 4.0
