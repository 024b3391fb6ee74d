"""RL baselines (agents/baselines/rl.py): tiny training runs, loading, determinism, errors."""

from __future__ import annotations

import json
import math
import re
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import av_mpc_env
from agents import AgentStats, make_agent
from agents.baselines import rl
from av_mpc_env.config import ConfigError

#: A small PPO: 2 envs x 256 steps per rollout, 2 epochs -> about 2000 steps in a few seconds.
TINY_PPO = {"train": {"n_envs": 2, "n_steps": 256, "batch_size": 128, "n_epochs": 2}}
TINY_SAC = {"train": {"learning_starts": 100, "batch_size": 64, "net_arch": [32, 32]}}
#: One rollout of 64 steps: a model that only needs to exist (its env and spaces are tested).
ONE_ROLLOUT = {"n_envs": 1, "n_steps": 64, "batch_size": 64, "n_epochs": 1}
VELOCITY = {"action": {"mode": "velocity"}}


@pytest.fixture(scope="module")
def ppo_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ppo")
    return rl.train("ppo", "cut-in", 2048, seed=3, out_dir=out, config=TINY_PPO)


@pytest.fixture(scope="module")
def sac_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return rl.train("sac", "cut-in", 200, seed=0, out_dir=tmp_path_factory.mktemp("sac"), config=TINY_SAC)


@pytest.fixture(scope="module")
def velocity_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """PPO trained with action.mode velocity: the same Box(-1, 1, (2,)) as acceleration."""
    out = tmp_path_factory.mktemp("velocity")
    return rl.train("ppo", "cut-in", 64, seed=0, out_dir=out, config={"env": VELOCITY, "train": ONE_ROLLOUT})


def _run_episode(agent, scenario: str = "cut-in", seed: int = 0) -> dict:
    env = gym.make(av_mpc_env.env_id(scenario), config={"observation": {"type": agent.observation}})
    obs, info = env.reset(seed=seed)
    agent.reset(env.observation_space, env.action_space, info)
    for _ in range(10_000):
        action = agent.act(obs)
        assert env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            env.close()
            return info
    raise AssertionError("episode did not end")


def _probe_actions(agent: rl.RLAgent, n: int = 16) -> np.ndarray:
    env = rl.make_training_env("cut-in", randomized=False)
    agent.reset(env.observation_space, env.action_space, {"scenario": "cut-in"})
    obs = np.random.default_rng(0).uniform(-1, 1, (n, *env.observation_space.shape)).astype(np.float32)
    return np.stack([agent.act(o) for o in obs])


def test_ppo_train_save_load_and_full_episode(ppo_model: Path) -> None:
    assert ppo_model.name == "ppo-cut-in-seed3.zip" and ppo_model.is_file()
    meta = json.loads(rl.sidecar_path(ppo_model).read_text())
    assert meta["algo"] == "ppo" and meta["scenario"] == "cut-in" and meta["steps"] == 2048
    assert meta["seed"] == 3 and meta["observation_type"] == "kinematics"
    assert meta["reward_weights"]["collision"] > 0 and meta["hyperparameters"]["n_steps"] == 256
    assert meta["reward_weights"]["band_samples"] == "last"  # which samples the comfort and jerk terms read
    assert meta["hyperparameters"]["total_timesteps"] == 2048 and meta["trained_timesteps"] >= 2048
    agent = make_agent(f"rl:{ppo_model}")
    assert isinstance(agent, rl.RLAgent) and agent.algo == "ppo" and agent.observation == "kinematics"
    info = _run_episode(agent)
    metrics = info["episode_metrics"]
    assert metrics and all(math.isfinite(float(v)) for v in metrics.values())
    stats = agent.stats()
    assert stats == AgentStats()  # a policy network: no solver, no fallbacks


def test_same_seed_same_policy(ppo_model: Path, tmp_path: Path) -> None:
    again = rl.train("ppo", "cut-in", 2048, seed=3, out_dir=tmp_path, config=TINY_PPO)
    a = _probe_actions(rl.load_rl_agent(ppo_model))
    b = _probe_actions(rl.load_rl_agent(again))
    np.testing.assert_array_equal(a, b)


def test_sac_tiny_run_and_registered_agent(tmp_path: Path) -> None:
    path = rl.train("sac", "cut-in", 300, seed=0, out_dir=tmp_path, config=TINY_SAC, progress=True)
    assert path.name == "sac-cut-in-seed0.zip"
    loaded = make_agent(f"rl:{path}")
    assert loaded.algo == "sac"
    assert rl.load_rl_agent(path.with_suffix("")).algo == "sac"  # SB3 style: .zip may be left off
    agent = make_agent("sac", {"model_dir": str(tmp_path), "seed": 0})
    info = _run_episode(agent)
    assert all(math.isfinite(float(v)) for v in info["episode_metrics"].values())
    np.testing.assert_array_equal(_probe_actions(loaded), _probe_actions(agent._agents["cut-in"]))


