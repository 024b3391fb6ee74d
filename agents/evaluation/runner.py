"""Run episodes: one function, three executors (sequential, process pool, Ray).

:func:`run_episode` is a pure function of its :class:`EpisodeTask` (scenario, seed, agent and
overrides): it builds the env and the agent, runs the episode and returns one results row and
the per-step trace. Every executor calls the same function, so identical tasks give identical
rows everywhere - except the ``step_time_ms_*`` columns, which measure wall time.

Step timing lives here only (:class:`StepTimes`, around ``agent.act``); agents report
counters (:class:`~agents.base.AgentStats`), never their own timing.
"""

from __future__ import annotations

import itertools
import json
import os
import queue
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym
import numpy as np

import av_mpc_env
from agents.base import (
    Agent,
    AgentEntry,
    AgentStats,
    agent_entry,
    ensure_agent_registered,
    load_agent_config,
    make_agent,
)
from agents.evaluation import sweep
from agents.evaluation.experiment import AgentSpec, Experiment
from agents.evaluation.interrupts import (
    Interrupted,
    held_back,
    interrupted_by,
    sigint_blocked,
    single_threaded,
    worker_init,
)
from av_mpc_env.config import deep_merge
from av_mpc_env.registry import ScenarioEntry, ensure_registered

EXECUTORS = ("sequential", "process", "ray")
KEY_COLUMNS: tuple[str, ...] = ("scenario", "agent", "seed", "randomized")
EXTRA_COLUMNS: tuple[str, ...] = (
    "return",
    "decision_steps",
    "step_time_ms_mean",
    "step_time_ms_p95",
    "step_time_ms_max",
    "solver_failures",
    "fallbacks",
    "emergency_brakes",
    "solver_retries",
    "qp_backend_fallbacks",
    "lane_change_starts",
    "lane_change_taken",
)
TIMING_COLUMNS: tuple[str, ...] = ("step_time_ms_mean", "step_time_ms_p95", "step_time_ms_max")
COLUMNS: tuple[str, ...] = KEY_COLUMNS + av_mpc_env.METRIC_NAMES + EXTRA_COLUMNS


@dataclass(frozen=True)
class EpisodeTask:
    """Everything one episode depends on (picklable, for process and Ray workers)."""

    scenario: str
    seed: int
    agent: AgentSpec
    randomized: bool = False
    env_config: dict[str, Any] = field(default_factory=dict)
    keep_trace: bool = False
    #: the sweep cell: ``((column, value), ...)``, e.g. ``(("sweep.env.ego.actuator.tau_s", 0.5),)``
    sweep: tuple[tuple[str, Any], ...] = ()
    #: a scenario registered from a YAML file or a mapping, for workers to register it too
    scenario_entry: ScenarioEntry | None = None
    #: write the episode's video here (``.mp4`` or ``.gif``, :mod:`agents.evaluation.video`)
    video_path: str | None = None
    #: the agent's registration, for workers to register an agent registered at run time too
    agent_entry: AgentEntry | None = None

    @property
    def key(self) -> tuple[str, str, int, str]:
        """(scenario, agent label, seed, cell id): what identifies a row (``""``: no sweep)."""
        return (self.scenario, self.agent.name, self.seed, self.cell)

    @property
    def cell(self) -> str:
        return sweep.cell_id({c: sweep.fmt_value(v) for c, v in self.sweep})


@dataclass
class StepTimes:
    """Wall and CPU time of every ``agent.act`` call of an episode [s].

    CPU time is this process's (``time.process_time``): what an unloaded core would need,
    where wall time also counts waiting for a shared CPU.
    """

    wall_s: list[float] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)

    def act(self, agent: Agent, obs: Any) -> np.ndarray:
        """``agent.act(obs)``, timed."""
        t0, c0 = time.perf_counter(), time.process_time()
        action = agent.act(obs)
        self.wall_s.append(time.perf_counter() - t0)
        self.cpu_s.append(time.process_time() - c0)
        return action

    def columns(self) -> dict[str, float]:
        """The ``step_time_ms_*`` columns: mean, p95 and max wall time per decision [ms]."""
        ms = np.asarray(self.wall_s) * 1e3 if self.wall_s else np.zeros(1)
        return {
            "step_time_ms_mean": float(ms.mean()),
            "step_time_ms_p95": float(np.percentile(ms, 95)),
            "step_time_ms_max": float(ms.max()),
        }


@dataclass
class EpisodeResult:
    task: EpisodeTask
    row: dict[str, Any]
    trace: dict[str, np.ndarray] | None
    agent_stats: AgentStats
    #: wall time of the whole episode (agent and env construction included) [s]; not a CSV
    #: column (it depends on machine load), used by ``benchmarks/eval_throughput.py``
    wall_time_s: float = 0.0


