"""``idm-follower``: a simple built-in policy that shows every scenario is solvable.

Longitudinal: the Intelligent Driver Model (Treiber et al. 2000) toward the task's desired
speed, with the red stop line as a standing obstacle, allowed to use the vehicle's full
braking (the action range, -6 m/s^2 by default). A vehicle closing in from behind in the ego
lane (time-to-collision below ``rear_ttc_s``) raises the desired speed to its speed plus a
margin, so the ego gets out of its way within the speed limit.

Lateral (2-D action only): gap acceptance toward ``task.target_lane`` and, once there, back to
``task.return_lane`` as soon as that lane is free ahead; lane keeping with
:func:`agents.lateral.lane_keeping_steering`. Reads only the ``scene`` observation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import AgentStats, action_scale_for
from agents.lateral import lane_keeping_steering
from av_mpc_env import ActionScale, SceneView
from av_mpc_env.config import from_dict, spec
from av_mpc_env.scene import require_scene_space


@dataclass(frozen=True)
class FollowerConfig:
    accel_max_mps2: float = spec(2.0, lo=0.1, hi=10.0, doc="IDM a")
    comfort_decel_mps2: float = spec(2.0, lo=0.1, hi=10.0, doc="IDM b")
    time_headway_s: float = spec(1.5, lo=0.0, hi=5.0, doc="IDM T")
    min_gap_m: float = spec(4.0, lo=0.0, hi=20.0, doc="IDM s0")
    stop_line_gap_m: float = spec(0.5, lo=0.0, hi=10.0, doc="s0 to the stop line")
    delta: float = spec(4.0, lo=1.0, hi=10.0)
    rear_ttc_s: float = spec(6.0, lo=0.0, hi=30.0, doc="react to a vehicle behind below this TTC")
    rear_speed_margin_mps: float = spec(2.0, lo=0.0, hi=10.0)
    rear_escape_accel_mps2: float = spec(3.0, lo=0.0, hi=10.0, doc="min accel while escaping a rear threat")
    accept_rear_ttc_s: float = spec(6.0, lo=0.0, hi=30.0, doc="lane change: min TTC to the new follower")
    accept_min_gap_m: float = spec(10.0, lo=0.0, hi=100.0)
    return_free_m: float = spec(60.0, lo=0.0, hi=500.0, doc="return lane must be free this far ahead")


class FollowerAgent:
    """IDM follower with stop-line handling, rear-threat response and gap acceptance."""

    observation = "scene"

    def __init__(self, config: FollowerConfig, name: str = "idm-follower") -> None:
        self.config = config
        self.name = name
        self.scale: ActionScale | None = None

    def reset(self, observation_space: gym.Space, action_space: gym.Space, info: dict[str, Any]) -> None:
        require_scene_space(observation_space, self.name)
        self.scale = action_scale_for(action_space, info)
        self.returning = False

    def act(self, obs: Any) -> np.ndarray:
        assert self.scale is not None, "call reset() first"
        view = SceneView(obs)
        lane_now = int(view.ego("lane"))
        lane_goal = self._lane_goal(view, lane_now)
        accel = self._idm_accel(view, lane_now)
        if lane_goal != lane_now:  # also respect the leader in the lane we move into
            accel = min(accel, self._idm_accel(view, lane_goal))
        lo, hi = self.scale.longitudinal_range
        if self.scale.mode == "velocity":
            command = view.ego("speed_mps") + accel * 1.0  # speed one second ahead
        else:
            command = accel
        command = min(max(command, lo), hi)
        steer = 0.0
        if self.scale.lateral:
            y_goal = view.lane("center_y_m")[lane_goal]
            steer = lane_keeping_steering(
                view.ego("y_m"), view.ego("heading_rad"), view.ego("speed_mps"), y_goal,
                view.ego("length_m"), self.scale.max_steering_rad,
            )
        return self.scale.to_action(command, steer)

    def stats(self) -> AgentStats:
        """A rule: no solver, no fallbacks (all counters 0)."""
        return AgentStats()

    # ------------------------------------------------------------------ longitudinal
    def _idm_accel(self, view: SceneView, lane: int) -> float:
        c = self.config
        v = view.ego("speed_mps")
        v0 = max(view.task("desired_speed_mps"), 0.1)
        rear = _neighbour(view, lane, ahead=False)
        escaping = rear is not None and rear[1] - v > 0 and rear[0] / (rear[1] - v) < c.rear_ttc_s
        if escaping and rear is not None:  # (escaping implies a rear car; says so to mypy)
            v0 = max(v0, min(rear[1] + c.rear_speed_margin_mps, view.lane("speed_limit_mps")[lane]))
        accel = c.accel_max_mps2 * (1.0 - (v / v0) ** c.delta)
        if escaping and v < v0:
            accel = max(accel, c.rear_escape_accel_mps2)
        obstacles = []
        front = _neighbour(view, lane, ahead=True)
        if front is not None:
            obstacles.append((front[0], front[1], c.min_gap_m))
        if view.stop_line("present") > 0.5 and view.stop_line("red") > 0.5:
            gap = view.stop_line("x_m") - (view.ego("x_m") + view.ego("length_m") / 2)
            if gap > -1.0:  # not yet past the line
                obstacles.append((gap, 0.0, c.stop_line_gap_m))
        for gap, v_lead, s0 in obstacles:
            s_star = s0 + max(0.0, v * c.time_headway_s + v * (v - v_lead) / (2 * math.sqrt(c.accel_max_mps2 * c.comfort_decel_mps2)))
            accel -= c.accel_max_mps2 * (s_star / max(gap, 0.1)) ** 2
        return accel

    # ------------------------------------------------------------------ lateral
    def _lane_goal(self, view: SceneView, lane_now: int) -> int:
        target, ret = int(view.task("target_lane")), int(view.task("return_lane"))
        if ret >= 0 and lane_now == target and self._return_lane_free(view, ret):
            self.returning = True
        goal = ret if self.returning and ret >= 0 else target
        if goal == lane_now:
            return lane_now
        step = lane_now + (1 if goal > lane_now else -1)
        return step if self._gap_accepted(view, step) else lane_now

    def _gap_accepted(self, view: SceneView, lane: int) -> bool:
        c = self.config
        v = view.ego("speed_mps")
        rear = _neighbour(view, lane, ahead=False)
        front = _neighbour(view, lane, ahead=True)
        if rear is not None:
            closing = rear[1] - v
            if rear[0] < c.accept_min_gap_m or (closing > 0 and rear[0] < c.accept_rear_ttc_s * closing):
                return False
        if front is not None:
            closing = v - front[1]
            if front[0] < c.accept_min_gap_m or (closing > 0 and front[0] < 3.0 * closing):
                return False
        return True

    def _return_lane_free(self, view: SceneView, lane: int) -> bool:
        front = _neighbour(view, lane, ahead=True)
        return (front is None or front[0] > self.config.return_free_m) and self._gap_accepted(view, lane)


def _neighbour(view: SceneView, lane: int, ahead: bool) -> tuple[float, float] | None:
    """(bumper gap [m], speed [m/s]) of the nearest vehicle ahead/behind in ``lane``, or None."""
    width = view.lane("width_m")[lane]
    y_lane = view.lane("center_y_m")[lane]
    ex, el = view.ego("x_m"), view.ego("length_m")
    xs, ys = view.vehicles("x_m"), view.vehicles("y_m")
    ws, ls, vs = view.vehicles("width_m"), view.vehicles("length_m"), view.vehicles("speed_mps")
    in_lane = np.abs(ys - y_lane) < (width + ws) / 2
    side = (xs > ex) if ahead else (xs <= ex)
    mask = in_lane & side
    if not np.any(mask):
        return None
    gaps = np.abs(xs[mask] - ex) - (ls[mask] + el) / 2
    i = int(np.argmin(gaps))
    return float(gaps[i]), float(vs[mask][i])


def make_follower(config: dict[str, Any]) -> FollowerAgent:
    return FollowerAgent(from_dict(FollowerConfig, config, where="idm / idm-follower config"))
