"""The faults of ``--executor dask`` and ``--workers`` a new user meets: each ends in one line naming
the option, within a bounded time, never a traceback, a hang or thousands of processes."""

import contextlib
import http.server
import logging
import os
import select
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

from scenarios import executors
from scenarios.cli import main
from scenarios.executors import DaskExecutor, ExecutorError, ProcessExecutor, make_executor
from tests.scenarios.test_faults import cli_process


@pytest.mark.parametrize("kind", ["process", "dask"])
def test_a_local_worker_count_beyond_the_machine_is_refused_naming_the_range(kind, monkeypatch):
    if kind == "dask":
        pytest.importorskip("distributed")
    monkeypatch.setattr(executors, "cpus", lambda: 2)
    limit = 2 * executors.MAX_WORKERS_PER_CPU
    with pytest.raises(ExecutorError, match=rf"^--workers 100000: must be 1 to {limit} on this machine"):
        make_executor(100000, kind)
    with pytest.raises(ExecutorError, match=rf"--workers {limit + 1}: must be 1 to {limit}"):
        make_executor(limit + 1, kind)
    assert make_executor(limit, kind).workers == limit  # nothing starts before the first batch


def test_the_executors_themselves_refuse_too_many_workers():
    with pytest.raises(ExecutorError, match="--workers"):
        ProcessExecutor(executors.max_workers() + 1)
    pytest.importorskip("distributed")
    with pytest.raises(ExecutorError, match="--workers"):
        DaskExecutor(executors.max_workers() + 1)


@pytest.mark.parametrize(
    "address, message",
    [
        (
            "not a url",
            "--scheduler 'not a url': not HOST:PORT; a Dask scheduler's address is tcp://HOST:PORT",
        ),
        ("http://127.0.0.1:8787/status", "--scheduler http://127.0.0.1:8787/status: a web address"),
        ("https://example.org", "--scheduler https://example.org: a web address"),
        ("inproc://127.0.0.1/1/1", "--scheduler inproc://127.0.0.1/1/1: not a protocol of a Dask scheduler"),
        ("tcp://127.0.0.1", "--scheduler tcp://127.0.0.1: no port"),
        ("tcp://127.0.0.1:70000", "--scheduler tcp://127.0.0.1:70000: not HOST:PORT"),
    ],
)
def test_a_malformed_scheduler_address_is_one_line_before_anything_runs(address, message, tmp_path, capsys):
    pytest.importorskip("distributed")
    argv = ["run", "paper-6.1a", "--runs", "1", "--quiet", "--out", str(tmp_path / "o")]
    assert main([*argv, "--scheduler", address]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"cooptrack: error: {message}") and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_a_scheduler_address_is_completed_with_its_protocol():
    assert executors.scheduler_address("10.0.0.7:8786") == "tcp://10.0.0.7:8786"
    assert executors.scheduler_address("TLS://[::1]:8786") == "tls://[::1]:8786"
    assert executors.scheduler_address("ws://sched.example.org:8786") == "ws://sched.example.org:8786"


# ---- a scheduler address where something else listens ---------------------------------------------
HANG_BOUND_S = 15  # generous: with timeout=1 each fault ends in about 2 s


@contextlib.contextmanager
def _listener(on_accept):
    """A TCP server on an ephemeral port of 127.0.0.1 that hands each connection to ``on_accept``."""
    server = socket.create_server(("127.0.0.1", 0))
    accepted = []

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:  # closed
                return
            accepted.append(conn)
            on_accept(conn)

    threading.Thread(target=serve, daemon=True).start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        with contextlib.suppress(OSError):
            server.shutdown(socket.SHUT_RDWR)  # wakes accept()
        server.close()
        for conn in accepted:
            conn.close()


@contextlib.contextmanager
def _http_server():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield f"tcp://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def _fails_within_the_bound(address, message):
    t0 = time.monotonic()
    with (
        DaskExecutor(scheduler=address, timeout=1) as ex,
        pytest.raises(ExecutorError, match=message) as e,
    ):
        list(ex.map(abs, [1]))
    assert time.monotonic() - t0 < HANG_BOUND_S
    assert str(e.value).startswith(f"--scheduler {address}: ") and "\n" not in str(e.value)


@pytest.mark.parametrize(
    "peer, message",
    [
        # 0xff * 8 read as a frame length is 16 EiB: distributed tried to allocate it
        (lambda c: c.sendall(b"\xff" * 8), "does not speak the Dask protocol"),
        (lambda c: None, "accepted the connection but sent no Dask handshake within 2 s"),
        (lambda c: c.close(), "closed the connection during Dask's handshake"),
    ],
    ids=["garbage", "silent", "closes"],
)
def test_a_peer_that_is_not_a_dask_scheduler_is_one_line_within_a_bound(peer, message):
    pytest.importorskip("distributed")
    with _listener(peer) as address:
        _fails_within_the_bound(address, message)


def test_a_web_server_at_the_scheduler_address_is_one_line_within_a_bound():
    pytest.importorskip("distributed")
    with _http_server() as address:
        _fails_within_the_bound(address, "not a Dask scheduler")


