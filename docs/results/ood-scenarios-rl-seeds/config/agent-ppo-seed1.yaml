model_dir: models
seed: 1
device: cpu
env: null
train:
  total_timesteps: 200000
  n_envs: 4
  learning_rate: 0.0003
  n_steps: 512
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  log_std_init: -0.5
  net_arch:
  - 64
  - 64
  torch_threads: 1
model_name: null
domain_randomization: []