def test_sac_exploration_options_reach_sb3_and_the_sidecar(tmp_path: Path) -> None:
    """use_sde / target_entropy reach SB3 and the sidecar; sac-sde (gSDE) trains and is found
    by name as sac-sde-<scenario>-seed<k>.zip."""
    config = {"train": {**TINY_SAC["train"], "target_entropy": -3.5}}
    path = rl.train("sac", "cut-in", 200, seed=0, out_dir=tmp_path, config=config, agent_config="sac-sde")
    assert path.name == "sac-sde-cut-in-seed0.zip"
    model = rl.load_rl_agent(path).model
    assert model.use_sde and model.target_entropy == -3.5
    meta = json.loads(rl.sidecar_path(path).read_text())
    assert meta["hyperparameters"]["use_sde"] is True and meta["hyperparameters"]["target_entropy"] == -3.5
    agent = make_agent("sac-sde", {"model_dir": str(tmp_path)})
    assert agent.model_path("cut-in") == path
    with pytest.raises(FileNotFoundError, match="av-mpc train --algo sac --config sac-sde --scenario leader-braking"):
        agent.model_path("leader-braking")
    assert not rl.load_rl_config("sac").train.use_sde
    assert rl.load_rl_config("sac").train.sb3_kwargs()["target_entropy"] == "auto"  # SB3's -dim(actions)
    with pytest.raises(ConfigError, match=r"train\.target_entropy: 'high'"):
        rl.load_rl_config("sac", {"train": {"target_entropy": "high"}})


def test_rl_path_may_leave_off_zip_as_sb3_does(ppo_model: Path, tmp_path: Path, capsys) -> None:
    """rl:models/ppo-cut-in-seed0 is models/ppo-cut-in-seed0.zip for make_agent and the CLI as
    it was for load_rl_agent (make_agent said "RL model file not found ... train one")."""
    from agents.evaluation.cli import main

    stem = ppo_model.with_suffix("")
    assert make_agent(f"rl:{stem}").path == ppo_model == rl.resolve_model_file(stem)
    out = tmp_path / "run"
    assert main(["evaluate", "--scenario", "cut-in", "--agent", f"rl:{stem}", "--quiet", "--no-figures",
                 "--out", str(out)]) == 0, capsys.readouterr().err
    with pytest.raises(FileNotFoundError, match=r"nope or .*nope\.zip; train one"):
        make_agent(f"rl:{tmp_path / 'nope'}")


def _copy_model(source: Path, target: Path, size: int | None = None, sidecar: Path | None = None) -> Path:
    """``target``: the first ``size`` bytes of the model ``source`` (all: None), with ``sidecar``
    copied as its sidecar if given."""
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(source.read_bytes()[:size])
    if sidecar is not None:
        rl.sidecar_path(target).write_text(sidecar.read_text())
    return target


