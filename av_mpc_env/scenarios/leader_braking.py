"""leader-braking (AM paper, Fig. 8): the ego follows a leader at about 20 m/s with a
time-headway gap; the leader brakes abruptly (-6 m/s^2) to a lower speed or to a stop."""

from av_mpc_env.scenarios.base import ScenarioEnv


class LeaderBrakingEnv(ScenarioEnv):
    scenario_name = "leader-braking"

    def _event_time_s(self) -> float:
        """The leader's first braking segment."""
        brakes = [s.t_s for v in self.cfg.vehicles for s in v.timeline if s.accel_mps2 < 0]
        return min(brakes) if brakes else self.cfg.event_time_s
