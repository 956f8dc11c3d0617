"""Where Monte-Carlo runs execute: the runner's executor seam.

An executor maps a picklable function over tasks and yields the results *as they finish* (in any
order; each result carries its task index). :class:`SerialExecutor` runs them in this process;
:class:`ProcessExecutor` in a pool of spawned worker processes; :class:`DaskExecutor` on a
``dask.distributed`` cluster (the ``dask`` extra), an existing one at a scheduler address or a local
one it starts. Executors are context managers: a Dask cluster started for a batch is closed after it.
Results never depend on the executor: a run's seed is a function of its index only, and a worker's
cached solvers carry no state from one run to the next.

* **Ctrl-C.** CasADi catches an interrupt that arrives inside a solver and turns it into a failed
  solve, so a run could carry on and be saved as if nothing had happened. While the serial executor
  runs, a SIGINT handler records the interrupt and raises it again shortly after, until it surfaces
  in Python; a task that saw one is never returned. The process pool is stopped at once (pending
  tasks cancelled, workers terminated); runs in flight are lost, finished ones are already saved.
  A local Dask cluster's worker processes start with SIGINT blocked (a Ctrl-C in a terminal reaches
  every process of its foreground job): the client cancels the tasks and stops them within a second,
  and the cluster logs nothing (a task's error or a lost worker reaches the client anyway).
* **Orphans.** A worker exits as soon as its parent dies (``kill -9`` of the parent leaves no
  orphans: ``PR_SET_PDEATHSIG`` on Linux, and a watchdog thread everywhere).
* A worker that dies (killed, out of memory) is a :class:`WorkerDied` error, not a traceback. Dask
  first gives a lost worker's task to another worker (three times), so a sweep survives a lost
  machine; only the task that keeps killing its workers is an error.
* **Local workers** are at most :data:`MAX_WORKERS_PER_CPU` per CPU this process may use: a run keeps
  one core busy, so more gain nothing, and a mistyped count must not spawn thousands of processes.
* **A scheduler address** is checked before anything runs (``tcp://HOST:PORT``, ``tls://``, ``ws://``,
  ``wss://``, or ``HOST:PORT``); then the peer is asked who it is in Dask's own protocol, within the
  executor's ``timeout``. Nothing listening, something else answering (a web server, garbage),
  nothing answering, or a worker and not a scheduler: each is one :class:`ExecutorError` line. Every
  later call that could block on the cluster (joining it, listing or checking its workers, cancelling,
  closing) is bounded too.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing as mp
import os
import queue
import re
import shlex
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from scenarios import progress

#: Seconds between two looks at the workers' progress reports while waiting for results.
POLL_S = 0.25
#: How long stopping a pool waits for its manager thread to finish tidying up (s).
MANAGER_JOIN_S = 10.0


class WorkerDied(RuntimeError):
    """A worker process ended without returning its task's result."""


class ExecutorError(RuntimeError):
    """An executor cannot be used as asked (a missing extra, an unreachable scheduler, workers that
    run other code); the message names the option."""


#: Most worker processes of this machine per CPU this process may use (``--workers``): a run keeps one
#: core busy, so a pool or local cluster larger than the CPUs only shares them out; 4 per CPU leaves
#: room to oversubscribe and still refuses a count that would spawn thousands of processes.
MAX_WORKERS_PER_CPU = 4


