"""The Ray executor on a real multi-node cluster (ray.cluster_utils.Cluster, all on 127.0.0.1):
rows equal to a sequential run (an rl:PATH agent included), code and models shipped to the
workers, a worker node lost mid-run, flags and addresses checked, and clean stops of a private
local Ray (Ctrl-C keeps the finished rows; kill -9 of the driver leaves no Ray process).

Experiments are tiny (a few short episodes) so that the module stays well under a minute.
"""

from __future__ import annotations

import csv
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import ClassVar

import pytest

from agents.evaluation.cli import main
from agents.evaluation.experiment import AgentSpec
from agents.evaluation.interrupts import Interrupted
from agents.evaluation.results import safe_name
from agents.evaluation.runner import TIMING_COLUMNS, EpisodeTask

ray = pytest.importorskip("ray")

REPO = Path(__file__).resolve().parents[1]
LOOPBACK = "127.0.0.1"
QUIET = ["--quiet", "--no-figures"]


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "episodes.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _deterministic(rows: list[dict[str, str]]) -> list[tuple]:
    return [tuple(v for k, v in r.items() if k not in TIMING_COLUMNS) for r in rows]


def _experiment(path: Path, agents: list[str], episodes: int, duration_s: float, scenario: str = "cut-in") -> Path:
    quoted = ", ".join(f'"{a}"' for a in agents)
    path.write_text(f"name: {path.stem}\nscenarios: [{scenario}]\nrandomized: true\nagents: [{quoted}]\n"
                    f"episodes: {episodes}\nenv: {{duration_s: {duration_s}}}\n")
    return path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((LOOPBACK, 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    """A head and one worker node, one CPU each, dashboard and usage statistics off."""
    from ray.cluster_utils import Cluster

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAY_USAGE_STATS_ENABLED", "0")
        # a lost node is declared dead after ~1 s instead of Ray's default ~15 s
        health = {"health_check_period_ms": 300, "health_check_timeout_ms": 300, "health_check_failure_threshold": 3}
        c = Cluster(initialize_head=True, enable_token_auth=False,
                    head_node_args={"num_cpus": 1, "node_ip_address": LOOPBACK, "include_dashboard": False,
                                    "_system_config": health})
        c.add_node(num_cpus=1, node_ip_address=LOOPBACK)
        yield c
        if ray.is_initialized():
            ray.shutdown()
        c.shutdown()


@pytest.fixture
def rl_model(tmp_path: Path, monkeypatch) -> str:
    """``rl:m/ppo-cut-in-seed0.zip`` relative to a fresh working directory (only the driver sees it)."""
    (tmp_path / "m").mkdir()
    for suffix in (".zip", ".json"):
        shutil.copy(REPO / "models" / f"ppo-cut-in-seed0{suffix}", tmp_path / "m")
    monkeypatch.chdir(tmp_path)
    return "rl:m/ppo-cut-in-seed0.zip"


def test_two_node_cluster_gives_the_rows_of_a_sequential_run(cluster, tmp_path: Path, rl_model: str) -> None:
    # rl:PATH relative to the driver's directory and ppo's models/ (found in the project root):
    # neither exists on the workers unless shipped
    exp = _experiment(tmp_path / "two-node.yaml", ["idm", rl_model, "ppo"], episodes=2, duration_s=3.0)
    args = ["evaluate", "--experiment", str(exp), *QUIET]
    assert main([*args, "--out", "seq"]) == 0
    assert main([*args, "--executor", "ray", "--ray-address", cluster.address, "--out", "ray"]) == 0
    seq, par = _rows(tmp_path / "seq"), _rows(tmp_path / "ray")
    assert len(seq) == 6 and {r["agent"] for r in seq} == {"idm", rl_model, "ppo"}
    assert _deterministic(par) == _deterministic(seq)
    trace = Path("traces/cut-in") / safe_name(rl_model) / "seed0.csv"
    assert (tmp_path / "ray" / trace).read_bytes() == (tmp_path / "seq" / trace).read_bytes()
    assert not ray.is_initialized()  # the connection is closed, the cluster keeps running
    assert cluster.head_node.any_processes_alive()


def test_workers_run_the_shipped_code_and_configs_and_the_pool_follows_the_cluster(cluster) -> None:
    from agents.evaluation import ray_executor

    def where() -> tuple[str, str, str]:
        import agents
        from av_mpc_env.resources import config_root

        return agents.__file__, str(config_root()), os.getcwd()

    with ray_executor.runtime_env() as env:
        ray.init(address=cluster.address, runtime_env=env, log_to_driver=False)
    try:
        agents_file, config_dir, cwd = ray.get(ray.remote(where).remote())
        # the working_dir copy, not the driver's checkout or an installed av-mpc
        assert Path(agents_file).is_relative_to(cwd) and Path(config_dir).is_relative_to(cwd)
        assert not Path(agents_file).is_relative_to(REPO)
        cpus = int(ray.cluster_resources()["CPU"])
        assert ray_executor._Pool(ray, 1.0, None).size() == cpus
        assert ray_executor._Pool(ray, 0.5, None).size() == 2 * cpus
        assert ray_executor._Pool(ray, 1.0, 1).size() == 1
    finally:
        ray.shutdown()


def test_a_plugin_agent_is_shipped_to_the_workers_and_runs_there(cluster, tmp_path: Path, monkeypatch) -> None:
    """A plugin's module is copied into the working_dir: a worker node has no copy of the user's file."""
    from agents.base import _REGISTRY
    from agents.evaluation import ray_executor

    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "plugin_ray_agents.py").write_text(
        "from agents.base import register_agent\n"
        "register_agent('idm-plugin', 'plugin_ray_agents:make', 'idm.yaml')\n"
        "def make(config):\n    from agents.baselines.follower import make_follower\n    return make_follower(config)\n")
    monkeypatch.setattr(sys, "path", list(sys.path))
    exp = _experiment(tmp_path / "plugin.yaml", ["idm-plugin"], episodes=2, duration_s=3.0)
    try:
        assert main(["evaluate", "--experiment", str(exp), "--plugin", str(tmp_path / "lib" / "plugin_ray_agents.py"),
                     *QUIET, "--executor", "ray", "--ray-address", cluster.address, "--out", str(tmp_path / "r")]) == 0
        assert [r["agent"] for r in _rows(tmp_path / "r")] == ["idm-plugin", "idm-plugin"]

        def where() -> tuple[str, str]:
            import plugin_ray_agents

            return plugin_ray_agents.__file__, os.getcwd()

        with ray_executor.runtime_env(("plugin_ray_agents",)) as env:
            ray.init(address=cluster.address, runtime_env=env, log_to_driver=False)
        try:
            module_file, cwd = ray.get(ray.remote(where).remote())
            assert Path(module_file).is_relative_to(cwd)  # the working_dir's copy, not tmp_path/lib
        finally:
            ray.shutdown()
    finally:
        _REGISTRY.pop("idm-plugin", None)
        sys.modules.pop("plugin_ray_agents", None)


def test_losing_a_worker_node_mid_run_still_records_every_row_once(cluster, tmp_path: Path) -> None:
    exp = _experiment(tmp_path / "lose-node.yaml", ["idm"], episodes=10, duration_s=20.0, scenario="leader-braking")
    args = ["evaluate", "--experiment", str(exp), *QUIET]
    doomed = cluster.add_node(num_cpus=1, node_ip_address=LOOPBACK)
    out = tmp_path / "ray"
    removed, finished = threading.Event(), threading.Event()
    errors: list[BaseException] = []

    def remove_after_two_rows() -> None:
        # no deadline of its own: on a loaded machine the run may take minutes to its second row
        # (a fixed 60 s made the test flaky); it stops when the run has returned
        try:
            while not finished.is_set():
                if (out / "episodes.csv").exists() and len(_rows(out)) >= 2:
                    cluster.remove_node(doomed, allow_graceful=False)
                    removed.set()
                    return
                time.sleep(0.05)
        except BaseException as exc:  # noqa: BLE001 - reported by the test below, not lost in the thread
            errors.append(exc)

    remover = threading.Thread(target=remove_after_two_rows, daemon=True)
    remover.start()
    try:
        assert main([*args, "--executor", "ray", "--ray-address", cluster.address, "--out", str(out)]) == 0
    finally:
        finished.set()
    remover.join(timeout=30)
    assert not errors, errors
    assert removed.is_set()
    assert main([*args, "--out", str(tmp_path / "seq")]) == 0
    rows = _rows(out)
    assert len({(r["agent"], r["seed"]) for r in rows}) == len(rows) == 10
    assert _deterministic(rows) == _deterministic(_rows(tmp_path / "seq"))


def test_a_task_interrupted_in_its_worker_interrupts_the_run_an_episode_error_does_not(cluster) -> None:
    """What the driver gets back for a task whose worker was interrupted (a KeyboardInterrupt
    there, as a Ctrl-C reaching the worker raises, or a cancel) stops the run as the driver's own
    Ctrl-C does, with nothing recorded: whichever the driver sees first, the run ends
    interrupted (exit 130). An exception of the episode itself is still an episode error."""
    from agents.evaluation import ray_executor

    def interrupted() -> None:
        raise KeyboardInterrupt

    def broken() -> None:
        raise ValueError("episode bug")

    def slow() -> None:
        time.sleep(60)

    task = EpisodeTask("leader-braking", 0, AgentSpec("idm"))
    recorded: list[BaseException] = []

    def on_error(t: EpisodeTask, exc: BaseException) -> None:
        recorded.append(exc)

    ray.init(address=cluster.address, log_to_driver=False)
    try:
        once = {"max_retries": 0, "retry_exceptions": False}
        cancelled = ray.remote(slow).options(**once).remote()
        ray.cancel(cancelled, force=True)
        for ref in (ray.remote(interrupted).options(**once).remote(), cancelled):
            with pytest.raises(Interrupted):
                ray_executor._result(ray, ref, task, on_error)
        assert recorded == []
        assert ray_executor._result(ray, ray.remote(broken).options(**once).remote(), task, on_error) is None
        # the episode's own error, one line as on the other executors; the remote traceback kept
        assert len(recorded) == 1 and type(recorded[0]) is ValueError and str(recorded[0]) == "episode bug"
        assert isinstance(recorded[0].__cause__, ray.exceptions.RayTaskError)
    finally:
        ray.shutdown()


@pytest.mark.parametrize(
    "flags, env, message",
    [
        (["--ray-address", f"{LOOPBACK}:{{port}}"], {}, "no Ray cluster answers at 127.0.0.1:"),
        (["--executor", "ray"], {"RAY_ADDRESS": f"{LOOPBACK}:{{port}}"}, "no Ray cluster answers at 127.0.0.1:"),
        (["--ray-address", "nonsense"], {}, "is not host:port, auto or ray://host:port"),
        (["--ray-address", "auto", "--executor", "process"], {}, "--ray-address needs --executor ray"),
        (["--executor", "ray", "--ray-num-cpus", "0"], {}, "--ray-num-cpus: 0.0 is out of range"),
        (["--executor", "ray", "--ray-max-retries", "-1"], {}, "--ray-max-retries: -1 is out of range"),
    ],
)
def test_bad_ray_flags_and_unreachable_addresses_fail_at_once(tmp_path, monkeypatch, capsys, flags, env, message):
    port = _free_port()  # nobody listens there
    for key, value in env.items():
        monkeypatch.setenv(key, value.format(port=port))
    flags = [f.format(port=port) for f in flags]
    start = time.monotonic()
    assert main(["evaluate", "--agent", "idm", "--scenario", "leader-braking", *QUIET, "--out", str(tmp_path / "x"),
                 *flags]) == 2
    assert message in capsys.readouterr().err
    assert time.monotonic() - start < 10


# ---------------------------------------------------------------------------- stopping a local Ray
def _descendants(pid: int) -> set[int]:
    """PIDs of every live process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(pid)
    return alive


#: Longest wait for a local Ray run's first row [s]: ~50 s on this 2-core machine beside another test run,
#: 100-230 s with two busy loops as well (a fixed 90 s made the Ctrl-C test fail under load).
FIRST_ROW_S = 600.0


def _start_local_ray_run(tmp_path: Path, episodes: int) -> tuple[subprocess.Popen, Path, list[str]]:
    """``av-mpc evaluate --executor ray --workers 2`` in its own session, once a row is in.

    If no row comes (the run died or took too long), the run and its Ray are killed before
    the test fails: left running, they would load the machine for the tests after it.
    """
    exp = _experiment(tmp_path / "local.yaml", ["idm"], episodes=episodes, duration_s=30.0, scenario="leader-braking")
    out = tmp_path / "run"
    args = ["evaluate", "--experiment", str(exp), *QUIET, "--out", str(out)]
    env = dict(os.environ, PYTHONPATH=str(REPO), RAY_USAGE_STATS_ENABLED="0")
    env.pop("RAY_ADDRESS", None)
    proc = subprocess.Popen([sys.executable, "-m", "agents.evaluation.cli", *args, "--executor", "ray", "--workers", "2"],
                            env=env, cwd=tmp_path, start_new_session=True, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + FIRST_ROW_S
    try:
        while not ((out / "episodes.csv").exists() and len(_rows(out)) >= 1):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, f"no row within {FIRST_ROW_S:.0f} s"
            time.sleep(0.1)
    except BaseException:
        _kill(_descendants(proc.pid) | {proc.pid})
        raise
    return proc, out, args


def _kill(pids: set[int]) -> None:
    for pid in _alive(pids):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


def test_ctrl_c_stops_a_local_ray_run_at_once_and_resume_completes_it(tmp_path: Path) -> None:
    episodes = 10  # ~0.5 s each: the run is still going when the Ctrl-C comes
    proc, out, args = _start_local_ray_run(tmp_path, episodes)
    ray_processes = _descendants(proc.pid)
    try:
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
        start = time.monotonic()
        _, err = proc.communicate(timeout=30)
        assert time.monotonic() - start < 5, "Ctrl-C took longer than 5 s"
        assert proc.returncode == 130 and "--resume" in err
        kept = _rows(out)
        assert 1 <= len(kept) < episodes and len({r["seed"] for r in kept}) == len(kept)
        time.sleep(1)
        assert not _alive(ray_processes), "Ray processes outlived the run"
    finally:
        _kill(ray_processes | {proc.pid})
    # every kept row is complete: --resume (sequential here) adds exactly the missing ones
    assert main([*args, "--resume"]) == 0
    assert [int(r["seed"]) for r in _rows(out)] == list(range(episodes))


def test_kill_9_of_the_driver_leaves_no_ray_process(tmp_path: Path) -> None:
    proc, _, _ = _start_local_ray_run(tmp_path, episodes=400)
    ray_processes = _descendants(proc.pid)
    try:
        assert len(ray_processes) >= 3  # gcs_server, raylet, workers, ...
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 10
        while _alive(ray_processes) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _alive(ray_processes), f"alive 10 s after kill -9: {sorted(_alive(ray_processes))}"
    finally:
        _kill(ray_processes)


# ---------------------------------------------------------------------------- a stop while Ray starts
class _RayInitStopped:
    """A stand-in for ``ray`` whose ``init`` starts a process, as Ray's starts its GCS server,
    raylet and agents, and is then stopped by a Ctrl-C."""

    started: ClassVar[list[subprocess.Popen]] = []

    @staticmethod
    def is_initialized() -> bool:
        return False

    @classmethod
    def init(cls, **kwargs) -> None:
        from agents.evaluation import ray_guard

        cls.started.append(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"],
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        time.sleep(4 * ray_guard.POLL_S)  # the guard has recorded it
        raise KeyboardInterrupt


def test_a_stop_while_the_private_ray_starts_leaves_none_of_its_processes(monkeypatch) -> None:
    """A Ctrl-C during ``ray.init`` left Ray's dashboard and runtime-env agents running for good
    (the guard was told to end without killing anything)."""
    from agents.evaluation import ray_executor

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    monkeypatch.setattr(_RayInitStopped, "started", [])
    with pytest.raises(KeyboardInterrupt):
        ray_executor.connect(_RayInitStopped, ray_executor.RayOptions(), 1, {})
    (proc,) = _RayInitStopped.started
    try:
        assert proc.wait(timeout=5) == -signal.SIGTERM
    finally:
        proc.kill()
        proc.wait()


SIGNAL_WHILE_RAY_STARTS = """
import os, signal, sys, time
from agents.evaluation.interrupts import Interrupted, stop_on_signals
from agents.evaluation.ray_executor import RayOptions, connect

class RayStarting:  # its init takes the SIGTERM handler, as Ray's does; then a Ctrl-C comes
    @staticmethod
    def is_initialized():
        return False

    @staticmethod
    def init(**kwargs):
        signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(signum))
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(60)

try:
    with stop_on_signals():
        connect(RayStarting, RayOptions(), 1, {})
except Interrupted:
    print("first", flush=True)
    time.sleep(60)  # a slow clean-up (Ray's shutdown at exit): only the second signal ends it
"""


def test_a_second_signal_after_a_stop_while_ray_starts_exits_at_once(tmp_path: Path) -> None:
    """The handlers saved around ``ray.init`` were put back over the immediate exit that the
    first Ctrl-C had installed: a second Ctrl-C raised a KeyboardInterrupt in the clean-up, a
    second SIGTERM killed the process (status 143, not 130)."""
    env = dict(os.environ, PYTHONPATH=str(REPO), RAY_USAGE_STATS_ENABLED="0")
    env.pop("RAY_ADDRESS", None)
    proc = subprocess.Popen([sys.executable, "-c", SIGNAL_WHILE_RAY_STARTS], env=env, cwd=tmp_path,
                            start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "first"
        os.kill(proc.pid, signal.SIGTERM)
        start = time.monotonic()
        _, err = proc.communicate(timeout=30)
        assert time.monotonic() - start < 5
        assert proc.returncode == 130 and "second interrupt" in err, err
    finally:
        _kill(_descendants(proc.pid) | {proc.pid})
