"""The road of a scenario and every geometric query on it: :class:`ScenarioRoad`.

Observations (:mod:`av_mpc_env.observations`), metrics (:mod:`av_mpc_env.metrics`), rewards
(:mod:`av_mpc_env.rewards`) and rendering (:mod:`av_mpc_env.rendering`) read the road and its
vehicles through this object; none of them calls back into the env.

Geometry: straight parallel lanes along +x from ``ROAD_START_X_M`` to ``road.length_m``;
lane ``i`` is centred at ``y = i * lane_width_m`` (lane 0 at the top of a rendered frame).
Positions are vehicle centres [m], speeds [m/s].
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from av_mpc_env.env_config import ROAD_START_X_M, RoadConfig, StopLineConfig


class _StraightRoadNetwork(RoadNetwork):
    """Parallel straight lanes ``("a", "b", i)``: the closest lane follows from y in O(1).

    highway-env searches every lane of the network for every vehicle at every simulation step;
    on a straight road that search is a rounding.
    """

    def __init__(self, lanes: int, lane_width_m: float) -> None:
        super().__init__()
        self.n_lanes, self.lane_width_m = lanes, lane_width_m

    def get_closest_lane_index(self, position: np.ndarray, heading: float | None = None) -> LaneIndex:
        lane = int(min(max(round(position[1] / self.lane_width_m), 0), self.n_lanes - 1))
        return ("a", "b", lane)


class ScenarioRoad(Road):
    """highway-env's :class:`~highway_env.road.road.Road` (lanes + ``vehicles``) on straight
    lanes, with the scenario's stop line and traffic light and the simulation clock.

    The clock counts simulation steps as an integer (:meth:`step` adds one), so
    ``time_s = sim_steps / simulation_frequency`` never accumulates rounding.

    :param road: lanes, width, length and speed limit.
    :param stop_line: the stop line and its light schedule.
    :param simulation_frequency: simulation steps per second [Hz] (one :meth:`step` each).
    :param np_random: the env's seeded RNG (highway-env's vehicles draw from it).
    """

    def __init__(
        self,
        road: RoadConfig,
        stop_line: StopLineConfig,
        simulation_frequency: int,
        np_random: np.random.Generator,
    ) -> None:
        network = _StraightRoadNetwork(road.lanes, road.lane_width_m)
        for i in range(road.lanes):
            left = LineType.CONTINUOUS_LINE if i == 0 else LineType.STRIPED
            right = LineType.CONTINUOUS_LINE if i == road.lanes - 1 else LineType.NONE
            y = i * road.lane_width_m
            network.add_lane("a", "b", StraightLane([ROAD_START_X_M, y], [road.length_m, y], width=road.lane_width_m,
                                                    line_types=(left, right), speed_limit=road.speed_limit_mps))
        super().__init__(network=network, np_random=np_random, record_history=False)
        self.config = road
        self.stop_line = stop_line
        self.simulation_frequency = simulation_frequency
        self.sim_steps = 0

    # ------------------------------------------------------------------ clock
    def step(self, dt: float) -> None:
        """Step every vehicle by ``dt`` [s] (one simulation step, ``1 / simulation_frequency``)."""
        super().step(dt)
        self.sim_steps += 1

    @property
    def time_s(self) -> float:
        """Elapsed simulated time [s], from the integer step count."""
        return self.sim_steps / self.simulation_frequency

    # ------------------------------------------------------------------ lanes
    @staticmethod
    def lane_index(lane: int) -> LaneIndex:
        """highway-env's index of lane ``lane``."""
        return ("a", "b", lane)

    def lane_center_y_m(self, lane: int) -> float:
        """Lateral position of the centre of ``lane`` [m]."""
        return lane * self.config.lane_width_m

    def lane_of(self, y_m: float) -> int:
        """The lane whose centre is closest to ``y_m`` (clamped to the road's lanes)."""
        w, n = self.config.lane_width_m, self.config.lanes
        return int(min(max(round(y_m / w), 0), n - 1))

    def lanes_table(self) -> np.ndarray:
        """``(L, 3)`` rows ``(center_y_m, width_m, speed_limit_mps)``, lane 0 first
        (:data:`~av_mpc_env.scene.LANE_FIELDS`)."""
        r = self.config
        return np.array([[i * r.lane_width_m, r.lane_width_m, r.speed_limit_mps] for i in range(r.lanes)])

    def off_road(self, vehicle: Vehicle) -> bool:
        """The vehicle's centre is outside the outer edges of the outer lanes."""
        r = self.config
        y = vehicle.position[1]
        return bool(y < -r.lane_width_m / 2 or y > (r.lanes - 0.5) * r.lane_width_m)

    # ------------------------------------------------------------------ stop line
    @property
    def light_red(self) -> bool:
        """The stop line's light is red now (False without a stop line)."""
        s = self.stop_line
        if not s.enabled or not s.red:
            return False
        return s.green_after_s is None or self.time_s < s.green_after_s - 1e-9

    @property
    def red_stop_line_x_m(self) -> float:
        """Position of the stop line while its light is red [m], else NaN."""
        return self.stop_line.x_m if self.stop_line.enabled and self.light_red else math.nan

    def stop_line_overrun_m(self, vehicle: Vehicle) -> float:
        """How far the vehicle's front bumper is past the stop line while it is red [m], else 0."""
        s = self.stop_line
        if not (s.enabled and self.light_red):
            return 0.0
        return max(0.0, float(vehicle.position[0]) + vehicle.LENGTH / 2 - s.x_m)

    # ------------------------------------------------------------------ perception
    def nearby_vehicles(self, ego: Vehicle, range_m: float, count: int) -> list[Vehicle]:
        """At most ``count`` other vehicles whose centres are closer than ``range_m`` [m] to
        the ego's, nearest first (ties in the order of ``vehicles``)."""
        others = [
            (math.hypot(v.position[0] - ego.position[0], v.position[1] - ego.position[1]), i, v)
            for i, v in enumerate(self.vehicles)
            if v is not ego
        ]
        others = sorted(o for o in others if o[0] < range_m)
        return [v for _, _, v in others[:count]]

    def gaps(self, ego: Vehicle) -> tuple[float, float, float, float]:
        """(front gap, closing speed to it, rear gap, closing speed of it) [m, m/s].

        Bumper to bumper, to the nearest vehicle ahead / behind that overlaps the ego's lane
        (its body reaches into the lane) or the ego's body laterally; NaN gap (and 0 closing
        speed) when there is none. Closing speeds are positive when the gap shrinks.
        """
        w = self.config.lane_width_m
        lane_y = self.lane_of(ego.position[1]) * w
        ex, ey = ego.position
        front = rear = math.inf
        front_v = rear_v = 0.0
        for v in self.vehicles:
            if v is ego:
                continue
            vx, vy = v.position
            half_w = v.WIDTH / 2
            if abs(vy - lane_y) >= w / 2 + half_w and abs(vy - ey) >= ego.WIDTH / 2 + half_w:
                continue
            dx = vx - ex
            gap = abs(dx) - (ego.LENGTH + v.LENGTH) / 2
            if dx >= 0 and gap < front:
                front, front_v = gap, v.speed
            elif dx < 0 and gap < rear:
                rear, rear_v = gap, v.speed
        f = (front, ego.speed - front_v) if front < math.inf else (math.nan, 0.0)
        r = (rear, rear_v - ego.speed) if rear < math.inf else (math.nan, 0.0)
        return f[0], f[1], r[0], r[1]
