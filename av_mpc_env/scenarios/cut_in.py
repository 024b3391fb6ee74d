"""cut-in: the speed-shaping paper's experiment (Mizushima et al. 2019, Sec. 4, Fig. 8).

Two lanes, a red light ahead. The ego cruises at 40 km/h and, following its CC target, would
stop at the line decelerating at about -0.981 m/s^2. A vehicle in the adjacent lane, itself
braking at -1.47 m/s^2 to stop before the line, changes into the ego lane at a scripted time
(the ego is not told in advance). Stopping 5 m behind it then needs more than the comfort
deceleration (-0.981) and less than the hard limit (-1.96): see ``configs/scenarios/cut-in.yaml``
and ``tests/test_scenarios.py`` for the check of that window.
"""

from av_mpc_env.scenarios.base import ScenarioEnv


class CutInEnv(ScenarioEnv):
    scenario_name = "cut-in"

    def _event_time_s(self) -> float:
        """The cut-in: the first scripted lane change."""
        changes = [c.t_s for v in self.cfg.vehicles for c in v.lane_changes]
        return min(changes) if changes else self.cfg.event_time_s
