"""AM-MPC agents: configs, fallbacks, and a short closed-loop episode."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from agents import AgentStats, make_agent
from agents.am_mpc.config import ConfigError, load_am_config
from agents.am_mpc.model import MotionModel
from agents.am_mpc.mpc import RecedingHorizonMPC
from tests.am_instances import free_road_instance
from tests.helpers import run_agent


@pytest.mark.parametrize(
    "data, key",
    [
        ({"limits": {"v_max_mps": -1.0}}, "limits.v_max_mps"),
        ({"iteration": {"epsilon": 0.0}}, "iteration.epsilon"),
        ({"actuator": {"model": "second_order"}}, "actuator.model"),
        ({"cost": {"speeed": 1.0}}, "speeed"),
        ({"horizon": 1}, "horizon"),
        ({"obstacles": {"max_count": "six"}}, "obstacles.max_count"),
        # solver cvxpy solves with Clarabel: another backend was accepted and silently not used
        ({"iteration": {"solver": "cvxpy", "backend": "dense"}}, "iteration.backend: 'dense' needs iteration.solver 'fast'"),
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
    assert mpc.counts["solver_failures"] == 2 and mpc.counts["fallbacks_shifted_plan"] + mpc.counts["fallbacks_braking"] == 2
    assert mpc.counts["fallbacks_braking"] == 1 and mpc.counts["fallbacks_shifted_plan"] == 1


def test_short_episode_in_the_env():
    gym = pytest.importorskip("gymnasium")
    import av_mpc_env  # noqa: F401  (registers the scenarios)

    config = {"observation": {"type": "scene"}, "action": {"mode": "velocity"}, "duration_s": 3.0}
    env = gym.make("av_mpc_env/lane-change-v0", config=config)
    agent = make_agent("am-mpc", {"sysid": {"env_id": "av_mpc_env/lane-change-v0", "env_config": config}})
    info, observations = run_agent(env, agent, seed=0)
    obs = observations[-1]
    stats = agent.stats()
    assert isinstance(stats, AgentStats) and stats.iterations_mean >= 1.0
    assert stats.solves == 30 and stats.fallbacks == 0
    assert stats.actuator_identified and stats.actuator_tau_s == pytest.approx(0.5, rel=0.1)
    assert not info["episode_metrics"]["collision"]
    # a NaN observation does not raise: the agent brakes at full authority, wheels straight
    bad = {k: np.array(v, dtype=float) for k, v in obs.items()}
    bad["ego"][:] = np.nan
    action = agent.act(bad)
    assert env.action_space.contains(action)
    assert action[0] == -1.0 and action[1] == 0.0
    assert agent.stats().emergency_brakes == 1 and agent.stats().fallbacks == 0
    # the counters are the episode's: a reset clears them (the identified actuator stays)
    _, info = env.reset(seed=1)
    agent.reset(env.observation_space, env.action_space, info)
    s = agent.stats()
    assert s.solves == s.emergency_brakes == s.fallbacks == 0 and s.qp_solves_mean == 0.0 and s.actuator_identified


def test_model_heading_is_the_direction_of_motion():
    """theta0 = heading + slip angle: the planned positions follow the bicycle's motion.

    During the lane change the one-step lateral prediction error stays below 1 cm RMS (with
    the bare heading it is about 2 cm, and 10 cm after 1 s)."""
    import math

    gym = pytest.importorskip("gymnasium")
    import av_mpc_env  # noqa: F401  (registers the scenarios)
    from av_mpc_env.scene import SceneView

    config = {"observation": {"type": "scene"}, "action": {"mode": "velocity"}, "duration_s": 6.0}
    env = gym.make("av_mpc_env/lane-change-v0", config=config)
    agent = make_agent("am-mpc", {"actuator": {"model": "first_order", "tau_s": 0.5}})
    obs, info = env.reset(seed=0)
    agent.reset(env.observation_space, env.action_space, info)
    errors, steered = [], 0
    for _ in range(60):
        action = agent.act(obs)
        view, inst, plan = SceneView(obs), agent.last_instance, agent.last_plan
        slip = math.atan(0.5 * math.tan(view.ego("steering_rad")))
        assert inst.theta0 == pytest.approx(view.ego("heading_rad") + slip, abs=1e-12)
        steered += abs(slip) > 1e-3
        obs, _, terminated, truncated, _ = env.step(action)
        errors.append(env.unwrapped.vehicle.position[1] - plan.y[1])
        if terminated or truncated:
            break
    assert steered >= 10  # the lane change really steers
    assert float(np.sqrt(np.mean(np.square(errors)))) < 0.01


class _FailOnce:
    """Wraps a ``clarabel.DefaultSolver``: the next solve reports InsufficientProgress."""

    def __init__(self, real):
        self.real, self.failed = real, False

    def update(self, **kw):
        self.real.update(**kw)

    def solve(self):
        from types import SimpleNamespace

        sol = self.real.solve()
        if self.failed:
            return sol
        self.failed = True
        return SimpleNamespace(status="InsufficientProgress", x=sol.x, obj_val=sol.obj_val, iterations=sol.iterations)


@pytest.mark.parametrize("layer", ["angular", "velocity"])
def test_failed_update_solve_is_retried_on_a_rebuilt_solver(layer):
    from tests.am_instances import lane_change_instance

    model = MotionModel(load_am_config({"actuator": {"model": "first_order"}}))
    mpc = RecedingHorizonMPC(model)
    inst = lane_change_instance(model)
    _, source = mpc.plan(inst)  # builds the persistent solvers
    assert source == "solved"
    reference, _ = RecedingHorizonMPC(model).solver.solve(inst, mpc.initial_guess(inst, 1))
    fast = getattr(mpc.solver, layer).solver.backends[0]  # the persistent Clarabel backend
    fast._solver = _FailOnce(fast._solver)
    plan, source = mpc.plan(inst)
    assert source == "solved" and mpc.last_info.ok
    assert fast.retries == 1 and fast.retry_successes == 1
    assert not isinstance(fast._solver, _FailOnce)  # rebuilt
    assert mpc.last_info.solver_retries == 1 and mpc.counts["solver_retries"] == 1
    assert mpc.counts["fallbacks_shifted_plan"] + mpc.counts["fallbacks_braking"] == 0 and mpc.counts["solver_failures"] == 0
    # equal to solver accuracy (the rebuilt solver's equilibration differs from the updated one's)
    np.testing.assert_allclose(plan.v_c, reference.v_c, atol=1e-4)
    np.testing.assert_allclose(plan.theta_dd, reference.theta_dd, atol=1e-4)


def _fail_on_call(layer, call: int):
    """Make ``layer.solve`` report a failure on its ``call``-th invocation (1-based)."""
    from agents.am_mpc.layers import LayerResult

    real, calls = layer.solve, [0]

    def solve(*args, **kw):
        calls[0] += 1
        if calls[0] == call:
            return LayerResult(False, "InsufficientProgress", np.inf, None, None, 0)
        return real(*args, **kw)

    layer.solve = solve


@pytest.mark.parametrize("method, layer", [("am", "angular"), ("am", "velocity"), ("joint", "layer")])
def test_failure_after_the_first_iteration_keeps_the_last_iterate(method, layer):
    from tests.am_instances import lane_change_instance

    base = {"actuator": {"model": "first_order"}, "method": method}
    one = MotionModel(load_am_config({**base, "iteration": {"max_iterations": 1}}))
    model = MotionModel(load_am_config(base))
    inst = lane_change_instance(model)
    guess = model.lane_following_plan(inst)
    first, first_info = RecedingHorizonMPC(one).solver.solve(inst, guess)
    assert first_info.ok and first_info.iterations == 1
    _, full_info = RecedingHorizonMPC(model).solver.solve(inst, guess)
    assert full_info.iterations >= 2  # the instance needs a second iteration
    mpc = RecedingHorizonMPC(model)
    _fail_on_call(getattr(mpc.solver, layer), 2)
    plan, source = mpc.plan(inst)
    assert source == "solved"
    info = mpc.last_info
    assert info.ok and info.early_stop and info.iterations == 1 and "early stop" in info.status
    assert info.cost == pytest.approx(first_info.cost)
    np.testing.assert_allclose(plan.v_c, first.v_c, atol=1e-9)
    np.testing.assert_allclose(plan.theta_dd, first.theta_dd, atol=1e-9)
    assert mpc.counts["early_stops_on_failure"] == 1
    assert mpc.counts["fallbacks_shifted_plan"] + mpc.counts["fallbacks_braking"] == 0 and mpc.counts["solver_failures"] == 0
    # a failure in the first iteration still fails the solve (-> fallback)
    mpc = RecedingHorizonMPC(model)
    _fail_on_call(getattr(mpc.solver, layer), 1)
    _, source = mpc.plan(inst)
    assert source == "fallback_braking" and mpc.counts["early_stops_on_failure"] == 0


def test_obstacles_are_predicted_at_constant_acceleration_until_stop_by_default():
    from av_mpc_env.scene import SceneView
    from tests.toy_scenes import make_scene

    lead = {"x_m": 30.0, "y_m": 0.0, "speed_mps": 6.0, "accel_mps2": -3.0}  # stops after 2 s, 6 m
    view = SceneView(make_scene({"x_m": 0.0, "speed_mps": 10.0}, [lead]))
    agent = make_agent("am-mpc-no-actuator")
    assert agent.config.obstacles.prediction == "constant_acceleration"
    obs = agent.obstacles(view, agent.model.N, agent.model.dt)
    np.testing.assert_allclose(obs.x[0, -1], 36.0, atol=0.05)  # stopped at 30 + 6^2 / (2 * 3)
    assert np.all(np.diff(obs.x[0]) >= 0.0)  # never reverses
    cv = make_agent("am-mpc-no-actuator", {"obstacles": {"prediction": "constant_velocity"}})
    np.testing.assert_allclose(cv.obstacles(view, cv.model.N, cv.model.dt).x[0, -1], 30.0 + 6.0 * 5.0)


def _braking_leader_two_lanes(model: MotionModel, lanes: int = 2):
    """Ego in lane 0 at 20 m/s, a leader 25 m ahead in lane 0 at 8 m/s, lane 1 free (or no
    lane 1 with ``lanes = 1``): from the lane-following guess the alternation brakes to about
    the leader's speed."""
    from agents.am_mpc.model import Instance
    from tests.am_instances import EGO_LENGTH_M, EGO_WIDTH_M, LANE_WIDTH_M, constant_velocity_obstacles

    obs = constant_velocity_obstacles(model, [(25.0 + EGO_LENGTH_M, 0.0, 8.0)], 20.0)
    y_min, y_max = -LANE_WIDTH_M / 2 + EGO_WIDTH_M / 2, (lanes - 0.5) * LANE_WIDTH_M - EGO_WIDTH_M / 2
    return Instance(0.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0, 20.0, y_min, y_max, obs)


