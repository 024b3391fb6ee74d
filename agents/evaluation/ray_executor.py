"""The Ray executor: episodes as Ray tasks, on a private local Ray or on an existing cluster.

    run_ray(tasks, workers=None, on_error=None, options=RayOptions(address="10.0.0.5:6379"))

Where it runs
    ``options.address`` (``--ray-address``), else the environment variable ``RAY_ADDRESS``:
    connect to that cluster (``"auto"`` finds one started on this machine with ``ray start``)
    and leave it running afterwards. Neither: start a private Ray on this machine, bound to
    127.0.0.1 (see :func:`_import_ray`), with ``workers x num_cpus`` CPUs, dashboard off, usage
    statistics off unless ``RAY_USAGE_STATS_ENABLED`` says otherwise; it is stopped at the end.
    None of its processes outlives the driver, ``kill -9`` included: Ray ties its GCS server and
    raylet to the driver (``PR_SET_PDEATHSIG``), the workers die with the raylet, and
    :mod:`agents.evaluation.ray_guard` kills the rest (the raylet's agents, which Ray 2.61
    leaves hanging). If Ray is already initialized in this process, that connection
    is used as it is (the caller's ``ray.init`` must then ship the code: pass it
    ``runtime_env=`` :func:`runtime_env` ``(...)["env"]``).

What is shipped
    * Code and configs, through the job's ``runtime_env`` ``working_dir``: a staging copy of
      the packages ``agents`` and ``av_mpc_env`` and of the config directory the driver reads
      (scenario and agent YAML files), so workers run the driver's code and configs even when
      their nodes have another av-mpc installed (or none). The nodes need the project's
      dependencies (numpy, cvxpy, highway-env, ... and torch / stable-baselines3 for RL agents):
      the same Python environment on every node, e.g. ``pip install "av-mpc[all]"``.
    * The experiment itself (scenario and agent overrides, seeds): in each task's payload
      (:class:`~agents.evaluation.runner.EpisodeTask`).
    * Model files (``rl:PATH`` and the ``ppo`` / ``sac`` agents' ``model_dir`` files, with
      their JSON sidecars): read on the driver, put once in Ray's object store and passed to
      the tasks that need them; a worker writes them to ``<tmp>/av-mpc-models/<sha256>/`` (once
      per node) and loads them from there. A relative ``rl:PATH`` is thus resolved against the
      driver's working directory, as in the other executors.

Scheduling
    Each episode is one task with ``num_cpus`` CPUs (``--ray-num-cpus``, default 1). At most
    ``pool`` tasks are in flight, where ``pool`` = the cluster's CPUs / ``num_cpus``, re-read
    every ``POOL_REFRESH_S`` so a growing (autoscaling) cluster is used, capped by ``workers``
    (``--workers``) when given; the rest wait on the driver, which never holds more than
    ``pool`` futures. A task whose worker or node dies is retried by Ray up to ``max_retries``
    times (``--ray-max-retries``, default 3); an exception raised by the episode itself is not
    retried (episodes are deterministic) but reported to ``on_error``. Results come back to
    the driver, which yields each task's result once (a result seen twice is dropped), so the
    caller writes every row exactly once.

Stopping
    On an exception in the driver (``KeyboardInterrupt`` included) every in-flight task is
    cancelled (``force=True``: its worker process is killed) and the private Ray is stopped;
    the connection to a user's cluster is closed, the cluster keeps running. A task that comes
    back interrupted or cancelled (:func:`interrupt_types`) stops the run the same way, as an
    interrupt (``KeyboardInterrupt``), never as an episode error: whichever the driver sees
    first, the worker's failure or its own Ctrl-C, the run ends interrupted, with no error entry
    for the episodes it stopped, and ``--resume`` completes it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from agents.evaluation.experiment import AgentSpec
from agents.evaluation.interrupts import single_threaded
from agents.evaluation.runner import EpisodeResult, EpisodeTask, _handle, run_episode
from av_mpc_env.config import deep_merge
from av_mpc_env.resources import CONFIG_DIR_ENV

#: Environment variable naming the cluster to connect to (Ray's own convention).
ADDRESS_ENV = "RAY_ADDRESS"
#: Ray's single-machine switch ("0": this node's address is 127.0.0.1), see :func:`_import_ray`.
SINGLE_MACHINE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
#: How often the in-flight pool is re-sized from the cluster's resources [s].
POOL_REFRESH_S = 5.0
#: Longest wait for a finished task before the driver looks up again (signals, pool size) [s].
WAIT_S = 0.25
#: The packages shipped to the workers (``[tool.setuptools.packages.find]`` of pyproject.toml).
PACKAGES: tuple[str, ...] = ("agents", "av_mpc_env")
#: Where workers keep shipped model files (under the system temp directory).
MODEL_CACHE = "av-mpc-models"


@dataclass(frozen=True)
class RayOptions:
    """How the Ray executor connects and schedules (the ``--ray-*`` flags of ``av-mpc evaluate``)."""

    #: cluster address (``host:port``, ``auto`` or ``ray://host:port``); None: ``$RAY_ADDRESS``,
    #: else a private local Ray
    address: str | None = None
    #: CPUs reserved per episode task (fractions allowed, e.g. 0.5 runs two per CPU)
    num_cpus: float = 1.0
    #: re-runs of an episode whose worker process or node died (0: none)
    max_retries: int = 3

    def __post_init__(self) -> None:
        if not self.num_cpus > 0 or self.num_cpus != self.num_cpus or self.num_cpus == float("inf"):
            raise ValueError(f"--ray-num-cpus: {self.num_cpus} is out of range; allowed: a finite number > 0")
        if self.max_retries < 0:
            raise ValueError(f"--ray-max-retries: {self.max_retries} is out of range; allowed: 0 or more")
        if self.address is not None and not self.address.strip():
            raise ValueError("--ray-address: empty address; give host:port, auto or ray://host:port")

    def cluster_address(self) -> str | None:
        """The address to connect to: the option, else ``$RAY_ADDRESS``, else None (local Ray)."""
        return self.address or os.environ.get(ADDRESS_ENV) or None


def _on_loopback(address: str | None) -> bool:
    """A private local Ray (None) or a cluster addressed as 127.0.0.1 / localhost."""
    if address is None:
        return True
    host = address.split("://", 1)[-1].rpartition(":")[0].strip("[]")
    return host in ("127.0.0.1", "localhost", "::1")


def _import_ray(loopback: bool):
    """Import Ray; for a private local Ray or a 127.0.0.1 cluster first ask for loopback.

    Ray replaces a node address of 127.0.0.1 with the machine's network address unless
    ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (its single-machine mode) was set when it was
    imported; the switch is set here (unless the environment says otherwise) so that the
    private Ray's traffic stays on 127.0.0.1, and so that a driver reaches a cluster started
    with ``ray start --node-ip-address 127.0.0.1`` (which listens on 127.0.0.1 only when
    started with the same switch). It only takes effect if Ray is not imported yet (the CLI
    imports Ray only here); a caller that imported Ray before gets Ray's default.
    """
    if loopback and "ray" not in sys.modules:
        os.environ.setdefault(SINGLE_MACHINE_ENV, "0")
    try:
        import ray  # noqa: PLC0415
    except ImportError as exc:
        raise RuntimeError('the ray executor needs Ray: pip install -e ".[ray]"') from exc
    return ray


# ---------------------------------------------------------------------------- shipping
def _config_root() -> Path:
    """The config directory the driver reads (scenarios/, agents/, experiments/), on disk."""
    from av_mpc_env.resources import config_root  # noqa: PLC0415

    root = Path(str(config_root()))
    if not root.is_dir():
        raise RuntimeError(f"the Ray executor ships the config directory, but {root} is not a directory on disk")
    return root


def stage_code(target: Path, modules: Sequence[str] = ()) -> Path:
    """Copy the packages and the config directory into ``target`` (a project-root layout).

    Workers import from this copy (Ray puts the ``working_dir`` first on ``sys.path``), and the
    packages find ``configs/`` next to them as in a source checkout; a packaged
    ``av_mpc_env/configs`` is left out, and :func:`runtime_env` blanks ``AV_MPC_CONFIG_DIR`` on
    the workers, so that the driver's configs (whichever directory it reads) are the ones used.
    ``modules``: the top-level modules of agents registered outside the packages (a plugin's
    ``myagents``), copied beside them (a file, or a package's folder).
    """
    import importlib  # noqa: PLC0415

    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "configs")
    for name in PACKAGES:
        src = Path(str(importlib.import_module(name).__file__)).resolve().parent
        shutil.copytree(src, target / name, ignore=ignore)
    shutil.copytree(_config_root(), target / "configs", ignore=shutil.ignore_patterns("__pycache__"))
    for name in modules:
        src = Path(str(importlib.import_module(name).__file__)).resolve()
        if src.name == "__init__.py":
            shutil.copytree(src.parent, target / name, ignore=ignore)
        else:
            shutil.copy2(src, target / src.name)
    return target


def agent_modules(tasks: Iterable[EpisodeTask]) -> tuple[str, ...]:
    """The top-level modules of the tasks' agents registered outside the shipped packages
    (by a plugin or a script): Ray workers on other nodes have no copy of them otherwise. A
    ``__main__`` module is left out (a script's: Ray runs it as the driver's own)."""
    names = {ref.split(":")[0].split(".")[0] for task in tasks if task.agent_entry is not None
             for ref in (task.agent_entry.factory, task.agent_entry.config_class or "") if ref}
    return tuple(sorted(names - {*PACKAGES, "__main__"}))


@contextmanager
def runtime_env(modules: Sequence[str] = ()) -> Iterator[dict[str, Any]]:
    """The job's ``runtime_env`` (code and configs staged in a temporary ``working_dir``;
    ``modules``: see :func:`stage_code`).

    The staging directory is removed on exit; Ray has uploaded it by then (``ray.init``
    packs and uploads the working_dir at connection time).
    """
    with tempfile.TemporaryDirectory(prefix="av-mpc-ray-") as tmp:
        stage = stage_code(Path(tmp) / "project", modules)
        yield {"working_dir": str(stage), "env_vars": {"OMP_NUM_THREADS": "1", CONFIG_DIR_ENV: ""}}


@dataclass(frozen=True)
class ModelFiles:
    """The model files one agent reads, shipped in its tasks' payload.

    ``names`` are file names in the order of the blobs passed with the task; ``rl_file`` is
    the zip of an ``rl:PATH`` agent, None for a ``model_dir`` agent (``ppo`` / ``sac``).
    """

    names: tuple[str, ...]
    digest: str  # sha256 over names and contents: the cache folder on the workers
    rl_file: str | None

    def materialize(self, blobs: Sequence[bytes]) -> Path:
        """Write the files into the worker's cache (once per node; atomic rename) -> folder."""
        folder = Path(tempfile.gettempdir()) / MODEL_CACHE / self.digest
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in zip(self.names, blobs, strict=True):
            path = folder / name
            if not path.is_file():
                tmp = folder / f".{name}.{os.getpid()}.tmp"
                tmp.write_bytes(data)
                os.replace(tmp, path)
        return folder

    def localize(self, spec: AgentSpec, folder: Path) -> AgentSpec:
        """``spec`` reading its models from ``folder``; its label (the row's agent) unchanged."""
        if self.rl_file is not None:
            return replace(spec, agent=f"rl:{folder / self.rl_file}", label=spec.name)
        return replace(spec, config=deep_merge(spec.config, {"model_dir": str(folder)}), label=spec.name)


