"""Reinforcement-learning baselines: stable-baselines3 PPO and SAC (``MlpPolicy``).

Train, then evaluate like any other agent::

    from agents.baselines.rl import train
    zip_path = train("ppo", "cut-in", steps=200_000, seed=0, out_dir=Path("models"))
    agent = make_agent(f"rl:{zip_path}")     # a saved model file
    agent = make_agent("ppo")                # models/ppo-<info["scenario"]>-seed0.zip at reset

Training env
    ``gym.make(av_mpc_env.env_id(scenario, randomized), config={"observation": {"type":
    "kinematics"}})``: the normalized flat ``Box(-1, 1, (7 + 6 * vehicles_count,))`` float32
    observation (ego block, then the nearest vehicles, see :mod:`av_mpc_env.observations`) and
    the common action ``Box(-1, 1, (2,))`` = [longitudinal, steering]. Optional overrides of
    the env config (e.g. reward weights, ``action.mode``) come from the agent config's ``env``
    mapping; they are stored in the sidecar (``env_overrides``), and the evaluation runs the
    model on them (:func:`training_env`). The randomized variant (default) draws the scenario's ranges at
    every reset from the env's seeded RNG. **Domain randomization** (``ppo-dr``,
    ``configs/agents/ppo-dr.yaml``): the config's ``domain_randomization`` ranges (e.g. the
    ego's ``ego.actuator.tau_s`` and ``dead_time_s``) are drawn as well, at every reset, on
    top of the scenario's own ranges; its models are named ``<model_name>-<scenario>-...``.
    **Exploration** (``sac-sde``, ``configs/agents/sac-sde.yaml``): SAC's ``train.use_sde``
    (generalized state-dependent exploration) and ``train.target_entropy`` are SB3's options of
    the same names; the defaults are SB3's (per-step Gaussian noise, target -action dims).

Reward used for training
    The env's own reward (:class:`av_mpc_env.env_config.RewardConfig`, computed in
    :mod:`av_mpc_env.rewards`), per decision step (10 Hz by default), with default weights::

        r =  0.1  * min(v / v_desired, 1)          progress: speed relative to the task's speed
           - 10   * crashed                         safety: collision (the episode then ends)
           - 0.05 * dist(a, [-0.981, 0.981])        comfort: realised accel outside the band [m/s^2]
           - 0.01 * dist(j, [-1.25, 0.909])         jerk outside its comfort band [m/s^3]
           - 1.0  * stop_line_overrun_m             past a red stop line [m], every step
           - 5    * off_road                        left the road (the episode then ends)
           - 0.05 * |lane - task.target_lane|       lane: away from the task's lane [lanes]

    ``dist(x, [lo, hi])`` is the distance of ``x`` to the band (0 inside), ``a`` and ``j`` the
    realised acceleration and jerk at the last simulation step of the decision (the env's
    ``reward.band_samples: last``, on which the shipped models were trained; ``decision_mean``,
    the mean over the decision's steps, sees the jerk of a command change, which the last step
    misses in velocity mode or with an ideal actuator: :func:`av_mpc_env.rewards.reward_terms`).
    Episodes end
    on collision or off-road (terminated) or at ``duration_s`` (truncated, bootstrapped by
    SB3 via ``TimeLimit.truncated``).

Files
    ``out_dir/<algo>-<scenario>-seed<seed>.zip`` (SB3's format) and a JSON sidecar with the
    same stem (algo, scenario, randomized, steps, seed, hyperparameters, env overrides,
    the resolved reward section as ``reward_weights`` (the weights and ``band_samples``; a
    sidecar without ``band_samples`` predates the key and was trained with ``last``),
    observation type and shape, action shape, av-mpc / SB3 / torch versions,
    wall time and steps/s of training, final episode-return statistics).

Determinism
    ``seed`` seeds SB3 (Python, numpy, torch and the env's reset seeds); training is run
    with ``torch_threads`` (default 1) CPU threads, so the same seed gives the same policy.
"""

from __future__ import annotations

import json
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import av_mpc_env
from agents.base import AgentStats, load_agent_config
from av_mpc_env.config import ConfigError, deep_merge, from_dict, spec, to_dict
from av_mpc_env.env_config import RandomRange

ALGOS: tuple[str, ...] = ("ppo", "sac")
OBSERVATION_TYPE = "kinematics"
PROJECT_ROOT = Path(__file__).resolve().parents[2]
_INSTALL_HINT = 'stable-baselines3 is not installed; install the RL extra with: pip install -e ".[rl]"'


