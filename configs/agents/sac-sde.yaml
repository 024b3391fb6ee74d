# sac-sde: SAC with generalized state-dependent exploration (gSDE; stable-baselines3's
# use_sde) in place of per-step Gaussian action noise (agents/baselines/rl.py). These keys go
# over configs/agents/sac.yaml (same hyperparameters and budget). Train with
#   av-mpc train --algo sac --config sac-sde --scenario leader-braking --seed K
# which writes models/sac-sde-leader-braking-seed<K>.zip (not in the repository; no shipped
# experiment uses it). Tried because the default SAC on leader-braking steers at its limits
# and leaves the road: with gSDE training seed 0 stays on it, seeds 1 and 2 do not do better
# than the default SAC overall (README, RL baselines).
model_name: sac-sde
seed: 0                       # training seed of the model to load (an experiment's training_seeds sets it)
train:
  use_sde: true
