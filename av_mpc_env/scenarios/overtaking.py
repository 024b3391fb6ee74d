"""overtaking (AM paper): a slow leader ahead in the ego lane; the ego is asked to overtake
through the adjacent lane (``task.target_lane``) and come back (``task.return_lane``), while a
faster vehicle approaches from behind in the passing lane."""

from av_mpc_env.scenarios.base import ScenarioEnv


class OvertakingEnv(ScenarioEnv):
    scenario_name = "overtaking"
