"""Upper-level controller of the speed-shaping MPC: CC, ACC and their combination (Sec. 2.3-2.5).

Everything is evaluated on the MPC time grid ``t[k] = k * dt_h``, ``k = 0..N`` (shape (N+1,)),
in a *relative* longitudinal coordinate: distance 0 is the ego centre now, so the MPC's initial
running distance is ``d[0] = 0`` (keeps the QP data small and well scaled). Pure numpy.

Conventions, all in the ego-centre coordinate:

* ``d_bar_cc`` = stop line - ego_length / 2 (the front bumper stays behind the line) while red.
* ``d_bar_acc[k]`` = predicted leader rear bumper - ``d_bar_gap_m`` - ego_length / 2.
* The leader is the nearest vehicle ahead that overlaps the ego lane now (see
  :func:`find_leader`); a cut-in is seen only once it happens, never predicted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agents.speed_shaping.config import MPCConfig, ReferenceConfig
from av_mpc_env.scene import SceneView

#: "No limit" in the QP data [m] or [m/s]: finite (solvers dislike inf in b), far beyond any
#: distance or speed reachable in a 30 s horizon.
NO_LIMIT = 1.0e4


@dataclass(frozen=True)
class Leader:
    """The vehicle ahead in the ego lane, relative to the ego centre now.

    :param rear_m: its rear bumper position [m] in the ego-centre coordinate.
    :param speed_mps: its speed [m/s].
    :param accel_mps2: its realised acceleration [m/s^2].
    """

    rear_m: float
    speed_mps: float
    accel_mps2: float


@dataclass(frozen=True)
class Reference:
    """Target and limits on the grid, shapes (N+1,); index 0 is now."""

    t: np.ndarray  # time [s]
    d_t: np.ndarray  # target running distance [m] (integral of v_t)
    v_t: np.ndarray  # target velocity [m/s] = min(v_t_cc, v_t_acc)
    a_t: np.ndarray  # target acceleration [m/s^2] (derivative of v_t)
    d_bar: np.ndarray  # upper limit of running distance [m], eq. (8)
    v_bar: np.ndarray  # upper limit of velocity [m/s], eq. (9)
    v_t_cc: np.ndarray
    v_t_acc: np.ndarray
    leader: Leader | None


def time_grid(horizon_s: float, n_steps: int) -> np.ndarray:
    """``t[k] = k * horizon_s / n_steps`` for k = 0..N, shape (N+1,) [s]."""
    return np.arange(n_steps + 1) * (horizon_s / n_steps)


# ----------------------------------------------------------------------------------- CC ---
def cc_profile(
    v0: float, v_cruise: float, d_stop: float | None, t: np.ndarray, cfg: ReferenceConfig
) -> tuple[np.ndarray, float]:
    """CC target velocity on the grid (eq. 3-4 generalised to any initial speed).

    From the current speed ``v0`` the target moves to the cruise speed at ``a_accel_mps2``
    (or comes down to it at ``|a_r|``), cruises, and, with a red stop point ``d_stop`` [m]
    ahead, decelerates at the constant ``a_r`` to 0 exactly at ``d_stop``. For ``v0`` equal
    to the cruise speed this is eq. (3)-(4): deceleration from ``t_s = (d_r + a_r dt_d^2/2)/v_s``
    for ``dt_d = -v_s/a_r``. If ``|a_r|`` is no longer enough to stop at ``d_stop``, the target
    brakes from now with the constant deceleration ``v0^2 / (2 d_stop)`` that is.

    :returns: target velocity (N+1,) [m/s] and the arrival time ``t_e`` [s] at the stop point
        (``inf`` without a stop point).
    """
    b = -cfg.a_r_mps2  # deceleration magnitude > 0
    if d_stop is None:
        return _ramp(v0, v_cruise, t, cfg.a_accel_mps2, b), math.inf
    if d_stop <= 1e-6 or v0 * v0 / (2.0 * b) >= d_stop:
        if d_stop <= 1e-6 or v0 <= 1e-9:
            return np.zeros_like(t), 0.0
        a_req = v0 * v0 / (2.0 * d_stop)  # stops exactly at d_stop
        return np.maximum(v0 - a_req * t, 0.0), v0 / a_req
    a_up = cfg.a_accel_mps2
    if v0 <= v_cruise:  # peak speed at which accelerate-then-decelerate covers d_stop
        v_p = min(v_cruise, math.sqrt((2.0 * a_up * b * d_stop + b * v0 * v0) / (a_up + b)))
        a1 = a_up
    else:
        v_p, a1 = v_cruise, b
    if v_p <= 1e-9:  # cruise speed 0: stay
        return np.zeros_like(t), 0.0
    t1 = abs(v_p - v0) / a1
    d1 = 0.5 * (v0 + v_p) * t1
    d3 = v_p * v_p / (2.0 * b)
    t2 = max(d_stop - d1 - d3, 0.0) / v_p  # cruise; t_s = t1 + t2 in eq. (3)
    t_s = t1 + t2
    t_e = t_s + v_p / b  # eq. (4)
    v = np.where(t < t1, v0 + math.copysign(a1, v_p - v0) * t, v_p)
    v = np.where(t >= t_s, np.maximum(v_p - b * (t - t_s), 0.0), v)
    return v, t_e


def _ramp(v0: float, v_cruise: float, t: np.ndarray, a_up: float, b: float) -> np.ndarray:
    """Constant-acceleration ramp from ``v0`` to ``v_cruise`` (up at ``a_up``, down at ``b``)."""
    if v0 <= v_cruise:
        return np.minimum(v0 + a_up * t, v_cruise)
    return np.maximum(v0 - b * t, v_cruise)


def comfortable_braking_speed(v0: float, a0: float, t: np.ndarray, a_s_min: float, u_s_min: float) -> np.ndarray:
    """Speed [m/s] on the grid when braking from (v0, a0) with the comfortable jerk and
    deceleration: ``a(t) = max(a0 + u_s_min t, min(a0, a_s_min))``, ``v >= 0``. (N+1,)."""
    a = np.maximum(a0 + u_s_min * t, min(a0, a_s_min))
    v = v0 + np.concatenate(([0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(t))))
    return np.maximum(v, 0.0)


def cc_limits(
    v_brake: np.ndarray,
    v_limit: float,
    d_stop_line: float | None,
    t_e: float,
    d_t: np.ndarray,
    t: np.ndarray,
    cfg: ReferenceConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """CC limits ``d_bar_cc`` and ``v_bar_cc`` on the grid, shapes (N+1,).

    ``v_bar_cc`` is the speed limit while cruising and ``v_bar_stop_mps`` (0.5 km/h) while
    red from the target's arrival ``t_e`` on, where the target ``d_t`` is within
    ``stop_zone_m`` of the line, "so that the vehicle can stop immediately". Neither may ask
    for more than comfortable braking from the current state (``v_brake``, from
    :func:`comfortable_braking_speed`): a car above the limit, or still rolling when the target
    has arrived, comes down along that envelope, else (9) would be infeasible (a hard limit
    that no jerk-limited car can meet is a modelling artefact, not safety).
    """
    v_bar = np.full_like(t, v_limit)
    if d_stop_line is None:
        return np.full_like(t, NO_LIMIT), np.maximum(v_bar, v_brake)
    near = (t >= t_e - 1e-9) & (d_t >= d_stop_line - cfg.stop_margin_m - cfg.stop_zone_m)
    v_bar = np.where(near, cfg.v_bar_stop_mps, v_bar)
    return np.full_like(t, d_stop_line), np.maximum(v_bar, v_brake)


# ---------------------------------------------------------------------------------- ACC ---
def predict_leader(leader: Leader, t: np.ndarray, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Leader rear bumper [m] and speed [m/s] on the grid, shapes (N+1,).

    ``constant_acceleration``: keeps its current acceleration; a braking leader stops and
    stays (never reverses). ``constant_velocity``: keeps its current speed.
    """
    v0, a = leader.speed_mps, (leader.accel_mps2 if mode == "constant_acceleration" else 0.0)
    if a < 0.0:
        t_stop = v0 / -a
        tt = np.minimum(t, t_stop)
    else:
        tt = t
    speed = np.maximum(v0 + a * tt, 0.0)
    rear = leader.rear_m + v0 * tt + 0.5 * a * tt * tt
    return rear, speed


