"""The reward of a decision step: its terms (:func:`reward_terms`) and their weighted sum
(:func:`total_reward`, weights :class:`~av_mpc_env.env_config.RewardConfig`).

For RL training; the MPC agents do not use it. Every step's terms are in ``info["rewards"]``.
"""

from __future__ import annotations

from av_mpc_env.env_config import RewardConfig, ScenarioConfig
from av_mpc_env.metrics import MetricsRecorder, band_distance
from av_mpc_env.road import ScenarioRoad
from av_mpc_env.vehicles import LaggedVehicle

#: The terms, in the order of :func:`total_reward`.
REWARD_TERMS: tuple[str, ...] = ("speed", "collision", "comfort", "jerk", "overrun", "offroad", "lane")


def reward_terms(road: ScenarioRoad, ego: LaggedVehicle, recorder: MetricsRecorder, cfg: ScenarioConfig) -> dict[str, float]:
    """The unweighted terms now (:data:`REWARD_TERMS`).

    ``speed`` v / v_desired capped at 1; ``collision`` and ``offroad`` 0 or 1; ``comfort`` and
    ``jerk`` the distance [m/s^2, m/s^3] of the latest realised acceleration and jerk (50 Hz
    samples of ``recorder``) to the comfort bands of ``cfg.metrics``; ``overrun`` the stop-line
    overrun [m]; ``lane`` the number of lanes between the ego and ``task.target_lane``.
    """
    a = recorder.last("accel_mps2")
    j = recorder.last("jerk_mps3")
    return {
        "speed": min(ego.speed / max(cfg.desired_speed_mps, 1e-6), 1.0),
        "collision": float(ego.crashed),
        "comfort": band_distance(a, cfg.metrics.comfort_accel_mps2),
        "jerk": band_distance(j, cfg.metrics.comfort_jerk_mps3),
        "overrun": road.stop_line_overrun_m(ego),
        "offroad": float(road.off_road(ego)),
        "lane": float(abs(road.lane_of(ego.position[1]) - cfg.target_lane)),
    }


def total_reward(r: dict[str, float], w: RewardConfig) -> float:
    """``speed * r_speed - collision * r_collision - ... - lane * r_lane`` (weights ``w``)."""
    return float(
        w.speed * r["speed"]
        - w.collision * r["collision"]
        - w.comfort * r["comfort"]
        - w.jerk * r["jerk"]
        - w.overrun * r["overrun"]
        - w.offroad * r["offroad"]
        - w.lane * r["lane"]
    )
