"""Plugins: the user's own agents on the command line (``--plugin FILE.py``, ``plugins:``).

The end-to-end runs are subprocesses (a fresh registry each, as a user's shell has); the
error cases import into this process under module names no other test uses, and unregister
what they registered.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from agents.base import _REGISTRY
from agents.evaluation.experiment import AgentSpec, load_experiment
from agents.evaluation.ray_executor import agent_modules, stage_code
from agents.evaluation.runner import EpisodeTask
from agents.plugins import import_plugin
from av_mpc_env.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]

BRAKE_AGENT = '''
from dataclasses import dataclass

from agents.base import AgentStats, action_scale_for, register_agent
from av_mpc_env.config import from_dict, spec
from av_mpc_env.scene import require_scene_space


@dataclass(frozen=True)
class BrakeConfig:
    accel_mps2: float = spec(-1.0, lo=-6.0, hi=0.0, doc="constant command")


class BrakeAgent:
    observation = "scene"

    def __init__(self, cfg):
        self.cfg, self.name = cfg, "brake"

    def reset(self, observation_space, action_space, info):
        require_scene_space(observation_space, self.name)
        self.scale = action_scale_for(action_space, info)

    def act(self, obs):
        return self.scale.to_action(self.cfg.accel_mps2)

    def stats(self):
        return AgentStats()


def make_brake(config):
    return BrakeAgent(from_dict(BrakeConfig, config, where="brake config"))


register_agent("{name}", "{module}:make_brake", None, "{module}:BrakeConfig")
'''


def _plugin(folder: Path, module: str, name: str = "brake") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{module}.py"
    path.write_text(BRAKE_AGENT.format(module=module, name=name), encoding="utf-8")
    return path


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # the checkout, from any working directory
    return subprocess.run([sys.executable, "-m", "agents.evaluation.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env=env, check=False)


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "episodes.csv", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_a_plugin_agent_runs_in_workers_resumes_and_reports_from_anywhere(tmp_path: Path) -> None:
    """The README's BrakeAgent as a user's file: the CLI knew the package's agents only."""
    _plugin(tmp_path / "work", "myagents")
    out = tmp_path / "run"
    args = ["evaluate", "--plugin", "myagents.py", "--agent", "brake", "--agent", "idm", "--scenario",
            "leader-braking", "--randomized", "--episodes", "2", "--out", str(out), "--quiet", "--no-figures"]
    run = _cli(*args, "--workers", "2", cwd=tmp_path / "work")
    assert run.returncode == 0, run.stderr
    rows = _rows(out)
    assert sorted((r["agent"], r["seed"]) for r in rows) == [("brake", "0"), ("brake", "1"), ("idm", "0"), ("idm", "1")]
    saved = yaml.safe_load((out / "experiment.yaml").read_text(encoding="utf-8"))
    assert saved["plugins"] == [str(tmp_path / "work" / "myagents.py")]
    assert yaml.safe_load((out / "config" / "agent-brake.yaml").read_text(encoding="utf-8")) == {"accel_mps2": -1.0}

    lines = (out / "episodes.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    (out / "episodes.csv").write_text("".join(lines[:-2]), encoding="utf-8")  # as if stopped after two rows
    resumed = _cli(*args, "--resume", cwd=tmp_path / "work")
    assert resumed.returncode == 0, resumed.stderr
    assert sorted((r["agent"], r["seed"]) for r in _rows(out)) == sorted((r["agent"], r["seed"]) for r in rows)

    report = _cli("report", str(out), "--no-figures", cwd=Path("/"))  # the plugin by its saved absolute path
    assert report.returncode == 0, report.stderr
    assert "brake" in (out / "report.md").read_text(encoding="utf-8")


def test_an_experiment_file_imports_its_plugins_relative_to_its_folder(tmp_path: Path, monkeypatch) -> None:
    _plugin(tmp_path / "exp" / "lib", "plugin_rel_agents", name="brake-rel")
    exp = tmp_path / "exp" / "mine.yaml"
    exp.write_text("name: mine\nscenarios: [cut-in]\nagents: [brake-rel, idm]\nplugins: [lib/plugin_rel_agents.py]\n",
                   encoding="utf-8")
    monkeypatch.chdir(tmp_path)  # not the experiment's folder
    monkeypatch.setattr(sys, "path", list(sys.path))
    try:
        loaded = load_experiment(exp)
        assert loaded.plugins == (str(tmp_path / "exp" / "lib" / "plugin_rel_agents.py"),)
        assert [a.name for a in loaded.agents] == ["brake-rel", "idm"]
        task = EpisodeTask("cut-in", 0, AgentSpec("brake-rel"), agent_entry=_REGISTRY["brake-rel"])
        assert agent_modules([task, EpisodeTask("cut-in", 0, AgentSpec("idm"), agent_entry=_REGISTRY["idm"])]) == (
            "plugin_rel_agents",)
        stage = stage_code(tmp_path / "stage", agent_modules([task]))  # what a Ray worker node receives
        assert (stage / "plugin_rel_agents.py").read_text() == (tmp_path / "exp/lib/plugin_rel_agents.py").read_text()
    finally:
        _REGISTRY.pop("brake-rel", None)
        sys.modules.pop("plugin_rel_agents", None)


@pytest.mark.parametrize(("file_name", "source", "message"), [
    (None, None, r"--plugin: plugin file not found: .*absent_agents\.py"),
    ("my-agents.py", "", r"the file name must be a Python module name \(letters, digits, _\), got 'my-agents'; rename"),
    ("numpy.py", "", r"numpy\.py: a module named 'numpy' is already imported \(from .*numpy.*\); rename the file"),
    ("plugin_raises.py", "x = 1\nraise RuntimeError('no brakes')\n",
     r"plugin '.*plugin_raises\.py' failed while it was imported: RuntimeError: no brakes at .*plugin_raises\.py:2"),
    ("plugin_needs.py", "import not_installed_dependency_xyz\n",
     r"failed while it was imported: ModuleNotFoundError: No module named 'not_installed_dependency_xyz' at "
     r".*plugin_needs\.py:1"),
])
def test_a_plugin_file_that_cannot_be_imported_is_refused_naming_the_file(tmp_path, monkeypatch, file_name, source,
                                                                          message) -> None:
    monkeypatch.setattr(sys, "path", list(sys.path))
    ref = str(tmp_path / (file_name or "absent_agents.py"))
    if file_name is not None:
        (tmp_path / file_name).write_text(source, encoding="utf-8")
    try:
        with pytest.raises(ConfigError, match=message):
            import_plugin(ref, "--plugin")
    finally:
        for module in ("plugin_raises", "plugin_needs"):
            sys.modules.pop(module, None)


def test_a_module_plugin_is_found_in_the_working_directory_or_refused(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(sys, "path", list(sys.path))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"--plugin: no module named 'plugin_absent_mod' on the Python path \(or in "
                                          r".*\); give the module's \.py file, or install it"):
        import_plugin("plugin_absent_mod", "--plugin")
    with pytest.raises(ConfigError, match=r"'my agents' is neither a module name nor a \.py file"):
        import_plugin("my agents", "--plugin")
    _plugin(tmp_path, "plugin_cwd_agents", name="brake-cwd")
    try:
        assert import_plugin("plugin_cwd_agents", "--plugin") == "plugin_cwd_agents"  # saved as given
        assert "brake-cwd" in _REGISTRY
    finally:
        _REGISTRY.pop("brake-cwd", None)
        sys.modules.pop("plugin_cwd_agents", None)


def test_plugins_in_an_experiment_file_must_be_a_list(tmp_path: Path) -> None:
    exp = tmp_path / "one.yaml"
    exp.write_text("name: one\nscenarios: [cut-in]\nagents: [idm]\nplugins: myagents.py\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"one\.yaml\.plugins: expected a list, got str 'myagents\.py'"):
        load_experiment(exp)


def test_an_unknown_agent_says_how_to_bring_your_own(tmp_path: Path) -> None:
    run = _cli("evaluate", "--agent", "brake", "--scenario", "cut-in", "--out", str(tmp_path / "r"), cwd=tmp_path)
    assert run.returncode == 2 and "given with av-mpc evaluate --plugin FILE.py" in run.stderr, run.stderr
    assert not (tmp_path / "r").exists()