def cpus() -> int:
    """The CPUs this process may run on (its affinity where the system tells it)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def max_workers() -> int:
    """The most local worker processes ``--workers`` may ask for on this machine."""
    return MAX_WORKERS_PER_CPU * cpus()


def _worker_count(workers) -> int:
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    limit = max_workers()
    if workers > limit:
        raise ExecutorError(
            f"--workers {workers}: must be 1 to {limit} on this machine ({MAX_WORKERS_PER_CPU} worker "
            f"processes per CPU, {cpus()} CPUs); a run keeps a core busy, so more workers gain nothing"
        )
    return int(workers)


class _Context:
    """Executors are context managers; only the Dask one holds anything to release. ``batch``: how many
    runs of one scenario a worker steps together (``None``: the runner's choice, see
    :func:`scenarios.runner.batch_size`)."""

    batch: int | None = None

    def slots(self) -> int:
        """How many tasks run at once (what an automatic batch size divides the runs by)."""
        return self.workers

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        pass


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


class SerialExecutor(_Context):
    """Run the tasks one after another in this process."""

    workers = 1

    def reporter(self):
        """How a task reports its progress (:mod:`scenarios.progress`): a direct call."""
        return progress.Here()

    def map(self, fn: Callable, tasks: Iterable, on_progress=None) -> Iterator:
        with _Interrupts().active() as interrupts, progress.here(on_progress):
            for task in tasks:
                result = fn(task)
                interrupts.check()  # a result computed across a Ctrl-C is not trusted
                yield result


def _pool_worker(parent: int, reports) -> None:
    """Process-pool worker initializer: end with ``parent``; report progress into ``reports``."""
    _exit_with_parent(parent)
    progress.set_pool_queue(reports)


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
    """Cancel what has not started and end the workers now (Python < 3.14 has no public call).

    Then wait for the pool's manager thread: after a worker died it is still closing the pool's
    wake-up pipe, and the interpreter's exit hook writes to that pipe unguarded (CPython < 3.12), a
    race that ends the process with a second traceback after our one-line error."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # shutdown forgets them
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    if manager is not None and manager is not threading.current_thread():
        manager.join(timeout=MANAGER_JOIN_S)


class ProcessExecutor(_Context):
    """Run the tasks on ``workers`` spawned processes (results as they finish). Used as a context
    manager, the pool is spawned once for the whole block (its workers keep their solvers from one
    batch to the next); otherwise once per :meth:`map`."""

    def __init__(self, workers: int):
        self.workers = _worker_count(workers)
        self._keep = False
        self._pool: ProcessPoolExecutor | None = None
        self._queue = None

    def __enter__(self):
        self._keep = True
        return self

    def reporter(self):
        """How a task reports its progress (:mod:`scenarios.progress`): the pool's queue."""
        return progress.PoolQueue()

    def _get_pool(self, n_tasks: int) -> ProcessPoolExecutor:
        if self._pool is None:
            context = mp.get_context("spawn")
            self._queue = context.Queue()
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers if self._keep else min(self.workers, n_tasks),
                mp_context=context,
                initializer=_pool_worker,
                initargs=(os.getpid(), self._queue),
            )
        return self._pool

    def _drain(self, on_progress) -> None:
        """Hand the workers' progress reports that have arrived to ``on_progress``."""
        while self._queue is not None:
            try:
                key, fraction = self._queue.get_nowait()
            except (queue.Empty, OSError, ValueError, EOFError):
                return
            if on_progress is not None:
                on_progress(key, fraction)

    def map(self, fn: Callable, tasks: Iterable, on_progress=None) -> Iterator:
        tasks = list(tasks)
        if not tasks:
            return
        pool = self._get_pool(len(tasks))
        try:
            pending = {pool.submit(fn, t) for t in tasks}
            while pending:
                finished, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
                self._drain(on_progress)
                for fut in finished:
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        raise WorkerDied(
                            "a worker process died without finishing its run (killed, or out of memory?)"
                        ) from None
                    yield result
        except BaseException:  # an error, Ctrl-C, or the consumer stopped early
            self._pool = None
            _stop(pool)
            if self._queue is not None:
                self._queue.close()
                self._queue = None
            raise
        if not self._keep:
            self.close()

    def close(self) -> None:
        self._keep = False
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._queue is not None:
            self._queue.close()
            self._queue = None


def _drain_events(reports: queue.SimpleQueue, on_progress) -> None:
    """Hand the Dask workers' progress events that have arrived to ``on_progress``."""
    while True:
        try:
            event = reports.get_nowait()
        except queue.Empty:
            return
        if on_progress is not None and isinstance(event, dict):
            on_progress(event.get("key"), float(event.get("fraction", 0.0)))


def _exit_with_client_plugin(pid: int):
    """A worker plugin for a local cluster: its worker processes end when the client process is gone,
    and ignore Ctrl-C (the client stops them)."""
    import distributed

    class ExitWithClient(distributed.WorkerPlugin):
        name = "cooptrack-exit-with-client"

        def setup(self, worker):
            _exit_with_parent(pid)
            if threading.current_thread() is threading.main_thread():  # Ctrl-C is the client's
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return ExitWithClient()