@pytest.mark.parametrize("method", ["am", "joint"])
def test_lane_change_start_finds_the_cheaper_swerve(method):
    model = MotionModel(load_am_config({"method": method, "actuator": {"model": "first_order"}}))
    inst = _braking_leader_two_lanes(model)
    with_start, without = RecedingHorizonMPC(model), RecedingHorizonMPC(
        MotionModel(load_am_config({"method": method, "actuator": {"model": "first_order"},
                                    "iteration": {"lane_change_start": False}})))
    plan, source = with_start.plan(inst)
    in_lane, _ = without.plan(inst)
    assert source == "solved" and with_start.counts["lane_change_taken"] == 1
    assert with_start.last_info.cost < without.last_info.cost
    assert np.min(plan.v) > np.min(in_lane.v) + 5.0  # passes instead of braking to the leader's speed


def test_lane_change_start_counts_the_work_of_every_start():
    """The decision's info carries the work of the starts whose plan was not kept (their
    retries too: ``solver_retries`` in episodes.csv counts every re-solved QP)."""
    model = MotionModel(load_am_config({"actuator": {"model": "first_order"}}))
    mpc = RecedingHorizonMPC(model)
    infos, solve = [], mpc.solver.solve

    def recorded(inst, guess):
        plan, info = solve(inst, guess)
        info.solver_retries = 1  # as if each start had re-solved one QP
        infos.append(dataclasses.replace(info))
        return plan, info

    mpc.solver.solve = recorded
    mpc.plan(_braking_leader_two_lanes(model))
    assert len(infos) == 2 and mpc.counts["lane_change_starts"] == 1
    for name in ("iterations", "qp_solves", "qp_iterations", "solver_retries", "qp_time_s"):
        assert getattr(mpc.last_info, name) == pytest.approx(sum(getattr(i, name) for i in infos)), name
    assert mpc.counts["solver_retries"] == 2 and mpc.counts["iterations"] == sum(i.iterations for i in infos)


