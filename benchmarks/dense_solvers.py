"""The dense solver behind the condensed AM layer QPs: DAQP against other dense QP solvers
from the package index, on layer QPs recorded in closed loop.

The dense backend (:class:`agents.qp.backends.DenseBackend`) hands DAQP one condensed QP per
AM layer, ``min 1/2 y'Hy + f'y`` s.t. ``bl <= [y_b; A y] <= bu``: N = 50 inputs plus the
slacks (``per_family``: 3), a few hundred rows, a new H and new rows every solve. This asks
whether another dense solver takes less time per QP at the same optimum.

1. Record MPC instances as ``am_vs_joint.py`` does (or load its ``--save-problems`` pickle),
   solve them with AM on the ``dense`` backend (``per_family`` slacks) and keep every
   ``--every``-th condensed QP that DAQP got.
2. Solve each QP with every installed solver, interleaved per QP, each from scratch (as the
   backend does for these QPs: a changed H and rows void a warm start), and with Clarabel on
   the same condensed QP as the reference.
3. Report ms per QP inside the solver call (median, mean), the time to bring DAQP's form into
   the solver's (that a backend of its own would pay too, in some form), iterations, and the
   share of QPs at the reference's optimum (cost at most 1e-6 relative above Clarabel's, rows
   within 1e-6; a lower cost, feasible, is Clarabel's tolerance showing: the min / max
   columns give the signed relative cost differences).

quadprog (Goldfarb-Idnani) needs H > 0, and the slacks have no quadratic cost: H gets
``--quadprog-reg`` times its largest diagonal entry added on the diagonal, which moves the
optimum (the at-optimum column says by how much it matters).

    python benchmarks/dense_solvers.py                       # ~1 min; pip install quadprog proxsuite to compare
    python benchmarks/dense_solvers.py --problems /tmp/am-problems.pkl --every 1
"""

from __future__ import annotations

import argparse
import importlib
import pickle
import time
from collections.abc import Callable
from pathlib import Path

import am_vs_joint as avj  # a sibling script
import clarabel
import numpy as np
import scipy.sparse as sp
from _options import integer, real  # a sibling module

from agents.am_mpc.config import load_am_config
from agents.am_mpc.model import MotionModel
from agents.am_mpc.mpc import AlternatingMinimization
from agents.qp.backends import DAQP_SETTINGS, one_blas_thread
from agents.qp.problem import ParametricQP

BIG = 1e20  # DAQP's bounds beyond this are infinite
#: one recorded QP: (H, f, A, bu, bl), ``n_b = len(bu) - len(A)`` simple bounds first
QP = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def record_qps(problems: list[dict], every: int) -> list[QP]:
    """Every ``every``-th condensed QP of AM (dense backend, ``per_family``) on ``problems``."""
    config = dict(avj.AGENT_CONFIG, iteration={"backend": "dense"}, slack_structure="per_family")
    am = AlternatingMinimization(MotionModel(load_am_config(config)))
    for p in problems:  # builds a layer per obstacle count
        am.solve(p["instance"], p["guess"])
    qps: list[QP] = []
    for layers in (am.angular, am.velocity):
        for layer in layers.variants.values():
            assert isinstance(layer.solver, ParametricQP), "the dense backend is a ParametricQP"
            condensed = layer.solver.backends[0].condensed

            def at(data, _at=condensed.at):
                d = _at(data)
                qps.append((d.H.copy(), d.f.copy(), d.A.copy(), d.bu.copy(), d.bl.copy()))
                return d

            condensed.at = at
    for p in problems:
        am.solve(p["instance"], p["guess"])
    return qps[::every]


