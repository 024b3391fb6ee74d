"""The scenario configuration: one frozen dataclass per section of ``configs/scenarios/*.yaml``.

Defaults live in one place: the fields below (``spec(default, ...)``, also listed in the
README's config reference). A scenario's YAML (``configs/scenarios/<name>.yaml``) describes
that scenario - its road, stop line, ego, vehicles, traffic, task, duration, event and
randomization - and leaves the benchmark settings (frequencies, action, observation, metric
bands, reward, render) to their defaults (``tests/test_scenarios.py`` checks that it does not
restate them). :func:`~av_mpc_env.registry.load_scenario_config` merges user overrides
(``gym.make(id, config={...})``) into the YAML and validates the result, so a typo or an
out-of-range value fails at construction with the key path in the message.
Units are SI throughout: metres, seconds, m/s, m/s^2, radians.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from av_mpc_env.actuators import ActuatorConfig, SteeringConfig
from av_mpc_env.config import ConfigError, from_dict, nearest_steps, spec, to_dict
from av_mpc_env.vehicles import MAX_SPEED_MPS, AccelSegment, LaneChange

#: Lanes start behind the ego so that vehicles approaching from behind are on the road [m].
ROAD_START_X_M = -300.0
#: An episode is truncated when the ego is this close to the end of the road [m].
ROAD_END_MARGIN_M = 50.0
#: Body length of every vehicle (highway-env's) [m]: closer centres in one lane overlap.
VEHICLE_LENGTH_M = float(Vehicle.LENGTH)
#: ``reward.band_samples``: which simulation steps of a decision the reward's comfort and
#: jerk terms read (:func:`av_mpc_env.rewards.reward_terms`).
BAND_SAMPLES = ("last", "decision_mean")


@dataclass(frozen=True)
class RoadConfig:
    """Straight road of parallel lanes along +x; lane ``i`` is centred at ``y = i * width``."""

    lanes: int = spec(2, lo=1, hi=6)
    lane_width_m: float = spec(4.0, lo=2.0, hi=6.0)
    length_m: float = spec(1000.0, lo=50.0, hi=20000.0)
    speed_limit_mps: float = spec(30.0, lo=1.0, hi=MAX_SPEED_MPS)


@dataclass(frozen=True)
class StopLineConfig:
    """A stop line with a traffic light (part of the scene, drawn when rendering)."""

    enabled: bool = False
    x_m: float = spec(200.0, lo=0.0)
    red: bool = spec(True, doc="light state at t = 0")
    green_after_s: float | None = spec(None, lo=0.0, doc="switch to green at this time, None = never")


@dataclass(frozen=True)
class EgoConfig:
    """Initial state and actuators of the ego (``env.unwrapped.vehicle``)."""

    lane: int = spec(0, lo=0)
    x_m: float = spec(0.0)
    speed_mps: float = spec(11.11, lo=0.0, hi=MAX_SPEED_MPS)
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    steering: SteeringConfig = field(default_factory=SteeringConfig)


@dataclass(frozen=True)
class VehicleConfig:
    """A scripted, non-reactive vehicle (acceleration timeline + scripted lane changes)."""

    lane: int = spec(0, lo=0)
    x_m: float = spec(50.0)
    speed_mps: float = spec(10.0, lo=0.0, hi=MAX_SPEED_MPS)
    timeline: tuple[AccelSegment, ...] = ()
    lane_changes: tuple[LaneChange, ...] = ()
    stop_at_x_m: float | None = spec(None, doc="brake to stop the front bumper here, None = never")
    stop_decel_mps2: float = spec(-1.47, lo=-20.0, hi=-0.01, doc="deceleration of that stop")
    actuator: ActuatorConfig = field(default_factory=lambda: ActuatorConfig(model="ideal"))


@dataclass(frozen=True)
class TrafficConfig:
    """Optional background traffic driven by highway-env's IDM/MOBIL."""

    count: int = spec(0, lo=0, hi=50)
    x_range_m: tuple[float, float] = spec((-100.0, 300.0), ordered=True)
    speed_range_mps: tuple[float, float] = spec((15.0, 25.0), lo=0.0, hi=MAX_SPEED_MPS, ordered=True)
    min_spacing_m: float = spec(25.0, lo=5.0)
    actuator: ActuatorConfig = field(default_factory=lambda: ActuatorConfig(model="ideal"))

    def capacity(self, lanes: int) -> int:
        """How many vehicles random placement can be asked for: half the slots of
        ``min_spacing_m`` in ``x_range_m`` on every lane (random sequential placement jams
        at about three quarters of the slots; half leaves it room)."""
        slots = int((self.x_range_m[1] - self.x_range_m[0]) // self.min_spacing_m) + 1
        return lanes * slots // 2


@dataclass(frozen=True)
class ActionConfig:
    """Action space: ``Box(-1, 1, (2,))`` [longitudinal, steering] or ``(1,)`` if not lateral."""

    mode: str = spec("acceleration", choices=("acceleration", "velocity"))
    lateral: bool = spec(True, doc="False: longitudinal only, the env steers (to task.target_lane)")
    accel_range_mps2: tuple[float, float] = spec((-6.0, 4.0), lo=-20.0, hi=20.0)
    speed_range_mps: tuple[float, float] = spec((0.0, 30.0), lo=0.0, hi=MAX_SPEED_MPS)
    max_steering_rad: float = spec(0.785, lo=0.0, lo_open=True, hi=1.2)

    def validate(self, where: str) -> None:
        lo, hi = self.accel_range_mps2
        if not lo < 0.0 < hi:
            raise ConfigError(f"{where}.accel_range_mps2: need low < 0 < high, got {list(self.accel_range_mps2)}")
        if not self.speed_range_mps[0] < self.speed_range_mps[1]:
            raise ConfigError(f"{where}.speed_range_mps: need low < high, got {list(self.speed_range_mps)}")


@dataclass(frozen=True)
class ObservationConfig:
    """``kinematics`` (normalized Box, for RL), ``scene`` (physical Dict, for MPC), ``both``
    (Dict of the two) or ``stock_kinematics`` (highway-env's pandas Kinematics, for comparison)."""

    type: str = spec("kinematics", choices=("kinematics", "scene", "both", "stock_kinematics"))
    vehicles_count: int = spec(8, lo=1, hi=50)
    perception_range_m: float = spec(150.0, lo=10.0, hi=1000.0)


@dataclass(frozen=True)
class MetricsConfig:
    """Bands and caps of the episode metrics (defaults: speed-shaping paper, Table 1)."""

    comfort_accel_mps2: tuple[float, float] = spec((-0.981, 0.981), ordered=True)
    comfort_jerk_mps3: tuple[float, float] = spec((-1.25, 0.909), ordered=True)
    hard_accel_mps2: tuple[float, float] = spec((-1.96, 1.471), ordered=True)
    gap_cap_m: float = spec(200.0, lo=1.0, doc="min gaps are reported as min(gap, cap)")
    ttc_cap_s: float = spec(100.0, lo=1.0, doc="min TTC is reported as min(ttc, cap)")
    sign_change_deadband_mps2: float = spec(0.05, lo=0.0, doc="|a| below this is not a sign")
    overshoot_min_step_mps: float = spec(0.5, lo=0.0, doc="speed steps below this give 0 %")
    trace: bool = spec(True, doc="keep the per-step trace in info['episode_trace']")

    def validate(self, where: str) -> None:
        (clo, chi), (hlo, hhi) = self.comfort_accel_mps2, self.hard_accel_mps2
        if not hlo <= clo < chi <= hhi:
            raise ConfigError(
                f"{where}.comfort_accel_mps2: the comfort band {list(self.comfort_accel_mps2)} must lie inside "
                f"hard_accel_mps2 {list(self.hard_accel_mps2)}"
            )


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward terms (for RL training; MPC agents do not use it). Per decision
    step (:mod:`av_mpc_env.rewards`): ``speed * min(v / v_desired, 1) - collision * crashed
    - comfort * dist(a, comfort band) - jerk * dist(j, jerk band) - overrun * stop_line_overrun_m
    - offroad * off_road - lane * |lane - task.target_lane|``, and which simulation steps of
    the decision the two band terms read (``band_samples``, see :func:`~av_mpc_env.rewards.
    reward_terms`)."""

    speed: float = spec(0.1, lo=0.0)
    collision: float = spec(10.0, lo=0.0)
    comfort: float = spec(0.05, lo=0.0)
    jerk: float = spec(0.01, lo=0.0)
    overrun: float = spec(1.0, lo=0.0)
    offroad: float = spec(5.0, lo=0.0)
    lane: float = spec(0.05, lo=0.0, doc="penalty per step away from task.target_lane")
    # "last" stays the default: the shipped RL models were trained on it and the published
    # returns (docs/results) were computed with it
    band_samples: str = spec(
        "last", choices=BAND_SAMPLES,
        doc="the comfort and jerk terms: the band distance of the decision's last simulation step "
        "(last) or its mean over the decision's simulation steps (decision_mean) [m/s^2, m/s^3]",
    )


@dataclass(frozen=True)
class TaskConfig:
    """What the ego is asked to do (exposed in the ``scene`` observation's ``task``)."""

    target_lane: int | None = spec(None, lo=0, doc="None: the ego's initial lane")
    return_lane: int | None = spec(None, lo=0)
    desired_speed_mps: float | None = spec(None, lo=0.0, hi=MAX_SPEED_MPS, doc="None: the speed limit")


#: The fields ``event_time_from`` may name: times of the episode [s since reset] (a segment's or
#: a lane change's ``t_s``, ``stop_line.green_after_s``).
EVENT_TIME_FIELDS = ("t_s", "green_after_s")

#: Config keys (and sections) that shape the observation or action space: not randomizable.
SPACE_KEYS = ("duration_s", "road.lanes", "road.lane_width_m", "road.length_m", "observation", "action.lateral")


@dataclass(frozen=True)
class RandomRange:
    """A uniformly drawn value for the randomized variant, e.g. ``key: vehicles.0.x_m``."""

    key: str
    low: float
    high: float
    integer: bool = False

    def validate(self, where: str) -> None:
        if not self.low < self.high:
            raise ConfigError(f"{where}: need low < high, got low {self.low}, high {self.high} (key {self.key})")
        if self.integer and not self.integers[0] <= self.integers[1]:
            raise ConfigError(f"{where}: no integer in [{self.low}, {self.high}] (key {self.key}, integer: true)")
        for key in SPACE_KEYS:
            if self.key == key or self.key.startswith(key + "."):
                raise ConfigError(
                    f"{where}: key {self.key!r} sets the observation or action space, which must be the same "
                    "at every reset (vector envs and RL libraries fix it at construction); randomize other "
                    "keys, or make one env per value"
                )

    @property
    def integers(self) -> tuple[int, int]:
        """With ``integer: true``: the smallest and largest integer in ``[low, high]``."""
        return math.ceil(self.low), math.floor(self.high)

    @property
    def integer_values(self) -> range:
        """Every integer in ``[low, high]``: the draws of an integer range."""
        lo, hi = self.integers
        return range(lo, hi + 1)

    def draw(self, rng: np.random.Generator) -> float | int:
        """One value: uniform on ``[low, high]``, or with ``integer: true`` each integer in it
        equally likely."""
        if self.integer:
            lo, hi = self.integers
            return int(rng.integers(lo, hi + 1))
        return float(rng.uniform(self.low, self.high))

    @property
    def ends(self) -> tuple[float | int, float | int]:
        """The two extreme values a draw can take (probed at validation)."""
        return self.integers if self.integer else (float(self.low), float(self.high))

    @property
    def span(self) -> str:
        """The values a draw can take, for messages: ``[low, high]`` (its integers' with ``integer: true``)."""
        return _span(*self.ends)


@dataclass(frozen=True)
class RenderConfig:
    screen_width: int = spec(900, lo=100, hi=4000)
    screen_height: int = spec(200, lo=50, hi=4000)
    scaling: float = spec(6.0, lo=0.5, hi=50.0, doc="pixels per metre")
    centering_position: tuple[float, float] = spec((0.35, 0.5), lo=0.0, hi=1.0)


@dataclass(frozen=True)
class ScenarioConfig:
    """A whole scenario: timing, road, stop line, ego, scripted vehicles, traffic, spaces."""

    scenario: str
    simulation_frequency: int = spec(50, lo=1, hi=1000, doc="[Hz]")
    policy_frequency: int = spec(10, lo=1, hi=1000, doc="[Hz], must divide simulation_frequency")
    duration_s: float = spec(30.0, lo=0.0, lo_open=True, hi=3600.0, doc="[s], in whole decision periods (the nearest, halves up)")
    event_time_s: float = spec(0.0, lo=0.0, doc="start of the event for overshoot/oscillation [s]")
    event_time_from: str | None = spec(
        None, doc="dotted key of the config value that is the event time, e.g. vehicles.0.lane_changes.0.t_s "
        "(follows the randomized draw); no such list item or a null value falls back to event_time_s"
    )
    road: RoadConfig = field(default_factory=RoadConfig)
    stop_line: StopLineConfig = field(default_factory=StopLineConfig)
    ego: EgoConfig = field(default_factory=EgoConfig)
    vehicles: tuple[VehicleConfig, ...] = ()
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    action: ActionConfig = field(default_factory=ActionConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    randomized: bool = spec(False, doc="draw the `randomization` ranges at every reset")
    randomization: tuple[RandomRange, ...] = ()
    render: RenderConfig = field(default_factory=RenderConfig)

    def validate(self, where: str) -> None:
        if self.simulation_frequency % self.policy_frequency != 0:
            raise ConfigError(
                f"{where}.policy_frequency: {self.policy_frequency} Hz does not divide "
                f"simulation_frequency {self.simulation_frequency} Hz; allowed: a divisor of "
                f"{self.simulation_frequency}, e.g. {_divisors(self.simulation_frequency)}"
            )
        if self.max_decisions < 1:
            raise ConfigError(
                f"{where}.duration_s: {self.duration_s} s rounds to 0 decision periods of "
                f"{1.0 / self.policy_frequency} s (policy_frequency {self.policy_frequency} Hz); "
                f"allowed at least one period, {1.0 / self.policy_frequency} s"
            )
        lanes = self.road.lanes
        for path, lane in self._lane_refs():
            if lane is not None and not 0 <= lane < lanes:
                raise ConfigError(f"{where}.{path}: lane {lane} does not exist; allowed 0..{lanes - 1}")
        if self.ego.actuator.model == "velocity_tracking" and self.action.mode != "velocity":
            raise ConfigError(
                f"{where}.ego.actuator.model: 'velocity_tracking' needs action.mode 'velocity', "
                f"got {self.action.mode!r}"
            )
        others = [(f"vehicles.{i}", v.actuator) for i, v in enumerate(self.vehicles)] + [("traffic", self.traffic.actuator)]
        self.ego.actuator.check_used(f"{where}.ego.actuator", self.action.mode)
        for path, actuator in others:
            actuator.check_used(f"{where}.{path}.actuator", "acceleration")
            if actuator.model == "velocity_tracking":
                raise ConfigError(
                    f"{where}.{path}.actuator.model: 'velocity_tracking' is for the ego's speed commands; "
                    "scripted vehicles and traffic command accelerations (allowed: ideal, first_order)"
                )
        self._check_geometry(where)
        self._check_event_time_from(where)
        self._check_randomization(where)

    def _check_event_time_from(self, where: str) -> None:
        """``event_time_from`` names an existing key (or an item past the end of a list) whose
        field is a time of the episode (:data:`EVENT_TIME_FIELDS`): a number alone is not
        enough, ``vehicles.0.lane`` (0) would be read as an event at 0 s."""
        try:
            value = self._event_time_value()
        except ConfigError as exc:
            raise ConfigError(f"{where}.event_time_from: {exc}") from None
        if self.event_time_from is None:
            return
        field_name = self.event_time_from.rsplit(".", 1)[-1]
        if field_name not in EVENT_TIME_FIELDS or (value is not None and not isinstance(value, (int, float))):
            got = f"{value!r}" if value is not None else f"field {field_name!r}"
            raise ConfigError(
                f"{where}.event_time_from: {self.event_time_from!r} is {got}, not a time of the episode; it must "
                "name a time in seconds, the field t_s of a timeline segment or lane change, or "
                "stop_line.green_after_s (e.g. vehicles.0.lane_changes.0.t_s, vehicles.0.timeline.0.t_s)"
            )

    def _event_time_value(self) -> Any:
        """The value at ``event_time_from``; None when unset, null, or past the end of a list
        (e.g. ``vehicles: []``: no such event). A key that is not a config key raises."""
        if self.event_time_from is None:
            return None
        node: Any = to_dict(self)
        for part in self.event_time_from.split("."):
            if isinstance(node, list):
                if not part.isdigit():
                    raise ConfigError(f"key {self.event_time_from!r}: {part!r} is not a list index")
                if int(part) >= len(node):
                    return None
                node = node[int(part)]
            elif isinstance(node, dict) and part in node:
                node = node[part]
            else:
                known = sorted(node) if isinstance(node, dict) else []
                raise ConfigError(f"key {self.event_time_from!r}: {part!r} not found; known: {known}")
        return node

    @property
    def event_start_s(self) -> float:
        """When the scenario's event starts [s] (overshoot and oscillation are measured after
        it): the value at ``event_time_from`` if there is one, else ``event_time_s``."""
        value = self._event_time_value()
        return self.event_time_s if value is None else float(value)

    def drawn(self, rng: np.random.Generator) -> ScenarioConfig:
        """This config, or in the randomized variant one draw of its ``randomization`` ranges
        from ``rng`` (uniform, in the order of the ranges)."""
        if not self.randomized or not self.randomization:
            return self
        data = to_dict(self)
        # The draw is validated as a whole; its ranges are not probed again (``_check_randomization``
        # did when this config was built): the probes built 2 configs per range and were about
        # 3/4 of a randomized reset's CPU (cut-in: 22 ms, 5.5 ms without them).
        data["randomization"] = []
        for r in self.randomization:
            set_dotted(data, r.key, r.draw(rng))
        draw = from_dict(ScenarioConfig, data, where=f"{self.scenario} (randomized draw)")
        return replace(draw, randomization=self.randomization)

    @property
    def target_lane(self) -> int:
        """The lane the ego is asked to drive in: ``task.target_lane``, else its initial lane."""
        return self.ego.lane if self.task.target_lane is None else self.task.target_lane

    @property
    def desired_speed_mps(self) -> float:
        """The cruise speed asked for [m/s]: ``task.desired_speed_mps``, else the speed limit."""
        t = self.task
        return self.road.speed_limit_mps if t.desired_speed_mps is None else t.desired_speed_mps

    def _check_geometry(self, where: str) -> None:
        """The ego and vehicles on the road and apart at reset; placeable traffic."""
        length = self.road.length_m
        if not ROAD_START_X_M <= self.ego.x_m < length - ROAD_END_MARGIN_M:
            raise ConfigError(
                f"{where}.ego.x_m: {self.ego.x_m} is off the road; allowed [{ROAD_START_X_M}, "
                f"{length - ROAD_END_MARGIN_M}) (road.length_m {length} minus the {ROAD_END_MARGIN_M} m end margin)"
            )
        if self.stop_line.enabled and self.stop_line.x_m > length:
            raise ConfigError(
                f"{where}.stop_line.x_m: {self.stop_line.x_m} is beyond the end of the road; allowed [0, {length}] "
                f"(road.length_m)"
            )
        bodies = [("ego", self.ego.lane, self.ego.x_m)]
        for i, v in enumerate(self.vehicles):
            if not ROAD_START_X_M <= v.x_m <= length:
                raise ConfigError(
                    f"{where}.vehicles.{i}.x_m: {v.x_m} is off the road; allowed [{ROAD_START_X_M}, {length}]"
                )
            bodies.append((f"vehicles.{i}", v.lane, v.x_m))
        for j, (name_b, lane_b, x_b) in enumerate(bodies):
            for name_a, lane_a, x_a in bodies[:j]:
                if lane_a == lane_b and abs(x_a - x_b) < VEHICLE_LENGTH_M:
                    raise ConfigError(
                        f"{where}.{name_b}.x_m: {x_b} overlaps {name_a} (x {x_a}) in lane {lane_b} at reset; "
                        f"vehicles in one lane need centres at least {VEHICLE_LENGTH_M} m apart"
                    )
        t = self.traffic
        if t.count > t.capacity(self.road.lanes):
            raise ConfigError(
                f"{where}.traffic.count: {t.count} vehicles do not fit in x_range_m {list(t.x_range_m)} with "
                f"min_spacing_m {t.min_spacing_m} on {self.road.lanes} lanes; allowed at most "
                f"{t.capacity(self.road.lanes)} (widen x_range_m or lower min_spacing_m)"
            )

    def _check_randomization(self, where: str) -> None:
        """Every draw of the ranges gives a valid config (also when the variant is not
        randomized: a typo must not wait for the first randomized run).

        Probing each range's two ends is not enough where the valid values are not an interval:
        a vehicle whose x range passes through the ego in its lane ([-20, 20] around x 0), or a
        ``policy_frequency`` range holding non-divisors of ``simulation_frequency`` ([5, 10]:
        7, 8 and 9 Hz). Such a config was accepted and then raised at a random reset, and
        ``gym.make`` at random (highway-env resets once, unseeded, in ``__init__``). So:

        * every other check is convex in the values it couples (a range, ``low < high``, a band
          inside a band, the traffic capacity), and the values it couples lie in one section,
          the innermost mapping that holds the key (``traffic`` for its ranges and count,
          ``metrics`` for its bands, ``vehicles.0`` for a vehicle's fields): all corners of each
          section's ranges are probed together, the other sections' values nominal, which
          covers every draw (2 ** n probes of about 1 ms for n ranges in one section);
        * the two checks that are not convex are decided over every draw, without probes:
          overlaps at reset (:meth:`_check_overlap_draws`) and the frequencies' divisibility
          (:meth:`_check_frequency_draws`).
        """
        if not self.randomization:
            return
        data = to_dict(self)
        data["randomization"] = []
        sections: dict[str, list[int]] = {}
        for i, r in enumerate(self.randomization):
            sections.setdefault(_section_of(data, r.key), []).append(i)
        for members in sections.values():
            for corner in itertools.product(*(self.randomization[i].ends for i in members)):
                values = dict(zip(members, corner))
                error = self._probe(data, values, where)
                if error is None:
                    continue
                for i, value in values.items():  # one range's end alone (the others nominal) names it
                    alone = error if len(values) == 1 else self._probe(data, {i: value}, where)
                    if alone is not None:
                        r = self.randomization[i]
                        raise ConfigError(f"{where}.randomization.{i} (key {r.key!r}, value {value}): {alone} {_FIX_RANGES}")
                drawn = ", ".join(f"{self.randomization[i].key} = {v}" for i, v in values.items())
                raise ConfigError(
                    f"{where}.randomization.{', '.join(map(str, members))} (drawn together: {drawn}): {error} {_FIX_RANGES}"
                )
        last = {r.key: (i, r) for i, r in enumerate(self.randomization)}  # a key drawn twice keeps the later draw
        self._check_overlap_draws(where, last)
        self._check_frequency_draws(where, last)

    def _probe(self, data: dict[str, Any], values: dict[int, float | int], where: str) -> ConfigError | None:
        """The error of ``data`` with the values ``{range index: value}`` set, None if valid."""
        probe = copy.deepcopy(data)
        try:
            for i, value in values.items():
                set_dotted(probe, self.randomization[i].key, value)
            from_dict(ScenarioConfig, probe, where=where)
        except ConfigError as exc:
            return exc
        return None

    def _check_overlap_draws(self, where: str, ranges: dict[str, tuple[int, RandomRange]]) -> None:
        """No draw puts two bodies (the ego, the scripted vehicles) in one lane with centres
        closer than a body length at reset (:meth:`_check_geometry` checks one draw).

        For a pair, the draws of ``x_b - x_a`` fill ``[lo, hi]``, the ranges' ends being draws
        (with an integer range, in steps of 1 m, finer than the 10 m of ``(-length, length)``):
        some draw overlaps iff the lanes both can be drawn in meet and ``[lo, hi]`` meets
        ``(-length, length)``.

        :param ranges: the range of each randomized key (index, range).
        """
        spans = []
        for name, lane, x in [("ego", self.ego.lane, self.ego.x_m)] + [
            (f"vehicles.{i}", v.lane, v.x_m) for i, v in enumerate(self.vehicles)
        ]:
            lane_r, x_r = ranges.get(f"{name}.lane"), ranges.get(f"{name}.x_m")
            # a lane range is an integer one here: a non-integer end failed its probe
            lanes = lane_r[1].integer_values if lane_r else range(lane, lane + 1)
            xs = (float(x_r[1].ends[0]), float(x_r[1].ends[1])) if x_r else (x, x)
            spans.append((name, lanes, xs, [r for r in (x_r, lane_r) if r is not None]))
        length = VEHICLE_LENGTH_M
        for j, (name_b, lanes_b, (b_lo, b_hi), drawn_b) in enumerate(spans):
            for name_a, lanes_a, (a_lo, a_hi), drawn_a in spans[:j]:
                common = sorted(set(lanes_a) & set(lanes_b))
                lo, hi = b_lo - a_hi, b_hi - a_lo
                if not (drawn_a or drawn_b) or not common or lo >= length or hi <= -length:
                    continue  # a pair without ranges is _check_geometry's
                drawn = drawn_a + drawn_b
                head = _ranges_head(where, sorted(drawn, key=lambda d: d[0]))
                if len(drawn) == 1 and drawn[0][1].key.endswith(".x_m"):  # one x range: say which draws fail
                    other, x_other = (name_a, a_lo) if drawn_b else (name_b, b_lo)
                    r_lo, r_hi = (float(e) for e in drawn[0][1].ends)
                    bad = _interval(max(r_lo, x_other - length), r_lo > x_other - length,
                                    min(r_hi, x_other + length), r_hi < x_other + length)
                    raise ConfigError(
                        f"{head}: draws in {bad} overlap {other} (x {x_other}) in lane {common[0]} at reset; "
                        f"vehicles in one lane need centres at least {length} m apart {_FIX_RANGES}"
                    )
                gap = 0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi))
                raise ConfigError(
                    f"{head}: draws can put {name_b} (x {_span(b_lo, b_hi)}, lane {_span(lanes_b[0], lanes_b[-1])}) "
                    f"and {name_a} (x {_span(a_lo, a_hi)}, lane {_span(lanes_a[0], lanes_a[-1])}) in lane "
                    f"{common[0]} with centres {gap} m apart at reset; vehicles in one lane need centres at least "
                    f"{length} m apart {_FIX_RANGES}"
                )

    def _check_frequency_draws(self, where: str, ranges: dict[str, tuple[int, RandomRange]]) -> None:
        """Every draw of ``policy_frequency`` divides the draw of ``simulation_frequency``
        (every integer of their ranges: the divisors of 50 in [5, 10] are 5 and 10 alone).

        :param ranges: the range of each randomized key (index, range).
        """
        sim_r, pol_r = ranges.get("simulation_frequency"), ranges.get("policy_frequency")
        if sim_r is None and pol_r is None:
            return
        # integer ranges here: a non-integer end failed its probe (the fields are integers)
        sims = sim_r[1].integer_values if sim_r else (self.simulation_frequency,)
        pols = pol_r[1].integer_values if pol_r else (self.policy_frequency,)
        bad = list(itertools.islice(((s, p) for s in sims for p in pols if s % p), 10))
        if not bad:
            return
        drawn = sorted((d for d in (sim_r, pol_r) if d is not None), key=lambda d: d[0])
        head = _ranges_head(where, drawn)
        if sim_r is None:
            sim = self.simulation_frequency
            what = (f"draws {', '.join(str(p) for _, p in bad)} Hz do not divide simulation_frequency {sim} Hz; "
                    f"allowed: a range of divisors of {sim} alone ({_divisors(sim)})")
        elif pol_r is None:
            what = (f"draws {', '.join(str(s) for s, _ in bad)} Hz are not multiples of policy_frequency "
                    f"{self.policy_frequency} Hz; allowed: a range of its multiples alone")
        else:
            what = (f"draws (simulation_frequency, policy_frequency) {', '.join(map(str, bad))} Hz: policy_frequency "
                    "does not divide simulation_frequency; allowed: ranges where it divides in every draw")
        raise ConfigError(f"{head}: {what}, or one env per frequency {_FIX_RANGES}")

    def _lane_refs(self) -> list[tuple[str, int | None]]:
        refs: list[tuple[str, int | None]] = [("ego.lane", self.ego.lane)]
        refs += [("task.target_lane", self.task.target_lane), ("task.return_lane", self.task.return_lane)]
        for i, v in enumerate(self.vehicles):
            refs.append((f"vehicles.{i}.lane", v.lane))
            refs += [(f"vehicles.{i}.lane_changes.{j}.to_lane", c.to_lane) for j, c in enumerate(v.lane_changes)]
        return refs

    @property
    def frames_per_decision(self) -> int:
        return self.simulation_frequency // self.policy_frequency

    @property
    def max_decisions(self) -> int:
        """Number of decision steps of a full episode (the time limit, counted in steps)."""
        return nearest_steps(self.duration_s, 1.0 / self.policy_frequency)


def _divisors(n: int) -> list[int]:
    return [d for d in range(1, n + 1) if n % d == 0]


def _ranges_head(where: str, drawn: list[tuple[int, RandomRange]]) -> str:
    """The start of a message refusing ranges drawn together: each index, key and range."""
    return f"{where}.randomization." + ", ".join(f"{i} (key {r.key!r}, range {r.span})" for i, r in drawn)


#: The end of a message refusing a randomization range.
_FIX_RANGES = "(checked in every variant; fix the range, or drop the ranges with randomization: [])"


def _span(lo: float, hi: float) -> str:
    """``[lo, hi]``, or ``lo`` alone when they are equal (a value that is not drawn)."""
    return str(lo) if lo == hi else f"[{lo}, {hi}]"


def _interval(lo: float, lo_closed: bool, hi: float, hi_closed: bool) -> str:
    """An interval in the usual notation, e.g. ``[1.0, 5.0)``."""
    return f"{'[' if lo_closed else '('}{lo}, {hi}{']' if hi_closed else ')'}"


def _section_of(data: dict[str, Any], key: str) -> str:
    """The dotted path of the innermost mapping in ``data`` that holds the dotted ``key``
    (``"traffic"`` for ``traffic.x_range_m.0``, ``"vehicles.0"`` for ``vehicles.0.x_m``, ``""``
    for a top-level key); as far as the path exists (a wrong key fails its probe)."""
    node: Any = data
    path: list[str] = []
    section = ""
    for part in key.split(".")[:-1]:
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            break
        path.append(part)
        if isinstance(node, dict):
            section = ".".join(path)
    return section


def set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``data["a"][0]["b"] = value`` for ``key = "a.0.b"`` (lists indexed by integers)."""
    parts = key.split(".")
    node: Any = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            idx = int(part)
            if not 0 <= idx < len(node):
                raise ConfigError(f"randomization key {key!r}: index {idx} out of range")
            if last:
                node[idx] = value
            else:
                node = node[idx]
        elif isinstance(node, dict):
            if part not in node:
                raise ConfigError(f"randomization key {key!r}: {part!r} not found; known: {sorted(node)}")
            if last:
                node[part] = value
            else:
                node = node[part]
        else:
            raise ConfigError(f"randomization key {key!r}: cannot index into {node!r}")
