"""lane-change with rear approach (AM paper, Fig. 6-7): three lanes; the ego is asked
(``task.target_lane``) to move to the adjacent lane while a vehicle in that lane comes from
behind at a clearly higher speed and enters the collision range during the manoeuvre."""

from av_mpc_env.scenarios.base import ScenarioEnv


class LaneChangeEnv(ScenarioEnv):
    scenario_name = "lane-change"