# ---------------------------------------------------------------------------- configs
def _is_number(x: Any) -> bool:
    """An int or float from YAML (a bool is not a number here)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _check_net_arch(net_arch: tuple[int, ...], where: str) -> None:
    if not net_arch or any(n < 1 for n in net_arch):
        raise ConfigError(f"{where}.net_arch: need one or more positive layer sizes, got {list(net_arch)}")


@dataclass(frozen=True)
class PPOTrainConfig:
    """PPO hyperparameters (stable-baselines3 names) and the default training budget."""

    total_timesteps: int = spec(200_000, lo=1, doc="default budget [env steps] when steps is None")
    n_envs: int = spec(4, lo=1, hi=64, doc="parallel envs (DummyVecEnv, sequential)")
    learning_rate: float = spec(3e-4, lo=0.0, lo_open=True, hi=1.0)
    n_steps: int = spec(512, lo=2, doc="rollout length per env; rollout = n_steps * n_envs")
    batch_size: int = spec(64, lo=2)
    n_epochs: int = spec(10, lo=1, hi=100)
    gamma: float = spec(0.99, lo=0.0, hi=1.0)
    gae_lambda: float = spec(0.95, lo=0.0, hi=1.0)
    clip_range: float = spec(0.2, lo=0.0, lo_open=True, hi=1.0)
    ent_coef: float = spec(0.0, lo=0.0, hi=1.0)
    vf_coef: float = spec(0.5, lo=0.0, hi=10.0)
    max_grad_norm: float = spec(0.5, lo=0.0, lo_open=True)
    log_std_init: float = spec(0.0, lo=-5.0, hi=2.0, doc="initial log std of the Gaussian policy")
    net_arch: tuple[int, ...] = spec((64, 64), doc="hidden layers of the policy and value nets")
    torch_threads: int = spec(1, lo=1, hi=64)

    def validate(self, where: str) -> None:
        _check_net_arch(self.net_arch, where)

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.PPO``."""
        return {
            "learning_rate": self.learning_rate, "n_steps": self.n_steps, "batch_size": self.batch_size,
            "n_epochs": self.n_epochs, "gamma": self.gamma, "gae_lambda": self.gae_lambda,
            "clip_range": self.clip_range, "ent_coef": self.ent_coef, "vf_coef": self.vf_coef,
            "max_grad_norm": self.max_grad_norm,
            "policy_kwargs": {"net_arch": list(self.net_arch), "log_std_init": self.log_std_init},
        }