def model_files(spec: AgentSpec, scenarios: Sequence[str]) -> tuple[list[Path], str | None]:
    """Files ``spec`` loads on ``scenarios`` (with JSON sidecars) and the rl:PATH zip, if any."""
    from agents.base import load_agent_config, make_agent  # noqa: PLC0415
    from agents.baselines.rl import resolve_model_file, sidecar_path  # noqa: PLC0415

    if spec.agent.startswith("rl:"):
        zips = [resolve_model_file(spec.agent[3:])]
    else:
        # only agents configured with a model_dir (ppo, sac) read files: no controller is built
        if "model_dir" not in deep_merge(load_agent_config(spec.agent), spec.config):
            return [], None
        model_path = getattr(make_agent(spec.agent, spec.config), "model_path")  # noqa: B009 (not on Agent)
        zips = sorted({Path(model_path(s)) for s in scenarios if spec.runs_on(s)})
    files = [p for z in zips for p in (z, sidecar_path(z)) if p.is_file()]
    return files, (zips[0].name if spec.agent.startswith("rl:") else None)


def _spec_key(spec: AgentSpec) -> str:
    """Agent specs are unhashable (their config is a dict): one key per distinct spec."""
    return json.dumps([spec.agent, spec.label, spec.config], sort_keys=True, default=str)


