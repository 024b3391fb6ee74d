"""Actuator identification shared by every MPC agent: fit a first-order lag and a dead time.

The AM paper (Babu et al., ACC 2019) identifies "a first-order approximation" of the transient
response to a velocity command from data; the speed-shaping agents use the same procedure on
the acceleration channel (``actuator.model: identified`` in either agent's config). [ours]
procedure (numpy only):

1. :func:`record_step_response` drives a gymnasium env's ego through its ordinary action
   interface. ``velocity`` mode: hold the current speed for ``settle_steps``, step the command
   up by ``step_mps`` for ``record_steps``, then back down for ``record_steps``; the speed is
   read from the ``scene`` observation at every decision step. ``acceleration`` mode: the
   same schedule with acceleration commands 0 -> ``step_mps2`` -> 0, the *realised*
   acceleration (scene ``accel_mps2``) is recorded. The steps are small (0.5 m/s, 0.5 m/s^2)
   so that the env's acceleration and jerk saturation are not hit (a saturated response is
   not first order: 0.5 m/s / 0.2 s = 2.5 m/s^2 < 4 m/s^2).
2. :func:`fit_first_order` fits, by least squares on all samples, the response of a held
   command u from the value y_s at the switch time t_s (y: speed or acceleration)::

       y(t) = u + (y_s - u) exp(-(t - t_s - T_d) / tau)   for t >= t_s + T_d, else y_s

   over a log-spaced grid of tau and a grid of dead times T_d, then refines around the best
   point with two finer grids (no scipy needed).

The identification runs on a separate env (a copy built from the same id and config, without
other vehicles so nothing can collide) — never on the episode's env. It is deterministic, so
:func:`identify_actuator` caches its fits per process (agents are rebuilt every episode).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from agents.lateral import lane_keeping_steering
from av_mpc_env.action_scale import ActionScale
from av_mpc_env.config import deep_merge, spec
from av_mpc_env.scene import SceneView

MODES = ("velocity", "acceleration")


@dataclass(frozen=True)
class SysIdConfig:
    """Step-response identification of the env's actuator (:mod:`agents.actuator_id`)."""

    step_mps: float = spec(0.5, lo=0.05, hi=15.0, doc="velocity mode: speed step; small: stay below the accel saturation")
    step_mps2: float = spec(0.5, lo=0.05, hi=4.0, doc="acceleration mode: acceleration step [m/s^2]")
    settle_steps: int = spec(30, lo=0, hi=500)
    record_steps: int = spec(40, lo=5, hi=500)
    env_id: str | None = spec(None, doc="env to copy for identification (else info['env_id'])")
    env_config: Any = spec(None, doc="config overrides of that env (else info['env_config'])")
    seed: int = spec(0, lo=0)


@dataclass(frozen=True)
class StepResponse:
    """Recorded speed samples.

    :param t: sample times [s], shape (K+1,); :param v: measured speeds [m/s], shape (K+1,);
    :param command: the speed command acting on ``[t[k], t[k+1])`` [m/s], shape (K,).
    """

    t: np.ndarray
    v: np.ndarray
    command: np.ndarray


@dataclass(frozen=True)
class ActuatorFit:
    """Identified first-order model: tau [s], dead time [s], RMS residual [m/s]."""

    tau_s: float
    dead_time_s: float
    rms_mps: float


def record_step_response(env: gym.Env, cfg: SysIdConfig, seed: int = 0) -> StepResponse:
    """Drive ``env`` (``scene`` observation) with a step up and a step down of its command.

    Velocity mode records the speed, acceleration mode the realised acceleration.
    """
    obs, info = env.reset(seed=seed)
    scale = ActionScale.from_info(info)
    if scale.mode not in MODES:
        raise ValueError(f"record_step_response needs action.mode in {MODES}, got {scale.mode!r}")
    quantity = "speed_mps" if scale.mode == "velocity" else "accel_mps2"
    dt = float(info["dt_s"])
    view = SceneView(obs)
    hold = view.ego(quantity)
    step = cfg.step_mps if scale.mode == "velocity" else cfg.step_mps2
    y_lane = view.ego("y_m")
    length = view.ego("length_m")
    schedule = [hold] * cfg.settle_steps + [hold + step] * cfg.record_steps
    schedule += [hold] * cfg.record_steps
    v = [hold]
    for command in schedule:
        steer = lane_keeping_steering(view.ego("y_m"), view.ego("heading_rad"), view.ego("speed_mps"), y_lane, length)
        action = scale.to_action(command, steer) if scale.lateral else scale.to_action(command)
        obs, _r, terminated, truncated, _info = env.step(action)
        view = SceneView(obs)
        v.append(view.ego(quantity))
        if terminated or truncated:
            break
    k = len(v) - 1
    return StepResponse(np.arange(k + 1) * dt, np.asarray(v, float), np.asarray(schedule[:k], float))


