"""Policies for the av_mpc_env scenarios: MPC agents, classical and RL baselines.

Agents are created by name with :func:`agents.base.make_agent`; see :func:`available_agents`.
Factories are imported lazily, so ``import agents`` does not load cvxpy or torch.
"""

from agents.base import Agent, AgentStats, available_agents, make_agent, register_agent

# the config dataclasses the factories build (agents.base.AgentEntry.config_class)
_FOLLOWER = "agents.baselines.follower:FollowerConfig"
_SPEED_SHAPING = "agents.speed_shaping.config:SpeedShapingConfig"
_AM = "agents.am_mpc.config:AMConfig"

# Classical baselines
register_agent("idm-follower", "agents.baselines.follower:make_follower", None, _FOLLOWER)
register_agent("idm", "agents.baselines.follower:make_follower", "idm.yaml", _FOLLOWER)
# Reinforcement learning (stable-baselines3; needs the `rl` extra)
register_agent("ppo", "agents.baselines.rl:make_ppo", "ppo.yaml", "agents.baselines.rl:PPOAgentConfig")
register_agent("ppo-dr", "agents.baselines.rl:make_ppo_dr", "ppo-dr.yaml")  # over ppo.yaml: no config_class
register_agent("sac", "agents.baselines.rl:make_sac", "sac.yaml", "agents.baselines.rl:SACAgentConfig")
register_agent("sac-sde", "agents.baselines.rl:make_sac_sde", "sac-sde.yaml")  # over sac.yaml
# Speed-profile-shaping MPC (Mizushima et al., IFAC 2019) and its baselines
register_agent("speed-shaping-mpc", "agents.speed_shaping.agent:make_multiple_slack", "speed-shaping-mpc.yaml",
               _SPEED_SHAPING)
register_agent(
    "speed-shaping-mpc-constant-slack",
    "agents.speed_shaping.agent:make_constant_slack",
    "speed-shaping-mpc-constant-slack.yaml",
    _SPEED_SHAPING,
)
register_agent("mpc-no-penalty", "agents.speed_shaping.agent:make_no_penalty", "mpc-no-penalty.yaml", _SPEED_SHAPING)
register_agent("pd", "agents.speed_shaping.pd:make_pd", "pd.yaml", "agents.speed_shaping.config:PDConfig")
# Alternating-minimization MPC with actuator dynamics (Babu et al., ACC 2019)
register_agent("am-mpc", "agents.am_mpc.agent:make_am_mpc", "am-mpc.yaml", _AM)
register_agent("am-mpc-no-actuator", "agents.am_mpc.agent:make_am_mpc_no_actuator", "am-mpc-no-actuator.yaml", _AM)
register_agent("joint-mpc", "agents.am_mpc.agent:make_joint_mpc", "joint-mpc.yaml", _AM)

__all__ = ["Agent", "AgentStats", "available_agents", "make_agent", "register_agent"]