def tasks_of(exp: Experiment, trace_seeds: Iterable[int] | None = None, all_traces: bool = False) -> list[EpisodeTask]:
    """The experiment's episodes: scenario-major, then sweep cell, agent order, seeds ascending;
    a scenario (cell) whose episode does not depend on the seed runs only the first seed
    (:meth:`Experiment.seeds_for`)."""
    keep = set(trace_seeds if trace_seeds is not None else (exp.trace_seeds or (exp.seed,)))
    tasks = []
    for scenario in exp.scenarios:
        agents = [a for a in exp.agents if a.runs_on(scenario)]
        swept_agents = any(x.target == "agent" for x in sweep.axes_for(exp, scenario))
        agent_base = {a.name: _agent_defaults(a) for a in agents} if swept_agents else {}
        for cell, cell_env in sweep.cell_envs(exp, scenario):
            seeds = exp.seeds_for(scenario, cell_env)  # loads the scenario config: once per cell, not per agent
            for agent in (a for a in agents if sweep.runs_in(a, cell)):
                spec_ = sweep.agent_override(agent, agent_base.get(agent.name, {}), cell)
                agent_env = deep_merge(cell_env, agent.env) if agent.env else cell_env
                tasks += [
                    EpisodeTask(scenario, seed, spec_, exp.randomized, agent_env, all_traces or seed in keep,
                                sweep.cell_values(cell), exp.scenario_entry(scenario),
                                agent_entry=agent_entry(agent.agent))
                    for seed in seeds
                ]
    return tasks


def _agent_defaults(agent: AgentSpec) -> dict[str, Any]:
    return {} if agent.agent.startswith("rl:") else load_agent_config(agent.agent)


def run_episode(task: EpisodeTask) -> EpisodeResult:
    """Run one episode of ``task.agent`` on ``task.scenario`` with ``task.seed``."""
    start = time.perf_counter()
    if task.scenario_entry is not None:
        ensure_registered(task.scenario_entry)  # a fresh worker process knows the built-ins only
    if task.agent_entry is not None:
        ensure_agent_registered(task.agent.agent, task.agent_entry)
    agent = make_agent(task.agent.agent, task.agent.config)
    env = make_env(task, agent)
    video = None
    try:
        obs, info = env.reset(seed=task.seed)
        if task.video_path:
            from agents.evaluation.video import VideoRecorder  # noqa: PLC0415

            video = VideoRecorder(env, task.video_path, fps=1.0 / info["dt_s"])
            video.capture()
        agent.reset(env.observation_space, env.action_space, info)
        times = StepTimes()
        total_reward, steps = 0.0, 0
        while True:
            action = times.act(agent, obs)
            obs, reward, terminated, truncated, info = env.step(action)
            if video is not None:
                video.capture()
            total_reward += float(reward)
            steps += 1
            if terminated or truncated:
                break
    finally:
        if video is not None:
            video.close()
        env.close()
    stats = agent.stats()
    row: dict[str, Any] = {
        "scenario": task.scenario,
        "agent": task.agent.name,
        "seed": task.seed,
        "randomized": int(task.randomized),
        **dict(task.sweep),
        **info["episode_metrics"],
        "return": total_reward,
        "decision_steps": steps,
        **times.columns(),
        # the AgentStats counters of the results table (their meaning: agents.base.AgentStats)
        "solver_failures": float(stats.solver_failures),
        "fallbacks": float(stats.fallbacks),
        "emergency_brakes": float(stats.emergency_brakes),
        "solver_retries": float(stats.solver_retries),
        "qp_backend_fallbacks": float(stats.qp_backend_fallbacks),
        "lane_change_starts": float(stats.lane_change_starts),
        "lane_change_taken": float(stats.lane_change_taken),
    }
    return EpisodeResult(task, row, info.get("episode_trace"), stats, time.perf_counter() - start)


def make_env(task: EpisodeTask, agent: Agent) -> gym.Env:
    """The env of ``task``'s episode: its env config, with the observation ``agent`` reads
    (every agent gets its own) and the per-step trace if the task keeps it."""
    obs_type = getattr(agent, "observation", "scene")
    config = deep_merge(task.env_config, {"observation": {"type": obs_type}, "metrics": {"trace": task.keep_trace}})
    render_mode = "rgb_array" if task.video_path else None
    return gym.make(av_mpc_env.env_id(task.scenario, task.randomized), config=config, render_mode=render_mode)


