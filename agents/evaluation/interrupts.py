"""Clean stops: Ctrl-C / SIGTERM handling of a run and workers that die with their parent.

* :func:`stop_on_signals` (used by ``av-mpc evaluate`` around the set-up of the results
  folder, the episode loop and the report): the first SIGINT or SIGTERM raises
  :class:`Interrupted` (a ``KeyboardInterrupt``) in the main thread, so the executor cancels
  queued episodes, stops its workers and the CLI keeps every finished row and says which
  command finishes the run; a second signal while that happens ends the process at once
  (``os._exit(130)``) after killing the worker processes it knows of.
* :func:`held_back`: a block of the main thread the :class:`Interrupted` must not leave half-way
  - code of :mod:`concurrent.futures` that holds a lock its manager thread needs - gets it at
  its end instead (and a wait in the block is ended at once).
* :func:`interrupted_by`: whether a failed episode failed *because* it was interrupted (a
  ``KeyboardInterrupt`` in a worker, reported back wrapped, or caught and re-raised as another
  exception by library code). The executors treat such a failure as an interrupt of the run,
  never as an episode error: recorded, it would be a bogus ``errors.jsonl`` entry and the run
  would go on as if nothing had happened - the Ctrl-C lost.
* :func:`worker_init` (the process-pool initializer): a worker ignores SIGINT (Ctrl-C in a
  terminal reaches the whole process group; the parent decides how to stop) and starts
  :func:`watch_parent`, a daemon thread that ends the worker within ``PARENT_POLL_S`` once its
  parent is gone - also after ``kill -9`` of the parent, which no signal handler sees. The
  check is ``os.getppid()``: an orphan is re-parented (to PID 1 or a subreaper), so its parent
  PID changes.
* :func:`sigint_blocked`: the main thread's SIGINT blocked while it starts worker processes.
  A child inherits the signal mask across ``fork`` and ``exec``, so a Ctrl-C in the seconds a
  spawned worker takes to import before :func:`worker_init` runs stays pending in it, and
  :func:`worker_init`'s ``SIG_IGN`` discards it; without this the worker died with a
  ``KeyboardInterrupt`` traceback printed half-way into the terminal. The parent loses
  nothing: a process-directed signal goes to one of its threads that does not block it, and
  Python runs the handler in the main thread as always.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

#: How often a worker checks that its parent is alive [s].
PARENT_POLL_S = 0.5
#: Exit status after an interrupt (128 + SIGINT), the shell convention.
EXIT_INTERRUPTED = 130


class Interrupted(KeyboardInterrupt):
    """The run was stopped by SIGINT or SIGTERM (``signal_name`` says which)."""

    def __init__(self, signal_name: str = "SIGINT") -> None:
        super().__init__(signal_name)
        self.signal_name = signal_name


def interrupted_by(exc: BaseException, interrupt_types: tuple[type[BaseException], ...] = ()) -> bool:
    """Whether ``exc`` comes from an interrupt rather than from the episode itself.

    True if ``exc`` or an exception it was raised from or while handling (``__cause__``,
    ``__context__``, or the ``cause`` attribute a wrapper such as Ray's ``RayTaskError`` keeps)
    is a ``KeyboardInterrupt`` or one of ``interrupt_types`` (how an executor reports an
    interrupted or cancelled task, e.g. Ray's ``TaskCancelledError``). An episode's own error
    (a ``ValueError`` of a bad config, a solver failure) has none of them in its chain.
    """
    seen: set[int] = set()
    todo: list[BaseException] = [exc]
    while todo:
        err = todo.pop()
        if id(err) in seen:  # chains can be cycles
            continue
        seen.add(id(err))
        if isinstance(err, (KeyboardInterrupt, *interrupt_types)):
            return True
        linked = (err.__cause__, err.__context__, getattr(err, "cause", None))
        todo += [e for e in linked if isinstance(e, BaseException)]
    return False


def kill_children() -> None:
    """SIGKILL every live child process started by :mod:`multiprocessing` (no join)."""
    import multiprocessing  # noqa: PLC0415

    for child in multiprocessing.active_children():
        try:
            child.kill()
        except (OSError, ValueError):  # already gone or closed
            pass


#: The signal the last :func:`stop_on_signals` block received (None: none yet).
_received: str | None = None


def interrupt_name(exc: KeyboardInterrupt) -> str:
    """Which signal stopped the run: the :class:`Interrupted`'s own, else the one
    :func:`stop_on_signals` received, else SIGINT (a Ctrl-C outside such a block).

    Why not the exception alone: library code may turn the :class:`Interrupted` into a plain
    ``KeyboardInterrupt`` (Ray does during ``ray.wait``), and a SIGTERM was reported as SIGINT.
    """
    return getattr(exc, "signal_name", None) or _received or "SIGINT"


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """First SIGINT/SIGTERM -> :class:`Interrupted`; a second one -> immediate exit.

    Only in the main thread (signal handlers can only be installed there); elsewhere a no-op.
    The previous handlers are restored when the block ends normally or by another exception;
    after an interrupt the immediate-exit handler stays, since the process is on its way out
    (a second Ctrl-C during the clean-up must still end it at once).
    """
    global _received
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received = None
    signals = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.getsignal(s) for s in signals}

    def hard_exit(signum, frame) -> None:
        kill_children()
        os.write(2, b"\nsecond interrupt: exiting now\n")
        os._exit(EXIT_INTERRUPTED)

    def first(signum, frame) -> None:
        global _received, _held
        for s in signals:
            signal.signal(s, hard_exit)
        _received = signal.Signals(signum).name
        if _holding is not None:  # in a held_back() block: it raises at its end
            _held = _received
            _holding()
            return
        raise Interrupted(_received)

    for s in signals:
        signal.signal(s, first)
    try:
        yield
    finally:
        if signal.getsignal(signal.SIGINT) is first:  # not interrupted
            for s, handler in previous.items():
                signal.signal(s, handler)


#: While the main thread is in a :func:`held_back` block: its ``wake`` (None: not in one).
_holding: Callable[[], None] | None = None
#: The signal a :func:`held_back` block holds back (None: none).
_held: str | None = None


def _no_wait() -> None:
    pass


@contextmanager
def held_back(wake: Callable[[], None] = _no_wait) -> Iterator[None]:
    """The :class:`Interrupted` of a :func:`stop_on_signals` block raised at the end of this
    block, not where the signal lands in it; ``wake()`` (called by the signal handler) ends a
    wait of the block, e.g. by putting a token into the queue it waits on (a ``SimpleQueue``:
    its ``put`` may be called from a signal handler).

    Why: Python runs a signal handler between any two bytecodes of the main thread, also inside
    :mod:`concurrent.futures`, whose ``Future`` locks (``threading.Condition``, taken in Python
    code) and whose queue locks its manager thread needs too. An exception raised just after
    such a lock was taken leaves it taken for good: the manager thread then blocks when it marks
    the killed workers' episodes failed, and the exit, which joins that thread, never comes (the
    test of a SIGTERM of a ``--workers 2`` run hung once). Outside a :func:`stop_on_signals`
    block, or in another thread, the block changes nothing; a second signal still ends the
    process at once.
    """
    global _holding, _held
    if _holding is not None or threading.current_thread() is not threading.main_thread():
        yield
        return
    _held, _holding = None, wake
    try:
        yield
    finally:
        _holding = None  # first: a signal from here on raises at once
        held, _held = _held, None
        if held is not None:
            raise Interrupted(held)


def watch_parent(parent_pid: int, poll_s: float = PARENT_POLL_S) -> threading.Thread:
    """Start a daemon thread that ends this process (``os._exit(1)``) once ``parent_pid`` is
    no longer its parent."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    thread = threading.Thread(target=watch, name="parent-watch", daemon=True)
    thread.start()
    return thread


@contextmanager
def sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in the calling thread within the block (where ``pthread_sigmask``
    exists; elsewhere nothing changes): processes started in it begin with SIGINT blocked."""
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None:
        yield
        return
    previous = mask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if signal.SIGINT not in previous:
            mask(signal.SIG_UNBLOCK, {signal.SIGINT})


def worker_init(parent_pid: int) -> None:
    """Initializer of a process-pool worker: ignore Ctrl-C, die with the parent, one thread.

    SIGINT is ignored first and unblocked after (a worker starts with it blocked, see
    :func:`sigint_blocked`): a Ctrl-C that came while the worker was starting is discarded.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    watch_parent(parent_pid)
    single_threaded()


def single_threaded() -> None:
    """One BLAS/torch thread per worker process: the workers are the parallelism."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch  # noqa: PLC0415

        torch.set_num_threads(1)
    except ImportError:
        pass