def test_nothing_listening_at_the_scheduler_address_says_so():
    pytest.importorskip("distributed")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))  # a free port, not listened on
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    _fails_within_the_bound(address, "cannot connect \\(connection refused: nothing listens on that port\\)")


@pytest.fixture
def in_process_cluster():
    """A scheduler on 127.0.0.1 with one worker, both in this process (started in about a second)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1,
        processes=False,
        protocol="tcp",
        threads_per_worker=1,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    ) as cluster:
        yield cluster


def test_a_dask_scheduler_passes_the_checks_and_runs_the_tasks(in_process_cluster):
    with DaskExecutor(scheduler=in_process_cluster.scheduler_address, timeout=2) as ex:
        assert ex.slots() == 1
        assert sorted(ex.map(abs, [-1, 2, -3])) == [1, 2, 3]


def test_a_worker_address_given_for_the_scheduler_is_named_as_such(in_process_cluster):
    (worker,) = in_process_cluster.scheduler.workers
    _fails_within_the_bound(worker, "a Dask worker answers there, not a scheduler")


def test_a_scheduler_without_workers_is_one_line_after_the_wait(monkeypatch):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr(executors, "WORKERS_S", 1.0)
    with distributed.LocalCluster(
        n_workers=0, processes=False, protocol="tcp", dashboard_address=":0", silence_logs=logging.ERROR
    ) as cluster:
        _fails_within_the_bound(cluster.scheduler_address, "no worker joined within 1 s")


# ---- Ctrl-C under a local cluster -------------------------------------------------------------------
def _group(pgid):
    """Live (not zombie) processes of the process group ``pgid``, with their command lines (Linux /proc)."""
    out = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid and fields[0] != "Z":
                out[int(stat.parent.name)] = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
    return out


def _workers(pgid):
    return [p for p, cmd in _group(pgid).items() if b"spawn_main" in cmd]


@pytest.mark.slow  # 5-15 s each: a local cluster starts, then stops
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("when", ["starting", "busy", "idle"])
def test_ctrl_c_under_a_local_dask_cluster_prints_only_the_interrupted_line(tmp_path, when):
    """Ctrl-C reaches every process of the terminal's foreground group: the cluster's worker processes
    must leave it to the client, print nothing, and end with it; whether they are starting, running
    runs, or one is idle (its run saved, the other worker on the last run: a worker in that state
    printed tracebacks)."""
    pytest.importorskip("distributed")
    out = tmp_path / "o"
    runs, duration = ("3", "40") if when == "idle" else ("4", "400")
    p = cli_process(
        "run", "tracking-6.2a", "--executor", "dask", "--workers", "2", "--runs", runs,
        "--set", f"time.duration={duration}", "--set", "metrics.transient_s=2", "--out", str(out),
    )  # fmt: skip
    err = b""
    try:
        deadline = time.time() + 120
        while time.time() < deadline and b"run/s" not in err:  # the first progress output
            if select.select([p.stderr], [], [], 1)[0]:
                err += os.read(p.stderr.fileno(), 65536)
        assert b"run/s" in err, err
        if when in ("starting", "busy"):  # the worker processes exist (starting up)
            while time.time() < deadline and len(_workers(p.pid)) < 2:
                time.sleep(0.05)
            assert len(_workers(p.pid)) == 2, "the workers did not start"
        if when == "busy":  # and compute
            time.sleep(4)
        if when == "idle":
            while time.time() < deadline and len(list((out / "runs").glob("run-*.npz"))) < 2:
                time.sleep(0.05)
        os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        _, rest = p.communicate(timeout=60)
        err += rest
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    text = err.decode(errors="replace")
    assert p.returncode == 130 and "interrupted: finished runs are saved" in text
    assert "Traceback" not in text and "distributed." not in text, text
    deadline = time.time() + 15
    while time.time() < deadline and _group(p.pid):
        time.sleep(0.2)
    assert not _group(p.pid), "processes of the run outlived it"


@pytest.fixture
def silent_peer():
    """A listener that accepts and never answers."""
    pytest.importorskip("distributed")
    with _listener(lambda c: None) as address:
        yield address


def test_the_scheduler_timeout_bounds_a_silent_peer_from_the_command_line(silent_peer, tmp_path, capsys):
    """``--scheduler-timeout 1``: a peer that accepts and says nothing is one line within seconds
    (20 s with the default 10 s)."""
    t0 = time.monotonic()
    argv = ["run", "tracking-6.2a", "--runs", "1", "--scheduler", silent_peer, "--scheduler-timeout", "1"]
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    assert time.monotonic() - t0 < HANG_BOUND_S
    err = capsys.readouterr().err
    assert err.startswith(f"cooptrack: error: --scheduler {silent_peer}: ") and err.count("\n") == 1


def test_a_scheduler_timeout_without_a_scheduler_or_out_of_range_is_refused(tmp_path, capsys):
    for extra, message in (
        (["--scheduler-timeout", "5"], "bounds connecting to --scheduler: give the scheduler too"),
        (["--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout", "0"], "must be 0.1 to 3600 s"),
    ):
        argv = ["run", "tracking-6.2a", "--out", str(tmp_path / "o"), *extra]
        assert main(argv) == 2
        assert message in capsys.readouterr().err
