"""CLI hygiene: --version, help text without RST markup, report on an incomplete run."""

from __future__ import annotations

import argparse
import re
from importlib import metadata

import pytest

from agents.evaluation.cli import build_parser, main


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out == f"av-mpc {metadata.version('av-mpc')}"


def test_help_has_no_rst_markup() -> None:
    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for text in [parser.format_help()] + [p.format_help() for p in subs.choices.values()]:
        assert "``" not in text and "`" not in text and ":func:" not in text


def test_report_says_n_of_m_for_an_incomplete_run(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["evaluate", "--scenario", "cut-in", "--agent", "idm", "--episodes", "2", "--randomized", "--quiet",
                 "--no-figures", "--out", str(out)]) == 0
    assert main(["report", str(out), "--no-figures"]) == 0
    assert capsys.readouterr().out.startswith("2 of 2 episodes done")
    lines = (out / "episodes.csv").read_text(encoding="utf-8").splitlines()
    (out / "episodes.csv").write_text("\n".join(lines[:-1]) + "\n", encoding="utf-8")  # as if interrupted
    assert main(["report", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("INCOMPLETE: 1 of 2 episodes done") and "--resume" in text
    assert "INCOMPLETE: 1 of 2 episodes done" in (out / "report.md").read_text(encoding="utf-8")
    # an interrupted randomized run with one seed so far is not "the same episode for every seed"
    assert "the same episode for every seed" not in (out / "report.md").read_text(encoding="utf-8")


def _write(path, text: str):
    path.write_text(text, encoding="utf-8")
    return str(path)


@pytest.mark.parametrize(
    ("agent_line", "message"),
    [
        ("{agent: pd, env: {action: {mode: velocity}}}", r"agent pd on cut-in: action.mode 'velocity', but pd commands acceleration"),
        ("{agent: idm, env: {observation: {type: kinematics}}}", r"env observation.type 'kinematics' would be replaced"),
        ("{agent: idm, env: {metrics: {trace: true}}}", r"agent idm on cut-in: env metrics.trace would be replaced "
         r"\(the runner keeps the traces of the plotted seeds, trace_seeds:, or of every episode with --all-traces\); "
         r"drop metrics.trace"),
        ("{agent: idm, label: '..'}", r"label '\.\.' cannot name a folder"),
        ("{agent: idm, scenarios: [stop-line]}", r"experiment 'x' has no episode"),
    ],
)
def test_a_run_that_cannot_do_what_it_says_stops_before_its_folder(tmp_path, capsys, agent_line: str, message: str) -> None:
    exp = _write(tmp_path / "x.yaml", f"name: x\nscenarios: [cut-in]\nagents:\n  - {agent_line}\nepisodes: 1\n")
    out = tmp_path / "run"
    assert main(["evaluate", "--experiment", exp, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and "Traceback" not in err, err
    assert not out.exists()


@pytest.mark.parametrize(("flags", "message"), [
    (["--agent", "idm", "--agent", "idm"], "--agent: labels must be unique, got ['idm', 'idm']"),
    (["--scenario", "cut-in", "--scenario", "cut-in"], "--scenario: scenario names must be unique"),
    (["--agent", "idm", "--reference", "pd"], "--reference: 'pd' is not an agent of the run; agents: idm"),
    (["--agent", ".."], "--agent: label '..' cannot name a folder"),
])
def test_replacements_are_named_by_their_flags(tmp_path, capsys, flags, message) -> None:
    """The command line's errors name its flags (the Python API names its arguments instead)."""
    assert main(["evaluate", *flags, "--quiet", "--out", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err.startswith(f"av-mpc evaluate: error: {message}")


def test_a_damaged_results_file_is_one_line_naming_it(tmp_path, capsys) -> None:
    """Also bytes that are not UTF-8 (the codec's message named no file) and an empty
    experiment.yaml (--resume called it "a different experiment", listing every key)."""
    out = tmp_path / "run"
    args = ["evaluate", "--scenario", "cut-in", "--agent", "idm", "--episodes", "1", "--quiet", "--no-figures", "--out", str(out)]
    assert main(args) == 0
    report, resume = ["report", str(out), "--no-figures"], [*args, "--resume"]
    for name, text, uses in [("experiment.yaml", b"{{{", (report, resume)), ("experiment.yaml", b"- 1\n", (report, resume)),
                             ("experiment.yaml", b"name: x\n\xff\xfe\n", (report, resume)),
                             ("experiment.yaml", b"", (report, resume)),
                             ("config/agent-idm.yaml", b"{{", (resume,)),  # a report does not read agent configs
                             ("config/agent-idm.yaml", b"\xff", (resume,))]:
        original = (out / name).read_bytes()
        (out / name).write_bytes(text)
        for argv in uses:
            assert main(argv) == 2
            err = capsys.readouterr().err
            assert f"{name}: " in err and "the file is damaged" in err and err.count("\n") == 1, (text, err)
            assert "different experiment" not in err, err
        (out / name).write_bytes(original)
    assert main(["report", str(out), "--no-figures"]) == 0


def test_an_experiment_file_that_is_not_utf8_is_named(tmp_path, capsys) -> None:
    exp = tmp_path / "latin1.yaml"
    exp.write_bytes("name: caf\xe9\nscenarios: [cut-in]\nagents: [idm]\n".encode("latin-1"))
    assert main(["evaluate", "--experiment", str(exp), "--quiet", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err == f"av-mpc evaluate: error: {exp}: not UTF-8 text (byte 0xe9 at offset 9)\n", err


def test_train_refuses_a_config_of_another_algorithm_before_training(tmp_path) -> None:
    from agents.baselines.rl import train

    with pytest.raises(ValueError, match=r"ppo-dr is a PPO config; train it with --algo ppo \(got --algo sac\)"):
        train("sac", "cut-in", 10, 0, tmp_path, agent_config="ppo-dr")
    with pytest.raises(ValueError, match=r"'idm' is not an RL agent config; choose one of ppo, ppo-dr, sac, sac-sde"):
        train("ppo", "cut-in", 10, 0, tmp_path, agent_config="idm")
    assert not any(tmp_path.iterdir())  # nothing saved (the shipped ppo-dr model would have been replaced)


def test_train_out_that_is_a_file_is_refused_before_training(tmp_path, capsys, monkeypatch) -> None:
    """It trained first, then failed with a bare "File exists"; now one line, nothing trained."""
    import agents.baselines.rl

    def no_training(*args, **kwargs):
        raise AssertionError("trained before checking --out")

    monkeypatch.setattr(agents.baselines.rl, "train", no_training)
    existing = tmp_path / "models.txt"
    existing.write_text("mine\n", encoding="utf-8")
    assert main(["train", "--algo", "ppo", "--scenario", "cut-in", "--steps", "64", "--out", str(existing)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"av-mpc train: error: --out {existing} is a file, but --out must be a directory (the folder "
                   "of the model); choose another --out: an existing directory, or a path that does not exist yet "
                   "(it is created)"), err
    assert existing.read_text(encoding="utf-8") == "mine\n"


def test_run_experiment_refuses_a_string_for_a_list() -> None:
    from agents.evaluation.api import run_experiment

    with pytest.raises(TypeError, match=r"agents: expected a list of names, got 'idm'"):
        run_experiment(scenarios=["cut-in"], agents="idm")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"workers: 0 is out of range"):
        run_experiment(scenarios=["cut-in"], agents=["idm"], workers=0)


def test_report_names_the_agents_a_figure_leaves_out(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["evaluate", "--scenario", "cut-in", "--agent", "idm", "--agent", "pd", "--quiet", "--out", str(out)]) == 0
    (out / "traces" / "cut-in" / "pd" / "seed0.csv").unlink()
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert "figures/cut-in_seed0.png leaves out pd" in capsys.readouterr().err
