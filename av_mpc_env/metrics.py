"""Episode metrics: a recorder fed every simulation step, summarized at episode end.

The recorder stores one sample per simulation step in preallocated numpy arrays (no pandas,
no per-step dicts) and computes, at the end, the metrics defined below (and in the README) under the
names in :data:`METRIC_NAMES`. Definitions (``a`` realised ego acceleration, ``j`` its jerk as
the finite difference of ``a`` over one simulation step, ``dt`` the simulation period):

* ``collision`` - the ego crashed (bool as 0/1 in tables).
* ``off_road`` - the ego's centre left the road (bool as 0/1; it also ends the episode).
* ``stop_line_overrun_m`` - how far the ego's front bumper passed a red stop line (max, >= 0).
* ``min_front_gap_m`` / ``min_rear_gap_m`` - bumper-to-bumper gap to the nearest vehicle ahead /
  behind that overlaps the ego lane, capped at ``metrics.gap_cap_m`` when there is none.
* ``min_ttc_s`` - smallest time-to-collision (gap / closing speed) front or rear, capped.
* ``max_abs_accel``, ``rms_accel``, ``max_abs_jerk``, ``rms_jerk``.
* ``comfort_accel_time_s`` / ``comfort_jerk_time_s`` - time with ``a`` / ``j`` outside the
  comfort band; ``accel_dev_rms`` / ``jerk_dev_rms`` - RMS over the episode of the distance of
  ``a`` / ``j`` to the band (0 inside it): the speed-shaping paper's "deviation from the
  referential acceleration".
* ``hard_accel_violations`` - number of excursions (entries) of ``a`` outside the hard band.
* ``speed_overshoot_pct`` - after ``event_time_s``: the largest excursion of the speed beyond
  its final value, in the direction of the step, in % of the step ``|v_end - v_event|``
  (0 for steps below ``overshoot_min_step_mps``). Assumes the episode ends settled; for a
  manoeuvre that dips and recovers (brake, then return to the cruise speed) the step is small
  and the percentage large, so read it with ``speed_overshoot_mps``, the same excursion in m/s.
* ``accel_sign_changes`` - sign changes of ``a`` after the event, ignoring ``|a| <`` deadband.
* ``distance_m``, ``mean_speed_mps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from av_mpc_env.env_config import MetricsConfig
from av_mpc_env.road import ScenarioRoad
from av_mpc_env.vehicles import LaggedVehicle

METRIC_NAMES: tuple[str, ...] = (
    "collision",
    "off_road",
    "stop_line_overrun_m",
    "min_front_gap_m",
    "min_rear_gap_m",
    "min_ttc_s",
    "max_abs_accel",
    "rms_accel",
    "max_abs_jerk",
    "rms_jerk",
    "comfort_accel_time_s",
    "accel_dev_rms",
    "comfort_jerk_time_s",
    "jerk_dev_rms",
    "hard_accel_violations",
    "speed_overshoot_pct",
    "speed_overshoot_mps",
    "accel_sign_changes",
    "distance_m",
    "mean_speed_mps",
)

#: Columns of the per-step trace (one row per simulation step).
TRACE_FIELDS: tuple[str, ...] = (
    "t_s",
    "x_m",  # running distance d of the ego centre along the road
    "speed_mps",
    "accel_mps2",
    "jerk_mps3",
    "front_gap_m",  # NaN when there is no vehicle ahead in the ego lane
    "rear_gap_m",
    "command",  # longitudinal command (m/s^2, or m/s in velocity mode)
    "y_m",
    "stop_line_x_m",  # NaN when there is no red stop line
)
_COL = {name: i for i, name in enumerate(TRACE_FIELDS)}


@dataclass(frozen=True)
class StepSample:
    """What the env measures at one simulation step (all SI)."""

    x_m: float
    y_m: float
    speed_mps: float
    accel_mps2: float
    command: float
    front_gap_m: float  # NaN if none
    front_closing_mps: float  # ego speed - leader speed
    rear_gap_m: float
    rear_closing_mps: float  # follower speed - ego speed
    stop_line_overrun_m: float  # 0 if none or behind the line


class MetricsRecorder:
    """Collects :class:`StepSample` rows; :meth:`episode_metrics` summarizes them.

    :param max_steps: capacity (simulation steps of a full episode, plus the initial state).
    :param dt_s: simulation period [s].
    """

    def __init__(self, config: MetricsConfig, dt_s: float, max_steps: int, event_time_s: float = 0.0) -> None:
        self.config = config
        self.dt_s = dt_s
        self.event_time_s = event_time_s
        self._data = np.full((max_steps + 1, len(TRACE_FIELDS)), np.nan)
        self._ttc = np.full(max_steps + 1, np.inf)
        self._n = 0
        self._collision = False
        self._off_road = False
        self._overrun_m = 0.0

    def record(self, s: StepSample, collision: bool, stop_line_x_m: float = math.nan, off_road: bool = False) -> None:
        """Add one simulation step. Jerk is the finite difference with the previous sample."""
        if self._n >= len(self._data):  # longer than announced: grow rather than lose data
            self._data = np.vstack([self._data, np.full_like(self._data, np.nan)])
            self._ttc = np.concatenate([self._ttc, np.full_like(self._ttc, np.inf)])
        n = self._n
        jerk = 0.0 if n == 0 else (s.accel_mps2 - self._data[n - 1, _COL["accel_mps2"]]) / self.dt_s
        self._data[n] = (
            n * self.dt_s,
            s.x_m,
            s.speed_mps,
            s.accel_mps2,
            jerk,
            s.front_gap_m,
            s.rear_gap_m,
            s.command,
            s.y_m,
            stop_line_x_m,
        )
        self._ttc[n] = min(_ttc(s.front_gap_m, s.front_closing_mps), _ttc(s.rear_gap_m, s.rear_closing_mps))
        self._overrun_m = max(self._overrun_m, s.stop_line_overrun_m)
        self._collision = self._collision or collision
        self._off_road = self._off_road or off_road
        self._n += 1

    def record_road(self, road: ScenarioRoad, ego: LaggedVehicle) -> None:
        """Add one simulation step: the state of ``ego`` on ``road`` now (gaps, stop line, collision)."""
        front_gap, front_close, rear_gap, rear_close = road.gaps(ego)
        self.record(
            StepSample(
                x_m=float(ego.position[0]),
                y_m=float(ego.position[1]),
                speed_mps=float(ego.speed),
                accel_mps2=float(ego.accel_mps2),
                command=float(ego.actuator.command),
                front_gap_m=front_gap,
                front_closing_mps=front_close,
                rear_gap_m=rear_gap,
                rear_closing_mps=rear_close,
                stop_line_overrun_m=road.stop_line_overrun_m(ego),
            ),
            collision=bool(ego.crashed),
            stop_line_x_m=road.red_stop_line_x_m,
            off_road=road.off_road(ego),
        )

    @property
    def n_samples(self) -> int:
        return self._n

    def last(self, field: str) -> float:
        """The latest value of one :data:`TRACE_FIELDS` column."""
        return float(self._data[self._n - 1, _COL[field]])

    def recent(self, field: str, n: int) -> np.ndarray:
        """The latest ``n`` values of one :data:`TRACE_FIELDS` column, oldest first (fewer
        while fewer are recorded); a view, not a copy."""
        return self._data[max(self._n - n, 0) : self._n, _COL[field]]

    def trace(self) -> dict[str, np.ndarray]:
        """The per-step trace as named columns (copies), shape (n_samples,) each."""
        return {name: self._data[: self._n, i].copy() for i, name in enumerate(TRACE_FIELDS)}

    def episode_metrics(self) -> dict[str, float]:
        """All of :data:`METRIC_NAMES` as finite floats (``collision``, ``off_road`` as 0.0 / 1.0)."""
        c = self.config
        d = self._data[: self._n]
        if self._n == 0:
            raise RuntimeError("no step recorded")
        t, v, a, jerk = d[:, _COL["t_s"]], d[:, _COL["speed_mps"]], d[:, _COL["accel_mps2"]], d[:, _COL["jerk_mps3"]]
        jerk = jerk[1:] if self._n > 1 else jerk  # the first sample has no previous acceleration
        a_dev = _band_distance(a, c.comfort_accel_mps2)
        j_dev = _band_distance(jerk, c.comfort_jerk_mps3)
        hard_out = _band_distance(a, c.hard_accel_mps2) > 0.0
        after = t >= self.event_time_s - 1e-9
        overshoot_mps, overshoot_pct = _overshoot(v[after], c.overshoot_min_step_mps)
        return {
            "collision": float(self._collision),
            "off_road": float(self._off_road),
            "stop_line_overrun_m": self._overrun_m,
            "min_front_gap_m": _capped_min(d[:, _COL["front_gap_m"]], c.gap_cap_m),
            "min_rear_gap_m": _capped_min(d[:, _COL["rear_gap_m"]], c.gap_cap_m),
            "min_ttc_s": float(min(np.min(self._ttc[: self._n]), c.ttc_cap_s)),
            "max_abs_accel": float(np.max(np.abs(a))),
            "rms_accel": _rms(a),
            "max_abs_jerk": float(np.max(np.abs(jerk))),
            "rms_jerk": _rms(jerk),
            "comfort_accel_time_s": float(np.count_nonzero(a_dev > 0.0) * self.dt_s),
            "accel_dev_rms": _rms(a_dev),
            "comfort_jerk_time_s": float(np.count_nonzero(j_dev > 0.0) * self.dt_s),
            "jerk_dev_rms": _rms(j_dev),
            "hard_accel_violations": float(np.count_nonzero(hard_out[1:] & ~hard_out[:-1]) + hard_out[0]),
            "speed_overshoot_pct": overshoot_pct,
            "speed_overshoot_mps": overshoot_mps,
            "accel_sign_changes": float(_sign_changes(a[after], c.sign_change_deadband_mps2)),
            "distance_m": float(d[-1, _COL["x_m"]] - d[0, _COL["x_m"]]),
            "mean_speed_mps": float(np.mean(v)),
        }


def _ttc(gap_m: float, closing_mps: float) -> float:
    if math.isnan(gap_m) or closing_mps <= 1e-6:
        return math.inf
    return max(gap_m, 0.0) / closing_mps


def band_distance(x: float, band: tuple[float, float]) -> float:
    """Distance of a scalar to the band [lo, hi] (0 inside it)."""
    return float(_band_distance(np.asarray(x), band))


def mean_band_distance(x: np.ndarray, band: tuple[float, float]) -> float:
    """Mean over the samples ``x`` of their distance to the band [lo, hi] (0 inside it)."""
    return float(np.mean(_band_distance(np.asarray(x), band)))


def _band_distance(x: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    lo, hi = band
    return np.maximum(lo - x, 0.0) + np.maximum(x - hi, 0.0)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else 0.0


def _capped_min(x: np.ndarray, cap: float) -> float:
    finite = x[~np.isnan(x)]
    return float(min(np.min(finite), cap)) if finite.size else float(cap)


def _overshoot(v: np.ndarray, min_step: float) -> tuple[float, float]:
    """Largest excursion of ``v`` beyond its final value in the step's direction: (m/s, % of
    the step ``|v[-1] - v[0]|``); (0, 0) for steps below ``min_step``."""
    if v.size < 2:
        return 0.0, 0.0
    step = float(v[-1] - v[0])
    if abs(step) < min_step:
        return 0.0, 0.0
    beyond = max(float(np.max((v - v[-1]) * np.sign(step))), 0.0)  # > 0: past the final value
    return beyond, beyond / abs(step) * 100.0


def _sign_changes(a: np.ndarray, deadband: float) -> int:
    signs = np.sign(a[np.abs(a) >= deadband])
    return int(np.count_nonzero(signs[1:] != signs[:-1]))
