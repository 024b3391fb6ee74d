"""AM-MPC agents: configs, fallbacks, and a short closed-loop episode."""

from __future__ import annotations

import numpy as np
import pytest

from agents import make_agent
from agents.am_mpc.config import ConfigError, load_am_config
from agents.am_mpc.instances import free_road_instance
from agents.am_mpc.model import MotionModel
from agents.am_mpc.mpc import RecedingHorizonMPC
from tests.helpers import run_agent

STAT_KEYS = {"solves", "iterations_mean", "solver_failures", "fallbacks", "step_time_ms_mean",
             "step_time_ms_p95", "step_time_ms_max"}


@pytest.mark.parametrize(
    "data, key",
    [
        ({"limits": {"v_max_mps": -1.0}}, "limits.v_max_mps"),
        ({"iteration": {"epsilon": 0.0}}, "iteration.epsilon"),
        ({"actuator": {"model": "second_order"}}, "actuator.model"),
        ({"cost": {"speeed": 1.0}}, "speeed"),
        ({"horizon": 1}, "horizon"),
        ({"obstacles": {"max_count": "six"}}, "obstacles.max_count"),
    ],
)
def test_bad_config_names_the_key(data, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_am_config(data)


def test_registered_agents_load_their_yaml():
    for name, method, actuator in (("am-mpc", "am", "identified"), ("am-mpc-no-actuator", "am", "none"),
                                   ("joint-mpc", "joint", "identified")):
        agent = make_agent(name)
        assert agent.name == name and agent.observation == "scene"
        assert agent.config.method == method and agent.config.actuator.model == actuator
        assert agent.config.horizon == 50 and agent.config.dt_s == 0.1


def test_bad_agent_override_raises_config_error():
    with pytest.raises(ConfigError, match=r"limits\.a_max_mps2"):
        make_agent("am-mpc", {"limits": {"a_max_mps2": 0.0}})


def _infeasible(model: MotionModel):
    """A measured yaw rate of 0.4 rad/s at 0.1 m/s: |theta_d[1]| <= kappa v[1] cannot hold
    (theta_dd can remove only 0.1 rad/s per step) -> the angular layer is infeasible."""
    from dataclasses import replace

    return replace(free_road_instance(model, v0=0.1, v_desired=0.0), theta_d0=0.4)


def test_fallback_on_an_infeasible_instance():
    model = MotionModel(load_am_config({"actuator": {"model": "first_order"}}))
    mpc = RecedingHorizonMPC(model)
    plan, source = mpc.plan(_infeasible(model))
    assert source == "fallback_braking"  # no previous plan yet
    assert np.all(np.diff(plan.v_c) <= 1e-12) and np.all(plan.v_c >= 0.0)
    ok_plan, source = mpc.plan(free_road_instance(model, v0=10.0))
    assert source == "solved"
    plan, source = mpc.plan(_infeasible(model))
    assert source == "fallback_shifted"
    np.testing.assert_allclose(plan.v_c[:-1], ok_plan.v_c[1:])
    assert mpc.counts["solver_failures"] == 2 and mpc.counts["fallbacks"] == 2
    assert mpc.counts["fallback_braking"] == 1 and mpc.counts["fallback_shifted"] == 1


def test_short_episode_in_the_env():
    gym = pytest.importorskip("gymnasium")
    import av_mpc_env  # noqa: F401  (registers the scenarios)

    config = {"observation": {"type": "scene"}, "action": {"mode": "velocity"}, "duration_s": 3.0}
    env = gym.make("av_mpc_env/lane-change-v0", config=config)
    agent = make_agent("am-mpc", {"sysid": {"env_id": "av_mpc_env/lane-change-v0", "env_config": config}})
    info, observations = run_agent(env, agent, seed=0)
    obs = observations[-1]
    stats = agent.stats()
    assert STAT_KEYS <= set(stats)
    assert stats["solves"] == 30 and stats["fallbacks"] == 0
    assert stats["actuator_identified"] == 1.0 and stats["actuator_tau_s"] == pytest.approx(0.5, rel=0.1)
    assert not info["episode_metrics"]["collision"]
    # a NaN observation does not raise: the agent brakes and counts a fallback
    bad = {k: np.array(v, dtype=float) for k, v in obs.items()}
    bad["ego"][:] = np.nan
    action = agent.act(bad)
    assert env.action_space.contains(action)
    assert agent.stats()["fallbacks"] >= 1
