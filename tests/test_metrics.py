"""Episode metrics on constructed samples with known answers."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import av_mpc_env
from av_mpc_env.env_config import MetricsConfig, ScenarioConfig
from av_mpc_env.metrics import METRIC_NAMES, MetricsRecorder, StepSample

DT = 0.02


def _record(accels, speeds=None, front_gaps=None, overrun=None, event_time_s=0.0) -> dict[str, float]:
    n = len(accels)
    speeds = speeds if speeds is not None else [10.0] * n
    rec = MetricsRecorder(MetricsConfig(), DT, max_steps=n, event_time_s=event_time_s)
    x = 0.0
    for i in range(n):
        gap = math.nan if front_gaps is None else front_gaps[i]
        rec.record(StepSample(x, 0.0, speeds[i], accels[i], accels[i], gap, 1.0 if front_gaps else 0.0,
                              math.nan, 0.0, 0.0 if overrun is None else overrun[i]), collision=False)
        x += speeds[i] * DT
    return rec.episode_metrics()


def test_names_and_finiteness() -> None:
    m = _record([0.0] * 10)
    assert tuple(m) == METRIC_NAMES
    assert all(math.isfinite(v) for v in m.values())
    assert m["min_front_gap_m"] == 200.0 and m["min_ttc_s"] == 100.0  # caps when nobody is there


def test_comfort_band_deviation_and_time() -> None:
    # half the samples at -1.481 (0.5 below the comfort band), half inside
    m = _record([-1.481] * 50 + [-0.5] * 50)
    assert m["comfort_accel_time_s"] == pytest.approx(50 * DT)
    assert m["accel_dev_rms"] == pytest.approx(math.sqrt(0.5 * 0.5**2))
    assert m["max_abs_accel"] == pytest.approx(1.481)
    assert m["hard_accel_violations"] == 0.0


def test_hard_violations_count_excursions() -> None:
    a = [0.0] * 10 + [-2.5] * 5 + [0.0] * 10 + [-2.2] * 3 + [0.0] * 5
    assert _record(a)["hard_accel_violations"] == 2.0


def test_jerk_is_the_finite_difference() -> None:
    a = list(np.arange(20) * 0.02)  # +0.02 m/s^2 per step = 1 m/s^3
    m = _record(a)
    assert m["max_abs_jerk"] == pytest.approx(1.0)
    assert m["rms_jerk"] == pytest.approx(1.0)
    assert m["jerk_dev_rms"] == pytest.approx(1.0 - 0.909)


def test_overshoot_and_sign_changes_after_the_event() -> None:
    # speed steps from 20 down to 10, undershoots to 9 then settles at 10: 10 % overshoot
    v = [20.0] * 10 + list(np.linspace(20, 9, 20)) + list(np.linspace(9, 10, 10)) + [10.0] * 20
    a = [0.3, -0.3] * 5 + [-1.0] * 20 + [0.5] * 10 + [0.0] * 20  # oscillation before the event is ignored
    m = _record(a, speeds=v, event_time_s=10 * DT)
    assert m["speed_overshoot_pct"] == pytest.approx(10.0)
    assert m["speed_overshoot_mps"] == pytest.approx(1.0)
    assert m["accel_sign_changes"] == 1.0


def test_gaps_ttc_and_overrun() -> None:
    gaps = [30.0 - i for i in range(20)]
    m = _record([0.0] * 20, front_gaps=gaps, overrun=[0.0] * 19 + [0.7])
    assert m["min_front_gap_m"] == pytest.approx(11.0)
    assert m["min_ttc_s"] == pytest.approx(11.0)  # closing at 1 m/s
    assert m["stop_line_overrun_m"] == pytest.approx(0.7)


def _bang_bang_reward_terms(band_samples: str | None) -> tuple[list[dict[str, float]], dict[str, np.ndarray], ScenarioConfig]:
    """Full brake / full throttle alternating every decision, ideal actuator, no other vehicle."""
    config: dict = {"vehicles": [], "randomization": [], "event_time_from": None, "ego": {"actuator": {"model": "ideal"}}}
    if band_samples is not None:
        config["reward"] = {"band_samples": band_samples}
    env = gym.make(av_mpc_env.env_id("leader-braking"), config=config)
    env.reset(seed=0)
    terms = [env.step(np.array([1.0 if k % 2 else -1.0, 0.0], np.float32))[-1]["rewards"] for k in range(6)]
    return terms, env.unwrapped.episode_trace(), env.unwrapped.cfg


def test_reward_band_terms_read_the_last_sample_by_default_and_the_decision_mean_on_request() -> None:
    """A command change makes its jerk in the decision's first simulation step: the default
    (``last``, what the shipped models were trained on) does not see it with an ideal actuator,
    ``decision_mean`` averages the band distance over the decision's steps."""
    last, _, cfg = _bang_bang_reward_terms(None)
    assert cfg.reward.band_samples == "last"
    assert [t["jerk"] for t in last] == [0.0] * 6
    terms, trace, cfg = _bang_bang_reward_terms("decision_mean")
    f = cfg.frames_per_decision
    m = cfg.metrics

    def per_decision_mean(x: np.ndarray, band: tuple[float, float]) -> np.ndarray:
        dist = np.maximum(band[0] - x, 0.0) + np.maximum(x - band[1], 0.0)
        return dist[1:].reshape(-1, f).mean(axis=1)  # sample 0 is the reset state

    np.testing.assert_allclose([t["jerk"] for t in terms], per_decision_mean(trace["jerk_mps3"], m.comfort_jerk_mps3))
    np.testing.assert_allclose([t["comfort"] for t in terms], per_decision_mean(trace["accel_mps2"], m.comfort_accel_mps2))
    assert min(t["jerk"] for t in terms[1:]) > 90.0  # a 10 m/s^2 jump in one 0.02 s step, over 5 steps
    assert [t["speed"] for t in terms] == [t["speed"] for t in last]  # the other terms are unchanged


def test_the_samples_end_at_the_collision() -> None:
    """After a collision highway-env stops the crashed car (a = -v) for the rest of the
    decision; those samples entered the comfort metrics (|a| up to the speed, beyond the
    actuator's limits, and jerk spikes of ~10^3 m/s^3 that made the crash dominate rms jerk)."""
    env = gym.make(av_mpc_env.env_id("cut-in", randomized=True), config={"metrics": {"trace": True}})
    env.reset(seed=100)
    info: dict = {}
    for _ in range(1000):  # zero acceleration: the cutter is hit
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
        if terminated or truncated:
            break
    m, trace = info["episode_metrics"], info["episode_trace"]
    assert m["collision"] and info["crashed"]
    lo, hi = env.unwrapped.cfg.ego.actuator.accel_limits_mps2
    assert max(-lo, hi) >= m["max_abs_accel"] and m["max_abs_jerk"] < 100.0  # no crash braking in them
    v, a = np.asarray(trace["speed_mps"]), np.asarray(trace["accel_mps2"])
    assert not np.any(np.isclose(a[1:], -v[:-1]) & (v[:-1] > 0.5))  # no sample of a = -v
