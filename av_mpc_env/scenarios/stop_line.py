"""stop-line: CC alone (speed-shaping paper). The ego cruises at the speed limit toward a red
light, stops at the line, and, when ``stop_line.green_after_s`` is set, accelerates back to the
limit once the light turns green."""

from av_mpc_env.scenarios.base import ScenarioEnv


class StopLineEnv(ScenarioEnv):
    scenario_name = "stop-line"

    def _event_time_s(self) -> float:
        """The switch to green (overshoot of the re-acceleration), else the config value."""
        g = self.cfg.stop_line.green_after_s
        return self.cfg.event_time_s if g is None else g