def test_lane_change_start_needs_room_in_the_corridor():
    model = MotionModel(load_am_config({"actuator": {"model": "first_order"}}))
    mpc = RecedingHorizonMPC(model)
    plan, _ = mpc.plan(_braking_leader_two_lanes(model, lanes=1))
    assert mpc.counts["lane_change_starts"] == 0 and np.max(np.abs(plan.y)) < 1.0


def test_task_lanes_corridor_keeps_the_start_lane_after_the_crossing():
    """With ``task_lanes`` the corridor spans the start lane and the target lane for the whole
    episode: once the ego is in the target lane it can still abort the lane change (a faster
    car closing from behind); a new episode starts from its own lane again."""
    from av_mpc_env.scene import SceneView
    from tests.toy_scenes import make_scene

    agent = make_agent("am-mpc", {"task": {"corridor": "task_lanes"}})
    margin = agent.config.obstacles.road_margin_m

    def view(y_m: float) -> SceneView:
        obs = make_scene({"x_m": 0.0, "y_m": y_m, "speed_mps": 20.0, "lane": round(y_m / 4.0)}, lanes=3)
        obs["task"][0] = 2.0  # target lane 2 (start in lane 1)
        return SceneView(obs)

    agent.observe(view(4.0))  # first decision step, in lane 1
    y_min, y_max = agent.corridor(view(4.0), 2)
    assert y_min == pytest.approx(2.0 + 1.0 + margin) and y_max == pytest.approx(10.0 - 1.0 - margin)
    agent.observe(view(8.0))
    assert agent.corridor(view(8.0), 2)[0] == pytest.approx(2.0 + 1.0 + margin)  # crossed: lane 1 stays
    fresh = make_agent("am-mpc", {"task": {"corridor": "task_lanes"}})
    assert fresh.corridor(view(8.0), 2)[0] == pytest.approx(6.0 + 1.0 + margin)  # started in lane 2
    gym = pytest.importorskip("gymnasium")
    import av_mpc_env  # noqa: F401  (registers the scenarios)

    env = gym.make("av_mpc_env/lane-change-v0", config={"observation": {"type": "scene"}})
    _, info = env.reset(seed=0)
    agent.reset(env.observation_space, env.action_space, info)
    agent.observe(view(8.0))
    assert agent.corridor(view(8.0), 2)[0] == pytest.approx(6.0 + 1.0 + margin)


