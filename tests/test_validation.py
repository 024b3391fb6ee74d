"""Every bad input is refused up front with a ConfigError naming the key (issue 11, cases
8-12, 14, 15), and a property-based fuzz test: any scenario or agent config gives a
ConfigError or a finite episode."""

from __future__ import annotations

import math
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import av_mpc_env
from agents.base import make_agent
from agents.evaluation.cli import main
from agents.evaluation.experiment import (
    AgentSpec,
    Experiment,
    load_experiment,
    with_overrides,
)
from agents.evaluation.runner import EpisodeTask, run_episode
from av_mpc_env import ConfigError

INF = math.inf


def _make(scenario: str = "cut-in", **config) -> gym.Env:
    return gym.make(av_mpc_env.env_id(scenario), config=config)


# ---------------------------------------------------------------------------- case 8: infinity
@pytest.mark.parametrize(("config", "key"), [
    ({"ego": {"x_m": INF}}, "ego.x_m"),
    ({"vehicles": [{"x_m": -INF}]}, "vehicles[0].x_m"),
    ({"reward": {"speed": INF}}, "reward.speed"),
    ({"metrics": {"gap_cap_m": INF}}, "metrics.gap_cap_m"),
    ({"metrics": {"comfort_accel_mps2": [-INF, 1.0]}}, "metrics.comfort_accel_mps2"),
])
def test_scenario_infinity_is_refused(config, key) -> None:
    with pytest.raises(ConfigError, match=re.escape(key) + r": -?inf is not allowed; the value must be a finite number"):
        _make(**config)


@pytest.mark.parametrize(("agent", "config", "key"), [
    ("speed-shaping-mpc", {"mpc": {"q_u": INF}}, "mpc.q_u"),
    ("am-mpc", {"cost": {"slack": INF}}, "cost.slack"),
    ("pd", {"k_p": INF}, "k_p"),
])
def test_agent_infinity_is_refused(agent, config, key) -> None:
    with pytest.raises(ConfigError, match=rf"{key}: inf is not allowed"):
        make_agent(agent, config)


# ---------------------------------------------------------------------------- case 9: ranges
@pytest.mark.parametrize(("config", "match"), [
    ({"traffic": {"count": 1, "x_range_m": [300.0, -100.0]}}, r"traffic\.x_range_m: need low < high"),
    ({"traffic": {"count": 1, "speed_range_mps": [25.0, 15.0]}}, r"traffic\.speed_range_mps: need low < high"),
    ({"metrics": {"comfort_accel_mps2": [0.9, -0.9]}}, r"metrics\.comfort_accel_mps2: need low < high"),
    ({"metrics": {"comfort_jerk_mps3": [1.0, -1.0]}}, r"metrics\.comfort_jerk_mps3: need low < high"),
    ({"metrics": {"hard_accel_mps2": [1.0, -1.0]}}, r"metrics\.hard_accel_mps2: need low < high"),
    ({"metrics": {"hard_accel_mps2": [-0.5, 0.5]}}, r"comfort band .* must lie inside hard_accel_mps2"),
    ({"randomization": [{"key": "vehicles.0.x_m", "low": 19.0, "high": 15.0}]}, r"randomization\[0\]: need low < high"),
    ({"randomization": [{"key": "vehicles.0.x_m", "low": 15.0, "high": INF}]}, r"randomization\[0\]\.high: inf"),
])
def test_inverted_ranges_are_refused(config, match) -> None:
    with pytest.raises(ConfigError, match=match):
        _make(**config)


def test_speed_shaping_comfort_must_lie_inside_the_hard_limits() -> None:
    with pytest.raises(ConfigError, match=r"mpc\.a_s_min_mps2: the comfort bound must lie inside the hard limit"):
        make_agent("speed-shaping-mpc", {"mpc": {"a_s_min_mps2": -5.0}})
    make_agent("mpc-no-penalty", {"mpc": {"a_min_mps2": -0.981}})  # the paper's tightened limit: still valid


# ---------------------------------------------------------------------------- case 10: geometry
def test_vehicle_overlapping_the_ego_at_reset_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"vehicles\.0\.x_m: 2\.0 overlaps ego \(x 0\.0\) in lane 0"):
        _make("leader-braking", vehicles=[{"x_m": 2.0, "lane": 0}], randomization=[])
    _make("leader-braking", vehicles=[{"x_m": 2.0, "lane": 1}], randomization=[])  # the next lane: fine


