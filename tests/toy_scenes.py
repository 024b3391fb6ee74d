"""Test helpers: constructed ``scene`` observations and a toy closed loop.

:func:`make_scene` builds one observation in the layout of :mod:`av_mpc_env.scene` without the
simulator. :func:`toy_cut_in` runs an agent in a minimal copy of the paper's experiment: the ego
(triple integrator behind a first-order acceleration lag) approaches a red stop line at 40 km/h
and a vehicle braking at -1.47 m/s^2 cuts in from the adjacent lane mid-run. It is not the
environment (no highway-env, no lateral motion other than the scripted cut-in); use
``av_mpc_env/cut-in-v0`` for results. The action is mapped back to an acceleration with the
same :class:`~av_mpc_env.ActionScale` the reset ``info`` gives the agent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from av_mpc_env.action_scale import ActionScale
from av_mpc_env.scene import EGO, EGO_FIELDS, LANE_FIELDS, STOP_LINE_FIELDS, TASK_FIELDS, VEH, VEHICLE_FIELDS


def make_scene(
    ego: dict[str, float],
    vehicles: Sequence[dict[str, float]] = (),
    lanes: int = 2,
    lane_width_m: float = 4.0,
    speed_limit_mps: float = 11.11,
    stop_line_x_m: float | None = None,
    red: bool = True,
    desired_speed_mps: float = 0.0,
    time_s: float = 0.0,
    vehicles_count: int = 8,
) -> dict[str, np.ndarray]:
    """One ``scene`` observation; missing ego/vehicle fields default to 0 (length 5, width 2)."""
    e = np.zeros(len(EGO_FIELDS))
    e[EGO["length_m"]], e[EGO["width_m"]] = 5.0, 2.0
    for k, v in ego.items():
        e[EGO[k]] = v
    veh = np.zeros((vehicles_count, len(VEHICLE_FIELDS)))
    for i, d in enumerate(vehicles):
        veh[i, VEH["presence"]], veh[i, VEH["length_m"]], veh[i, VEH["width_m"]] = 1.0, 5.0, 2.0
        for k, v in d.items():
            veh[i, VEH[k]] = v
    lane_arr = np.array([[i * lane_width_m, lane_width_m, speed_limit_mps] for i in range(lanes)])
    assert lane_arr.shape[1] == len(LANE_FIELDS)
    stop = np.array([0.0 if stop_line_x_m is None else 1.0, stop_line_x_m or 0.0, 1.0 if red else 0.0])
    assert stop.shape == (len(STOP_LINE_FIELDS),)
    task = np.array([float(e[EGO["lane"]]), -1.0, desired_speed_mps])
    assert task.shape == (len(TASK_FIELDS),)
    return {"ego": e, "vehicles": veh, "lanes": lane_arr, "stop_line": stop, "task": task, "time": np.array([time_s])}


def toy_info(dt_s: float = 0.1, lateral: bool = False, accel_range: tuple[float, float] = (-6.0, 4.0)) -> dict:
    """A reset ``info`` with the keys agents read (``dt_s``, ``action_scale``)."""
    scale = {"mode": "acceleration", "longitudinal_range": accel_range, "max_steering_rad": 0.785, "lateral": lateral}
    return {"dt_s": dt_s, "action_scale": scale}


def toy_spaces(lateral: bool = False) -> tuple[gym.Space, gym.Space]:
    """(observation_space, action_space) matching :func:`make_scene` / :func:`toy_info`."""
    obs = gym.spaces.Dict({k: gym.spaces.Box(-np.inf, np.inf, v.shape) for k, v in make_scene({}).items()})
    return obs, gym.spaces.Box(-1.0, 1.0, (2,) if lateral else (1,), dtype=np.float32)


@dataclass
class ToyCutIn:
    """Scripted toy cut-in (defaults close to ``configs/scenarios/cut-in.yaml``)."""

    ego_speed_mps: float = 11.11
    stop_line_x_m: float = 180.0
    leader_x_m: float = 17.0
    leader_speed_mps: float = 11.11
    leader_decel_mps2: float = -1.47
    leader_stop_front_x_m: float = 178.0
    cut_in_t_s: float = 12.3
    tau_s: float = 0.5
    dt_s: float = 0.1
    sim_dt_s: float = 0.02
    duration_s: float = 30.0
    trace: list[dict[str, float]] = field(default_factory=list)

    def run(self, agent: Any, record_obs: bool = False) -> tuple[dict[str, float], list[dict[str, np.ndarray]]]:
        """Closed loop; returns (metrics, observations seen by the agent if ``record_obs``)."""
        obs_space, act_space = toy_spaces(False)
        info = toy_info(self.dt_s, False)
        scale = ActionScale.from_info(info)
        agent.reset(obs_space, act_space, info)
        x, v, a = 0.0, self.ego_speed_mps, 0.0  # a: actuator output; a_real: dv/dt as the env reports
        a_real = 0.0
        xl, vl, al = self.leader_x_m, self.leader_speed_mps, 0.0
        brake_x = self.leader_stop_front_x_m - 2.5 - vl * vl / (2.0 * -self.leader_decel_mps2)
        n_sub = int(round(self.dt_s / self.sim_dt_s))
        gain = 1.0 - math.exp(-self.sim_dt_s / self.tau_s)
        seen, min_gap, collision, max_a = [], math.inf, False, 0.0
        for step in range(int(round(self.duration_s / self.dt_s))):
            t = step * self.dt_s
            lane_y = 0.0 if t >= self.cut_in_t_s else 4.0
            ego = {"x_m": x, "speed_mps": v, "accel_mps2": a_real}
            lead = {"x_m": xl, "y_m": lane_y, "speed_mps": vl, "accel_mps2": al, "lane": 0 if lane_y == 0 else 1}
            obs = make_scene(ego, [lead], stop_line_x_m=self.stop_line_x_m, time_s=t)
            if record_obs:
                seen.append(obs)
            a_cmd, _ = scale.to_physical(agent.act(obs))
            for _ in range(n_sub):
                a += gain * (a_cmd - a)
                v_new = max(v + a * self.sim_dt_s, 0.0)  # stops exactly at zero, never reverses
                a_real = (v_new - v) / self.sim_dt_s
                x, v = x + 0.5 * (v + v_new) * self.sim_dt_s, v_new
                al = self.leader_decel_mps2 if (xl >= brake_x and vl > 0.0) else 0.0
                xl, vl = xl + vl * self.sim_dt_s, max(vl + al * self.sim_dt_s, 0.0)
            max_a = max(max_a, abs(a_real))
            if lane_y == 0.0:
                gap = (xl - 2.5) - (x + 2.5)
                min_gap, collision = min(min_gap, gap), collision or gap <= 0.0
            self.trace.append({"t": t, "x": x, "v": v, "a": a, "xl": xl})
        overrun = max(0.0, max(r["x"] for r in self.trace) + 2.5 - self.stop_line_x_m)
        return {"collision": float(collision), "min_front_gap_m": min_gap, "stop_line_overrun_m": overrun, "max_abs_accel": max_a}, seen
