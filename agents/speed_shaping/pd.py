"""PD baseline of the speed-shaping paper, eq. (17).

Same upper-level controller as the MPC (CC + ACC + combination, :func:`build_reference`, with
the MPC's comfort envelope ``a_s_min_mps2`` / ``u_s_min_mps3``, whose defaults are
:class:`~agents.speed_shaping.config.MPCConfig`'s); the target acceleration used is the
current one, ``a_t[0]``. With the measured realised
acceleration ``a`` and the decision period ``dt``:

    e[k] = a_t[k] - a[k],     u[k] = K_P e[k] + K_D (e[k] - e[k-1]) / dt        (17)

``u`` is a jerk [m/s^3]; integrating it over one decision gives the acceleration wanted at the
next decision, ``a + u dt``, which is lag-compensated for the actuator exactly as for the MPC
(:func:`~agents.speed_shaping.actuation.lag_compensated_command`). There are no constraints:
the paper's point is that PD exceeds the hard acceleration limit. ``e[-1] = e[0]`` (no
derivative kick on the first decision).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import AgentStats, action_scale_for, require_acceleration_mode
from agents.speed_shaping.actuation import lag_compensated_command, to_env_action
from agents.speed_shaping.config import PDConfig
from agents.speed_shaping.reference import build_reference, time_grid
from av_mpc_env.action_scale import ActionScale
from av_mpc_env.config import from_dict
from av_mpc_env.scene import SceneView, require_scene_space


class PDAgent:
    """Eq. (17) on the combined CC/ACC target acceleration."""

    observation = "scene"
    action_modes = ("acceleration",)  # it plans accelerations (checked before a run and at reset)

    def __init__(self, cfg: PDConfig) -> None:
        self.cfg, self.name = cfg, cfg.name
        self.t_grid = time_grid(cfg.horizon_s, cfg.n_steps)
        self.scale: ActionScale | None = None
        self.dt = 0.1
        self._e_prev: float | None = None

    def reset(self, observation_space: gym.Space, action_space: gym.Space, info: dict) -> None:
        require_scene_space(observation_space, self.name)
        self.scale = action_scale_for(action_space, info)
        require_acceleration_mode(self.scale, self.name)
        self.dt = float(info.get("dt_s", 0.1))
        self._e_prev = None

    def jerk(self, a_target: float, a: float) -> float:
        """Eq. (17): jerk [m/s^3] from the target and measured acceleration [m/s^2]."""
        e = a_target - a
        e_prev = e if self._e_prev is None else self._e_prev
        self._e_prev = e
        return self.cfg.k_p * e + self.cfg.k_d * (e - e_prev) / self.dt

    def act(self, obs: Any) -> np.ndarray:
        assert self.scale is not None, "call reset() first"
        view = SceneView(obs)
        ref = build_reference(view, self.t_grid, self.cfg.reference, self.cfg.a_s_min_mps2, self.cfg.u_s_min_mps3)
        a = view.ego("accel_mps2")
        u = self.jerk(float(ref.a_t[0]), a)
        accel_cmd = lag_compensated_command(a, a + u * self.dt, self.dt, self.cfg.actuator_tau_s)
        return to_env_action(view, self.scale, accel_cmd, self.cfg.lane_keeping)

    def stats(self) -> AgentStats:
        """No solver, no fallbacks: all counters 0; the actuator tau it compensates."""
        return AgentStats(actuator_tau_s=self.cfg.actuator_tau_s)


def make_pd(config: dict[str, Any] | None = None) -> PDAgent:
    """Factory for the registry name ``pd``."""
    return PDAgent(from_dict(PDConfig, dict(config or {}), "pd config"))