def check_agents(tasks: Iterable[EpisodeTask]) -> None:
    """Let each agent that can (a ``check_env(scenario, observation_space, action_space)``
    method: the RL agents, which load their trained models for it) check every distinct env
    of its tasks once, before any episode.

    Why: a damaged model file, a model of another algorithm or one trained on other spaces
    would otherwise fail in every episode, after the results folder exists; here it is one
    error. Each distinct agent is made once, and checked once per distinct env (built, not reset).
    """
    agents: dict[str, Any] = {}
    checked: set[str] = set()
    for task in tasks:
        agent_key = json.dumps([task.agent.agent, task.agent.config], sort_keys=True, default=str)
        env_key = json.dumps([agent_key, task.scenario, task.randomized, task.env_config], sort_keys=True, default=str)
        if env_key in checked:
            continue
        checked.add(env_key)
        if agent_key not in agents:
            agents[agent_key] = make_agent(task.agent.agent, task.agent.config)
        check = getattr(agents[agent_key], "check_env", None)
        if not callable(check):
            continue
        if task.scenario_entry is not None:
            ensure_registered(task.scenario_entry)
        env = make_env(replace(task, keep_trace=False, video_path=None), agents[agent_key])
        try:
            check(task.scenario, env.observation_space, env.action_space)
        finally:
            env.close()


def run_tasks(
    tasks: list[EpisodeTask],
    executor: str = "sequential",
    workers: int | None = 1,
    on_error: Callable[[EpisodeTask, BaseException], None] | None = None,
    ray_options: Any = None,
) -> Iterator[EpisodeResult]:
    """Yield results as episodes finish (in completion order for the parallel executors).

    An episode that raises is reported to ``on_error`` (if given, else re-raised) and skipped,
    so one broken agent does not lose the other results. ``ray_options`` (a
    :class:`~agents.evaluation.ray_executor.RayOptions`) says where and how the Ray executor
    runs; ``workers`` caps its in-flight tasks (None: as many as the cluster's CPUs allow).
    """
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    if executor != "sequential" and (executor == "ray" or (workers or 1) > 1):
        _check_importable_agents(tasks, executor)
    if executor == "sequential" or (executor == "process" and (workers or 1) <= 1):
        yield from _sequential(tasks, on_error)
    elif executor == "process":
        yield from _process_pool(tasks, workers, on_error)
    else:
        from agents.evaluation.ray_executor import run_ray  # noqa: PLC0415 (ray is optional)

        yield from run_ray(tasks, workers, on_error, ray_options)


def _check_importable_agents(tasks: Iterable[EpisodeTask], executor: str) -> None:
    """Refuse, before any episode, an agent registered with a factory (or config class) in the
    ``__main__`` of an interactive session (a notebook): worker processes cannot import it, so
    every episode would fail with "unknown agent" or an import error."""
    import sys  # noqa: PLC0415

    if getattr(sys.modules.get("__main__"), "__file__", None) is not None:
        return  # a script: spawned workers import it again as their __main__
    for task in tasks:
        entry = task.agent_entry
        if entry is None or not any(t.split(":")[0] == "__main__" for t in (entry.factory, entry.config_class or "")):
            continue
        raise ValueError(
            f"agent {task.agent.agent!r} is registered with {entry.factory!r} (in __main__ of an interactive "
            f"session), which {executor} workers cannot import: put the factory in a module on the "
            f"path (e.g. myagents.py, register_agent({task.agent.agent!r}, 'myagents:make_agent')) or run "
            "with executor='sequential'"
        )


def _handle(
    task: EpisodeTask,
    exc: BaseException,
    on_error: Callable[[EpisodeTask, BaseException], None] | None,
    interrupt_types: tuple[type[BaseException], ...] = (),
) -> None:
    """Report a failed episode to ``on_error`` (None: re-raise it) - unless it was interrupted.

    Every executor sends its failures here, so that an interrupt always wins over the failures
    it causes: an episode that failed because it was interrupted (:func:`interrupted_by`; e.g. a
    Ray worker's task cancelled by a Ctrl-C that reached it, seen by the driver before its own
    ``KeyboardInterrupt``) stops the run as the driver's Ctrl-C does (:class:`Interrupted`, exit
    status 130 in the CLI), with no error entry for it: it did not fail, and ``--resume`` runs
    it again. ``interrupt_types``: how the executor reports an interrupted task.
    """
    if interrupted_by(exc, interrupt_types):
        raise Interrupted() from exc
    if on_error is None:
        raise exc
    on_error(task, exc)


def _sequential(tasks, on_error) -> Iterator[EpisodeResult]:
    for task in tasks:
        try:
            result = run_episode(task)
        except Exception as exc:  # noqa: BLE001 - reported, the run goes on
            _handle(task, exc, on_error)
            continue
        yield result


