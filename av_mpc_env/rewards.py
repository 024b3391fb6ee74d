"""The reward of a decision step: its terms (:func:`reward_terms`) and their weighted sum
(:func:`total_reward`, weights :class:`~av_mpc_env.env_config.RewardConfig`).

For RL training; the MPC agents do not use it. Every step's terms are in ``info["rewards"]``.
"""

from __future__ import annotations

from av_mpc_env.env_config import RewardConfig, ScenarioConfig
from av_mpc_env.metrics import MetricsRecorder, band_distance, mean_band_distance
from av_mpc_env.road import ScenarioRoad
from av_mpc_env.vehicles import LaggedVehicle

#: The terms, in the order of :func:`total_reward`.
REWARD_TERMS: tuple[str, ...] = ("speed", "collision", "comfort", "jerk", "overrun", "offroad", "lane")


def reward_terms(road: ScenarioRoad, ego: LaggedVehicle, recorder: MetricsRecorder, cfg: ScenarioConfig) -> dict[str, float]:
    """The unweighted terms now (:data:`REWARD_TERMS`).

    ``speed`` v / v_desired capped at 1; ``collision`` and ``offroad`` 0 or 1; ``overrun`` the
    stop-line overrun [m]; ``lane`` the number of lanes between the ego and ``task.target_lane``;
    ``comfort`` and ``jerk`` the distance [m/s^2, m/s^3] of the realised acceleration and jerk
    (the 50 Hz samples of ``recorder``) to the comfort bands of ``cfg.metrics``, read as
    ``cfg.reward.band_samples`` says:

    * ``last`` (the default) - the decision's last simulation step only. A command change makes
      its jerk in the decision's first step, which this does not see: with an ideal actuator
      (the acceleration jumps in one step) or in velocity mode (the default lag acts on the
      speed, so the acceleration jumps too) the jerk term sees almost none of it (0 for a
      bang-bang policy with an ideal actuator; README "Reward"). With the default lagged
      acceleration (``first_order``, ``tau_s`` 0.5 s) the jerk decays over the decision and the
      last step sees most of it. The shipped RL models were trained on this and the published
      returns computed with it.
    * ``decision_mean`` - the mean of the band distance over the decision's simulation steps
      (over the initial state at reset), so every step's jerk counts and the sum over an episode
      is the time integral of the distance per decision period, whatever the simulation
      frequency. The choice for new training in velocity mode or with an ideal actuator.
    """
    metrics = cfg.metrics
    if cfg.reward.band_samples == "decision_mean":
        n = cfg.frames_per_decision
        comfort = mean_band_distance(recorder.recent("accel_mps2", n), metrics.comfort_accel_mps2)
        jerk = mean_band_distance(recorder.recent("jerk_mps3", n), metrics.comfort_jerk_mps3)
    else:
        comfort = band_distance(recorder.last("accel_mps2"), metrics.comfort_accel_mps2)
        jerk = band_distance(recorder.last("jerk_mps3"), metrics.comfort_jerk_mps3)
    return {
        "speed": min(ego.speed / max(cfg.desired_speed_mps, 1e-6), 1.0),
        "collision": float(ego.crashed),
        "comfort": comfort,
        "jerk": jerk,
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