def rows(qp: QP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All rows of ``qp`` with their bounds: ([I_b; A], lower, upper)."""
    H, _f, A, bu, bl = qp
    n_b = len(bu) - A.shape[0]
    return np.vstack([np.eye(H.shape[0])[:n_b], A]), bl, bu


def one_sided(qp: QP) -> tuple[np.ndarray, np.ndarray]:
    """The rows as ``G y <= h`` (infinite sides dropped)."""
    R, lo, up = rows(qp)
    keep_u, keep_l = up < BIG, lo > -BIG
    return np.vstack([R[keep_u], -R[keep_l]]), np.concatenate([up[keep_u], -lo[keep_l]])


def solve_daqp(qp: QP) -> Callable[[], tuple[np.ndarray | None, int]]:
    import daqp

    H, f, A, bu, bl = qp
    sense = np.zeros(len(bu), dtype=np.int32)

    def run():
        y, _fval, flag, info = daqp.solve(H, f, A, bu, bl, sense, **DAQP_SETTINGS)
        return (np.asarray(y) if flag == 1 else None), int(info["iterations"])
    return run


def solve_quadprog(reg: float) -> Callable[[QP], Callable[[], tuple[np.ndarray | None, int]]]:
    def prepare(qp: QP):
        import quadprog

        H, f = qp[0], qp[1]
        G, h = one_sided(qp)
        P = H + reg * float(np.max(np.diag(H))) * np.eye(H.shape[0])
        C, b = np.ascontiguousarray(-G.T), -h  # quadprog: C'y >= b

        def run():
            try:
                out = quadprog.solve_qp(P, -f, C, b, 0)
            except ValueError:  # infeasible or H not positive definite
                return None, 0
            return out[0], int(out[4][0])
        return run
    return prepare


def solve_proxsuite(qp: QP):
    import proxsuite

    H, f, A, bu, bl = qp
    n, n_b = H.shape[0], len(bu) - A.shape[0]
    lb, ub = np.full(n, -BIG), np.full(n, BIG)
    lb[:n_b], ub[:n_b] = bl[:n_b], bu[:n_b]

    def run():
        solver = proxsuite.proxqp.dense.QP(n, 0, A.shape[0], True)
        solver.settings.eps_abs, solver.settings.eps_rel = 1e-9, 0.0
        solver.init(H, f, None, None, A, bl[n_b:], bu[n_b:], lb, ub)
        solver.solve()
        ok = solver.results.info.status == proxsuite.proxqp.PROXQP_SOLVED
        return (solver.results.x.copy() if ok else None), int(solver.results.info.iter)
    return run


def solve_clarabel(qp: QP) -> Callable[[], tuple[np.ndarray | None, int]]:
    H, f = qp[0], qp[1]
    G, h = one_sided(qp)
    P, Gs = sp.triu(sp.csc_matrix(H), format="csc"), sp.csc_matrix(G)
    settings = clarabel.DefaultSettings()
    settings.verbose = False

    def run():
        solver = clarabel.DefaultSolver(P, f, Gs, h, [clarabel.NonnegativeConeT(len(h))], settings)
        sol = solver.solve()
        ok = str(sol.status) == "Solved"
        return (np.asarray(sol.x) if ok else None), int(sol.iterations)
    return run


def evaluate(qps: list[QP], solvers: dict[str, Callable]) -> dict[str, dict[str, float]]:
    """Per solver: times, iterations and the at-the-optimum share against ``clarabel``."""
    out: dict[str, dict[str, list[float]]] = {name: {"ms": [], "form_ms": [], "it": [], "same": [], "gap": [], "viol": []}
                                              for name in solvers}
    for qp in qps:
        H, f = qp[0], qp[1]
        R, lo, up = rows(qp)
        cost_ref = None
        for name, prepare in solvers.items():  # clarabel first: the reference
            t0 = time.perf_counter()
            run = prepare(qp)
            t1 = time.perf_counter()
            y, iterations = run()
            t2 = time.perf_counter()
            o = out[name]
            o["form_ms"].append((t1 - t0) * 1e3)
            o["ms"].append((t2 - t1) * 1e3)
            o["it"].append(iterations)
            if y is None:
                o["same"].append(0.0)
                continue
            cost = 0.5 * y @ H @ y + f @ y
            viol = max(0.0, float(np.max(R @ y - up)), float(np.max(lo - R @ y)))
            if name == "clarabel":
                cost_ref = cost
            assert cost_ref is not None, "clarabel solves first"
            o["gap"].append((cost - cost_ref) / max(1.0, abs(cost_ref)))
            o["viol"].append(viol)
            # at the optimum: not above the reference's cost (a lower one, feasible, is Clarabel's
            # tolerance showing), rows within 1e-6
            ok = cost - cost_ref <= 1e-6 * max(1.0, abs(cost_ref)) and viol <= 1e-6
            o["same"].append(float(ok))
    return {name: {"median_ms": float(np.median(o["ms"])), "mean_ms": float(np.mean(o["ms"])),
                   "form_ms": float(np.mean(o["form_ms"])), "iterations": float(np.mean(o["it"])),
                   "same_optimum": float(np.mean(o["same"])),
                   "gap_min": float(np.min(o["gap"], initial=np.inf)), "gap_max": float(np.max(o["gap"], initial=-np.inf)),
                   "viol_max": float(np.max(o["viol"], initial=0.0))} for name, o in out.items()}


def build_parser() -> argparse.ArgumentParser:
    """The command line (counts and the regularization checked while parsing)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--problems", type=Path, default=None, help="am_vs_joint.py's --save-problems pickle")
    parser.add_argument("--stride", type=integer(1), default=3,
                        help="record every k-th decision step, k >= 1 (no --problems)")
    parser.add_argument("--every", type=integer(1), default=5, help="keep every k-th condensed layer QP (k >= 1)")
    parser.add_argument("--quadprog-reg", type=real(0.0), default=1e-6,
                        help="added to H's diagonal, x max diag(H) (>= 0; 0 leaves H singular: quadprog fails)")
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.problems is not None and not args.problems.is_file():
        parser.error(f"argument --problems: no such file: {args.problems}")
    one_blas_thread()  # as the dense backend runs
    if args.problems is not None:
        problems = pickle.loads(args.problems.read_bytes())
    else:
        problems = avj.record(avj.SCENARIOS, args.stride, (0,))
    qps = record_qps(problems, args.every)
    sizes = sorted({(q[0].shape[0], len(q[3])) for q in qps})
    print(f"{len(qps)} condensed AM layer QPs (variables, rows incl. bounds): {sizes}")
    solvers: dict[str, Callable] = {"clarabel": solve_clarabel, "daqp": solve_daqp}
    for name, prepare in (("quadprog", solve_quadprog(args.quadprog_reg)), ("proxsuite", solve_proxsuite)):
        try:
            importlib.import_module(name)
        except ImportError:
            print(f"{name}: not installed (pip install {name}), skipped")
            continue
        solvers[name] = prepare
    report = evaluate(qps, solvers)
    print(f"{'solver':10s} {'median ms':>9s} {'mean ms':>8s} {'form ms':>8s} {'iters':>6s} {'at optimum':>13s}"
          f" {'rel. cost - ref, min / max':>27s} {'max viol':>8s}")
    for name, r in report.items():
        print(f"{name:10s} {r['median_ms']:9.3f} {r['mean_ms']:8.3f} {r['form_ms']:8.3f} {r['iterations']:6.1f} "
              f"{r['same_optimum'] * 100:12.0f}% {r['gap_min']:+13.1e} / {r['gap_max']:+.1e} {r['viol_max']:8.1e}")


if __name__ == "__main__":
    main()
