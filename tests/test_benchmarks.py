"""Every script in benchmarks/ starts: its imports resolve and ``--help`` explains it (the
timings themselves are not tests: the machine is shared; see README "Benchmarks"). Their
options are checked while parsing, and the verdicts and same-optimum shares they print are
computed from fabricated rows here (no benchmark runs)."""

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
#: the scripts; benchmarks/_options.py is the module of their shared argument types
SCRIPTS = sorted(p for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_"))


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


@pytest.mark.parametrize(("name", "argv", "message"), [
    ("env_speed", ["--steps", "0"], "argument --steps: 0 is out of range; allowed: an integer >= 1"),
    ("env_speed", ["--repeats", "-1"], "argument --repeats: -1 is out of range; allowed: an integer >= 1"),
    ("env_speed", ["--scenario", "nope"], "argument --scenario: invalid choice: 'nope' (choose from 'cut-in'"),
    ("mpc_speed", ["--steps", "30", "1"], "argument --steps: mpc.n_steps: 1 is out of range; allowed range [2, 400]"),
    ("mpc_speed", ["--instances", "0"], "argument --instances: 0 is out of range"),
    ("mpc_speed", ["--rebuild", "0"], "argument --rebuild: 0 is out of range"),
    ("am_speed", ["--agents", "idm"], "argument --agents: invalid choice: 'idm' (choose from 'am-mpc'"),
    ("am_speed", ["--scenarios", "nope"], "argument --scenarios: invalid choice: 'nope'"),
    ("am_speed", ["--seeds", "-1"], "argument --seeds: -1 is out of range; allowed: an integer >= 0"),
    ("am_speed", ["--tau", "-0.1"], "argument --tau: env ego.actuator.tau_s: -0.1 is out of range; allowed range [0.0, 10.0]"),
    ("am_speed", ["--agent-config", "[]"], "argument --agent-config: expected a JSON object"),
    ("am_vs_joint", ["--stride", "0"], "argument --stride: 0 is out of range; allowed: an integer >= 1"),
    ("am_vs_joint", ["--seeds", "-1"], "argument --seeds: -1 is out of range"),
    ("am_vs_joint", ["--velocity-trust", "0"], "argument --velocity-trust: am-mpc iteration.velocity_trust_mps: 0.0 is out "
                                               "of range; allowed range (0.0, 50.0]"),
    ("am_vs_joint", ["--backends", "qp"], "argument --backends: invalid choice: 'qp' (choose from 'clarabel'"),
    ("am_vs_joint", ["--am-max-iterations", "0"], "argument --am-max-iterations: am-mpc iteration.max_iterations: 0 is "
                                                  "out of range; allowed range [1, 100]"),
    ("am_vs_joint", ["--slack-blocks", "60"], "argument --slack-blocks: am-mpc config.slack_blocks: 60 blocks for a "
                                              "horizon of 50 steps"),
    ("am_vs_joint", ["--am-iteration", '{"epsilon": 0}'], "argument --am-iteration: am-mpc config.iteration.epsilon: 0.0 "
                                                          "is out of range"),
    ("am_vs_joint", ["--problems", "/nonexistent/problems.pkl"], "argument --problems: no such file"),
    ("dense_solvers", ["--every", "0"], "argument --every: 0 is out of range"),
    ("dense_solvers", ["--stride", "0"], "argument --stride: 0 is out of range"),
    ("dense_solvers", ["--quadprog-reg", "-1"], "argument --quadprog-reg: -1 is out of range; allowed: a finite number >= 0"),
    ("backend_closed_loop", ["--candidate", "clarabel"], "argument --candidate: 'clarabel' is the reference: the "
                                                         "candidate must be another backend chain, one of piqp, dense"),
    ("backend_closed_loop", ["--candidate", "dense+piqp"], "argument --candidate: unknown backend chain 'dense+piqp'"),
    ("backend_closed_loop", ["--tol", "0"], "argument --tol: 0 is out of range; allowed: a finite number > 0"),
    ("backend_closed_loop", ["--tol", "-0.02"], "argument --tol: -0.02 is out of range"),
    ("backend_closed_loop", ["--tol", "inf"], "argument --tol: inf is out of range"),
    ("backend_closed_loop", ["--episodes", "0"], "argument --episodes: experiment episodes: 0 is out of range; allowed "
                                                 "range [1, 100000]"),
    ("backend_closed_loop", ["--seed", "-1"], "argument --seed: experiment seed: -1 is out of range"),
    ("backend_closed_loop", ["--scenario", "nope"], "argument --scenario: unknown scenario 'nope'; available: cut-in"),
    ("backend_closed_loop", ["--scenario", "cut-in", "cut-in"], "--scenario: scenario names must be unique"),
    ("backend_closed_loop", ["--agent", "idm"], "argument --agent: invalid choice: 'idm'"),
    ("backend_closed_loop", ["--experiment", "nope"], "argument --experiment: experiment file not found"),
    ("backend_closed_loop", ["--workers", "0"], "argument --workers: 0 is out of range"),
    ("backend_closed_loop", ["--config", '{"foo": 1}'], "argument --config: speed-shaping-mpc config: unknown key(s) 'foo'"),
    ("benchmark_backends", ["--episodes", "0"], "argument --episodes: experiment episodes: 0 is out of range"),
    ("benchmark_backends", ["--target-seeds", "0"], "argument --target-seeds: experiment episodes: 0 is out of range"),
    ("benchmark_backends", ["--workers", "0"], "argument --workers: 0 is out of range"),
    ("benchmark_backends", ["--scenario", "nope"], "argument --scenario: unknown scenario 'nope'"),
    ("benchmark_backends", ["--only-agent", "nope"], "--only-agent: 'nope' is not an agent of experiment 'benchmark'"),
    ("eval_throughput", ["--episodes", "0"], "argument --episodes: experiment episodes: 0 is out of range"),
    ("eval_throughput", ["--experiment", "nope"], "argument --experiment: experiment file not found"),
    ("rl_speed", ["--steps", "0"], "argument --steps: 0 is out of range"),
    ("rl_speed", ["--scenario", "nope"], "argument --scenario: invalid choice: 'nope'"),
    ("rl_speed", ["--setting", "4,4"], "argument --setting: '4,4': expected train_freq,gradient_steps,n_envs"),
    ("rl_speed", ["--setting", "4,0,1"], "argument --setting: '4,0,1': train.gradient_steps: 0 is out of range; "
                                         "allowed range [1, inf]"),
    ("step_time_regression", ["--old", str(ROOT), "--repeats", "0"], "argument --repeats: 0 is out of range"),
    ("step_time_regression", ["--old", str(ROOT), "--slow-repeats", "0"], "argument --slow-repeats: 0 is out of range"),
    ("step_time_regression", ["--old", str(ROOT), "--seeds", "-1"], "argument --seeds: -1 is out of range"),
    ("step_time_regression", ["--old", "/nonexistent"], "argument --old: /nonexistent is not a checkout of av-mpc"),
    ("step_time_regression", ["--old", str(ROOT), "--new", str(ROOT), "--agents", "nope"],
     "argument --agents: 'nope' not in the benchmark experiment of"),
    ("step_time_regression", ["--old", str(ROOT), "--new", str(ROOT), "--scenarios", "nope"],
     "argument --scenarios: 'nope' not in the scope of the agents run"),
])
def test_bad_options_are_refused_before_any_work(capsys, name: str, argv: list[str], message: str) -> None:
    """A count of 0, a negative seed or tolerance, an unknown name: argparse's error (exit 2)
    naming the option, the value and what is allowed, not a traceback after the run."""
    with pytest.raises(SystemExit) as exc:
        script(name).main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and f"error: {message}" in err and "Traceback" not in err, err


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


def test_backend_closed_loop_compare_refuses_a_zero_tolerance() -> None:
    """tol 0 divided by zero in the seeds-for-tol column (OverflowError after every episode)."""
    bcl = script("backend_closed_loop")
    df = _closed_loop_rows(np.array([0.01, 0.0, 0.02, 0.005]))
    ok, _lines = bcl.compare(df, "clarabel", "dense+clarabel", 0.02)
    assert ok
    with pytest.raises(ValueError, match=r"tol: 0\.0 is out of range; allowed: a finite number > 0"):
        bcl.compare(df, "clarabel", "dense+clarabel", 0.0)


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
