"""Test helpers: constructed AM-MPC instances (no simulator needed).

Each returns an :class:`~agents.am_mpc.model.Instance` with constant-velocity obstacles on
the project's road (lane i centred at y = 4 i, width 4 m, every car 5 m x 2 m), the obstacle
ellipses sized as the agent sizes them (:func:`agents.am_mpc.agent.obstacle_ellipse_axes`).
"""

from __future__ import annotations

import numpy as np

from agents.am_mpc.agent import obstacle_ellipse_axes
from agents.am_mpc.model import Instance, MotionModel, Obstacles

LANE_WIDTH_M = 4.0
EGO_LENGTH_M, EGO_WIDTH_M = 5.0, 2.0


def constant_velocity_obstacles(model: MotionModel, vehicles: list[tuple[float, float, float]], ego_speed: float) -> Obstacles:
    """Slots from ``(x0, y0, speed)`` tuples (heading along +x), the rest absent."""
    M, N, dt = model.config.obstacles.max_count, model.N, model.dt
    obs = Obstacles.empty(M, N)
    t = np.arange(N + 1) * dt
    x, y, a, b, present = obs.x.copy(), obs.y.copy(), obs.a.copy(), obs.b.copy(), obs.present.copy()
    for j, (x0, y0, v) in enumerate(vehicles[:M]):
        x[j], y[j] = x0 + v * t, np.full(N + 1, y0)
        car = (EGO_LENGTH_M, EGO_WIDTH_M)
        a[j], b[j] = obstacle_ellipse_axes(car, car, ego_speed if x0 >= 0 else v, model.config.obstacles)
        present[j] = True
    return Obstacles(x, y, a, b, present)


def _road(lanes: int) -> tuple[float, float]:
    half = EGO_WIDTH_M / 2.0
    return -LANE_WIDTH_M / 2.0 + half, (lanes - 0.5) * LANE_WIDTH_M - half


def lane_change_instance(model: MotionModel, rear_gap_m: float = 40.0, rear_speed: float = 27.0, v0: float = 20.0) -> Instance:
    """Ego in lane 1 asked to go to lane 2; a faster car comes from behind in lane 2."""
    y_min, y_max = _road(3)
    obs = constant_velocity_obstacles(model, [(-rear_gap_m, 2 * LANE_WIDTH_M, rear_speed)], v0)
    return Instance(0.0, LANE_WIDTH_M, 0.0, 0.0, v0, 0.0, 2 * LANE_WIDTH_M, 20.0, y_min, y_max, obs)


def following_instance(model: MotionModel, gap_m: float = 30.0, leader_speed: float = 12.0, v0: float = 20.0, v_desired: float = 25.0) -> Instance:
    """Ego behind a slower leader in its lane, wanting to go faster (collision row active)."""
    y_min, y_max = _road(1)
    obs = constant_velocity_obstacles(model, [(gap_m + EGO_LENGTH_M, 0.0, leader_speed)], v0)
    return Instance(0.0, 0.0, 0.0, 0.0, v0, 0.0, 0.0, v_desired, y_min, y_max, obs)


def free_road_instance(model: MotionModel, v0: float = 10.0, v_desired: float = 25.0, y0: float = 0.0) -> Instance:
    """No obstacles: speed and lane tracking only."""
    y_min, y_max = _road(2)
    return Instance(0.0, y0, 0.0, 0.0, v0, 0.0, 0.0, v_desired, y_min, y_max, Obstacles.empty(model.config.obstacles.max_count, model.N))