@dataclass(frozen=True)
class SACTrainConfig:
    """SAC hyperparameters (stable-baselines3 names) and the default training budget."""

    total_timesteps: int = spec(200_000, lo=1, doc="default budget [env steps] when steps is None")
    n_envs: int = spec(1, lo=1, hi=64)
    learning_rate: float = spec(3e-4, lo=0.0, lo_open=True, hi=1.0)
    buffer_size: int = spec(200_000, lo=1)
    learning_starts: int = spec(1000, lo=0)
    batch_size: int = spec(256, lo=1)
    tau: float = spec(0.005, lo=0.0, lo_open=True, hi=1.0)
    gamma: float = spec(0.99, lo=0.0, hi=1.0)
    train_freq: int = spec(1, lo=1, doc="[env steps] between updates")
    gradient_steps: int = spec(1, lo=1)
    ent_coef: Any = spec("auto", doc="'auto', 'auto_<initial value>' or a fixed number >= 0")
    target_entropy: Any = spec("auto", doc="entropy target of 'auto' ent_coef: 'auto' (-action dims) or a number")
    use_sde: bool = spec(False, doc="generalized state-dependent exploration (gSDE) in place of per-step Gaussian noise")
    net_arch: tuple[int, ...] = spec((256, 256), doc="hidden layers of the actor and critics")
    torch_threads: int = spec(1, lo=1, hi=64)

    def validate(self, where: str) -> None:
        _check_net_arch(self.net_arch, where)
        e = self.ent_coef
        ok = (_is_number(e) and e >= 0) or e == "auto"
        if isinstance(e, str) and e.startswith("auto_"):
            try:
                ok = float(e[5:]) > 0
            except ValueError:
                ok = False
        if not ok:
            raise ConfigError(f"{where}.ent_coef: {e!r} is not allowed; use 'auto', 'auto_0.1' or a number >= 0")
        t = self.target_entropy
        if not (t == "auto" or (_is_number(t) and math.isfinite(t))):
            raise ConfigError(f"{where}.target_entropy: {t!r} is not allowed; use 'auto' or a finite number, e.g. -4")

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.SAC``."""
        return {
            "learning_rate": self.learning_rate, "buffer_size": self.buffer_size,
            "learning_starts": self.learning_starts, "batch_size": self.batch_size, "tau": self.tau,
            "gamma": self.gamma, "train_freq": self.train_freq, "gradient_steps": self.gradient_steps,
            "ent_coef": self.ent_coef, "target_entropy": self.target_entropy, "use_sde": self.use_sde,
            "policy_kwargs": {"net_arch": list(self.net_arch)},
        }


@dataclass(frozen=True)
class _ModelAgentConfig:
    """Fields shared by ``configs/agents/ppo.yaml`` and ``sac.yaml``."""

    model_dir: str = spec("models", doc="relative: to the working directory, else the project root")
    seed: int = spec(0, lo=0, doc="training seed of the model to load")
    device: str = spec("cpu", choices=("cpu", "auto", "cuda"))
    env: Any = spec(None, doc="training env config overrides (mapping), e.g. reward weights")
    model_name: str | None = spec(None, doc="model file prefix (default: the algorithm), e.g. ppo-dr")
    #: ranges drawn at every training reset besides the scenario's own (domain randomization)
    domain_randomization: tuple[RandomRange, ...] = ()

    def validate(self, where: str) -> None:
        _check_env_overrides(self.env, where)


@dataclass(frozen=True)
class PPOAgentConfig(_ModelAgentConfig):
    """``configs/agents/ppo.yaml``: where the evaluation finds models, and how to train one."""

    train: PPOTrainConfig = field(default_factory=PPOTrainConfig)


@dataclass(frozen=True)
class SACAgentConfig(_ModelAgentConfig):
    """``configs/agents/sac.yaml``: where the evaluation finds models, and how to train one."""

    train: SACTrainConfig = field(default_factory=SACTrainConfig)


@dataclass(frozen=True)
class LoadConfig:
    """Config of ``make_agent("rl:PATH", config)``."""

    device: str = spec("cpu", choices=("cpu", "auto", "cuda"))


_AGENT_CONFIGS: dict[str, type] = {"ppo": PPOAgentConfig, "sac": SACAgentConfig}


def _check_env_overrides(env: Any, where: str) -> None:
    if env is not None and not isinstance(env, dict):
        raise ConfigError(f"{where}.env: expected a mapping of env config overrides, got {env!r}")


def _check_algo(algo: str) -> str:
    key = algo.lower() if isinstance(algo, str) else algo
    if key not in ALGOS:
        raise ValueError(f"unknown RL algorithm {algo!r}; allowed: {', '.join(ALGOS)}")
    return key


def load_rl_config(algo: str, overrides: dict[str, Any] | None = None) -> PPOAgentConfig | SACAgentConfig:
    """The validated config of ``algo``: its agent config (``configs/agents/<algo>.yaml``)
    merged with ``overrides``."""
    algo = _check_algo(algo)
    data = deep_merge(load_agent_config(algo), overrides or {})
    return from_dict(_AGENT_CONFIGS[algo], data, where=f"{algo}.yaml")


# ---------------------------------------------------------------------------- SB3 access
def _sb3() -> Any:
    """The stable_baselines3 module, or an ImportError telling how to install it."""
    try:
        import stable_baselines3  # noqa: PLC0415 (optional dependency)
    except ImportError as exc:
        raise ImportError(_INSTALL_HINT) from exc
    return stable_baselines3


def _algo_class(algo: str) -> Any:
    sb3 = _sb3()
    return {"ppo": sb3.PPO, "sac": sb3.SAC}[_check_algo(algo)]


def model_filename(algo: str, scenario: str, seed: int, model_name: str | None = None) -> str:
    """``<algo or model_name>-<scenario>-seed<seed>.zip``."""
    return f"{model_name or _check_algo(algo)}-{scenario}-seed{seed}.zip"


def sidecar_path(model_path: Path) -> Path:
    """The JSON metadata file next to a model zip (same stem)."""
    return Path(model_path).with_suffix(".json")


def train_command(algo: str, scenario: str, seed: int = 0, agent_config: str | None = None) -> str:
    """The CLI command that trains the model :func:`make_ppo` / :func:`make_sac` look for."""
    config = f" --config {agent_config}" if agent_config else ""
    return f"av-mpc train --algo {algo}{config} --scenario {scenario} --seed {seed}"


# ---------------------------------------------------------------------------- training
#: The registered RL agents and the algorithm of each (``train --config`` must match ``--algo``).
RL_AGENT_ALGOS = {"ppo": "ppo", "ppo-dr": "ppo", "sac": "sac", "sac-sde": "sac"}


def _check_agent_config(algo: str, agent_config: str) -> None:
    """``agent_config`` must be an RL agent of ``algo``: a SAC model saved under ``ppo-dr``'s
    name would replace the shipped PPO-DR model and fail at its first load."""
    if agent_config not in RL_AGENT_ALGOS:
        raise ValueError(f"--config: {agent_config!r} is not an RL agent config; choose one of "
                         f"{', '.join(RL_AGENT_ALGOS)}")
    if RL_AGENT_ALGOS[agent_config] != algo:
        raise ValueError(f"--config: {agent_config} is a {RL_AGENT_ALGOS[agent_config].upper()} config; "
                         f"train it with --algo {RL_AGENT_ALGOS[agent_config]} (got --algo {algo})")


def _check_observation_type(env_overrides: dict[str, Any] | None) -> None:
    """Refuse training-env overrides with another ``observation.type`` than the RL agents'
    ``kinematics``: :func:`make_training_env` would replace it silently, and the evaluation
    then refuses the model's recorded env (the runner gives the agent kinematics)."""
    observation = (env_overrides or {}).get("observation")
    given = observation.get("type", OBSERVATION_TYPE) if isinstance(observation, dict) else OBSERVATION_TYPE
    if given != OBSERVATION_TYPE:
        raise ConfigError(f"env.observation.type: {given!r}, but the RL agents observe {OBSERVATION_TYPE!r} "
                          "(their policies read the kinematics vector); drop observation.type from the env overrides")