def test_return_lane_only_after_the_target_lane_was_reached():
    """Overtaking: the agent steers for ``task.return_lane`` only once it has been in the target
    lane (``observe``) and the return lane is clear over the horizon; a car of the return lane
    next to it keeps it in the target lane."""
    from av_mpc_env.scene import SceneView
    from tests.toy_scenes import make_scene, toy_info, toy_spaces

    agent = make_agent("am-mpc")

    def view(y_m: float, vehicles=()) -> SceneView:
        obs = make_scene({"x_m": 0.0, "y_m": y_m, "speed_mps": 20.0, "lane": round(y_m / 4.0)}, vehicles, lanes=2)
        obs["task"][0], obs["task"][1] = 1.0, 0.0  # overtake in lane 1, return to lane 0
        return SceneView(obs)

    agent.observe(view(0.0))
    assert agent.target_lane(view(0.0)) == 1  # not yet in the target lane: no return
    agent.observe(view(4.0))
    assert agent.target_lane(view(4.0)) == 0  # reached, return lane empty
    beside = [{"x_m": 2.0, "y_m": 0.0, "speed_mps": 20.0, "lane": 0.0}]
    assert agent.target_lane(view(4.0, beside)) == 1  # return lane blocked
    agent.reset(*toy_spaces(lateral=True), toy_info(lateral=True))
    assert agent.target_lane(view(4.0)) == 1  # a new episode has not reached it yet


def test_qp_backend_fallbacks_are_counted_per_episode():
    """With ``dense+clarabel`` a failed dense solve is taken over by Clarabel: the solve
    succeeds, and the MPC counts the chain fallback (since its reset) over all its layers."""
    pytest.importorskip("daqp")
    from agents.qp.backends import BackendResult
    from tests.am_instances import lane_change_instance

    model = MotionModel(load_am_config({"actuator": {"model": "first_order"}, "slack_structure": "per_family",
                                        "iteration": {"backend": "dense+clarabel"}}))
    mpc = RecedingHorizonMPC(model)
    mpc.reset()
    inst = lane_change_instance(model)
    assert mpc.plan(inst)[1] == "solved" and mpc.qp_backend_fallbacks() == 0
    dense = mpc.solver.velocity.solver.backends[0]
    real, calls = dense.solve, []

    def fail_once(data):
        calls.append(1)
        return BackendResult(None, False, "forced failure", 0, 0.0) if len(calls) == 1 else real(data)

    dense.solve = fail_once
    _plan, source = mpc.plan(inst)
    assert source == "solved" and mpc.counts["solver_failures"] == 0
    assert mpc.qp_backend_fallbacks() == 1
    mpc.reset()
    assert mpc.qp_backend_fallbacks() == 0  # the episode's count, not the solver's lifetime