def test_traffic_that_cannot_be_placed_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"traffic\.count: 50 vehicles do not fit in x_range_m \[0\.0, 10\.0\]"):
        _make("leader-braking", traffic={"count": 50, "x_range_m": [0.0, 10.0]})


def test_ego_off_the_road_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"ego\.x_m: 5000\.0 is off the road"):
        _make(ego={"x_m": 5000.0})


def test_scenario_key_must_match_the_scenario() -> None:
    with pytest.raises(ConfigError, match=r"cut-in\.yaml\.scenario: 'stop-line' does not match the scenario 'cut-in'"):
        gym.make("av_mpc_env/cut-in-v0", config={"scenario": "stop-line"})


def test_randomization_keys_are_checked_in_the_default_variant_too() -> None:
    bad = [{"key": "vehicles.0.x_mm", "low": 15.0, "high": 19.0}]
    with pytest.raises(ConfigError, match=r"randomization\.0 \(key 'vehicles\.0\.x_mm'.*'x_mm' not found"):
        _make(randomization=bad, randomized=False)


def test_randomization_end_that_overlaps_is_refused() -> None:
    bad = [{"key": "vehicles.0.x_m", "low": 1.0, "high": 40.0}]
    with pytest.raises(ConfigError, match=r"randomization\.0 .*value 1\.0.*overlaps ego"):
        _make("leader-braking", randomization=bad)


@pytest.mark.parametrize(("config", "match"), [
    # both ends clear of the ego at x 0, the interior not
    ({"randomization": [{"key": "vehicles.0.x_m", "low": -20.0, "high": 20.0}]},
     r"randomization\.0 \(key 'vehicles\.0\.x_m', range \[-20\.0, 20\.0\]\): draws in \(-5\.0, 5\.0\) overlap ego "
     r"\(x 0\.0\) in lane 0"),
    # each range clear of the other's nominal value, not of its draws
    ({"vehicles": [{"lane": 0, "x_m": 30.0}], "randomization": [{"key": "vehicles.0.x_m", "low": 20.0, "high": 30.0},
                                                                 {"key": "ego.x_m", "low": 0.0, "high": 18.0}]},
     r"randomization\.0 .*, 1 \(key 'ego\.x_m', range \[0\.0, 18\.0\]\): draws can put vehicles\.0 .* and ego .* "
     r"in lane 0 with centres 2\.0 m apart"),
    # lanes 0 and 2 are clear of the ego's lane 1 at the same x, lane 1 is not
    ({"road": {"lanes": 3}, "ego": {"lane": 1}, "vehicles": [{"lane": 0, "x_m": 0.0}],
      "randomization": [{"key": "vehicles.0.lane", "low": 0, "high": 2, "integer": True}]},
     r"randomization\.0 \(key 'vehicles\.0\.lane', range \[0, 2\]\): draws can put vehicles\.0 .* in lane 1"),
    ({"randomization": [{"key": "policy_frequency", "low": 5, "high": 10, "integer": True}]},
     r"randomization\.0 \(key 'policy_frequency', range \[5, 10\]\): draws 6, 7, 8, 9 Hz do not divide "
     r"simulation_frequency 50 Hz"),
    ({"randomization": [{"key": "simulation_frequency", "low": 40, "high": 50, "integer": True}]},
     r"draws 41, 42, .* Hz are not multiples of policy_frequency 10 Hz"),
    # coupled ends of one section, each valid with the other nominal
    ({"randomization": [{"key": "metrics.comfort_accel_mps2.0", "low": -1.5, "high": -0.5},
                        {"key": "metrics.hard_accel_mps2.0", "low": -1.96, "high": -1.0}]},
     r"randomization\.0, 1 \(drawn together: metrics\.comfort_accel_mps2\.0 = -1\.5, metrics\.hard_accel_mps2\.0 = -1\.0\): "
     r".*comfort band \[-1\.5, 0\.981\] must lie inside"),
], ids=["x-interior", "two-x-ranges", "lane-range", "policy-frequency", "simulation-frequency", "coupled-bands"])
def test_randomization_whose_interior_or_joint_draws_are_invalid_is_refused(config, match) -> None:
    """Only each range's ends were probed: these were accepted, then a random reset raised, and
    gym.make at random (highway-env resets once, unseeded, in __init__)."""
    base = {"vehicles": [{"lane": 0, "x_m": 30.0, "speed_mps": 20.0}], "event_time_from": None}
    with pytest.raises(ConfigError, match=match):
        _make("leader-braking", **{**base, **config})


