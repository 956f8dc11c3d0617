"""Runs stepped together in lockstep give each run exactly what it gives alone, whatever the batch:
the closed loop with two and three UAVs and every filter.bias, the tracking loop planned and straight;
and the runner's files do not depend on how runs are batched."""

import numpy as np
import pytest

from scenarios.executors import ProcessExecutor, SerialExecutor
from scenarios.runner import run_file, run_scenario, run_seed
from scenarios.scenario import load

SHORT = ["time.duration=12", "metrics.transient_s=2"]
CASES = {
    "6.2a-white": ("paper-6.2a", ['planner.solver="sqp"']),
    "6.2a-consider-drawn": (
        "paper-6.2a",
        ['planner.solver="sqp"', 'filter.bias="consider"', 'systematic="drawn"'],
    ),
    "6.2c-estimate": ("paper-6.2c", ['planner.solver="sqp"', 'filter.bias="estimate"']),
    "6.2c-consider-localisation": (
        "paper-6.2c",
        ['planner.solver="sqp"', 'filter.bias="consider"', 'planner.measurement_noise="localisation"'],
    ),
    "6.2a-consider-at-prediction": (
        "paper-6.2a",
        ['planner.solver="sqp"', 'filter.bias="consider"', 'noise_point="prediction"'],
    ),
    "tracking-6.2a": ("tracking-6.2a", ['planner.solver="sqp"']),
    "tracking-1uav": ("tracking-1uav", []),
}
TIMES = ("solve_ms",)  # wall times: measurements


def _assert_same_run(got, want):
    assert set(got) == set(want)
    for key, w in want.items():
        if key.split("/")[-1] not in TIMES:
            np.testing.assert_array_equal(got[key], w, err_msg=key)  # bit for bit


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_batch_gives_each_run_what_it_gives_alone(case):
    name, overrides = CASES[case]
    sc = load(name, [*SHORT, *overrides])
    seeds = [run_seed(5, r) for r in range(3)]
    together = sc.experiment.run_batch(sc.config, seeds)
    for seed, got in zip(seeds, together, strict=True):
        _assert_same_run(got, sc.experiment.run_once(sc.config, seed))


def _runs(folder, n):
    out = []
    for r in range(n):
        with np.load(run_file(folder, r)) as z:
            out.append({k: z[k] for k in z.files if k != "__meta__"})
    return out


def test_the_runner_steps_the_missing_runs_of_a_point_in_batches(tmp_path, monkeypatch):
    """Batches of at most --batch runs of one scenario, of sizes that differ by one at most, the runs
    already saved left out."""
    from scenarios import runner

    sizes = []
    real = runner._run_batch

    def spy(scenario, seeds):
        sizes.append(len(seeds))
        return real(scenario, seeds)

    monkeypatch.setattr(runner, "_run_batch", spy)
    sc = load("tracking-1uav", ["time.duration=5", "metrics.transient_s=1", "monte_carlo.runs=7"])
    ex = SerialExecutor()
    ex.batch = 3
    run_scenario(sc, tmp_path, ex, progress=False)
    assert sizes == [3, 2, 2]
    run_file(tmp_path, 1).unlink()
    run_file(tmp_path, 4).unlink()
    sizes.clear()
    run_scenario(sc, tmp_path, ex, progress=False)
    assert sizes == [2]  # the two missing runs, together
    sizes.clear()
    more = load("tracking-1uav", ["time.duration=5", "metrics.transient_s=1", "monte_carlo.runs=20"])
    run_scenario(more, tmp_path, SerialExecutor(), progress=False)
    assert sizes == [4, 3, 3, 3]  # auto: the 13 missing runs in 4 units for the one worker


@pytest.mark.slow  # 5 s; each batch case above checks a run against itself alone in-process
def test_the_saved_runs_do_not_depend_on_the_batch_or_the_workers(tmp_path):
    sc = load(
        "tracking-6.2a",
        ["time.duration=6", "metrics.transient_s=2", 'planner.solver="sqp"', "monte_carlo.runs=5"],
    )
    one = SerialExecutor()
    one.batch = 1
    run_scenario(sc, tmp_path / "alone", one, progress=False)
    three = SerialExecutor()
    three.batch = 3
    run_scenario(sc, tmp_path / "three", three, progress=False)
    with ProcessExecutor(2) as pool:  # batches of 3 + 2 on two processes
        pool.batch = 3
        run_scenario(sc, tmp_path / "pool", pool, progress=False)
    want = _runs(tmp_path / "alone", 5)
    for folder in ("three", "pool"):  # Dask with batches: tests/scenarios/test_sweep.py
        for got, w in zip(_runs(tmp_path / folder, 5), want, strict=True):
            _assert_same_run(got, w)
