# sac-sde: SAC with generalized state-dependent exploration (gSDE; stable-baselines3's
# use_sde) in place of per-step Gaussian action noise (agents/baselines/rl.py). These keys go
# over configs/agents/sac.yaml (same hyperparameters and budget). Train with
#   av-mpc train --algo sac --config sac-sde --scenario leader-braking
# which writes models/sac-sde-leader-braking-seed0.zip. Why it exists: the default SAC on
# leader-braking drives off the road in about half its episodes, steering at its +-1 limits
# (README, RL baselines); with gSDE it stays on the road.
model_name: sac-sde
train:
  use_sde: true
