# ppo: stable-baselines3 PPO (MlpPolicy) on the `kinematics` observation (agents/baselines/rl.py).
# Evaluation (`make_agent("ppo")`) loads <model_dir>/ppo-<scenario>-seed<seed>.zip at reset;
# train one with `av-mpc train --algo ppo --scenario cut-in`. `train` holds SB3's PPO
# hyperparameters and the default budget; `env` optional training env overrides (e.g.
# `reward: {collision: 20.0}`), stored in the model's JSON sidecar.
model_dir: models
seed: 0
device: cpu
env: null
train:
  total_timesteps: 200000     # default budget [env steps]
  n_envs: 4                   # DummyVecEnv (sequential); rollout = n_steps * n_envs = 2048
  learning_rate: 3.0e-4
  n_steps: 512
  batch_size: 64
  n_epochs: 10
  gamma: 0.99                 # 10 Hz decisions: ~10 s horizon
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  log_std_init: -0.5          # initial action std 0.61 (of the [-1, 1] range)
  net_arch: [64, 64]
  torch_threads: 1
