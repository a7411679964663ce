"""Local worker processes of a study (``sweep --jobs``, ``ensemble --jobs``).

:func:`run_in_processes` runs tasks in a ``ProcessPoolExecutor`` and hands each result
to the caller as it arrives, so finished work is recorded at once.  On top of the
executor it makes three promises:

* a worker that dies (killed, out of memory) does not end the study: the pool is made
  again and the tasks not yet finished are submitted again, up to
  :data:`POOL_RESTARTS` times; then :class:`WorkersDied` (one line, exit 1);
* SIGTERM to the driver is handled like Ctrl-C: the results that arrived are kept, the
  workers are terminated at once rather than awaited, and :class:`StudyInterrupted`
  says so (exit 128 + the signal).  The workers ignore SIGINT (Ctrl-C in a terminal
  reaches the whole process group: the driver alone decides) and die quietly of SIGTERM;
  they are started with both signals blocked, so that none arrives before they have
  set this up;
* a worker whose driver is gone (killed with SIGKILL) exits within
  :data:`ORPHAN_POLL_S` seconds instead of running on, then blocking forever.
"""
from __future__ import annotations

import contextlib
import os
import signal
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Sequence

from ..progress import RunInterrupted

__all__ = ["run_in_processes", "WorkersDied", "StudyInterrupted", "POOL_RESTARTS"]

#: how many times a pool whose worker died is made again before the study stops
POOL_RESTARTS = 3
#: how often a worker checks that its driver is alive, s
ORPHAN_POLL_S = 1.0


class WorkersDied(RuntimeError):
    """Worker processes kept dying: the study stopped, its finished work kept."""


class StudyInterrupted(RunInterrupted):
    """SIGINT or SIGTERM stopped a study; ``message`` says what was kept."""


#: the signals a worker leaves to its driver (SIGINT) or dies of quietly (SIGTERM)
_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _start_worker(parent: int) -> None:
    """A worker's initializer: SIGINT ignored, SIGTERM at its default (the handlers a
    forked worker inherits from its driver would print a traceback), then both unblocked
    (the driver blocked them while it started the worker); exit when the driver is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)
    _watch_parent(parent)


@contextlib.contextmanager
def _signals_blocked():
    """SIGINT and SIGTERM held back while it lasts (a worker forked meanwhile starts with
    them blocked); one that came meanwhile is delivered at its end."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _watch_parent(parent: int) -> None:
    """In a worker: exit when the driver that started it is gone."""
    def watch():
        while True:
            threading.Event().wait(ORPHAN_POLL_S)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="filament-parent-watch").start()


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop the pool's workers now (a running task is not waited for)."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in processes:
        with contextlib.suppress(Exception):
            p.join(timeout=5)


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM raises KeyboardInterrupt in the driver (main thread only) while it lasts."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []

    def handler(signum, frame):
        received.append(signum)
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield received
    finally:
        signal.signal(signal.SIGTERM, old)


def run_in_processes(fn: Callable, tasks: Sequence[tuple], jobs: int,
                     on_result: Callable[[int, object], None], *, what: str = "tasks") -> None:
    """Run ``fn(*tasks[i])`` in ``jobs`` processes; ``on_result(i, result)`` in this
    process as each finishes.  An exception raised by ``fn`` propagates (the study's
    tasks catch their own); see the module doc for dead workers and signals."""
    pending = dict(enumerate(tasks))
    restarts = 0
    with _sigterm_as_interrupt() as received:
        while pending:
            pool = ProcessPoolExecutor(max_workers=jobs, initializer=_start_worker,
                                       initargs=(os.getpid(),))
            futs = {}
            try:
                with _signals_blocked():    # the workers are forked as the tasks are submitted
                    futs = {pool.submit(fn, *args): i for i, args in pending.items()}
                waiting = set(futs)
                while waiting:
                    done, waiting = wait(waiting, return_when=FIRST_COMPLETED)
                    for f in done:
                        if f.cancelled():
                            continue
                        try:
                            result = f.result()
                        except BrokenProcessPool:
                            continue          # this task runs again in a new pool
                        i = futs[f]
                        on_result(i, result)
                        pending.pop(i, None)
                    if any(isinstance(f.exception(), BrokenProcessPool) for f in done
                           if not f.cancelled()):
                        break
            except KeyboardInterrupt:
                # keep what finished meanwhile, then stop the workers at once
                for f, i in futs.items():
                    if i in pending and f.done() and not f.cancelled() and f.exception() is None:
                        on_result(i, f.result())
                        pending.pop(i, None)
                _terminate(pool)
                signum = received[0] if received else signal.SIGINT
                raise StudyInterrupted(signum, None) from None
            except BaseException:
                _terminate(pool)
                raise
            pool.shutdown(wait=True)
            if pending:
                restarts += 1
                if restarts > POOL_RESTARTS:
                    raise WorkersDied(
                        f"a worker process died {restarts} times (killed, or out of memory) with "
                        f"{len(pending)} {what} left; the finished ones are kept")

