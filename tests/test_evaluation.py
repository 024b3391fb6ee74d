"""The evaluation CLI end to end: columns, determinism across executors, resume, bad input."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

import av_mpc_env
from agents.evaluation.cli import main
from agents.evaluation.results import safe_name
from agents.evaluation.runner import COLUMNS, TIMING_COLUMNS

FAST = ["--scenario", "leader-braking", "--scenario", "rear-approach", "--agent", "idm-follower", "--agent", "idm",
        "--episodes", "2", "--randomized", "--quiet", "--no-figures"]


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "episodes.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _deterministic(rows: list[dict[str, str]]) -> list[tuple]:
    return [tuple(v for k, v in r.items() if k not in TIMING_COLUMNS) for r in rows]


def test_evaluate_writes_every_column_with_finite_metrics(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["evaluate", *FAST, "--out", str(out)]) == 0
    rows = _rows(out)
    assert len(rows) == 2 * 2 * 2
    assert tuple(rows[0]) == COLUMNS
    for name in (*av_mpc_env.METRIC_NAMES, "step_time_ms_mean", "step_time_ms_p95", "solver_failures", "fallbacks", "solver_retries"):
        assert all(math.isfinite(float(r[name])) for r in rows), name
    assert {(r["scenario"], r["agent"], r["seed"]) for r in rows} == {
        (s, a, k) for s in ("leader-braking", "rear-approach") for a in ("idm-follower", "idm") for k in ("0", "1")
    }
    for f in ("summary.json", "report.md", "experiment.yaml", "config/scenario-leader-braking.yaml",
              "config/agent-idm.yaml", "traces/leader-braking/idm/seed0.csv"):
        assert (out / f).exists(), f
    assert main(["report", str(out), "--no-figures"]) == 0


def test_identical_rows_across_executors(tmp_path: Path) -> None:
    assert main(["evaluate", *FAST, "--out", str(tmp_path / "seq")]) == 0
    assert main(["evaluate", *FAST, "--workers", "2", "--executor", "process", "--out", str(tmp_path / "proc")]) == 0
    seq, proc = _rows(tmp_path / "seq"), _rows(tmp_path / "proc")
    assert _deterministic(seq) == _deterministic(proc)
    assert (tmp_path / "seq" / "traces/rear-approach/idm/seed0.csv").read_bytes() == (
        tmp_path / "proc" / "traces/rear-approach/idm/seed0.csv").read_bytes()


def test_identical_rows_under_ray(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    args = ["evaluate", "--scenario", "leader-braking", "--agent", "idm", "--episodes", "2", "--quiet", "--no-figures"]
    assert main([*args, "--out", str(tmp_path / "seq")]) == 0
    assert main([*args, "--executor", "ray", "--workers", "2", "--out", str(tmp_path / "ray")]) == 0
    assert _deterministic(_rows(tmp_path / "seq")) == _deterministic(_rows(tmp_path / "ray"))


def test_interrupted_run_resumes_without_duplicates(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["evaluate", *FAST, "--out", str(out)]) == 0
    full = _rows(out)
    # simulate an interruption after three episodes: keep the header and three rows
    lines = (out / "episodes.csv").read_text().splitlines()
    (out / "episodes.csv").write_text("\n".join(lines[:4]) + "\n")
    assert main(["evaluate", *FAST, "--out", str(out)]) == 2  # refuses to overwrite without --resume
    assert main(["evaluate", *FAST, "--out", str(out), "--resume"]) == 0
    resumed = _rows(out)
    assert len(resumed) == len(full)
    assert _deterministic(resumed) == _deterministic(full)


def test_resume_refuses_a_different_experiment(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["evaluate", *FAST, "--out", str(out)]) == 0
    three_seeds = [a if a != "2" else "3" for a in FAST]
    assert main(["evaluate", *three_seeds, "--out", str(out), "--resume"]) == 2
    assert "different experiment" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--agent", "mpc-magic"], "unknown agent 'mpc-magic'; available agents:"),
        (["--scenario", "moon-landing"], "unknown scenario 'moon-landing'; available: cut-in"),
        (["--agent", "rl:/nonexistent/model.zip"], "/nonexistent/model.zip"),
        (["--experiment", "no-such-experiment"], "experiment file not found"),
        (["--episodes", "0"], "episodes"),
    ],
)
def test_bad_arguments_exit_non_zero_naming_the_problem(tmp_path: Path, capsys, args, message) -> None:
    code = main(["evaluate", *args, "--quiet", "--out", str(tmp_path / "x")])
    assert code != 0
    assert message in capsys.readouterr().err


def test_bad_experiment_yaml_names_the_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nscenarios: [cut-in]\nagents: [pd]\nepisodez: 3\n")
    assert main(["evaluate", "--experiment", str(bad), "--quiet", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "unknown key(s) 'episodez'" in err and "episodes" in err
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    assert main(["evaluate", "--experiment", str(broken), "--quiet", "--out", str(tmp_path / "y")]) == 2
    assert "invalid YAML" in capsys.readouterr().err


def test_help_explains_every_subcommand(capsys) -> None:
    for sub in ("evaluate", "train", "report"):
        with pytest.raises(SystemExit) as exc:
            main([sub, "--help"])
        assert exc.value.code == 0
        assert "usage: av-mpc " + sub in capsys.readouterr().out


def test_train_then_evaluate_the_saved_model_through_the_cli(tmp_path: Path, capsys) -> None:
    """`av-mpc train` (a ~2k-step PPO run) saves a model that `--agent rl:PATH` evaluates."""
    pytest.importorskip("stable_baselines3")
    models = tmp_path / "models"
    tiny = '{"train": {"n_envs": 2, "n_steps": 256, "batch_size": 128, "n_epochs": 2}}'
    assert main(["train", "--algo", "ppo", "--scenario", "leader-braking", "--steps", "2048", "--out", str(models),
                 "--overrides", tiny]) == 0
    model = models / "ppo-leader-braking-seed0.zip"
    assert model.is_file() and f"rl:{model}" in capsys.readouterr().out
    assert json.loads(model.with_suffix(".json").read_text())["hyperparameters"]["n_steps"] == 256
    with pytest.raises(SystemExit):
        main(["train", "--algo", "ppo", "--scenario", "cut-in", "--overrides", "{train: 1}"])
    assert "argument --overrides: not JSON" in capsys.readouterr().err
    out = tmp_path / "run"
    agent = f"rl:{model}"
    assert main(["evaluate", "--scenario", "leader-braking", "--agent", agent, "--agent", "idm",
                 "--episodes", "2", "--randomized", "--quiet", "--no-figures", "--out", str(out)]) == 0
    rows = [r for r in _rows(out) if r["agent"] == agent]
    assert len(rows) == 2
    assert all(math.isfinite(float(r[m])) for r in rows for m in av_mpc_env.METRIC_NAMES)
    safe = safe_name(agent)
    assert "/" not in safe and ":" not in safe
    assert (out / "traces" / "leader-braking" / safe / "seed0.csv").is_file()
    assert (out / "config" / f"agent-{safe}.yaml").is_file()


def test_csv_values_round_trip_numpy_scalars():
    """A metric computed in numpy (np.float64) is written as a plain float, not its repr."""
    import numpy as np

    from agents.evaluation.results import _fmt

    assert _fmt(np.float64(0.1)) == "0.1" and float(_fmt(np.float64(1 / 3))) == 1 / 3
    assert _fmt(np.int64(3)) == "3" and _fmt(2.5) == "2.5"