def acc_profile(
    v0: float, ego_half_length: float, leader: Leader, t: np.ndarray, cfg: ReferenceConfig
) -> tuple[np.ndarray, np.ndarray]:
    """ACC target velocity (eq. 5-7 rolled out over the horizon) and ``d_bar_acc``.

    The rollout starts from the measured ego speed; the gap ``dS[k]`` (bumper to bumper) is
    between the predicted leader and the ego moving with the ACC target itself.

    :returns: ``v_t_acc`` (N+1,) [m/s] and ``d_bar_acc`` (N+1,) [m], ego-centre coordinate.
    """
    rear, v_p = predict_leader(leader, t, cfg.leader_prediction)
    dt = np.diff(t)
    v_t = np.empty_like(t)
    v, d = v0, 0.0
    for k in range(len(t)):
        v_t[k] = v
        if k == len(dt):
            break
        gap = rear[k] - (d + ego_half_length)
        ds_t = v * cfg.t_thw_s - (v_p[k] - v) * cfg.t_ttc_s + cfg.ds_bar_m  # eq. (5)
        a_t = cfg.k_s * (gap - ds_t) - cfg.k_v * (v - v_p[k])  # eq. (6)
        v_next = max(v + a_t * dt[k], 0.0)  # eq. (7); the target never reverses
        d += 0.5 * (v + v_next) * dt[k]
        v = v_next
    d_bar_acc = rear - cfg.d_bar_gap_m - ego_half_length
    return v_t, d_bar_acc