def test_damaged_or_other_algorithm_models_are_one_line_before_the_results_folder(
    ppo_model: Path, sac_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A truncated zip was an AssertionError traceback ('No data found in the saved file'), a SAC
    zip whose sidecar says ppo a TypeError traceback (exit 1); named agents failed in every
    episode after the results folder existed. Now: exit 2, one line naming the file, no folder."""
    from agents.evaluation.cli import main

    ppo_side = rl.sidecar_path(ppo_model)
    trunc = _copy_model(ppo_model, tmp_path / "trunc.zip", ppo_model.stat().st_size // 2, ppo_side)
    sac_as_ppo = _copy_model(sac_model, tmp_path / "sac_as_ppo.zip", sidecar=ppo_side)
    _copy_model(ppo_model, tmp_path / "models" / "ppo-cut-in-seed0.zip", 1000)  # named ppo: damaged
    _copy_model(sac_model, tmp_path / "models" / "ppo-leader-braking-seed0.zip")  # named ppo: a SAC model
    other_algo = _copy_model(ppo_model, tmp_path / "dqn.zip", sidecar=ppo_side)
    rl.sidecar_path(other_algo).write_text(json.dumps({**json.loads(ppo_side.read_text()), "algo": "dqn"}))
    monkeypatch.chdir(tmp_path)  # ppo's model_dir "models" is looked up in the working directory first
    cases = [
        ("cut-in", f"rl:{trunc}", rf"{trunc}: the file is damaged or not a stable-baselines3 PPO model \(ppo: "
                                  r"AssertionError: No data found in the saved file\); train it again"),
        ("cut-in", f"rl:{sac_as_ppo}", rf"{sac_as_ppo} is a SAC model, not a PPO one \(its sidecar "
                                       r"sac_as_ppo\.json says ppo\)"),
        ("cut-in", "ppo", r"models/ppo-cut-in-seed0\.zip: the file is damaged .* train it again with: "
                          r"av-mpc train --algo ppo --scenario cut-in --seed 0 --out models"),
        ("leader-braking", "ppo", r"models/ppo-leader-braking-seed0\.zip is a SAC model, not a PPO one "
                                  r"\(agent ppo loads PPO models\)"),
        ("cut-in", f"rl:{other_algo}", rf"{rl.sidecar_path(other_algo)}: algo 'dqn' is not one of ppo, sac; the "
                                       r"sidecar is damaged"),  # it said "unknown RL algorithm 'dqn'", no file
    ]
    for scenario, agent, message in cases:
        out = tmp_path / "run"
        assert main(["evaluate", "--scenario", scenario, "--agent", agent, "--quiet", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert re.search(message, err) and err.count("\n") == 1 and "Traceback" not in err, err
        assert not out.exists()
    with pytest.raises(ValueError, match="is a SAC model"):
        rl.load_rl_agent(sac_as_ppo)
    assert rl.load_rl_agent(_copy_model(sac_model, tmp_path / "no_sidecar.zip")).algo == "sac"


def test_missing_model_file_names_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope.zip"
    with pytest.raises(FileNotFoundError, match=r"nope\.zip") as exc:
        make_agent(f"rl:{missing}")
    assert "av-mpc train" in str(exc.value)
    agent = make_agent("ppo", {"model_dir": str(tmp_path)})
    env = rl.make_training_env("leader-braking", randomized=False)
    _, info = env.reset(seed=0)
    with pytest.raises(FileNotFoundError, match=r"ppo-leader-braking-seed0\.zip") as exc:
        agent.reset(env.observation_space, env.action_space, info)
    assert "av-mpc train --algo ppo --scenario leader-braking" in str(exc.value)


def test_bad_algo_and_bad_config(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="allowed: ppo, sac"):
        rl.train("dqn", "cut-in", 10, seed=0, out_dir=tmp_path)
    with pytest.raises(ConfigError, match="learning_rat"):
        rl.train("ppo", "cut-in", 10, seed=0, out_dir=tmp_path, config={"train": {"learning_rat": 1e-3}})
    with pytest.raises(ConfigError, match="ent_coef"):
        rl.load_rl_config("sac", {"train": {"ent_coef": "often"}})
    with pytest.raises(ConfigError, match="unknown scenario"):
        rl.train("ppo", "no-such-scenario", 10, seed=0, out_dir=tmp_path)
    assert not list(tmp_path.iterdir())  # nothing trained or saved on a bad request


def test_observation_space_mismatch_is_a_clear_error(ppo_model: Path) -> None:
    agent = rl.load_rl_agent(ppo_model)
    env = gym.make(av_mpc_env.env_id("cut-in"), config={"observation": {"type": "kinematics", "vehicles_count": 3}})
    _, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="observation space"):
        agent.reset(env.observation_space, env.action_space, info)


def test_default_configs_validate() -> None:
    ppo, sac = rl.load_rl_config("ppo"), rl.load_rl_config("sac")
    assert ppo.train.total_timesteps == sac.train.total_timesteps == 200_000
    assert ppo.model_dir == sac.model_dir == "models"


def test_missing_stable_baselines3_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import now raises ImportError
    with pytest.raises(ImportError, match=r'pip install -e "\.\[rl\]"'):
        rl.train("ppo", "cut-in", 10, seed=0, out_dir=Path("unused"))


def test_ppo_dr_trains_over_lag_ranges_and_is_found_by_name(tmp_path: Path) -> None:
    """ppo-dr: the training env draws tau and dead time per reset besides the scenario's own
    ranges; the model is saved and looked up as ppo-dr-<scenario>-seed<k>.zip."""
    dr = make_agent("ppo-dr").config.domain_randomization
    env = rl.make_training_env("cut-in", True, None, dr)
    draws = []
    for seed in range(4):
        env.reset(seed=seed)
        c = env.unwrapped.cfg
        draws.append((c.ego.actuator.tau_s, c.ego.actuator.dead_time_s, c.vehicles[0].x_m))
    env.close()
    taus, deads, xs = zip(*draws)
    assert len(set(taus)) == 4 and all(0.1 <= t <= 1.0 for t in taus) and all(0.0 <= d <= 0.3 for d in deads)
    assert len(set(xs)) == 4  # the scenario's own ranges are still drawn
    path = rl.train("ppo", "cut-in", 512, seed=1, out_dir=tmp_path, agent_config="ppo-dr",
                    config={"train": {"n_envs": 1, "n_steps": 256, "batch_size": 128, "n_epochs": 1}})
    assert path.name == "ppo-dr-cut-in-seed1.zip"
    assert json.loads(rl.sidecar_path(path).read_text())["domain_randomization"][0]["key"] == "ego.actuator.tau_s"
    agent = make_agent("ppo-dr", {"model_dir": str(tmp_path), "seed": 1})
    assert agent.model_path("cut-in") == path
    with pytest.raises(FileNotFoundError, match="av-mpc train --algo ppo --config ppo-dr --scenario leader-braking"):
        agent.model_path("leader-braking")


def test_training_takes_whole_rollouts_and_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A budget of 100 steps trains one whole rollout (2 x 256): the note and the progress bar
    say 512, as SB3 does (the bar counted to 512 of 100 without a word). Training leaves nothing
    in the temp folder (SB3's default logger made an empty ``SB3-<date>`` folder per run)."""
    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    path = rl.train("ppo", "cut-in", 100, seed=0, out_dir=tmp_path, config=TINY_PPO, progress=True)
    meta = json.loads(rl.sidecar_path(path).read_text())
    assert meta["trained_timesteps"] == rl.trained_steps(rl.load_rl_config("ppo", TINY_PPO).train, 100) == 512
    err = capsys.readouterr().err
    assert "note: ppo trains in whole rollouts of 512 env steps: 512 steps for a budget of 100" in err
    sac = {"train": {"n_envs": 3, "train_freq": 8, "learning_starts": 1000}}  # no update: fast
    meta = json.loads(rl.sidecar_path(rl.train("sac", "cut-in", 100, 0, tmp_path, config=sac)).read_text())
    assert meta["trained_timesteps"] == rl.trained_steps(rl.load_rl_config("sac", sac).train, 100) == 120
    assert [p.name for p in temp.iterdir() if p.name.startswith("SB3-")] == []


def test_rl_agent_runs_on_the_env_it_was_trained_on(velocity_model: Path, tmp_path: Path, capsys) -> None:
    """rl:PATH runs on its sidecar's env_overrides, applied as an entry's env is (a velocity-mode
    model ran in acceleration mode, the same Box, without a word); a conflicting experiment
    setting is refused up front, naming both values."""
    from agents.evaluation.api import run_experiment
    from agents.evaluation.cli import main
    from agents.evaluation.experiment import AgentSpec, Experiment

    agent = f"rl:{velocity_model}"
    columns = ["min_front_gap_m", "rms_jerk", "return", "decision_steps"]
    auto = run_experiment(scenarios=["cut-in"], agents=[agent])[columns]
    by_hand = run_experiment(Experiment(agents=(AgentSpec(agent, env=VELOCITY),)))[columns]
    assert auto.equals(by_hand), (auto, by_hand)
    out = tmp_path / "run"
    assert main(["evaluate", "--scenario", "cut-in", "--agent", agent, "--quiet", "--no-figures", "--out", str(out)]) == 0
    assert yaml.safe_load((out / "experiment.yaml").read_text())["agents"][0]["env"] == VELOCITY
    exp = tmp_path / "x.yaml"
    exp.write_text(f"name: x\nscenarios: [cut-in]\nenv: {{action: {{mode: acceleration}}}}\nagents: ['{agent}']\n")
    assert main(["evaluate", "--experiment", str(exp), "--quiet", "--out", str(tmp_path / "refused")]) == 2
    err = capsys.readouterr().err
    assert (f"its model was trained with action.mode = 'velocity' (its sidecar {rl.sidecar_path(velocity_model)}), "
            "but the experiment's env sets action.mode = 'acceleration'") in err and err.count("\n") == 1, err
    assert not (tmp_path / "refused").exists()
    from agents.evaluation.experiment import with_training_envs

    sweep = {"env.action.mode": ["acceleration", "velocity"]}
    with pytest.raises(ConfigError, match=r"the sweep runs env\.action\.mode at \['acceleration', 'velocity'\]; .*"
                                          r"cells: \{env\.action\.mode: \['velocity'\]\}"):
        with_training_envs(Experiment(agents=(AgentSpec(agent),), sweep=sweep))
    only = Experiment(agents=(AgentSpec(agent, cells={"env.action.mode": ["velocity"]}),), sweep=sweep)
    assert with_training_envs(only).agents[0].env == VELOCITY


def test_named_rl_agents_run_on_their_config_env_which_the_model_must_match(velocity_model: Path, tmp_path: Path) -> None:
    """ppo's config env is its training env: applied at evaluation (it was ignored), and a model
    whose sidecar says another env is refused when loaded, with what to do."""
    from agents.evaluation.experiment import AgentSpec, Experiment
    from agents.evaluation.runner import tasks_of

    models = tmp_path / "models"
    _copy_model(velocity_model, models / "ppo-cut-in-seed0.zip", sidecar=rl.sidecar_path(velocity_model))
    plain = {"model_dir": str(models)}
    with pytest.raises(ValueError, match=r"was trained with env overrides \{'action': \{'mode': 'velocity'\}\} "
                                         r"\(ppo-cut-in-seed0\.json\), but agent ppo's config env is \{\}") as exc:
        make_agent("ppo", plain).agent_for("cut-in")
    assert "rl:" in str(exc.value)
    config = {**plain, "env": VELOCITY}
    assert isinstance(make_agent("ppo", config).agent_for("cut-in"), rl.RLAgent)
    from agents.evaluation.experiment import with_training_envs

    exp = with_training_envs(Experiment(agents=(AgentSpec("ppo", config=config),)))
    assert [t.env_config for t in tasks_of(exp)] == [VELOCITY]
    shipped = with_training_envs(Experiment(agents=(AgentSpec("ppo"), AgentSpec("ppo-dr"), AgentSpec("sac"))))
    assert all(a.env == {} for a in shipped.agents)  # the shipped models: trained on the scenarios as they are


def test_a_model_trained_with_other_observation_settings_runs_or_is_refused_before_the_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    """vehicles_count 3 (observation 25 long, not 55): with its sidecar the episodes get that
    observation (every episode failed, after the folder existed); without one, the space
    mismatch is one error before the folder."""
    from agents.evaluation.cli import main

    model = rl.train("ppo", "cut-in", 64, seed=0, out_dir=tmp_path / "m",
                     config={"env": {"observation": {"vehicles_count": 3}}, "train": ONE_ROLLOUT})
    out = tmp_path / "run"
    assert main(["evaluate", "--scenario", "cut-in", "--agent", f"rl:{model}", "--quiet", "--no-figures",
                 "--out", str(out)]) == 0, capsys.readouterr().err
    assert len((out / "episodes.csv").read_text().splitlines()) == 2 and not (out / "errors.jsonl").exists()
    rl.sidecar_path(model).unlink()
    capsys.readouterr()
    with pytest.warns(UserWarning, match=r"has no sidecar"):  # the warning's own test is below
        assert main(["evaluate", "--scenario", "cut-in", "--agent", f"rl:{model}", "--quiet",
                     "--out", str(tmp_path / "r2")]) == 2
    err = capsys.readouterr().err
    assert "was trained on observation space Box(-1.0, 1.0, (25,), float32) but the env gives" in err, err
    assert err.count("\n") == 1 and not (tmp_path / "r2").exists()


def test_training_env_with_another_observation_type_is_refused_before_training(tmp_path: Path) -> None:
    """make_training_env replaced it with kinematics without a word (and evaluation then
    refused the model's recorded env)."""
    with pytest.raises(ConfigError, match=r"env.observation.type: 'scene', but the RL agents observe 'kinematics'"):
        rl.train("ppo", "cut-in", 10, 0, tmp_path, config={**TINY_PPO, "env": {"observation": {"type": "scene"}}})
    assert not any(tmp_path.iterdir())


def test_a_model_without_a_sidecar_is_run_with_a_warning_naming_the_file(ppo_model: Path, tmp_path: Path) -> None:
    """A model trained outside ``av-mpc train`` (no sidecar) in velocity mode ran in
    acceleration mode without a word (the same Box): the env it was trained on is unknown."""
    bare = _copy_model(ppo_model, tmp_path / "mine.zip")
    with pytest.warns(UserWarning, match=r"mine\.zip has no sidecar mine\.json: it runs on the experiment's env; .*"
                                         r"write them to .*mine\.json as \{\"env_overrides\": \{\.\.\.\}\}"):
        assert rl.training_env(f"rl:{bare}") == ({}, f"its sidecar {rl.sidecar_path(bare)}")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rl.training_env(f"rl:{ppo_model}")  # with its sidecar: nothing to say
