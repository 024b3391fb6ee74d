"""The exact presolve of the condensed QPs: a general row is dropped only if no point of the
variables' box can violate it, and dropping the rows changes no solution."""

from __future__ import annotations

import numpy as np
import pytest

from agents.am_mpc.config import load_am_config
from agents.am_mpc.layers import AngularLayer, VelocityLayer, localize
from agents.am_mpc.model import MotionModel
from agents.qp.condense import INF, DenseQP
from agents.qp.presolve import RowPresolve, needed_rows
from tests.am_instances import following_instance

pytest.importorskip("daqp")


def box_qp(rows: list[tuple[list[float], float, float]]) -> DenseQP:
    """Variables y1, y2 in [-1, 1] and a slack s >= 0 (unbounded above); general rows
    ``bl <= a'y <= bu`` as (a, bl, bu)."""
    A = np.array([a for a, _, _ in rows], dtype=float)
    bu = np.array([1.0, 1.0, INF] + [u for _, _, u in rows])
    bl = np.array([-1.0, -1.0, 0.0] + [lo for _, lo, _ in rows])
    return DenseQP(np.eye(3), np.zeros(3), A, bu, bl, np.zeros(3), np.zeros(0))


def test_a_row_is_dropped_only_if_the_box_cannot_violate_it():
    rows = [
        ([1.0, 1.0, 0.0], -INF, 3.0),  # 0: max 2 < 3: redundant
        ([1.0, 1.0, 0.0], -INF, 1.5),  # 1: binds
        ([1.0, 0.0, -1.0], -INF, 5.0),  # 2: y1 - s <= 1 at most: redundant
        ([1.0, 0.0, 1.0], -INF, 5.0),  # 3: s is unbounded above: can be violated
        ([1.0, -1.0, 0.0], -3.0, 3.0),  # 4: in [-2, 2]: both sides redundant
        ([1.0, -1.0, 0.0], -3.0, 1.0),  # 5: the upper side binds
        ([1.0, 1.0, 0.0], -INF, 2.0),  # 6: its bound is the range's end: kept (round-off margin)
        ([0.0, 0.0, -1.0], -INF, 0.5),  # 7: -s <= 0 < 0.5 for every s >= 0: redundant
        ([0.0, 0.0, -1.0], -1.0, INF),  # 8: -s >= -1, i.e. s <= 1: binds
    ]
    assert needed_rows(box_qp(rows)).tolist() == [1, 3, 5, 6, 8]


def test_no_general_rows_and_non_finite_rows_are_handled():
    bounds_only = DenseQP(np.eye(3), np.zeros(3), np.zeros((0, 3)), np.array([1.0, 1.0, INF]),
                          np.array([-1.0, -1.0, 0.0]), np.zeros(3), np.zeros(0))
    assert needed_rows(bounds_only).size == 0
    nan_row = box_qp([([np.nan, 1.0, 0.0], -INF, 3.0)])
    assert needed_rows(nan_row).tolist() == [0]  # unknown range: kept


@pytest.mark.parametrize("layer_cls", [AngularLayer, VelocityLayer])
def test_the_dense_backend_drops_rows_and_finds_the_same_solution(layer_cls, monkeypatch):
    model = MotionModel(load_am_config({"horizon": 30, "actuator": {"model": "first_order", "tau_s": 0.5},
                                        "slack_structure": "per_family", "iteration": {"backend": "dense"}}))
    inst = localize(following_instance(model, gap_m=20.0, v0=15.0, leader_speed=10.0))
    guess = model.lane_following_plan(inst)
    args = (0.1,) if layer_cls is AngularLayer else ()
    kept: list[tuple[int, int]] = []
    real = RowPresolve.needed

    def counting(self, dense):
        rows = real(self, dense)
        kept.append((len(rows), dense.A.shape[0]))
        return rows

    monkeypatch.setattr(RowPresolve, "needed", counting)
    with_presolve = layer_cls(model, 1).solve(inst, guess, *args)
    monkeypatch.setattr(RowPresolve, "needed", lambda self, dense: np.arange(dense.A.shape[0]))
    without = layer_cls(model, 1).solve(inst, guess, *args)
    assert with_presolve.ok and without.ok
    assert kept and all(k < n for k, n in kept)  # rows were dropped
    assert with_presolve.objective == pytest.approx(without.objective, rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(with_presolve.v_c, without.v_c, atol=1e-7)
    np.testing.assert_allclose(with_presolve.theta_dd, without.theta_dd, atol=1e-7)