#: The protocols of a scheduler's address: distributed's comms that reach another process.
SCHEMES = ("tcp", "tls", "ws", "wss")
_HOST = r"(?:\[[0-9A-Za-z:.%]+\]|[A-Za-z0-9][A-Za-z0-9._-]*)"
_DASK_ADDRESS = (
    "a Dask scheduler's address is tcp://HOST:PORT (8786 by default), as `dask scheduler` prints it"
)


def _option(scheduler: str) -> str:
    return f"--scheduler {shlex.quote(scheduler)}"


def scheduler_address(scheduler: str) -> str:
    """The address ``--scheduler`` names, in full (``tcp://`` if it gives no protocol), or an
    :class:`ExecutorError` saying what is wrong with it."""
    option = _option(scheduler)
    scheme, sep, location = scheduler.partition("://")
    if not sep:
        scheme, location = "tcp", scheduler
    if scheme.lower() in ("http", "https"):
        host = re.match(rf"{_HOST}", location)
        guess = f" (tcp://{host[0]}:8786?)" if host else ""
        raise ExecutorError(f"{option}: a web address (the dashboard's?); {_DASK_ADDRESS}{guess}")
    if scheme.lower() not in SCHEMES:
        raise ExecutorError(
            f"{option}: not a protocol of a Dask scheduler ({', '.join(f'{s}://' for s in SCHEMES)}); "
            f"{_DASK_ADDRESS}"
        )
    if re.fullmatch(_HOST, location):
        raise ExecutorError(f"{option}: no port; {_DASK_ADDRESS}")
    match = re.fullmatch(rf"{_HOST}:([0-9]{{1,5}})", location)
    if not match or not 0 < int(match[1]) < 65536:
        raise ExecutorError(f"{option}: not HOST:PORT; {_DASK_ADDRESS}")
    return f"{scheme.lower()}://{location}"


#: What must match between the client and every worker for results to be the same.
MATCHING = ("cooptrack", "casadi", "numpy", "scipy", "python")
#: Longest a local cluster may take to start (about 10 s for two workers on a busy 2-core machine).
START_S = 120.0
#: How long a local worker busy with a run is given to stop, when its cluster closes, before it is
#: killed.
QUICK_STOP_S = 0.5
#: Longest wait for a scheduler's first worker to join, and for its workers to answer (a worker
#: imports CasADi before it answers).
WORKERS_S = 60.0
#: How long each step of connecting to a scheduler may take by default (s; ``--scheduler-timeout``).
CONNECT_S = 10.0


class _TimedOut(Exception):
    """A :func:`_bounded` call that did not return in time."""


def _bounded(fn: Callable, seconds: float, late: Callable | None = None):
    """``fn()``, in a daemon thread waited for at most ``seconds`` (then :class:`_TimedOut`). The wait
    is interruptible: Ctrl-C raises at once. If the wait ends first (timed out or interrupted), what
    ``fn`` returns is handed to ``late`` (to close it) instead of being lost; the thread is otherwise
    left to finish, or to die with the process.

    The thread blocks SIGINT, and so do the threads it starts and the processes those spawn (a signal
    mask is inherited): Ctrl-C goes to this process's main thread only."""
    outcome: dict = {}
    lock = threading.Lock()
    done = threading.Event()

    def run():
        if hasattr(signal, "pthread_sigmask"):
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        result = error = None
        try:
            result = fn()
        except BaseException as e:  # handed to the waiting thread
            error = e
        with lock:
            outcome.update(result=result, error=error)
            done.set()
            abandoned = outcome.get("abandoned", False)
        if abandoned and error is None and late is not None:
            late(result)

    threading.Thread(target=run, daemon=True, name="cooptrack-dask-call").start()
    interrupted = True
    try:
        done.wait(seconds)
        interrupted = False
    finally:
        with lock:
            finished = done.is_set()
            outcome["abandoned"] = not finished
        if interrupted and finished and outcome["error"] is None and late is not None:
            threading.Thread(target=late, args=(outcome["result"],), daemon=True).start()
    if not finished:
        raise _TimedOut
    if outcome["error"] is not None:
        raise outcome["error"]
    return outcome["result"]


async def _stop_nannies(nannies) -> None:
    await asyncio.gather(*(nanny.close(timeout=QUICK_STOP_S) for nanny in nannies))


