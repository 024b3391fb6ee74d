"""rear-approach: a fast scripted vehicle approaches the ego from behind in the ego lane and
does not yield; the ego must keep a safe rear gap (accelerate within limits and/or change
lane). The adjacent lane is free."""

from av_mpc_env.scenarios.base import ScenarioEnv


class RearApproachEnv(ScenarioEnv):
    scenario_name = "rear-approach"