def make_training_env(
    scenario: str,
    randomized: bool = True,
    env_overrides: dict[str, Any] | None = None,
    domain_randomization: tuple[RandomRange, ...] = (),
) -> gym.Env:
    """The env RL agents train on: the scenario with the ``kinematics`` observation; with
    ``domain_randomization``, those ranges are drawn at every reset after the scenario's own."""
    config = deep_merge(env_overrides or {}, {"observation": {"type": OBSERVATION_TYPE}})
    if domain_randomization:
        own = av_mpc_env.load_scenario_config(scenario, config).randomization if randomized else ()
        config["randomization"] = [to_dict(r) for r in (*own, *domain_randomization)]
        randomized = True
    return gym.make(av_mpc_env.env_id(scenario, randomized), config=config)


def train(
    algo: str,
    scenario: str,
    steps: int | None,
    seed: int,
    out_dir: Path,
    config: dict[str, Any] | None = None,
    randomized: bool = True,
    progress: bool = False,
    agent_config: str | None = None,
) -> Path:
    """Train a PPO or SAC ``MlpPolicy`` on ``scenario`` and save it; returns the zip path.

    :param algo: ``"ppo"`` or ``"sac"``.
    :param steps: training budget [env steps]; None: the config's ``train.total_timesteps``.
    :param seed: seeds SB3 and the env resets; the same seed gives the same policy.
    :param out_dir: where ``<algo>-<scenario>-seed<seed>.zip`` and its ``.json`` sidecar go.
    :param config: overrides of ``configs/agents/<algo>.yaml`` (e.g. ``{"train": {...}}``).
    :param randomized: train on the randomized variant of the scenario.
    :param progress: show a tqdm progress bar (on stderr).
    :param agent_config: a registered RL agent whose YAML goes over ``<algo>.yaml`` (e.g.
        ``ppo-dr``: domain randomization, models ``ppo-dr-<scenario>-seed<seed>.zip``).
    """
    algo = _check_algo(algo)
    if not 0 <= seed < 2**32:
        raise ValueError(f"seed: {seed} is out of range; allowed [0, 2**32 - 1]")
    if agent_config:
        _check_agent_config(algo, agent_config)
        config = deep_merge(load_agent_config(agent_config), config or {})
    cls = _algo_class(algo)
    cfg = load_rl_config(algo, config)
    _check_observation_type(cfg.env)
    tc = cfg.train
    budget = tc.total_timesteps if steps is None else int(steps)
    if budget < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    av_mpc_env.env_id(scenario)  # unknown scenario -> ConfigError listing the available ones
    import torch  # noqa: PLC0415 (optional dependency, present with SB3)

    torch.set_num_threads(tc.torch_threads)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)  # before training: a bad --out fails at once
    trained = trained_steps(tc, budget)
    if progress and trained != budget:
        print(f"note: {algo} trains in whole rollouts of {_rollout_steps(tc)} env steps: {trained} steps for "
              f"a budget of {budget}", file=sys.stderr)
    vec_env = _make_vec_env(scenario, randomized, cfg.env, tc.n_envs, cfg.domain_randomization)
    try:
        model = cls("MlpPolicy", vec_env, seed=seed, device=cfg.device, verbose=0, **tc.sb3_kwargs())
        model.set_logger(_silent_logger())
        t0 = time.perf_counter()
        callback = _progress_callback(trained, f"{algo} {scenario}") if progress else None
        model.learn(total_timesteps=budget, callback=callback)
        wall_s = time.perf_counter() - t0
        zip_path = out_dir / model_filename(algo, scenario, seed, cfg.model_name)
        model.save(zip_path)
        meta = _sidecar(algo, scenario, randomized, budget, seed, cfg, vec_env, model, wall_s)
    finally:
        vec_env.close()
    sidecar_path(zip_path).write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return zip_path