def _close_quietly(*things, timeout: float = 10.0) -> None:
    """Close Dask clients and clusters, in this order, whatever state they are in. A local cluster's
    workers are stopped at once (Dask gives a busy worker 4 s to finish first): its runs in flight
    are lost either way."""
    from distributed import SpecCluster

    for thing in things:
        if isinstance(thing, SpecCluster):  # a LocalCluster: its nannies
            with contextlib.suppress(Exception):
                thing.sync(_stop_nannies, list(thing.workers.values()), callback_timeout=timeout)
    for thing in things:
        if thing is not None:
            with contextlib.suppress(Exception):
                thing.close(timeout=timeout)


async def _identity(address: str, timeout: float, connection_args: dict) -> object:
    """What the Dask server at ``address`` says it is (its ``identity``), asked as
    :class:`distributed.core.rpc` asks: Dask's handshake, then ``{"op": "identity"}``."""
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout, **connection_args)
    try:
        await comm.write({"op": "identity", "reply": True, "close": True})
        return await comm.read()
    finally:
        comm.abort()


def _unreachable(address: str, timeout: float) -> str | None:
    """Why a TCP connection to ``address`` fails, in a few words (Dask's connect only says it timed
    out, having retried), or ``None`` if one can be made."""
    host, _, port = address.partition("://")[2].rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except ConnectionRefusedError:
        return "connection refused: nothing listens on that port"
    except socket.gaierror as e:
        return f"unknown host {host}: {e.strerror}"
    except TimeoutError:
        return f"no answer within {timeout:g} s: the host is down or a firewall drops the connection"
    except OSError as e:
        return e.strerror or _one_line(e)
    return None


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text[:200]}" if text else type(e).__name__


