"""Progress inside a unit of work: how far the runs a worker steps together have come.

A run of the closed loop is thousands of steps (a 10^6-step run is hours), so a bar that moves
only when a run finishes sits at 0 for minutes. The experiment's loop calls :func:`advance` after
each step; inside a unit of work (:func:`unit`, opened by the runner around each call), at most
every :data:`INTERVAL` seconds, the fraction done is handed to the unit's *reporter*, which carries
it to the process that draws the bar:

* :class:`Here`: the unit runs in the bar's own process (the serial executor): a direct call;
* :class:`PoolQueue`: a worker of a process pool: the queue the pool's initializer gave the worker;
* :class:`DaskTopic`: a Dask worker: an event on a topic the client subscribes to.

The executor that runs a unit chooses its reporter (``executor.reporter()``) and hands the
fractions to ``on_progress(unit key, fraction)`` in the main thread. Progress never changes what a
run computes: outside a unit (a test, a library call), :func:`advance` does nothing.
"""

from __future__ import annotations

import contextlib
import threading
import time

#: Seconds between two reports of one unit (the last step is always reported).
INTERVAL = 0.5

_local = threading.local()
#: The queue a process-pool worker reports into (set by the pool's initializer).
_pool_queue = None
#: Where :class:`Here` reports go: ``on_progress`` of the serial executor's running ``map``.
_here_sink = None


class Here:
    """Reports of a unit computed in the bar's own process."""

    def send(self, key, fraction: float) -> None:
        if _here_sink is not None:
            _here_sink(key, fraction)


class PoolQueue:
    """Reports of a unit computed by a process-pool worker, into the queue its pool gave it."""

    def send(self, key, fraction: float) -> None:
        if _pool_queue is not None:
            with contextlib.suppress(Exception):  # a full or closed queue loses a report, no more
                _pool_queue.put_nowait((key, fraction))


class DaskTopic:
    """Reports of a unit computed on a Dask worker, as events of ``topic``."""

    def __init__(self, topic: str):
        self.topic = topic

    def send(self, key, fraction: float) -> None:
        with contextlib.suppress(Exception):  # not on a worker, or the worker is closing
            from distributed import get_worker

            get_worker().log_event(self.topic, {"key": key, "fraction": fraction})


def set_pool_queue(queue) -> None:
    """Process-pool worker initializer's part: the queue this worker's reports go to."""
    global _pool_queue
    _pool_queue = queue


@contextlib.contextmanager
def here(sink):
    """While active, :class:`Here` reports go to ``sink(key, fraction)``."""
    global _here_sink
    previous, _here_sink = _here_sink, sink
    try:
        yield
    finally:
        _here_sink = previous


@contextlib.contextmanager
def unit(reporter, key):
    """Within, :func:`advance` reports to ``reporter`` (``None``: nowhere) under ``key``."""
    previous = getattr(_local, "state", None)
    _local.state = None if reporter is None else [reporter, key, -float("inf")]
    try:
        yield
    finally:
        _local.state = previous


def advance(done: int, total: int) -> None:
    """``done`` of ``total`` steps of the current unit are finished (every run of it together)."""
    state = getattr(_local, "state", None)
    if state is None or total <= 0:
        return
    now = time.monotonic()
    if done < total and now - state[2] < INTERVAL:
        return
    state[2] = now
    state[0].send(state[1], min(1.0, done / total))
