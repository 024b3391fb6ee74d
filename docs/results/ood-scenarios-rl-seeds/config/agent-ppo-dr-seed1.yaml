model_name: ppo-dr
domain_randomization:
- key: ego.actuator.tau_s
  low: 0.1
  high: 1.0
- key: ego.actuator.dead_time_s
  low: 0.0
  high: 0.3
seed: 1