def ship_models(ray, tasks: Sequence[EpisodeTask]) -> dict[str, tuple[ModelFiles, list[Any]]]:
    """Put every agent's model files in the object store once: spec key -> (files, refs)."""
    agents: dict[str, AgentSpec] = {_spec_key(t.agent): t.agent for t in tasks}
    scenarios = sorted({t.scenario for t in tasks})
    shipped: dict[str, tuple[ModelFiles, list[Any]]] = {}
    for key, spec in agents.items():
        files, rl_file = model_files(spec, scenarios)
        if not files:
            continue
        blobs = [p.read_bytes() for p in files]
        digest = hashlib.sha256()
        for p, data in zip(files, blobs, strict=True):
            digest.update(p.name.encode() + b"\0" + hashlib.sha256(data).digest())
        meta = ModelFiles(tuple(p.name for p in files), digest.hexdigest()[:32], rl_file)
        shipped[key] = (meta, [ray.put(b) for b in blobs])
    return shipped


def ray_episode(task: EpisodeTask, models: ModelFiles | None, *blobs: bytes) -> EpisodeResult:
    """The Ray task: materialize shipped model files, then :func:`run_episode`."""
    single_threaded()
    if models is not None:
        task = replace(task, agent=models.localize(task.agent, models.materialize(blobs)))
    return run_episode(task)