#: One BLAS/torch thread per worker (the Ray executor's workers call it too).
_init_worker = single_threaded


def _process_pool(tasks, workers, on_error) -> Iterator[EpisodeResult]:
    """At most ``2 * workers`` episodes in flight, so an interrupt has little to cancel.

    On any exit before the end (Ctrl-C, SIGTERM, the consumer stopping early) the workers are
    killed and the queued episodes cancelled at once, instead of ``ProcessPoolExecutor``'s
    default of waiting for every queued episode. Workers ignore SIGINT and die with this
    process (:func:`~agents.evaluation.interrupts.worker_init`).

    Every call into the pool is in a :func:`~agents.evaluation.interrupts.held_back` block: a
    signal landing in ``concurrent.futures`` code could leave a lock of a future taken, and the
    exit would wait forever for the pool's manager thread. So finished futures come through a
    ``SimpleQueue`` (their done-callbacks put them there, the signal handler puts ``None``),
    not ``concurrent.futures.wait``.
    """
    from concurrent.futures.process import BrokenProcessPool  # noqa: PLC0415

    done: queue.SimpleQueue = queue.SimpleQueue()  # finished futures; None: a signal came
    with held_back():
        pool = _new_pool(workers)
    pending = iter(tasks)
    futures: dict = {}
    finished = broken = False
    try:
        while True:
            with held_back(lambda: done.put(None)):  # an interrupt raises at the end of the block
                if broken:  # a worker died: its episodes failed (reported), the rest run in a new pool
                    pool.shutdown(wait=False)
                    pool, broken = _new_pool(workers), False
                pending, broken = _fill(pool, pending, futures, 2 * workers, done.put)
                if not futures:
                    if broken:
                        continue
                    break
                fut = done.get()
                if fut is None:
                    continue
                task, fut_pool = futures.pop(fut)
                exc = fut.exception()
                if exc is None:
                    result: EpisodeResult = fut.result()
            if isinstance(exc, BrokenProcessPool):
                _handle(task, exc, on_error)
                broken = broken or fut_pool is pool  # not again for the other episodes of a replaced pool
            elif isinstance(exc, Exception):  # reported, the run goes on
                _handle(task, exc, on_error)
            elif exc is not None:
                raise exc
            else:
                yield result
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            _stop_pool(pool)


def _fill(pool, pending: Iterator[EpisodeTask], futures: dict, in_flight: int,
          on_done: Callable) -> tuple[Iterator[EpisodeTask], bool]:
    """Submit episodes until ``in_flight`` are in ``futures`` (future -> (task, pool)).

    Returns the tasks still to submit and whether the pool turned out broken: a worker can die
    after the last result came and before this submit, and ``submit`` then raises
    ``BrokenProcessPool``; that task did not run, so it goes back in front of the others, for
    the next pool (the episodes the dead worker had are reported by their futures).
    """
    from concurrent.futures.process import BrokenProcessPool  # noqa: PLC0415

    while len(futures) < in_flight:
        task = next(pending, None)
        if task is None:
            break
        try:
            with sigint_blocked():  # submit starts the workers: they begin deaf to Ctrl-C
                fut = pool.submit(run_episode, task)
        except BrokenProcessPool:
            return itertools.chain([task], pending), True
        futures[fut] = task, pool
        fut.add_done_callback(on_done)
    return pending, False


def _new_pool(workers: int):
    import multiprocessing as mp  # noqa: PLC0415
    from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415

    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                               initializer=worker_init, initargs=(os.getpid(),))


def _stop_pool(pool) -> None:
    """Kill the pool's workers and cancel what is queued, without waiting for anything.

    ``ProcessPoolExecutor`` has no public way to stop running workers before Python 3.14
    (``kill_workers``); before that, its private ``_processes`` map is the only handle.

    Then this process closes its end of the results pipe, which only the workers write to:
    a worker killed while it sent a result (a large one - a trace - goes in pieces: a header,
    then the rest) leaves the pool's manager thread reading the rest, which never comes, and
    the exit of this process, which joins that thread, waits for ever. With every writing end
    closed, that read ends (end of file), and the thread with it.
    """
    with held_back():
        results = getattr(pool, "_result_queue", None)
        stop = getattr(pool, "kill_workers", None)
        if callable(stop):
            stop()
        else:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                try:
                    proc.kill()
                except (OSError, ValueError):
                    pass
        pool.shutdown(wait=False, cancel_futures=True)
        writer = getattr(results, "_writer", None)
        if writer is not None:
            writer.close()