class DaskExecutor(_Context):
    """Run the tasks on a ``dask.distributed`` cluster: the one at ``scheduler`` (``tcp://host:8786``),
    or, without an address, a local cluster of ``workers`` processes of one thread each, started at the
    first batch and closed with the executor. Results are yielded as they arrive; every worker must
    run the same cooptrack, CasADi, numpy, scipy and Python as this process (checked on connecting).

    ``timeout`` bounds each step of connecting to a scheduler: the connection (``timeout`` s), Dask's
    handshake and the scheduler's first answer (``timeout`` s more; ``None``: :data:`CONNECT_S`);
    waiting for workers takes up to :data:`WORKERS_S`."""

    def __init__(
        self, workers: int | None = None, scheduler: str | None = None, timeout: float | None = None
    ):
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ExecutorError(
                "--executor dask needs dask.distributed: pip install 'cooptrack[dask]'"
            ) from None
        self.scheduler = scheduler
        self._topic = f"cooptrack-progress-{os.getpid()}-{id(self):x}"
        self._address = None if scheduler is None else scheduler_address(scheduler)
        self.workers = 1 if workers is None else _worker_count(workers)
        self.timeout = CONNECT_S if timeout is None else timeout
        self._client = self._cluster = None

    def _connect(self):
        import distributed

        if self._client is not None:
            return self._client
        if self.scheduler is None:
            try:  # in a thread blocking SIGINT: the worker processes it spawns inherit the block
                self._cluster, self._client = _bounded(
                    self._start_local, START_S, late=lambda started: _close_quietly(*reversed(started))
                )
            except _TimedOut:
                raise ExecutorError(
                    f"--executor dask: a local cluster of {self.workers} workers did not start within "
                    f"{START_S:g} s"
                ) from None
        else:
            self._check_scheduler()
            self._client = self._ask(
                "accept this client",
                lambda: distributed.Client(self._address, timeout=self.timeout),
                3 * self.timeout,
                late=_close_quietly,
            )
            self._check_workers()
        return self._client

    def _start_local(self):
        """The local cluster and its client. Called in a :func:`_bounded` thread, which blocks SIGINT;
        the worker processes spawned from the threads it starts inherit the block, so Ctrl-C reaches
        the client only, which stops them."""
        import distributed

        if hasattr(signal, "pthread_sigmask"):
            from multiprocessing import resource_tracker

            resource_tracker.ensure_running()  # starting it unblocks SIGINT in its caller: do it first
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        cluster = distributed.LocalCluster(
            n_workers=self.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            # its logs (here and in the workers) are noise: what matters reaches the client as a
            # task's error or a lost worker, and stopping the cluster (Ctrl-C) logs errors
            silence_logs=logging.CRITICAL,
        )
        client = distributed.Client(cluster)
        client.register_plugin(_exit_with_client_plugin(os.getpid()))
        return cluster, client

    def _check_scheduler(self) -> None:
        """An :class:`ExecutorError` unless a Dask scheduler answers at the address within the
        timeout (what else listens there, if anything, is said)."""
        from distributed.comm import CommClosedError
        from distributed.security import Security

        option, t = _option(self.scheduler), self.timeout
        args = Security().get_connection_args("client")
        if self._address.startswith("tls://") and args.get("ssl_context") is None:
            raise ExecutorError(
                f"{option}: a TLS address, and Dask's configuration gives this client no certificate "
                "(distributed.comm.tls.ca-file and distributed.comm.tls.client.cert)"
            )
        try:  # the outer bound: a host name whose look-up hangs
            reply = _bounded(
                lambda: asyncio.run(asyncio.wait_for(_identity(self._address, t, args), 2 * t)), 2 * t + 5
            )
        except _TimedOut:
            raise ExecutorError(f"{option}: cannot connect (no answer within {2 * t + 5:g} s)") from None
        except TimeoutError:  # connected (connect() gives up after t s), then no handshake
            raise ExecutorError(
                f"{option}: something accepted the connection but sent no Dask handshake within "
                f"{2 * t:g} s: not a Dask scheduler; {_DASK_ADDRESS}"
            ) from None
        except Exception as e:
            why = None
            if type(e) is OSError:
                try:
                    why = _bounded(lambda: _unreachable(self._address, t), t + 5)
                except _TimedOut:  # the host name's look-up
                    why = f"no answer within {t + 5:g} s"
            if why:  # connect()'s own "Timed out trying to connect" (it retries), and TCP fails too
                raise ExecutorError(
                    f"{option}: cannot connect ({why}); is `dask scheduler` running there?"
                ) from None
            if isinstance(e, OSError):  # after connecting: Dask's CommClosedError, an SSL error
                why = "" if isinstance(e, CommClosedError) or type(e) is OSError else f" ({_one_line(e)})"
                raise ExecutorError(
                    f"{option}: the peer closed the connection during Dask's handshake{why}: not a Dask "
                    f"scheduler, or one that wants another protocol (tls://?); {_DASK_ADDRESS}"
                ) from None
            # garbage read as a frame length (MemoryError), or as msgpack: anything at all
            raise ExecutorError(
                f"{option}: the peer does not speak the Dask protocol ({_one_line(e)}): not a Dask "
                f"scheduler; {_DASK_ADDRESS}"
            ) from None
        kind = reply.get("type") if isinstance(reply, dict) else None
        if kind != "Scheduler":
            what = f"a Dask {kind.lower()}" if kind in ("Worker", "Nanny") else "a Dask server"
            raise ExecutorError(f"{option}: {what} answers there, not a scheduler; {_DASK_ADDRESS}")

    def _ask(self, what: str, fn: Callable, seconds: float | None = None, message=None, late=None):
        """``fn()`` on the connected cluster, bounded by ``seconds`` (default twice the timeout): an
        :class:`ExecutorError` saying it did not ``what`` in time (or ``message``), or the error it
        gave. ``late``: as for :func:`_bounded`."""
        option, seconds = _option(self.scheduler), seconds or 2 * self.timeout
        try:
            return _bounded(fn, seconds, late)
        except (_TimedOut, TimeoutError):
            raise ExecutorError(
                message or f"{option}: the scheduler did not {what} within {seconds:g} s"
            ) from None
        except OSError as e:  # the connection was lost
            raise ExecutorError(f"{option}: the scheduler did not {what} ({_one_line(e)})") from None

    def _check_workers(self) -> None:
        from scenarios import provenance

        client, option = self._client, _option(self.scheduler)
        if not self._ask("list its workers", client.scheduler_info).get("workers"):
            self._ask(
                "say when a worker joined",
                lambda: client.wait_for_workers(1, timeout=WORKERS_S),
                WORKERS_S + self.timeout,
                message=f"{option}: no worker joined within {WORKERS_S:g} s (start some with "
                f"`dask worker {self._address} --nthreads 1`)",
            )
        ours = provenance.versions()
        theirs = self._ask("hear from its workers", lambda: client.run(provenance.versions), WORKERS_S)
        for address, versions in theirs.items():
            differ = [
                f"{k} {versions.get(k)} (here {ours.get(k)})"
                for k in MATCHING
                if versions.get(k) != ours.get(k)
            ]
            if differ:
                raise ExecutorError(
                    f"{option}: worker {address} runs {', '.join(differ)}; install "
                    "the same versions on every worker"
                )

    def reporter(self):
        """How a task reports its progress (:mod:`scenarios.progress`): events on this executor's
        own topic, which :meth:`map` subscribes to."""
        return progress.DaskTopic(self._topic)

    def map(self, fn: Callable, tasks: Iterable, on_progress=None) -> Iterator:
        import distributed

        tasks = list(tasks)
        if not tasks:
            return
        client = self._connect()
        reports: queue.SimpleQueue = queue.SimpleQueue()
        if on_progress is not None:  # the handler runs on the client's thread: hand over, no more
            client.subscribe_topic(self._topic, lambda event: reports.put(event[1]))
        futures = [client.submit(fn, t, pure=False) for t in tasks]
        pending = distributed.as_completed(futures)
        try:
            while not pending.is_empty():
                done = pending.next_batch(block=False) if pending.has_ready() else []
                if not done:
                    time.sleep(POLL_S)
                _drain_events(reports, on_progress)
                for fut in done:
                    try:
                        result = fut.result()
                    except distributed.KilledWorker:
                        raise WorkerDied(
                            "a task killed every Dask worker it was given to (killed, or out of memory?)"
                        ) from None
                    yield result
        except BaseException:  # an error, Ctrl-C, or the consumer stopped early
            with contextlib.suppress(Exception):
                _bounded(lambda: client.cancel(futures), self.timeout)
            raise
        finally:
            if on_progress is not None:
                with contextlib.suppress(Exception):
                    client.unsubscribe_topic(self._topic)

    def slots(self) -> int:
        """The local cluster's workers, or the threads of the scheduler's workers (connecting)."""
        if self.scheduler is None:
            return self.workers
        client = self._connect()
        workers = self._ask("list its workers", client.scheduler_info).get("workers", {})
        return max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))

    def close(self) -> None:
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        if client is not None or cluster is not None:
            with contextlib.suppress(_TimedOut):  # what is left ends with this process
                _bounded(lambda: _close_quietly(client, cluster, timeout=self.timeout), 3 * self.timeout)