# ---------------------------------------------------------------------------- connecting
@contextmanager
def _keep_signal_handlers() -> Iterator[None]:
    """``ray.init`` replaces the SIGTERM handler; keep the caller's (e.g. the CLI's clean stop).

    Not after an interrupt (a Ctrl-C while Ray starts): the caller's handler ran then and put
    in the handlers it wants from there on - :func:`~agents.evaluation.interrupts.stop_on_signals`
    its immediate exit on a second signal, which the saved handlers would undo.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    interrupted = False
    try:
        yield
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        for s, handler in saved.items():
            if handler is not None and not interrupted:
                signal.signal(s, handler)


class _OrphanGuard:
    """The :mod:`agents.evaluation.ray_guard` process of a private local Ray (Linux only)."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        if sys.platform.startswith("linux"):
            script = Path(__file__).with_name("ray_guard.py")
            # its own session: a terminal's Ctrl-C is not for it; the pipe is not inherited by Ray
            self._proc = subprocess.Popen([sys.executable, str(script), str(os.getpid())], stdin=subprocess.PIPE,
                                          stdout=subprocess.DEVNULL, start_new_session=True)

    def stop(self) -> None:
        """Ray was shut down normally: end the guard without killing anything."""
        if self._proc is None or self._proc.stdin is None:
            return
        try:
            self._proc.stdin.write(b"stop\n")
            self._proc.stdin.close()
            self._proc.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            self._proc.kill()

    def abort(self) -> None:
        """Ray failed to start (an error, a Ctrl-C during ``ray.init``): close the pipe, so the
        guard kills now what the start left running - ``ray.init`` may have started the GCS
        server, the raylet and its agents, which nothing shuts down then, and the agents hang
        for good once the raylet dies with the driver."""
        if self._proc is None or self._proc.stdin is None:
            return
        try:
            self._proc.stdin.close()
        except OSError:
            pass


@dataclass
class _Session:
    """What :func:`connect` did: ``ray.init`` here (then shut down at the end), a guard."""

    initialized_here: bool
    guard: _OrphanGuard | None = None

    def close(self, ray) -> None:
        if self.initialized_here:
            ray.shutdown()
        if self.guard is not None:
            self.guard.stop()


def connect(ray, options: RayOptions, workers: int | None, env: dict[str, Any]) -> _Session:
    """Connect to the cluster or start a private local Ray (guarded against orphans)."""
    if ray.is_initialized():
        return _Session(False)
    address = options.cluster_address()
    common = {"runtime_env": env, "log_to_driver": False, "configure_logging": False}
    with _keep_signal_handlers():
        if address:
            _check_reachable(address)
            try:
                ray.init(address=address, **common)
            except ConnectionError as exc:
                raise RuntimeError(
                    f"cannot connect to the Ray cluster at {address!r} ({exc}); start one with "
                    "`ray start --head`, or drop --ray-address / RAY_ADDRESS to run on a local Ray"
                ) from exc
            return _Session(True)
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        guard = _OrphanGuard()
        try:
            # address="local": a new Ray even if one started with `ray start` runs on this machine
            ray.init(address="local", num_cpus=max(1.0, (workers or 1) * options.num_cpus),
                     include_dashboard=False, _node_ip_address="127.0.0.1", **common)
        except BaseException:
            guard.abort()
            raise
    return _Session(True, guard)


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast on a ``host:port`` nobody listens on (``ray.init`` retries for minutes)."""
    if address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"--ray-address / {ADDRESS_ENV}: {address!r} is not host:port, auto or ray://host:port")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise RuntimeError(
            f"no Ray cluster answers at {address} ({exc}); start one with `ray start --head --port {port}`, "
            f"or check --ray-address / {ADDRESS_ENV}"
        ) from exc


class _Pool:
    """How many tasks may be in flight: the cluster's CPUs / num_cpus, capped by ``workers``."""

    def __init__(self, ray, num_cpus: float, workers: int | None) -> None:
        self._ray, self._num_cpus, self._workers = ray, num_cpus, workers
        self._size, self._read_at = 1, -float("inf")

    def size(self) -> int:
        now = time.monotonic()
        if now - self._read_at >= POOL_REFRESH_S:
            cpus = float(self._ray.cluster_resources().get("CPU", 0.0))
            fits = max(1, int(cpus / self._num_cpus + 1e-9))
            self._size = fits if self._workers is None else max(1, min(fits, self._workers))
            self._read_at = now
        return self._size