def test_randomization_with_valid_draws_only_is_accepted_and_every_reset_works() -> None:
    ranges = [{"key": "vehicles.0.x_m", "low": -20.0, "high": -5.0}, {"key": "ego.x_m", "low": 0.0, "high": 10.0},
              {"key": "policy_frequency", "low": 1, "high": 2, "integer": True},
              {"key": "metrics.comfort_accel_mps2.0", "low": -1.5, "high": -0.5}]
    env = _make("leader-braking", vehicles=[{"lane": 0, "x_m": -20.0}], event_time_from=None, randomization=ranges,
                randomized=True, duration_s=1.0)
    for seed in range(20):
        env.reset(seed=seed)


def test_a_draw_keeps_its_ranges_and_lies_inside_them() -> None:
    """``drawn`` validates the drawn config as a whole but does not probe its ranges again;
    the draw still carries them (``randomized`` and ``randomization`` are unchanged)."""
    from av_mpc_env.config import to_dict

    cfg = av_mpc_env.load_scenario_config("leader-braking", {"randomized": True})
    draws = [cfg.drawn(np.random.default_rng(k)) for k in range(5)]
    for draw in draws:
        assert draw.randomized and draw.randomization == cfg.randomization
        data = to_dict(draw)
        for r in cfg.randomization:
            node = data
            for part in r.key.split("."):
                node = node[int(part)] if isinstance(node, list) else node[part]
            assert r.low <= node <= r.high, r.key
    assert len({to_dict(d)["vehicles"][0]["x_m"] for d in draws}) == 5