def find_leader(view: SceneView) -> Leader | None:
    """The nearest vehicle ahead that overlaps the ego lane (or the ego body) laterally now.

    Overlap with the lane: ``|y - y_lane| < (lane_width + width) / 2``; with the ego body:
    ``|y - y_ego| < (ego_width + width) / 2``. "Ahead": its rear bumper is ahead of the
    ego's rear bumper (a car alongside and slightly ahead also blocks the ego).
    """
    xs = view.vehicles("x_m")
    if xs.size == 0:
        return None
    ys, lengths, widths = view.vehicles("y_m"), view.vehicles("length_m"), view.vehicles("width_m")
    x_e, y_e = view.ego("x_m"), view.ego("y_m")
    len_e, wid_e = view.ego("length_m"), view.ego("width_m")
    lane = int(round(view.ego("lane")))
    lane = min(max(lane, 0), view.n_lanes - 1)
    y_lane, w_lane = view.lane("center_y_m")[lane], view.lane("width_m")[lane]
    overlap = (np.abs(ys - y_lane) < 0.5 * (w_lane + widths)) | (np.abs(ys - y_e) < 0.5 * (wid_e + widths))
    rear = xs - 0.5 * lengths - x_e
    ahead = overlap & (rear > -0.5 * len_e)
    if not np.any(ahead):
        return None
    i = int(np.argmin(np.where(ahead, rear, np.inf)))
    return Leader(
        rear_m=float(rear[i]),
        speed_mps=float(view.vehicles("speed_mps")[i]),
        accel_mps2=float(view.vehicles("accel_mps2")[i]),
    )


