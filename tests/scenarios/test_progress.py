"""Progress inside a run: the bar moves with the steps of the runs in flight, not only when a run
finishes (a 1500 s run sat at 0/6 for minutes, a 10^6-step run at 0/1 for hours)."""

import numpy as np
import pytest

from scenarios import progress, runner
from scenarios.executors import ProcessExecutor, SerialExecutor
from scenarios.runner import run_file, run_scenario
from scenarios.scenario import load

TINY = ["time.duration=20", "metrics.transient_s=2", "monte_carlo.runs=2"]


@pytest.fixture
def reports(monkeypatch):
    """Every report the bar gets: ``[(key, fraction)]``, one per step (no throttling)."""
    got = []
    monkeypatch.setattr(progress, "INTERVAL", 0.0)
    partial = runner._Bar.partial

    def record(self, key, fraction):
        got.append((key, fraction))
        partial(self, key, fraction)

    monkeypatch.setattr(runner._Bar, "partial", record)
    return got


def _check(got, units, steps):
    keys = sorted({k for k, _ in got})
    assert keys == units
    for key in keys:
        f = [x for k, x in got if k == key]
        assert f == pytest.approx([(k + 1) / (steps + 1) for k in range(steps + 1)])  # every step, in order


def test_serial_runs_report_every_step(tmp_path, reports):
    sc = load("tracking-6.2a", TINY)
    run_scenario(sc, tmp_path, SerialExecutor(), progress=True)
    _check(reports, [0, 1], sc.config.time.steps)  # units of one run each


def test_pool_workers_report_their_batch(tmp_path, reports, monkeypatch):
    """A pool worker's reports come through the pool's queue; a batch of 2 is one unit. (The
    worker's own INTERVAL is the module default: only the last report is certain.)"""
    sc = load("tracking-6.2a", TINY)
    with ProcessExecutor(2) as pool:
        pool.batch = 2
        run_scenario(sc, tmp_path, pool, progress=True)
    assert reports and {k for k, _ in reports} == {0} and reports[-1] == (0, 1.0)
    assert all(0 < f <= 1 for _, f in reports) and np.all(np.diff([f for _, f in reports]) >= 0)


def test_the_bar_counts_runs_in_flight_and_never_goes_back():
    bar = runner._Bar(total=6, initial=1, desc="", show=False, sizes={2: 3, 5: 1})
    bar.partial(2, 0.5)
    assert bar.n == pytest.approx(2.5)
    bar.partial(2, 0.25)  # a late report: no step back
    assert bar.n == pytest.approx(2.5)
    bar.partial(5, 0.5)
    assert bar.n == pytest.approx(3.0)
    bar.finished(2, 3)
    assert bar.n == pytest.approx(4.5)
    bar.finished(5, 1)
    assert bar.n == 5
    bar.close()


def test_progress_does_not_change_a_run(tmp_path, reports):
    sc = load("tracking-6.2a", TINY)
    run_scenario(sc, tmp_path / "a", SerialExecutor(), progress=True)
    run_scenario(sc, tmp_path / "b", SerialExecutor(), progress=False)
    for r in range(2):
        with np.load(run_file(tmp_path / "a", r)) as a, np.load(run_file(tmp_path / "b", r)) as b:
            for k in b.files:
                if k not in ("__meta__", "solve_ms"):  # the solve times are wall-clock
                    np.testing.assert_array_equal(a[k], b[k])


def test_reports_go_to_the_unit_open_and_nowhere_outside_one(monkeypatch):
    monkeypatch.setattr(progress, "INTERVAL", 0.0)
    got = []

    class Recorder:
        def send(self, key, fraction):
            got.append((key, fraction))

    with progress.unit(Recorder(), 7):
        progress.advance(1, 4)
        with progress.unit(None, 8):  # a unit without a bar: nothing sent
            progress.advance(2, 4)
        progress.advance(4, 4)
    progress.advance(3, 4)  # a library call outside any unit: nothing sent
    assert got == [(7, 0.25), (7, 1.0)]


@pytest.mark.slow  # a local Dask cluster: about 10 s
def test_dask_workers_report_their_batch_as_events(tmp_path, reports):
    from scenarios.executors import DaskExecutor

    sc = load("tracking-6.2a", TINY)
    with DaskExecutor(2) as dask:
        dask.batch = 2
        run_scenario(sc, tmp_path, dask, progress=True)
    assert reports and {k for k, _ in reports} == {0} and reports[-1] == (0, 1.0)