def _silent_logger() -> Any:
    """An SB3 logger without outputs: with verbose 0 SB3's own one still creates an empty
    ``/tmp/SB3-<date>`` folder per ``learn`` (one per training run left behind)."""
    from stable_baselines3.common.logger import Logger  # noqa: PLC0415

    return Logger(folder=None, output_formats=[])


def _rollout_steps(tc: PPOTrainConfig | SACTrainConfig) -> int:
    """Env steps SB3 collects between budget checks: PPO a whole rollout (n_steps per env),
    SAC train_freq steps of every env."""
    return tc.n_steps * tc.n_envs if isinstance(tc, PPOTrainConfig) else tc.train_freq * tc.n_envs


def trained_steps(tc: PPOTrainConfig | SACTrainConfig, budget: int) -> int:
    """The env steps ``model.learn(total_timesteps=budget)`` takes: SB3 stops at the first
    whole rollout at or beyond the budget (PPO with 4 x 512: 2048 steps for a budget of 64)."""
    return -(-budget // _rollout_steps(tc)) * _rollout_steps(tc)


def _progress_callback(total: int, desc: str) -> Any:
    """A tqdm progress bar over env steps (SB3's own bar would need ``rich`` as well)."""
    from stable_baselines3.common.callbacks import BaseCallback  # noqa: PLC0415

    from agents.progress import progress_bar  # noqa: PLC0415

    class ProgressBar(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = progress_bar(total=total, unit="step", desc=desc)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return ProgressBar()


def _make_vec_env(scenario: str, randomized: bool, env_overrides: dict[str, Any] | None, n_envs: int,
                  domain_randomization: tuple[RandomRange, ...] = ()) -> Any:
    from stable_baselines3.common.monitor import Monitor  # noqa: PLC0415
    from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: PLC0415

    def factory() -> gym.Env:
        return Monitor(make_training_env(scenario, randomized, env_overrides, domain_randomization))

    return DummyVecEnv([factory] * n_envs)


def _sidecar(
    algo: str, scenario: str, randomized: bool, steps: int, seed: int,
    cfg: PPOAgentConfig | SACAgentConfig, vec_env: Any, model: Any, wall_s: float,
) -> dict[str, Any]:
    base = vec_env.envs[0].unwrapped
    returns = [float(ep["r"]) for ep in model.ep_info_buffer]
    lengths = [int(ep["l"]) for ep in model.ep_info_buffer]
    return {
        "algo": algo,
        "scenario": scenario,
        "randomized": randomized,
        "env_id": av_mpc_env.env_id(scenario, randomized),
        "steps": steps,
        "seed": seed,
        # the budget of this run (the config's total_timesteps is only the default of --steps)
        "hyperparameters": {**to_dict(cfg.train), "total_timesteps": steps},
        "trained_timesteps": int(model.num_timesteps),  # whole rollouts: may exceed steps
        "env_overrides": cfg.env or {},
        "domain_randomization": [to_dict(r) for r in cfg.domain_randomization],
        "reward_weights": to_dict(base.base_cfg.reward),  # with band_samples: what the band terms read
        "observation_type": OBSERVATION_TYPE,
        "observation_shape": list(vec_env.observation_space.shape),
        "action_shape": list(vec_env.action_space.shape),
        "versions": {"av-mpc": _version("av-mpc"), "stable-baselines3": _version("stable-baselines3"),
                     "torch": _version("torch")},
        "train_wall_s": round(wall_s, 3),
        "train_steps_per_s": round(model.num_timesteps / max(wall_s, 1e-9), 1),
        "final_episodes": {"count": len(returns),
                           "return_mean": float(np.mean(returns)) if returns else None,
                           "length_mean": float(np.mean(lengths)) if lengths else None},
    }


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "unknown"


# ---------------------------------------------------------------------------- the agent
class RLAgent:
    """A trained SB3 policy behind the Agent protocol; reads the ``kinematics`` observation.

    ``act(obs)``: ``model.predict(obs, deterministic=True)``, float32, clipped to the action
    space. ``stats()``: policy inference time per step [ms]; no solver, so 0 failures.
    """

    observation = OBSERVATION_TYPE

    def __init__(self, model: Any, path: Path, algo: str, meta: dict[str, Any] | None = None,
                 name: str | None = None) -> None:
        self.model = model
        self.path = Path(path)
        self.algo = algo
        self.meta = meta or {}
        self.name = name or f"rl:{path}"
        self._low: np.ndarray | None = None  # the action bounds, from reset()
        self._high: np.ndarray | None = None
        self._shape: tuple[int, ...] = tuple(model.action_space.shape)

    def check_env(self, scenario: str, observation_space: gym.Space, action_space: gym.Space) -> None:
        """Refuse an env whose spaces are not the ones the model was trained on; the evaluation
        calls it once per env before any episode (:func:`agents.evaluation.runner.check_agents`),
        ``reset`` at every episode. ``scenario`` is unused: this agent has one model."""
        _check_space("observation", self.model.observation_space, observation_space, self.path)
        _check_space("action", self.model.action_space, action_space, self.path)

    def reset(self, observation_space: gym.Space, action_space: gym.Space, info: dict[str, Any]) -> None:
        """Check that the env's spaces are the ones the model was trained on."""
        self.check_env(str(info.get("scenario", "")), observation_space, action_space)
        if not isinstance(action_space, gym.spaces.Box):
            raise ValueError(f"{self.name}: needs a Box action space, got {action_space}")
        self._low = np.asarray(action_space.low, dtype=np.float32)
        self._high = np.asarray(action_space.high, dtype=np.float32)
        self._shape = tuple(action_space.shape)

    def act(self, obs: Any) -> np.ndarray:
        """Deterministic action for one ``kinematics`` observation (shape ``(7 + 6 V,)``)."""
        if self._low is None:
            raise RuntimeError(f"{self.name}: call reset(observation_space, action_space, info) before act()")
        action, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return np.clip(np.asarray(action, dtype=np.float32).reshape(self._shape), self._low, self._high)

    def stats(self) -> AgentStats:
        """A policy network: no solver, no fallbacks (all counters 0)."""
        return AgentStats()


def _check_space(kind: str, trained: gym.Space, given: gym.Space, path: Path) -> None:
    same = (
        isinstance(given, gym.spaces.Box)
        and isinstance(trained, gym.spaces.Box)
        and trained.shape == given.shape
        and np.allclose(trained.low, given.low)
        and np.allclose(trained.high, given.high)
    )
    if not same:
        hint = (" (RL agents need the 'kinematics' observation with the same vehicles_count as in training)"
                if kind == "observation" else " (the same action mode and lateral setting as in training)")
        raise ValueError(f"RL model {path} was trained on {kind} space {trained} but the env gives {given}{hint}")


def training_env(agent: str, config: dict[str, Any] | None = None) -> tuple[dict[str, Any], str]:
    """The env overrides the model(s) of ``agent`` were trained with, and where they are read.

    Why: a model acts on the spaces, and the meaning of the actions, of its training env; the
    evaluation runs an RL agent's episodes on it (:func:`agents.evaluation.experiment.
    with_training_envs`). Read without loading a model:

    * ``rl:PATH``: the sidecar's ``env_overrides`` (``{}`` without a sidecar: unknown, the
      spaces are still checked before any episode);
    * a registered RL agent (``ppo``, ``ppo-dr``, ``sac``, ``sac-sde``): its config's ``env``, the
      overrides its models are trained with; each model's sidecar must agree when it is loaded
      (:meth:`ScenarioModelAgent.agent_for`);
    * any other agent: ``({}, "")``.

    :returns: (overrides, their source for messages: the sidecar, or the agent's config).
    """
    if agent.startswith("rl:"):
        zip_path = resolve_model_file(agent[3:])
        env = _read_sidecar(zip_path).get("env_overrides") or {}
        side = sidecar_path(zip_path)
        if not side.is_file():  # a model trained outside av-mpc train: its env is not known
            warnings.warn(
                f"{zip_path} has no sidecar {side.name}: it runs on the experiment's env; a model trained "
                "with other env settings of the same spaces (e.g. action.mode velocity, another actuator lag) "
                f"would drive them wrongly: write them to {side} as {{\"env_overrides\": {{...}}}} "
                "(the config= you gave gym.make; av-mpc train writes it)", UserWarning, stacklevel=2)
        if not isinstance(env, dict):
            raise ConfigError(f"{side}: env_overrides: expected a mapping of env config overrides, got {env!r}; "
                              "the sidecar is damaged: train the model again")
        return env, f"its sidecar {side}"
    if agent in RL_AGENT_ALGOS:
        from agents.base import make_agent  # noqa: PLC0415 (agents.base imports this module lazily)

        model_agent = make_agent(agent, config)
        if isinstance(model_agent, ScenarioModelAgent):
            return model_agent.training_env, f"agent {agent}'s config env"
    return {}, ""


def load_rl_agent(path: str | Path, config: dict[str, Any] | None = None) -> RLAgent:
    """Load a saved PPO/SAC model (``make_agent("rl:PATH")``).

    The algorithm comes from the JSON sidecar, else PPO then SAC are tried.
    :raises FileNotFoundError: the file does not exist (the message says how to train one).
    :raises ValueError: the file is damaged, or a model of another algorithm than its sidecar's.
    """
    cfg = from_dict(LoadConfig, config or {}, where="rl agent config")
    zip_path = resolve_model_file(path)
    meta = _read_sidecar(zip_path)
    stated = meta.get("algo")
    if stated is not None and (not isinstance(stated, str) or stated.lower() not in ALGOS):
        raise ValueError(f"{sidecar_path(zip_path)}: algo {stated!r} is not one of {', '.join(ALGOS)}; the sidecar "
                         "is damaged or of another library: train the model again (`av-mpc train` prints the path)")
    model, algo = _load_model(zip_path, stated, cfg.device, f"its sidecar {sidecar_path(zip_path).name} says {stated}",
                              "train it again (`av-mpc train` prints the path)")
    return RLAgent(model, zip_path, algo, meta, name=f"rl:{path}")


def resolve_model_file(path: str | Path) -> Path:
    """The model file ``rl:PATH`` names: ``PATH``, else ``PATH.zip`` (SB3's ``save`` and
    ``load`` add ``.zip``, so ``models/ppo-cut-in-seed0`` names ``models/ppo-cut-in-seed0.zip``).

    The one place that resolves the path of ``rl:PATH``, so that the evaluation's checks, the
    loader and the Ray executor's model shipping agree on which file it is.
    :raises FileNotFoundError: neither exists (the message says how to train one).
    """
    path = Path(path)
    candidates = [path] if path.suffix == ".zip" else [path, path.with_name(path.name + ".zip")]
    for c in candidates:
        if c.is_file():
            return c
    raise FileNotFoundError(
        f"RL model file not found: {' or '.join(map(str, candidates))}; train one with e.g. "
        f"`av-mpc train --algo ppo --scenario S --out {path.parent}` (it prints the path; or agents.baselines.rl.train)"
    )


def _read_sidecar(zip_path: Path) -> dict[str, Any]:
    side = sidecar_path(zip_path)
    if not side.is_file():
        return {}
    try:
        data = json.loads(side.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{side}: invalid JSON sidecar of {zip_path.name}: {exc}") from exc
    return data if isinstance(data, dict) else {}


def _load_model(zip_path: Path, algo: str | None, device: str, expected: str = "", fix: str = "") -> tuple[Any, str]:
    """The SB3 model in ``zip_path`` and its algorithm: ``algo`` (from the sidecar, or the
    agent's own), else the first of :data:`ALGOS` that loads it.

    A file that does not load is one ValueError saying why, because SB3's own errors do not:
    a model of another algorithm (SB3: ``TypeError: SACPolicy() got multiple values for
    keyword argument 'use_sde'``) or a damaged file (``AssertionError: No data found in the
    saved file``). The other algorithms are tried only then, to name the one it is.

    :param expected: why ``algo`` was expected, for the message (e.g. "its sidecar x.json says ppo").
    :param fix: what to do, for the message (e.g. the command that trains the model again).
    """
    classes = {name: _algo_class(name) for name in ALGOS}  # ImportError (no SB3) is not a damaged file
    tried = ALGOS if algo is None else (_check_algo(algo),)
    errors: list[str] = []
    for name in tried:
        try:
            return classes[name].load(zip_path, device=device), name
        except Exception as exc:  # noqa: BLE001 (SB3 raises anything on a file it cannot read)
            errors.append(f"{name}: {type(exc).__name__}: {' '.join(str(exc).split())}")
    fix = f"; {fix}" if fix else ""
    for other in (name for name in ALGOS if name not in tried):
        try:
            classes[other].load(zip_path, device=device)
        except Exception:  # noqa: BLE001 (not this algorithm's model either)
            continue
        raise ValueError(f"{zip_path} is a {other.upper()} model, not a {tried[0].upper()} one ({expected}){fix}")
    what = "a stable-baselines3 model" if algo is None else f"a stable-baselines3 {algo.upper()} model"
    raise ValueError(f"{zip_path}: the file is damaged or not {what} ({'; '.join(errors)}){fix}")


class ScenarioModelAgent:
    """``ppo`` / ``sac``: at ``reset`` loads ``model_dir/<algo>-<info["scenario"]>-seed<seed>.zip``.

    Models are cached per scenario, so an evaluation over many episodes loads each once.
    """

    observation = OBSERVATION_TYPE

    def __init__(self, algo: str, config: PPOAgentConfig | SACAgentConfig) -> None:
        self.algo = algo
        self.config = config
        self.name = algo
        self._agents: dict[str, RLAgent] = {}
        self._current: RLAgent | None = None

    def model_path(self, scenario: str) -> Path:
        """Where the model for ``scenario`` is expected (first existing of cwd / project root)."""
        name = model_filename(self.algo, scenario, self.config.seed, self.config.model_name)
        model_dir = Path(self.config.model_dir)
        candidates = [model_dir / name] if model_dir.is_absolute() else [model_dir / name, PROJECT_ROOT / model_dir / name]
        for c in candidates:
            if c.is_file():
                return c
        tried = " or ".join(str(c) for c in candidates)
        raise FileNotFoundError(
            f"{self.config.model_name or self.algo}: no trained model for scenario {scenario!r} (looked for {tried}); "
            f"train it with: {self.train_command(scenario)}"
        )

    def train_command(self, scenario: str) -> str:
        """The command that trains the model :meth:`model_path` looks for on ``scenario``."""
        return f"{train_command(self.algo, scenario, self.config.seed, self.config.model_name)} --out {self.config.model_dir}"

    def agent_for(self, scenario: str) -> RLAgent:
        """The model of ``scenario`` behind the Agent protocol, loaded at the first call.

        :raises FileNotFoundError: no model (:meth:`model_path`); ValueError: a damaged file or
            a model of another algorithm (:func:`_load_model`).
        """
        if scenario not in self._agents:
            path = self.model_path(scenario)
            meta = _read_sidecar(path)
            self._check_sidecar_env(path, meta)
            model, _ = _load_model(path, self.algo, self.config.device, f"agent {self.name} loads {self.algo.upper()} models",
                                   f"train it again with: {self.train_command(scenario)}")
            self._agents[scenario] = RLAgent(model, path, self.algo, meta, name=self.name)
        return self._agents[scenario]

    @property
    def training_env(self) -> dict[str, Any]:
        """The env overrides this agent's models are trained with (its config's ``env``)."""
        return dict(self.config.env or {})

    def _check_sidecar_env(self, path: Path, meta: dict[str, Any]) -> None:
        """Refuse a model trained on another env than the config's ``env``, which is what its
        episodes run on (:func:`training_env`): they would drive another env than the model's."""
        if not meta:  # no sidecar: nothing recorded to compare (the spaces are still checked)
            return
        trained = meta.get("env_overrides") or {}
        if json.dumps(trained, sort_keys=True) != json.dumps(self.training_env, sort_keys=True):
            raise ValueError(
                f"{path} was trained with env overrides {trained!r} ({sidecar_path(path).name}), but agent "
                f"{self.name}'s config env is {self.training_env!r}, the env its episodes run on; give the agent "
                f"config: {{env: {json.dumps(trained)}}}, or evaluate the model as rl:{path} (it runs on its own "
                "training env)"
            )

    def check_env(self, scenario: str, observation_space: gym.Space, action_space: gym.Space) -> None:
        """Load the model of ``scenario`` and check it against the env's spaces: the
        evaluation calls it before any episode (:func:`agents.evaluation.runner.check_agents`)."""
        self.agent_for(scenario).check_env(scenario, observation_space, action_space)

    def reset(self, observation_space: gym.Space, action_space: gym.Space, info: dict[str, Any]) -> None:
        scenario = info.get("scenario")
        if not scenario:
            raise ValueError(f"{self.algo}: the reset info has no 'scenario'; cannot choose a model")
        self._current = self.agent_for(scenario)
        self._current.reset(observation_space, action_space, info)

    def act(self, obs: Any) -> np.ndarray:
        if self._current is None:
            raise RuntimeError(f"{self.name}: call reset(observation_space, action_space, info) before act()")
        return self._current.act(obs)

    def stats(self) -> AgentStats:
        return AgentStats() if self._current is None else self._current.stats()


def make_ppo(config: dict[str, Any]) -> ScenarioModelAgent:
    """Factory of the registered ``ppo`` agent (config: ``configs/agents/ppo.yaml``)."""
    return ScenarioModelAgent("ppo", from_dict(PPOAgentConfig, config, where="ppo.yaml"))


def make_ppo_dr(config: dict[str, Any]) -> ScenarioModelAgent:
    """``ppo-dr``: PPO trained with domain randomization (``ppo-dr.yaml`` over ``ppo.yaml``)."""
    return ScenarioModelAgent("ppo", load_rl_config("ppo", config))


def make_sac(config: dict[str, Any]) -> ScenarioModelAgent:
    """Factory of the registered ``sac`` agent (config: ``configs/agents/sac.yaml``)."""
    return ScenarioModelAgent("sac", from_dict(SACAgentConfig, config, where="sac.yaml"))


def make_sac_sde(config: dict[str, Any]) -> ScenarioModelAgent:
    """``sac-sde``: SAC with gSDE exploration (``sac-sde.yaml`` over ``sac.yaml``)."""
    return ScenarioModelAgent("sac", load_rl_config("sac", config))


__all__ = [
    "ALGOS", "RL_AGENT_ALGOS", "LoadConfig", "PPOAgentConfig", "PPOTrainConfig", "RLAgent", "SACAgentConfig",
    "SACTrainConfig", "ScenarioModelAgent", "load_rl_agent", "load_rl_config", "make_ppo", "make_sac",
    "make_sac_sde", "make_training_env", "model_filename", "resolve_model_file", "train", "train_command",
    "training_env",
]
