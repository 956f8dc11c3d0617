"""The faults of ``--executor dask`` and ``--workers`` a new user meets: each ends in one line naming
the option, within a bounded time, never a traceback, a hang or thousands of processes."""

import pytest

from scenarios import executors
from scenarios.cli import main
from scenarios.executors import DaskExecutor, ExecutorError, ProcessExecutor, make_executor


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