def simulate_first_order(resp: StepResponse, tau_s: float, dead_time_s: float) -> np.ndarray:
    """Model speeds at ``resp.t`` for the recorded commands, shape (K+1,).

    Exact for a piecewise-constant command: the delayed command w(t) = command(t - T_d)
    switches at ``t_switch + T_d``; between switches ``v`` relaxes exponentially towards w.
    Before the first sample the vehicle is assumed in steady state at the first command.
    """
    cmd = resp.command
    switch = [0] + [i for i in range(1, len(cmd)) if cmd[i] != cmd[i - 1]]
    times = resp.t[switch] + dead_time_s  # when each delayed command starts acting
    times[0] = resp.t[0]
    w = cmd[switch]
    v_at = np.empty(len(switch))
    v_at[0] = resp.v[0]
    for j in range(1, len(switch)):
        v_at[j] = w[j - 1] + (v_at[j - 1] - w[j - 1]) * math.exp(-(times[j] - times[j - 1]) / tau_s)
    seg = np.searchsorted(times, resp.t, side="right") - 1
    return w[seg] + (v_at[seg] - w[seg]) * np.exp(-(resp.t - times[seg]) / tau_s)


def fit_first_order(
    resp: StepResponse, tau_range_s: tuple[float, float] = (0.02, 5.0), dead_max_s: float = 1.0
) -> ActuatorFit:
    """Least-squares (tau, dead time) over grids, refined twice around the best point."""
    taus = np.geomspace(*tau_range_s, 50)
    deads = np.linspace(0.0, dead_max_s, 26)
    best = (np.inf, float(taus[0]), 0.0)
    ratio = (tau_range_s[1] / tau_range_s[0]) ** (1.0 / 49)  # the first grid's step
    for level in range(3):
        for tau in taus:
            for dead in deads:
                err = float(np.sum((simulate_first_order(resp, float(tau), float(dead)) - resp.v) ** 2))
                if err < best[0]:
                    best = (err, float(tau), float(dead))
        _, tau0, dead0 = best
        if level > 0:
            ratio = ratio ** (1.0 / 10)  # refine: half-width ratio**(1/10) around the best tau
        taus = np.geomspace(tau0 / ratio, tau0 * ratio, 21)
        d_step = deads[1] - deads[0]
        deads = np.unique(np.clip(np.linspace(dead0 - d_step, dead0 + d_step, 21), 0.0, dead_max_s))
    err, tau, dead = best
    return ActuatorFit(tau, dead, math.sqrt(err / len(resp.v)))


def identification_config(env_config: dict[str, Any] | None, mode: str = "velocity") -> dict[str, Any]:
    """The copy env's config: the same ego/actuator, action ``mode``, scene, an empty road."""
    override = {
        "observation": {"type": "scene"},
        "action": {"mode": mode, "lateral": True},
        "vehicles": [],
        "traffic": {"count": 0},
        "stop_line": {"enabled": False},
        "randomization": [],  # nothing drawn, also in a -randomized id's copy
        "duration_s": 60.0,
    }
    return deep_merge(dict(env_config or {}), override)


_CACHE: dict[str, ActuatorFit] = {}


def identify_actuator(
    env_id: str,
    env_config: dict[str, Any] | None = None,
    cfg: SysIdConfig | None = None,
    seed: int = 0,
    mode: str = "velocity",
) -> ActuatorFit:
    """Build a copy of ``env_id`` (with ``env_config`` overrides) in action ``mode``, record a
    step, fit it. Cached per process: the same arguments give the same fit."""
    cfg = cfg or SysIdConfig()
    if mode not in MODES:
        raise ValueError(f"identification mode must be one of {MODES}, got {mode!r}")
    key = json.dumps([env_id, env_config, asdict(cfg), seed, mode], sort_keys=True, default=repr)
    if key not in _CACHE:
        env = gym.make(env_id, config=identification_config(env_config, mode))
        try:
            resp = record_step_response(env, cfg, seed)
        finally:
            env.close()
        _CACHE[key] = fit_first_order(resp)
    return _CACHE[key]


def identify_from_info(info: dict[str, Any], cfg: SysIdConfig, mode: str) -> ActuatorFit | None:
    """Identify the env of a reset ``info`` (``info["env_id"]``, ``info["env_config"]``, unless
    ``cfg`` names them); ``None`` when there is no env id to copy."""
    env_id = cfg.env_id or info.get("env_id")
    if not env_id:
        return None
    return identify_actuator(env_id, cfg.env_config or info.get("env_config"), cfg, cfg.seed, mode)
