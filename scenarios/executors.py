"""Where Monte-Carlo runs execute: the runner's executor seam.

An executor maps a picklable function over tasks and yields the results *as they finish* (in any
order; each result carries its run index). :class:`SerialExecutor` runs them in this process;
:class:`ProcessExecutor` in a pool of spawned worker processes.

* **Ctrl-C.** CasADi catches an interrupt that arrives inside a solver and turns it into a failed
  solve, so a run could carry on and be saved as if nothing had happened. While the serial executor
  runs, a SIGINT handler records the interrupt and raises it again shortly after, until it surfaces
  in Python; a task that saw one is never returned. The process pool is stopped at once (pending
  tasks cancelled, workers terminated); runs in flight are lost, finished ones are already saved.
* **Orphans.** A worker exits as soon as its parent dies (``kill -9`` of the parent leaves no
  orphans: ``PR_SET_PDEATHSIG`` on Linux, and a watchdog thread everywhere).
* A worker that dies (killed, out of memory) is a :class:`WorkerDied` error, not a traceback.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool


class WorkerDied(RuntimeError):
    """A worker process ended without returning its task's result."""


class _Interrupts:
    """While active (main thread only): SIGINT sets :attr:`seen` and is re-raised every 0.2 s until
    it escapes the C code that swallowed it."""

    def __init__(self):
        self.seen = False
        self._armed = False

    def _resend(self):
        if self._armed:
            os.kill(os.getpid(), signal.SIGINT)

    def _handler(self, signum, frame):
        self.seen = True
        threading.Timer(0.2, self._resend).start()
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def active(self):
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = signal.signal(signal.SIGINT, self._handler)
        self._armed = True
        try:
            yield self
        finally:
            self._armed = False
            signal.signal(signal.SIGINT, previous)

    def check(self):
        """Raise KeyboardInterrupt if an interrupt arrived (even one that was swallowed)."""
        if self.seen:
            raise KeyboardInterrupt


class SerialExecutor:
    """Run the tasks one after another in this process."""

    workers = 1

    def map(self, fn: Callable, tasks: Iterable) -> Iterator:
        with _Interrupts().active() as interrupts:
            for task in tasks:
                result = fn(task)
                interrupts.check()  # a result computed across a Ctrl-C is not trusted
                yield result


def _exit_with_parent(parent: int) -> None:
    """Worker initializer: end this process when ``parent`` is gone."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before we got here
        os._exit(1)

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the workers now (Python < 3.14 has no public call)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # shutdown forgets them
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()


class ProcessExecutor:
    """Run the tasks on ``workers`` spawned processes (results as they finish)."""

    def __init__(self, workers: int):
        if int(workers) != workers or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers = int(workers)

    def map(self, fn: Callable, tasks: Iterable) -> Iterator:
        tasks = list(tasks)
        if not tasks:
            return
        pool = ProcessPoolExecutor(
            max_workers=min(self.workers, len(tasks)),
            mp_context=mp.get_context("spawn"),
            initializer=_exit_with_parent,
            initargs=(os.getpid(),),
        )
        try:
            pending = {pool.submit(fn, t) for t in tasks}
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        raise WorkerDied(
                            "a worker process died without finishing its run (killed, or out of memory?)"
                        ) from None
                    yield result
        except BaseException:  # an error, Ctrl-C, or the consumer stopped early
            _stop(pool)
            raise
        pool.shutdown(wait=True)


def make_executor(workers: int):
    """Serial for one worker, a process pool for more."""
    return SerialExecutor() if workers == 1 else ProcessExecutor(workers)