# -------------------------------------------------------------------------- combination ---
def combine(
    t: np.ndarray,
    v_t_cc: np.ndarray,
    v_t_acc: np.ndarray,
    d_bar_cc: np.ndarray,
    d_bar_acc: np.ndarray,
    v_bar_cc: np.ndarray,
    leader: Leader | None = None,
) -> Reference:
    """Combination function (Sec. 2.5): pointwise minimum of targets and limits.

    ``d_t`` is the trapezoidal time integral of ``v_t`` from 0, ``a_t`` its time derivative
    (second-order central differences inside, one-sided at the ends).
    """
    v_t = np.minimum(v_t_cc, v_t_acc)
    dt = np.diff(t)
    d_t = np.concatenate(([0.0], np.cumsum(0.5 * (v_t[1:] + v_t[:-1]) * dt)))
    a_t = np.gradient(v_t, t)
    d_bar = np.minimum(d_bar_cc, d_bar_acc)
    # The car cannot reverse: a limit behind it is met by standing still (d = 0); when it
    # is still moving, (8) stays infeasible and the agent falls back (never hidden).
    d_bar = np.maximum(d_bar, 0.0)
    return Reference(t, d_t, v_t, a_t, d_bar, v_bar_cc.copy(), v_t_cc, v_t_acc, leader)


def build_reference(
    view: SceneView,
    t: np.ndarray,
    cfg: ReferenceConfig,
    a_s_min: float = MPCConfig.a_s_min_mps2,
    u_s_min: float = MPCConfig.u_s_min_mps3,
) -> Reference:
    """CC + ACC + combination for one ``scene`` observation on the grid ``t`` (N+1,) [s].

    :param a_s_min: comfortable deceleration [m/s^2] and ``u_s_min`` comfortable jerk
        [m/s^3]: the envelope below which ``v_bar`` never asks the car to brake (default: the
        MPC's comfort band, :class:`~agents.speed_shaping.config.MPCConfig`).
    """
    v0 = max(view.ego("speed_mps"), 0.0)
    half = 0.5 * view.ego("length_m")
    lane = min(max(int(round(view.ego("lane"))), 0), view.n_lanes - 1)
    v_limit = float(view.lane("speed_limit_mps")[lane])
    desired = view.task("desired_speed_mps")
    v_cruise = min(desired, v_limit) if desired > 0.0 else v_limit
    d_line = _stop_line_limit(view, half)
    d_stop = None if d_line is None else max(d_line - cfg.stop_margin_m, 0.0)
    v_t_cc, t_e = cc_profile(v0, v_cruise, d_stop, t, cfg)
    leader = find_leader(view)
    if leader is None:
        v_t_acc, d_bar_acc = np.full_like(t, NO_LIMIT), np.full_like(t, NO_LIMIT)
    else:
        v_t_acc, d_bar_acc = acc_profile(v0, half, leader, t, cfg)
    v_t = np.minimum(v_t_cc, v_t_acc)
    d_t = np.concatenate(([0.0], np.cumsum(0.5 * (v_t[1:] + v_t[:-1]) * np.diff(t))))
    v_brake = comfortable_braking_speed(v0, view.ego("accel_mps2"), t, a_s_min, u_s_min)
    d_bar_cc, v_bar_cc = cc_limits(v_brake, v_limit, d_line, t_e, d_t, t, cfg)
    return combine(t, v_t_cc, v_t_acc, d_bar_cc, d_bar_acc, v_bar_cc, leader)


def _stop_line_limit(view: SceneView, ego_half_length: float) -> float | None:
    """``d_bar_cc`` [m] (ego centre) while a red stop line is ahead, else None.

    A line the front bumper has already crossed is behind the car: it is ignored (the car
    is in the crossing and must clear it, not brake in it).
    """
    if view.stop_line("present") < 0.5 or view.stop_line("red") < 0.5:
        return None
    d_line = view.stop_line("x_m") - view.ego("x_m") - ego_half_length
    return d_line if d_line > -0.25 else None
