"""CC (eq. 3-4), ACC (eq. 5-7), leader selection and the combination function."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.speed_shaping import reference as R
from agents.speed_shaping.config import ReferenceConfig
from av_mpc_env.scene import SceneView
from tests.toy_scenes import make_scene

CFG = ReferenceConfig()
T = R.time_grid(7.0, 30)
T_FINE = np.linspace(0.0, 30.0, 3001)


def test_cc_cruising_matches_eq_3_4():
    v_s, d_r, a_r = 11.11, 100.0, CFG.a_r_mps2
    v, t_e = R.cc_profile(v_s, v_s, d_r, T_FINE, CFG)
    dt_d = (0.0 - v_s) / a_r  # eq. (3)
    t_s = (d_r + a_r * dt_d**2 / 2.0) / v_s
    assert t_e == pytest.approx(t_s + dt_d)  # eq. (4)
    assert np.allclose(v[T_FINE < t_s], v_s)
    after = (T_FINE > t_s) & (T_FINE < t_e)
    assert np.allclose(np.diff(v[after]) / np.diff(T_FINE[after]), a_r)
    dist = np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(T_FINE))
    assert dist == pytest.approx(d_r, abs=1e-3)  # stops exactly at the stop point


def test_cc_too_close_brakes_harder_and_stops_at_point():
    v, t_e = R.cc_profile(11.11, 11.11, 30.0, T_FINE, CFG)  # 11.11^2 / (2 * 0.981) = 63 m > 30 m
    a = np.diff(v[T_FINE < t_e]) / np.diff(T_FINE[T_FINE < t_e])
    assert np.all(a < CFG.a_r_mps2)
    dist = np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(T_FINE))
    assert dist == pytest.approx(30.0, abs=1e-3)


def test_cc_accelerates_to_cruise_speed_without_stop_line():
    v, t_e = R.cc_profile(5.0, 11.11, None, T, CFG)
    assert math.isinf(t_e)
    assert v[0] == 5.0 and v[-1] == pytest.approx(11.11)
    assert np.all(np.diff(v) <= CFG.a_accel_mps2 * (T[1] - T[0]) + 1e-12)


def test_leader_prediction_stops_and_never_reverses():
    rear, speed = R.predict_leader(R.Leader(10.0, 5.0, -2.0), T, "constant_acceleration")
    assert speed.min() == 0.0 and np.all(np.diff(rear) >= 0.0)
    assert rear[-1] == pytest.approx(10.0 + 5.0**2 / 4.0)
    rear_cv, speed_cv = R.predict_leader(R.Leader(10.0, 5.0, -2.0), T, "constant_velocity")
    assert np.allclose(speed_cv, 5.0) and rear_cv[-1] == pytest.approx(10.0 + 5.0 * 7.0)


def test_acc_equilibrium_keeps_speed():
    v = 10.0
    gap = v * CFG.t_thw_s + CFG.ds_bar_m  # eq. (5) with v_p = v
    v_t, d_bar = R.acc_profile(v, 2.5, R.Leader(gap + 2.5, v, 0.0), T, CFG)
    assert np.allclose(v_t, v)
    assert d_bar[0] == pytest.approx(gap - CFG.d_bar_gap_m)  # rear - 5 m - half ego length


def test_acc_eq_6_first_step():
    v, vp, gap = 11.0, 9.0, 15.0
    v_t, _ = R.acc_profile(v, 2.5, R.Leader(gap + 2.5, vp, 0.0), T, CFG)
    ds_t = v * 3.3 - (vp - v) * 0.3 + 5.0
    a = 0.4 * (gap - ds_t) - 0.35 * (v - vp)
    assert v_t[1] == pytest.approx(max(v + a * (T[1] - T[0]), 0.0))
    assert np.all(v_t >= 0.0)


def test_find_leader_lane_overlap():
    ego = {"x_m": 0.0, "y_m": 0.0, "speed_mps": 10.0}
    adjacent = {"x_m": 20.0, "y_m": 4.0, "speed_mps": 8.0, "lane": 1}
    assert R.find_leader(SceneView(make_scene(ego, [adjacent]))) is None
    cutting = dict(adjacent, y_m=2.9)  # |2.9 - 0| < (4 + 2) / 2: overlaps the ego lane
    leader = R.find_leader(SceneView(make_scene(ego, [cutting])))
    assert leader is not None and leader.rear_m == pytest.approx(20.0 - 2.5 - 0.0)
    behind = {"x_m": -20.0, "y_m": 0.0, "speed_mps": 8.0}
    near = {"x_m": 30.0, "y_m": 0.1, "speed_mps": 7.0}
    far = {"x_m": 60.0, "y_m": 0.0, "speed_mps": 6.0}
    leader = R.find_leader(SceneView(make_scene(ego, [behind, far, near])))
    assert leader is not None and leader.speed_mps == 7.0


def test_combination_and_limits_from_scene():
    ego = {"x_m": 100.0, "speed_mps": 11.11, "accel_mps2": -0.5}
    lead = {"x_m": 130.0, "y_m": 0.0, "speed_mps": 8.0, "accel_mps2": -1.47}
    ref = R.build_reference(SceneView(make_scene(ego, [lead], stop_line_x_m=180.0)), T, CFG, -0.981)
    assert np.allclose(ref.v_t, np.minimum(ref.v_t_cc, ref.v_t_acc))
    assert np.allclose(np.diff(ref.d_t), 0.5 * (ref.v_t[1:] + ref.v_t[:-1]) * np.diff(T))
    assert np.allclose(ref.a_t, np.gradient(ref.v_t, T))
    rear, _ = R.predict_leader(R.Leader(130.0 - 2.5 - 100.0, 8.0, -1.47), T, "constant_acceleration")
    d_bar_cc = 180.0 - 100.0 - 2.5  # the front bumper stays behind the line
    assert np.allclose(ref.d_bar, np.maximum(np.minimum(d_bar_cc, rear - 5.0 - 2.5), 0.0))
    assert np.all(ref.v_bar <= 11.11 + 1e-12)


def test_stop_line_velocity_limit_near_line_while_red_only():
    ego = {"x_m": 170.0, "speed_mps": 1.0}
    red = R.build_reference(SceneView(make_scene(ego, stop_line_x_m=180.0)), T, CFG, -0.981)
    assert red.v_bar[-1] == pytest.approx(0.5 / 3.6) and red.v_bar[0] == pytest.approx(11.11)
    green = R.build_reference(SceneView(make_scene(ego, stop_line_x_m=180.0, red=False)), T, CFG, -0.981)
    assert np.allclose(green.v_bar, 11.11) and np.all(green.d_bar >= R.NO_LIMIT)


def test_velocity_limit_never_asks_more_than_comfortable_braking():
    # rolling at 0.47 m/s and -1 m/s^2 when the target has already arrived at the line
    ego = {"x_m": 147.0, "speed_mps": 0.47, "accel_mps2": -1.0}
    ref = R.build_reference(SceneView(make_scene(ego, stop_line_x_m=150.0)), T, CFG, -0.981, -1.25)
    v_brake = R.comfortable_braking_speed(0.47, -1.0, T, -0.981, -1.25)
    assert np.all(ref.v_bar >= v_brake - 1e-12) and ref.v_bar[1] > CFG.v_bar_stop_mps
    assert ref.v_bar[-1] == pytest.approx(CFG.v_bar_stop_mps)
    # above the speed limit: down along the comfortable envelope, not at once
    fast = R.build_reference(SceneView(make_scene({"speed_mps": 15.0})), T, CFG, -0.981, -1.25)
    assert fast.v_bar[1] > 11.11 and fast.v_bar[-1] == pytest.approx(11.11)