EXECUTORS = ("serial", "process", "dask")


def make_executor(
    workers: int | None = None,
    kind: str | None = None,
    scheduler: str | None = None,
    batch: int | None = None,
    timeout: float | None = None,
):
    """The executor of the command line's ``--executor``, ``--workers``, ``--scheduler``, ``--batch``
    and ``--scheduler-timeout``: by default ``process`` (serial for one worker), ``dask`` when a
    scheduler address is given."""
    if batch is not None and (int(batch) != batch or batch < 1):
        raise ExecutorError(f"--batch {batch}: must be an integer >= 1 (or auto)")
    if timeout is not None and not scheduler:
        raise ExecutorError("--scheduler-timeout bounds connecting to --scheduler: give the scheduler too")
    if timeout is not None and not 0.1 <= timeout <= 3600:
        raise ExecutorError(f"--scheduler-timeout {timeout:g}: must be 0.1 to 3600 s")
    executor = _executor(workers, kind, scheduler, timeout)
    executor.batch = batch
    return executor


def _executor(workers, kind, scheduler, timeout=None):
    if kind is None:
        kind = "dask" if scheduler else "process"
    if kind not in EXECUTORS:
        raise ExecutorError(f"--executor {kind}: must be one of {', '.join(EXECUTORS)}")
    if scheduler and kind != "dask":
        raise ExecutorError(
            f"--scheduler is the address of a Dask scheduler: use it with --executor dask, not {kind}"
        )
    if kind == "dask":
        if scheduler and workers is not None:
            raise ExecutorError(
                "--workers starts a local Dask cluster; with --scheduler the cluster has its own"
            )
        return DaskExecutor(workers, scheduler, timeout)
    workers = 1 if workers is None else workers
    if kind == "serial" and workers != 1:
        raise ExecutorError(f"--executor serial runs in this process: --workers {workers} does not apply")
    return SerialExecutor() if workers == 1 else ProcessExecutor(workers)
