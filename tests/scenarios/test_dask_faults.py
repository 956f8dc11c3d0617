"""The faults of ``--executor dask`` and ``--workers`` a new user meets: each ends in one line naming
the option, within a bounded time, never a traceback, a hang or thousands of processes."""

import pytest

from scenarios import executors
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
