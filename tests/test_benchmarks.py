"""Every script in benchmarks/ starts: its imports resolve and ``--help`` explains it (the
timings themselves are not tests: the machine is shared; see README "Benchmarks"). The
verdicts and same-optimum shares they print are computed from fabricated rows here (no
benchmark runs)."""

from __future__ import annotations

import functools
import importlib
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
SCRIPTS = sorted(BENCHMARKS.glob("*.py"))


def test_there_are_benchmarks() -> None:
    assert {p.name for p in SCRIPTS} >= {"mpc_speed.py", "am_vs_joint.py", "dense_solvers.py"}


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_benchmark_help(script: Path) -> None:
    out = subprocess.run([sys.executable, str(script), "--help"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("usage:") and len(out.stdout.splitlines()) > 3, out.stdout


@functools.cache
def script(name: str) -> ModuleType:
    """benchmarks/<name>.py as a module, its siblings importable as when it runs as a script."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    return importlib.import_module(name)


def _closed_loop_rows(candidate_gap: np.ndarray) -> pd.DataFrame:
    """Episode rows of Clarabel and dense+clarabel on 4 stop-line seeds; the candidate's min
    front gap is Clarabel's times 1 + ``candidate_gap`` (per seed)."""
    gap = np.array([10.0, 12.0, 9.0, 11.0])
    rows = [{"scenario": "stop-line", "agent": agent, "seed": seed, "collision": False, "min_front_gap_m": g,
             "step_time_ms_mean": 1.0}
            for agent, gaps in (("clarabel", gap), ("dense+clarabel", gap * (1 + candidate_gap)))
            for seed, g in enumerate(gaps)]
    return pd.DataFrame(rows)


@pytest.mark.parametrize(("candidate_gap", "status", "verdict"), [
    (np.zeros(4), 0, "PASS"),
    (np.array([0.10, 0.12, 0.08, 0.11]), 1, "FAIL"),
])
def test_backend_closed_loop_exit_status_is_its_verdict(monkeypatch, capsys, candidate_gap, status: int,
                                                        verdict: str) -> None:
    """PASS exits 0, FAIL 1 (it printed FAIL and exited 0: a CI job could not see it)."""
    bcl = script("backend_closed_loop")
    monkeypatch.setattr(bcl, "run_experiment", lambda *_a, **_k: _closed_loop_rows(candidate_gap))
    assert bcl.main(["--scenario", "stop-line", "--episodes", "4"]) == status
    out = capsys.readouterr().out
    assert f"\n{verdict}" in out and f'"ok": {str(status == 0).lower()}' in out


def _solve_rows(ok: list[bool], u: np.ndarray | None = None) -> list[dict]:
    """am_vs_joint's rows of one combo: per instance AM and joint solved (J 1, plan ``u``) or
    failed (J inf, a NaN plan), as ``ok`` says."""
    u = np.zeros(100) if u is None else u
    rows = []
    for k in ok:
        row: dict = {}
        for name in ("am", "joint"):
            row.update({f"{name}_ok": k, f"{name}_cost": 1.0 if k else np.inf,
                        f"{name}_u": u if k else np.full_like(u, np.nan)})
        rows.append(row)
    return rows


def test_same_optimum_counts_a_candidate_failure_as_another_optimum() -> None:
    """A backend that failed on 9 of 10 instances had 100 % "same optimum" (failures skipped)."""
    same_optimum = script("am_vs_joint").same_optimum
    reference = _solve_rows([True] * 10)
    assert same_optimum(_solve_rows([True] + [False] * 9), reference) == {"am": 0.1, "joint": 0.1}
    assert same_optimum(_solve_rows([True] * 10), reference) == {"am": 1.0, "joint": 1.0}
    assert same_optimum(_solve_rows([True] * 10, np.full(100, 1e-3)), reference) == {"am": 1.0, "joint": 1.0}  # dJ 0


def test_same_optimum_leaves_out_the_instances_the_reference_failed_on() -> None:
    """Where Clarabel failed there is no optimum to compare with: not counted either way."""
    same_optimum = script("am_vs_joint").same_optimum
    reference = _solve_rows([False] + [True] * 4)
    assert same_optimum(_solve_rows([False, True, True, True, False]), reference) == {"am": 0.75, "joint": 0.75}
    assert np.isnan(same_optimum(_solve_rows([True] * 3), _solve_rows([False] * 3))["am"])


def test_mpc_speed_shows_a_failed_solve_in_max_du() -> None:
    """A failed solve's NaN plan left max|du| unchanged (max(du, nan) is du): it is inf now."""
    solution_error = script("mpc_speed").solution_error
    ref_u = np.linspace(0.0, 1.0, 30)
    assert solution_error(np.full(30, np.nan), np.inf, ref_u, 2.0) == (np.inf, np.inf, False)
    e_u, e_j, same = solution_error(ref_u + 1e-6, 2.0, ref_u, 2.0)
    assert e_u == pytest.approx(1e-6) and e_j == 0.0 and same
    du = max(0.0, solution_error(np.full(30, np.nan), np.inf, ref_u, 2.0)[0])
    assert du == np.inf