# ---------------------------------------------------------------------------- case 11: CLI flags
@pytest.mark.parametrize(("flags", "match"), [
    (["--episodes", "100001"], r"--episodes: 100001 is out of range; allowed range \[1, 100000\]"),
    (["--episodes", "0"], r"--episodes: 0 is out of range"),
    (["--seed", "-1"], r"--seed: -1 is out of range"),
])
def test_cli_flags_get_the_experiment_checks_before_any_file(tmp_path: Path, capsys, flags, match) -> None:
    out = tmp_path / "run"
    assert main(["evaluate", "--agent", "idm", *flags, "--quiet", "--no-figures", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert re.search(match, err), err
    assert not out.exists()


def _experiment_yaml(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "exp.yaml"
    path.write_text("name: t\nscenarios: [cut-in]\nepisodes: 1\n" + body, encoding="utf-8")
    return path


@pytest.mark.parametrize(("body", "match"), [
    ("agents: [{agent: idm, scenarios: [cut-inn]}]\n", r"agents\.idm\.scenarios: unknown scenario 'cut-inn'"),
    ("agents: [idm]\nscenario_overrides: {cut-inn: {duration_s: 5.0}}\n",
     r"scenario_overrides: unknown scenario 'cut-inn'"),
    ("agents: [{agent: idm, label: a/b}, {agent: idm, label: a_b}]\n",
     r"labels 'a/b' and 'a_b' map to the same file name 'a_b'"),
])
def test_experiment_typos_and_collisions_are_refused(tmp_path: Path, capsys, body, match) -> None:
    """Cases 11-12: refused before any directory is made."""
    with pytest.raises(ConfigError, match=match):
        load_experiment(_experiment_yaml(tmp_path, body))
    out = tmp_path / "run"
    assert main(["evaluate", "--experiment", str(tmp_path / "exp.yaml"), "--quiet", "--out", str(out)]) == 2
    assert not out.exists()


def test_with_overrides_validates_like_the_yaml() -> None:
    exp = Experiment(agents=(AgentSpec("idm"),))
    with pytest.raises(ConfigError, match=r"--seed: -1 is out of range"):
        with_overrides(exp, seed=-1)
    assert with_overrides(exp, episodes=3, seed=5).seeds == range(5, 8)


# ---------------------------------------------------------------------------- case 14: config= and YAML
@pytest.mark.parametrize("config", [["ego"], "ego.x_m=3", 3.0])
def test_non_mapping_config_is_a_config_error(config) -> None:
    with pytest.raises(ConfigError, match="expected a mapping"):
        gym.make("av_mpc_env/cut-in-v0", config=config)
    with pytest.raises(ConfigError, match="expected a mapping"):
        make_agent("pd", config)
    env = gym.make("av_mpc_env/cut-in-v0")
    with pytest.raises(ConfigError, match="expected a mapping"):
        env.unwrapped.configure(config)


def test_malformed_agent_yaml_is_a_config_error(tmp_path: Path, monkeypatch) -> None:
    from agents import base

    bad = tmp_path / "broken.yaml"
    bad.write_text("mpc: {a_min_mps2: -1.0\n  q_u: [\n", encoding="utf-8")
    base.register_agent("broken-yaml", "agents.speed_shaping.agent:make_multiple_slack", str(bad))
    try:
        with pytest.raises(ConfigError, match=r"invalid YAML: .* \(line 2, column 6\)$") as err:
            make_agent("broken-yaml")
        assert "\n" not in str(err.value)  # one line
    finally:
        base._REGISTRY.pop("broken-yaml", None)


# ---------------------------------------------------------------------------- case 15: actions, ends, AM
@pytest.mark.parametrize("action", [np.array([0.1 + 0.5j, 0.0]), {"longitudinal": 0.1}, "0.1,0.0",
                                    np.array([True, False])])
def test_non_real_actions_are_refused(action) -> None:
    env = _make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be an array of real numbers"):
        env.unwrapped.step(action)


def test_stepping_a_finished_episode_raises() -> None:
    env = _make("leader-braking", duration_s=0.3)
    env.reset(seed=0)
    for _ in range(3):
        *_, truncated, info = env.step(np.zeros(2, np.float32))
    assert truncated and "episode_metrics" in info
    distance = info["episode_metrics"]["distance_m"]
    with pytest.raises(RuntimeError, match="the episode is over"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)  # a reset starts a new one
    env.step(np.zeros(2, np.float32))
    assert distance < 20.0


@pytest.mark.parametrize(("options", "match"), [
    ({"configs": {"duration_s": 0.3}}, r"reset options: unknown key\(s\) 'configs'; allowed: 'config'"),
    ({"config": {"duration_s": 0.3}, "seed": 1}, r"unknown key\(s\) 'seed'"),
    (3, r"reset options: expected a mapping"),
])
def test_unknown_reset_options_are_refused_and_change_nothing(options, match) -> None:
    """highway-env reads only ``options["config"]``: a typo (``configs``) reset with the old
    config without a word, and a non-mapping raised a bare TypeError."""
    env = _make()
    obs, _ = env.reset(seed=0)
    with pytest.raises(ConfigError, match=match):
        env.reset(seed=1, options=options)
    assert env.unwrapped.cfg.duration_s == 30.0  # not applied, in part or whole
    np.testing.assert_array_equal(env.reset(seed=0, options={})[0], obs)
    env.reset(seed=0, options={"config": {"duration_s": 0.3}})  # the one option, as configure() applies it
    assert env.unwrapped.cfg.max_decisions == 3


def test_am_plan_leaving_the_road_is_a_failure_with_fallback() -> None:
    """Leader-braking with the ego at 40 m/s (highway-env's speed cap; the 50 m/s once given here
    was clipped to it): the soft road bounds let the QP swerve off the road; that plan now
    counts as a solver failure and a fallback."""
    env = gym.make("av_mpc_env/leader-braking-v0",
                   config={"observation": {"type": "scene"}, "ego": {"speed_mps": 40.0}, "duration_s": 3.0})
    agent = make_agent("am-mpc")
    obs, info = env.reset(seed=0)
    agent.reset(env.observation_space, env.action_space, info)
    rejected = 0
    while True:
        action = agent.act(obs)
        plan = agent.last_plan
        if plan is not None and not agent.on_road(av_mpc_env.SceneView(obs), plan):
            rejected += 1  # only a fallback plan may be off the road, never an accepted one
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    stats = agent.stats()
    assert stats.solver_failures >= 1 and stats.fallbacks >= stats.solver_failures
    assert agent.sources.get("solved", 0) + rejected <= sum(agent.sources.values())


# ---------------------------------------------------------------------------- fuzz
_LEAVES = [  # (path, typical value) in the scenario config
    ("duration_s", 2.0), ("ego.x_m", 0.0), ("ego.speed_mps", 10.0), ("ego.lane", 0), ("ego.actuator.tau_s", 0.5),
    ("ego.actuator.dead_time_s", 0.0), ("road.lanes", 2), ("road.length_m", 1000.0), ("road.lane_width_m", 4.0),
    ("road.speed_limit_mps", 25.0), ("traffic.count", 0), ("traffic.min_spacing_m", 25.0),
    ("traffic.x_range_m", [-100.0, 300.0]), ("metrics.gap_cap_m", 200.0), ("metrics.comfort_accel_mps2", [-1.0, 1.0]),
    ("reward.speed", 0.1), ("action.accel_range_mps2", [-6.0, 4.0]), ("policy_frequency", 10),
    ("simulation_frequency", 50), ("task.target_lane", None), ("vehicles", []),
]
_WEIRD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32), st.integers(-10**6, 10**6), st.none(), st.booleans(),
    st.text(max_size=3), st.lists(st.floats(-1e3, 1e3, width=32), max_size=3),
)


def _value_near(typical):
    """Mostly plausible values (the typical one scaled, where an episode can run), sometimes
    anything at all (NaN, inf, text, None, lists)."""
    plausible = st.just(typical)
    if isinstance(typical, float):
        plausible = st.floats(0.25, 2.5).map(lambda f: typical * f if typical else (f - 1.0) * 10.0)
    elif isinstance(typical, int) and not isinstance(typical, bool):
        plausible = st.integers(0, 2 * typical + 1)
    # 3 in 4 plausible (one_of would flatten _WEIRD's branches and pick plausible rarely)
    return st.integers(0, 3).flatmap(lambda k: _WEIRD if k == 0 else plausible)


def _nested(path: str, value) -> dict:
    out: dict = {}
    node = out
    *head, last = path.split(".")
    for part in head:
        node = node.setdefault(part, {})
    node[last] = value
    return out


@st.composite
def _scenario_overrides(draw) -> dict:
    from av_mpc_env.config import deep_merge

    config: dict = {"duration_s": 1.0}
    for path, typical in draw(st.lists(st.sampled_from(_LEAVES), min_size=1, max_size=3, unique_by=lambda leaf: leaf[0])):
        value = draw(_value_near(typical))
        if path == "duration_s" and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = min(value, 2.0) if value > 0 else value  # keep episodes short (the fuzz is bounded)
        config = deep_merge(config, _nested(path, value))
    return config


_AGENT_LEAVES = {
    "pd": [("k_p", 4.0), ("k_d", 0.1), ("actuator_tau_s", 0.5), ("reference.t_thw_s", 3.3)],
    "idm": [("accel_max_mps2", 3.0), ("time_headway_s", 1.5), ("min_gap_m", 10.0), ("delta", 4.0)],
}


def _finite_episode(scenario: str, agent: str, scenario_cfg: dict, agent_cfg: dict) -> None:
    task = EpisodeTask(scenario, 0, AgentSpec(agent, config=agent_cfg), False, scenario_cfg)
    result = run_episode(task)
    for k, v in result.row.items():
        if isinstance(v, float):
            assert not math.isinf(v), (k, v)
    assert math.isfinite(result.row["return"]) and math.isfinite(result.row["distance_m"])


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(scenario=st.sampled_from(["cut-in", "leader-braking", "lane-change"]), overrides=_scenario_overrides())
def test_fuzz_scenario_config_gives_config_error_or_a_finite_episode(scenario, overrides) -> None:
    try:
        _make(scenario, **overrides)
    except ConfigError:
        return
    _finite_episode(scenario, "idm", overrides, {})


@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(agent=st.sampled_from(sorted(_AGENT_LEAVES)), data=st.data())
def test_fuzz_agent_config_gives_config_error_or_a_finite_episode(agent, data) -> None:
    from av_mpc_env.config import deep_merge

    config: dict = {}
    for path, typical in data.draw(st.lists(st.sampled_from(_AGENT_LEAVES[agent]), min_size=1, max_size=2, unique_by=lambda leaf: leaf[0])):
        config = deep_merge(config, _nested(path, data.draw(_value_near(typical))))
    try:
        make_agent(agent, config)
    except ConfigError:
        return
    _finite_episode("leader-braking", agent, {"duration_s": 1.0}, config)
