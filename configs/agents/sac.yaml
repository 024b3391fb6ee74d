# sac: stable-baselines3 SAC (MlpPolicy) on the `kinematics` observation (agents/baselines/rl.py).
# Evaluation (`make_agent("sac")`) loads <model_dir>/sac-<scenario>-seed<seed>.zip at reset;
# train one with `av-mpc train --algo sac --scenario cut-in`. `train` holds SB3's SAC
# hyperparameters and the default budget; `env` optional training env overrides.
model_dir: models
seed: 0
device: cpu
env: null
train:
  total_timesteps: 200000     # default budget [env steps]
  n_envs: 4                   # DummyVecEnv; one gradient step per 4 env steps (replay ratio 1/4)
  learning_rate: 3.0e-4
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1               # [vec-env steps] = 4 transitions with n_envs 4
  gradient_steps: 1           # benchmarks/rl_speed.py once measured 225 steps/s idle; full 2e5-step runs since: 82-88 steps/s
                              # with a core to itself (~40 min), 52 each with 3 runs on 2 cores (README, RL baselines)
  ent_coef: auto
  net_arch: [256, 256]
  torch_threads: 1
