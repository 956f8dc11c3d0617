"""Where Monte-Carlo runs execute: the runner's executor seam.

An executor maps a picklable function over tasks and yields the results *as they finish* (in any
order; each result carries its run index). :class:`SerialExecutor` runs them in this process;
:class:`ProcessExecutor` in a pool of spawned worker processes, each of which exits as soon as its
parent dies (``kill -9`` of the parent leaves no orphans: ``PR_SET_PDEATHSIG`` on Linux, and a
watchdog thread everywhere).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait


class SerialExecutor:
    """Run the tasks one after another in this process."""

    workers = 1

    def map(self, fn: Callable, tasks: Iterable) -> Iterator:
        for task in tasks:
            yield fn(task)


def _exit_with_parent(parent: int) -> None:
    """Worker initializer: end this process when ``parent`` is gone."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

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
        with ProcessPoolExecutor(
            max_workers=min(self.workers, len(tasks)),
            mp_context=mp.get_context("spawn"),
            initializer=_exit_with_parent,
            initargs=(os.getpid(),),
        ) as pool:
            pending = {pool.submit(fn, t) for t in tasks}
            try:
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        yield fut.result()
            finally:
                for fut in pending:
                    fut.cancel()


def make_executor(workers: int):
    """Serial for one worker, a process pool for more."""
    return SerialExecutor() if workers == 1 else ProcessExecutor(workers)