def test_agent_stats_report_the_mpc_counters():
    """``stats()`` carries the MPC's chain fallbacks and lane-change starts into AgentStats
    (and so into episodes.csv)."""
    gym = pytest.importorskip("gymnasium")
    import av_mpc_env  # noqa: F401  (registers the scenarios)

    env = gym.make("av_mpc_env/lane-change-v0", config={"observation": {"type": "scene"}})
    agent = make_agent("am-mpc")
    _, info = env.reset(seed=0)
    agent.reset(env.observation_space, env.action_space, info)
    agent.mpc.counts.update(lane_change_starts=3, lane_change_taken=1)
    agent.mpc._qp_fallbacks0 -= 2  # as if two QPs of this episode had fallen back
    s = agent.stats()
    assert (s.lane_change_starts, s.lane_change_taken, s.qp_backend_fallbacks) == (3, 1, 2)


def test_a_decision_period_that_is_not_whole_model_steps_is_refused():
    """At 25 Hz each 0.04 s decision was planned as one 0.1 s model step, without a word."""
    gym = pytest.importorskip("gymnasium")
    import av_mpc_env  # noqa: F401  (registers the scenarios)

    env = gym.make("av_mpc_env/leader-braking-v0", config={"observation": {"type": "scene"}, "policy_frequency": 25})
    _, info = env.reset(seed=0)
    agent = make_agent("am-mpc-no-actuator")
    with pytest.raises(ValueError, match=r"am-mpc-no-actuator: the env decides every 0\.04 s \(policy_frequency\), not a "
                                         r"whole number of the model's dt_s 0\.1 s steps; set the agent's dt_s"):
        agent.reset(env.observation_space, env.action_space, info)


def test_dead_time_history_is_in_model_steps_when_a_decision_spans_several():
    """At 5 Hz a command is held for 2 model steps: a 0.2 s dead time (2 steps) is the last
    command twice (the history held one entry per decision and read it as model steps)."""
    gym = pytest.importorskip("gymnasium")
    import av_mpc_env  # noqa: F401

    env = gym.make("av_mpc_env/leader-braking-v0", config={"observation": {"type": "scene"}, "policy_frequency": 5})
    obs, info = env.reset(seed=0)
    agent = make_agent("am-mpc", {"actuator": {"model": "first_order", "tau_s": 0.5, "dead_time_s": 0.2}})
    agent.reset(env.observation_space, env.action_space, info)
    assert agent.decision_steps == 2 and agent.model.delay_steps == 2
    obs, *_ = env.step(agent.act(obs))
    first = float(agent.last_plan.v_c[0])
    agent.act(obs)
    np.testing.assert_array_equal(agent.last_instance.past_commands, [first, first])


def test_a_failed_identification_plans_with_the_configured_lag():
    """The lag identified on the previous env stayed (with ``actuator_identified`` False)."""
    gym = pytest.importorskip("gymnasium")
    import av_mpc_env  # noqa: F401

    env = gym.make("av_mpc_env/leader-braking-v0", config={"observation": {"type": "scene"}, "ego": {"actuator": {"tau_s": 0.2}}})
    _, info = env.reset(seed=0)
    agent = make_agent("am-mpc")  # identified; configured tau_s 0.5
    agent.reset(env.observation_space, env.action_space, info)
    assert agent.stats().actuator_identified and agent.stats().actuator_tau_s == pytest.approx(0.2, rel=0.05)
    broken = dict(info, env_id="av_mpc_env/no-such-scenario-v0")  # an env that cannot be copied
    with pytest.warns(RuntimeWarning, match=r"am-mpc: actuator identification on av_mpc_env/no-such-scenario-v0 failed "
                                            r"\(NameNotFound.*planning with the configured tau_s 0\.5 s"):
        agent.reset(env.observation_space, env.action_space, broken)
    s = agent.stats()
    assert not s.actuator_identified and s.actuator_tau_s == 0.5
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the same env is not tried (and warned about) again
        agent.reset(env.observation_space, env.action_space, broken)
