model_dir: models
seed: 2
device: cpu
env: null
train:
  total_timesteps: 200000
  n_envs: 4
  learning_rate: 0.0003
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  net_arch:
  - 256
  - 256
  torch_threads: 1
  target_entropy: auto
  use_sde: false
model_name: null
domain_randomization: []