# ---------------------------------------------------------------------------- running
def interrupt_types(ray) -> tuple[type[BaseException], ...]:
    """How Ray reports an interrupted task: ``TaskCancelledError``.

    A ``KeyboardInterrupt`` in a worker (a SIGINT that reached it, ``ray.cancel``) comes back
    to the driver as ``RayTaskError(TaskCancelledError)``, a forced cancel as
    ``TaskCancelledError``; both are instances of it. :func:`~agents.evaluation.runner._handle`
    treats them as an interrupt of the run, not as episode errors.
    """
    return (ray.exceptions.TaskCancelledError,)


def run_ray(
    tasks: Sequence[EpisodeTask],
    workers: int | None = None,
    on_error: Callable[[EpisodeTask, BaseException], None] | None = None,
    options: RayOptions | None = None,
) -> Iterator[EpisodeResult]:
    """Yield one result per task as episodes finish (completion order); see the module doc."""
    options = options or RayOptions()
    ray = _import_ray(loopback=_on_loopback(options.cluster_address()))
    if not tasks:
        return
    with runtime_env(agent_modules(tasks)) as env:
        session = connect(ray, options, workers, env)
    try:
        yield from _schedule(ray, list(tasks), workers, on_error, options)
    finally:
        session.close(ray)


def _result(ray, ref, task: EpisodeTask,
            on_error: Callable[[EpisodeTask, BaseException], None] | None) -> EpisodeResult | None:
    """The finished task's result; None if the episode failed (reported to ``on_error``).

    A task that came back interrupted or cancelled raises
    :class:`~agents.evaluation.interrupts.Interrupted` instead (see
    :func:`~agents.evaluation.runner._handle`).
    """
    try:
        return ray.get(ref)
    except Exception as exc:  # noqa: BLE001 - reported, the run goes on (unless interrupted)
        _handle(task, _episode_error(ray, exc), on_error, interrupt_types(ray))
        return None


def _episode_error(ray, exc: Exception) -> BaseException:
    """The episode's own exception of a task that raised in its worker, as the other executors
    report it: Ray hands the driver a ``RayTaskError`` whose text is the whole remote traceback
    (with terminal colour codes), which would be the one-line ``error`` of ``errors.jsonl`` and
    of the console message. The remote traceback stays attached as its ``__cause__``."""
    cause = getattr(exc, "cause", None)
    if isinstance(exc, ray.exceptions.RayTaskError) and isinstance(cause, Exception):
        cause.__cause__ = exc
        return cause
    return exc


def _schedule(ray, tasks, workers, on_error, options: RayOptions) -> Iterator[EpisodeResult]:
    remote = ray.remote(ray_episode).options(num_cpus=options.num_cpus, max_retries=options.max_retries,
                                             retry_exceptions=False)
    shipped = ship_models(ray, tasks)
    pool = _Pool(ray, options.num_cpus, workers)
    queue: deque[EpisodeTask] = deque(tasks)
    pending: dict[Any, EpisodeTask] = {}
    seen: set[tuple] = set()
    try:
        while queue or pending:
            while queue and len(pending) < pool.size():
                task = queue.popleft()
                meta, refs = shipped.get(_spec_key(task.agent), (None, []))
                pending[remote.remote(task, meta, *refs)] = task
            # a short timeout: the driver wakes up to handle a Ctrl-C without waiting for a task
            done, _ = ray.wait(list(pending), num_returns=1, timeout=WAIT_S)
            for ref in done:
                task = pending.pop(ref)
                result = _result(ray, ref, task, on_error)
                if result is None or task.key in seen:  # failed; or never twice, whatever Ray re-executes
                    continue
                seen.add(task.key)
                yield replace(result, task=task)
    finally:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - already finished or its node is gone
                pass
