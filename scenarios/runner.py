"""Monte Carlo of any experiment: seeded runs, saved as they finish, resumed on rerun, summarised.

Run r of a scenario uses the seed ``SeedSequence([seed, r])``, so results depend neither on the
executor nor on the order runs finish in. Each finished run is written atomically to
``OUT/runs/run-NNNNN.npz`` with a header binding it to the scenario's fingerprint, its run index and
its seed; a rerun keeps the valid files and recomputes the rest (a truncated, corrupt, mis-shaped or
misplaced file is recomputed, with a line naming it). At the end ``OUT/summary.json`` (the
experiment's numbers and their provenance), ``OUT/table.md`` and ``OUT/figures/*.png`` are written.
The runner knows nothing of what an experiment computes (:mod:`scenarios.experiments`).

Underneath, a batch is a list of :class:`Task` (a picklable function, its arguments, the file its
result goes to and the header that binds it): :func:`compute` reads the valid files, runs the rest
on an executor (:mod:`scenarios.executors`) and saves each result the moment it arrives.
:func:`run_points` runs several scenarios (a sweep's points, a comparison's solvers) as one batch.

**Runs in lockstep.** The runs of one scenario that are still missing are computed ``batch`` at a
time by one call of the experiment's ``run_batch`` (all runs of a batch advance together, step by
step), each saved to its own file when its batch returns. A run's results do not depend on its
batch, so a resumed Monte Carlo may group its missing runs differently and still gives the same
numbers; an interruption loses the batches in flight, never a saved run.
"""

from __future__ import annotations

import json
import math
import sys
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from scenarios import provenance
from scenarios.config import (
    ADDED,
    MAX_SUMMARY_BYTES,
    ScenarioError,
    differences,
    read_regular,
    regular_file_problem,
)
from scenarios.executors import SerialExecutor
from scenarios.experiments.replay import folder_config
from scenarios.output import atomic_write, make_folder, prepare_output
from scenarios.progress import unit as progress_unit
from scenarios.scenario import Scenario, from_data

#: Largest total size of the runs' results held for the summary.
MAX_RESULT_BYTES = 4 * 2**30
#: Most runs stepped together by one worker with ``--batch auto``: beyond 32 the stages around the
#: planner cost hardly less per run-step (docs/closed-loop.md, "Speed").
MAX_BATCH = 32


class RunFailed(RuntimeError):
    """A run raised or returned malformed results; the message names the run and its seed."""


#: What a task's header carries for the runner only, not saved in its file.
NOT_SAVED = ("accepts", "resolved")


def run_seed(base_seed: int, run: int) -> int:
    """The seed of one Monte-Carlo run: a function of (base seed, run index) only."""
    return int(np.random.SeedSequence([base_seed, run]).generate_state(1)[0])


def _warn(message: str) -> None:
    print(f"cooptrack: {message}", file=sys.stderr)


# ---- files ---------------------------------------------------------------------------------------
def run_file(out: Path, r: int) -> Path:
    return out / "runs" / f"run-{r:05d}.npz"


def _save(path: Path, arrays: dict, meta: dict) -> None:
    header = np.array(json.dumps(meta))
    atomic_write(path, lambda f: np.savez(f, __meta__=header, **arrays))


def _load(path: Path, meta: dict, shapes: dict) -> tuple[dict | None, str, dict]:
    """``(arrays, "", header)`` of a saved run, or ``(None, why it cannot be used, header)``. Only a
    regular file no larger than its arrays need is opened (a device or a FIFO in ``runs/`` never)."""
    why = regular_file_problem(path, max_run_bytes(shapes))
    if why:
        return None, why, {}
    try:
        with zipfile.ZipFile(path) as zf:  # numpy reads members without checking their CRC
            if zf.testzip() is not None:
                raise zipfile.BadZipFile("CRC mismatch")
        with np.load(path, allow_pickle=False) as z:
            stored = json.loads(str(z["__meta__"]))
            data = {k: z[k] for k in z.files if k != "__meta__"}
    except (OSError, ValueError, EOFError, KeyError, TypeError, zipfile.BadZipFile, json.JSONDecodeError):
        return None, "unreadable (empty, truncated or corrupt)", {}
    accepted = meta.get("accepts", (meta["fingerprint"],))
    if not isinstance(stored, dict) or stored.get("fingerprint") not in accepted:
        raise ScenarioError(
            f"{path}: holds a run of a different configuration ({_what_differs(path, stored, meta)}); "
            "use another --out or remove the folder"
        )
    if stored.get("run") != meta["run"] or stored.get("seed") != meta["seed"]:
        return (
            None,
            f"holds run {stored.get('run')} (seed {stored.get('seed')}), not run {meta['run']}",
            stored,
        )
    _fill_added(data, shapes)
    bad = _shape_problem(data, shapes)
    return (None, bad, stored) if bad else (data, "", stored)


def _what_differs(path: Path, stored, meta: dict) -> str:
    """What differs between a saved run's configuration and this one: from the run's header (files
    saved since the header holds it), else from the folder's ``summary.json``."""
    if isinstance(stored, dict) and isinstance(stored.get("config"), dict) and "config" in meta:
        found = differences(stored["config"], meta["config"])
        if found:
            return found
        return "the same settings, but made by a cooptrack whose defaults differ from this one's"
    summary = path.parent.parent / "summary.json"
    if "resolved" in meta:
        try:
            theirs = json.loads(read_regular(summary, MAX_SUMMARY_BYTES))["provenance"]["config"]
        except (ScenarioError, ValueError, KeyError, TypeError):
            theirs = None
        if isinstance(theirs, dict):
            found = summary_differences(theirs, meta["resolved"])
            if found:
                return f"from its summary.json{found}"
    return "its file does not say which settings differ"


def summary_differences(theirs: dict, ours: dict) -> str:
    """What differs between a folder's resolved configuration (its ``summary.json``) and ``ours``:
    ``": KEY = A there, B here; ..."`` for the keys both have, else ``", options added since it was
    made: ..."`` (leaving out those that behave as before they existed, :data:`ADDED`), else ``""``."""
    found = differences(theirs, ours, missing="absent", added=False)
    if found:
        return f": {found}"
    found = differences(theirs, ours, missing="absent", unchanged=ADDED)
    return f", options added since it was made: {found}" if found else ""


def max_run_bytes(shapes: dict) -> int:
    """The largest run file of arrays ``shapes`` read: twice their float64 size (a file holds them
    uncompressed), plus 1 MiB for the header and the zip structure."""
    return 2 * 8 * sum(math.prod(s) for s in shapes.values()) + 2**20


#: Arrays added to the run files after runs were first saved without them, by the last part of their
#: name (``planner/budget_stop``, ``budget_stop``): a saved run that lacks one is complete, and reads
#: it as NaN at every entry (the record did not exist), so older folders resume, replot and replay.
ADDED_ARRAYS = ("budget_stop",)


def _fill_added(data: dict, shapes: dict) -> None:
    """Put NaN arrays into ``data`` for the :data:`ADDED_ARRAYS` of ``shapes`` it was saved without."""
    for k in set(shapes) - set(data):
        if k.rsplit("/", 1)[-1] in ADDED_ARRAYS:
            data[k] = np.full(shapes[k], np.nan)


def _shape_problem(data: dict, shapes: dict) -> str:
    missing = sorted(set(shapes) - set(data))
    if missing:
        return f"arrays missing ({', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''})"
    for k, shape in shapes.items():
        if data[k].shape != tuple(shape):
            return f"array {k} has shape {data[k].shape}, expected {tuple(shape)}"
    return ""


# ---- running -------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Task:
    """One unit of work: ``fn(*args)`` returns the arrays ``{name: shape}`` of ``shapes``, saved at
    ``path`` with the header ``meta`` (which binds the file to what computed it); ``label`` names the
    task in messages. ``fn`` is a module-level function and ``args`` picklable: a task may run in
    another process or on another machine. ``together = (fn_many, common, item)``: tasks with the
    same ``fn_many`` and ``common`` (the same objects) may be computed in one call
    ``fn_many(*common, [item, ...])``, which returns their arrays in order."""

    path: Path
    meta: dict
    shapes: dict
    fn: Callable
    args: tuple
    label: str
    together: tuple | None = None


def _call(payload):
    """One unit of work in whatever process the executor chose: ``(indices, [arrays], compute
    seconds, error)``; ``labels`` name its tasks in an error. If a batch of several tasks raises, its
    tasks are computed again one by one (``alone``: each task's ``(fn, args)``), so that one failing
    run neither loses its batchmates nor hides which run it was: a failed task's arrays are ``None``
    and ``error`` names the first failure. ``reporter`` carries the unit's progress to the bar
    (:mod:`scenarios.progress`; ``None``: no bar), under the key ``indices[0]``."""
    indices, fn, args, labels, alone, reporter = payload
    t0 = time.perf_counter()
    try:
        with progress_unit(reporter, indices[0]):
            return indices, fn(*args), time.perf_counter() - t0, None
    except Exception as e:
        if len(indices) == 1:
            raise RunFailed(f"{labels[0]} failed: {_first_line(e)}") from e
    results, error = [], None
    for (f, a), label in zip(alone, labels, strict=True):
        try:
            results.append(f(*a))
        except Exception as e:
            results.append(None)
            error = error or f"{label} failed: {_first_line(e)}"
    return indices, results, time.perf_counter() - t0, error


def _first_line(e: Exception) -> str:
    return f"{type(e).__name__}: {e}".splitlines()[0]


def _joined(labels) -> str:
    return labels[0] if len(labels) == 1 else f"{labels[0]} (in a batch of {len(labels)} runs)"


def _one(fn, *args):
    return [fn(*args)]


def _work(tasks: list[Task], todo: list[int], batch: int) -> list[tuple]:
    """The units of work for the tasks ``todo``: each run of consecutive tasks that may be computed
    together is cut into the fewest units of at most ``batch`` tasks, of sizes that differ by at most
    one (8 runs at ``batch`` 5: two units of 4); the other tasks go one by one."""
    groups = []
    for i in todo:
        t, last = tasks[i].together, tasks[groups[-1][0]].together if groups else None
        if t is not None and last is not None and batch > 1 and _together(last, t):
            groups[-1].append(i)
        else:
            groups.append([i])
    out = []
    for group in groups:
        head = tasks[group[0]]
        if head.together is None or batch <= 1:  # a group of one
            out.append(((group[0],), _one, (head.fn, *head.args), [head.label], None))
            continue
        fn_many, common, _ = head.together
        for part in np.array_split(np.array(group), math.ceil(len(group) / batch)):
            part = [int(i) for i in part]
            items = [tasks[i].together[2] for i in part]
            alone = [(tasks[i].fn, tasks[i].args) for i in part]
            out.append((tuple(part), fn_many, (*common, items), [tasks[i].label for i in part], alone))
    return out


def _together(a: tuple, b: tuple) -> bool:
    """Whether two tasks' ``together`` share their ``fn_many`` and ``common`` (the same objects)."""
    return a[0] is b[0] and len(a[1]) == len(b[1]) and all(x is y for x, y in zip(a[1], b[1], strict=True))


def _run_once(scenario: Scenario, seed: int) -> dict:
    return scenario.experiment.run_once(scenario.config, seed)


def _run_batch(scenario: Scenario, seeds: list[int]) -> list[dict]:
    """The runs of ``seeds`` stepped together (an experiment without ``run_batch``: one by one)."""
    many = getattr(scenario.experiment, "run_batch", None)
    if many is None:
        return [scenario.experiment.run_once(scenario.config, s) for s in seeds]
    return many(scenario.config, seeds)


def run_task(scenario: Scenario, out: Path, r: int) -> Task:
    """Run ``r`` of ``scenario``'s Monte Carlo, saved in the run folder ``out``; it may be computed
    together with the other runs of the same scenario."""
    meta = _meta(scenario, r)
    label = f"run {r} (seed {meta['seed']}) of {scenario.name}"
    shapes = scenario.experiment.outputs(scenario.config)
    seed = meta["seed"]
    return Task(
        run_file(out, r), meta, shapes, _run_once, (scenario, seed), label, (_run_batch, (scenario,), seed)
    )


def _check_size(runs: int, shapes: dict, labels: dict) -> None:
    per_run = 8 * sum(math.prod(s) for s in shapes.values())
    if runs * per_run > MAX_RESULT_BYTES:
        source = f" (from {labels['monte_carlo.runs']})" if "monte_carlo.runs" in labels else ""
        raise ScenarioError(
            f"monte_carlo.runs = {runs}{source}: {runs} runs of {per_run / 2**20:.3g} MiB of results need "
            f"{runs * per_run / 2**30:.3g} GiB, more than the {MAX_RESULT_BYTES / 2**30:g} GiB a summary "
            "may hold; use fewer runs or a shorter time.duration"
        )


def _code() -> dict:
    """Which code computed a run (recorded in its file)."""
    return {"cooptrack": provenance.versions()["cooptrack"], "commit": provenance.git_revision()["commit"]}


def _meta(scenario: Scenario, r: int) -> dict:
    """A run file's header: the scenario's fingerprint, the run, its seed and the configuration the
    fingerprint hashes (so that a mismatch can say what differs); not written: ``accepts``, the
    fingerprints a saved file may carry (the legacy one of older folders too), and ``resolved``, the
    whole configuration (to compare with an older folder's ``summary.json``)."""
    return {
        "fingerprint": scenario.fingerprint(),
        "run": r,
        "seed": run_seed(scenario.config.monte_carlo.seed, r),
        "config": scenario.fingerprinted(),
        "accepts": scenario.fingerprints(),
        "resolved": scenario.resolved_data(),
    }


def saved(tasks: list[Task], then="computing it again"):
    """Yield ``(index, arrays, header)`` for each task whose saved file is valid, one file at a time
    (``header``: what the file was saved with, e.g. its ``compute_s``); each
    unusable file is named in a warning ending with ``then``, and files saved by other code than this
    are pointed out once per folder (at the end)."""
    others = {}
    for i, task in enumerate(tasks):
        if not task.path.exists():
            continue
        data, why, header = _load(task.path, task.meta, task.shapes)
        if data is None:
            _warn(f"{task.path}: {why}; {then}")
            continue
        code = header.get("code")
        if code and code != _code():
            label = f"cooptrack {code.get('cooptrack')} (git {str(code.get('commit'))[:10]})"
            others.setdefault(task.path.parent, set()).add(label)
        yield i, data, header
    now = _code()
    for folder, labels in others.items():
        _warn(
            f"{folder}: some runs were computed by {', '.join(sorted(labels))}, not by this cooptrack "
            f"{now['cooptrack']} (git {str(now['commit'])[:10]}); they are kept (remove them to recompute)"
        )


def load_runs(scenario: Scenario, out: Path, runs: int, then="computing it again") -> dict:
    """The valid saved runs among ``0..runs-1`` of the run folder ``out`` (see :func:`saved`)."""
    return {i: data for i, data, _ in saved([run_task(scenario, out, r) for r in range(runs)], then)}


#: With ``--batch auto``, the units of work each worker gets when there are runs enough: several, so
#: that the workers finish together (the last units of a sweep's heavier points balance out) and the
#: progress bar moves.
UNITS_PER_WORKER = 4


def batch_size(batch, todo: int, workers: int) -> int:
    """Runs per unit of work at most: ``batch`` if given, else (``None``, ``--batch auto``) the missing
    runs shared among :data:`UNITS_PER_WORKER` units per worker, at most :data:`MAX_BATCH`."""
    if batch is not None:
        return int(batch)
    return max(1, min(MAX_BATCH, math.ceil(todo / (UNITS_PER_WORKER * max(1, workers)))))


def compute(
    tasks: list[Task], executor=None, progress=True, desc="", on_done=None, keep=True, batch=None
) -> dict:
    """Every task's arrays, ``{index: arrays}``: the valid saved files are read, the others computed on
    ``executor`` (default serial) and saved the moment each arrives, so that an interruption loses no
    finished task and a rerun computes only what is missing. Tasks that may be computed together are,
    at most ``batch`` at a time (default: the executor's ``batch``; :func:`batch_size`).
    ``on_done(index, arrays, seconds, resumed)`` is called for each task as its file is read
    (``resumed`` true, ``seconds`` the compute time saved with it, ``None`` if the file has none) or
    after it is computed and saved; with ``keep=False`` the arrays are left to ``on_done`` and the
    dictionary maps to ``None``.
    """
    executor = executor or SerialExecutor()
    done = {}
    for i, arrays, header in saved(tasks):
        done[i] = arrays if keep else None
        if on_done:
            on_done(i, arrays, header.get("compute_s"), True)
    if done and progress:
        folders = sorted({str(tasks[i].path.parent) for i in done})
        where = folders[0] if len(folders) == 1 else f"{len(folders)} folders"
        print(f"resuming: {len(done)} of {len(tasks)} runs found in {where}", file=sys.stderr)
    todo = [i for i in range(len(tasks)) if i not in done]
    if batch is None:
        batch = getattr(executor, "batch", None)
    slots = executor.slots() if todo and batch is None and hasattr(executor, "slots") else 1
    reporter = executor.reporter() if progress and hasattr(executor, "reporter") else None
    work = [(*w, reporter) for w in _work(tasks, todo, batch_size(batch, len(todo), slots))]
    bar = _Bar(len(tasks), len(done), desc, progress, {w[0][0]: len(w[0]) for w in work})
    try:
        for indices, results, seconds, error in _map(executor, work, bar.partial if reporter else None):
            if len(results) != len(indices):
                raise RunFailed(
                    f"{_joined([tasks[i].label for i in indices])} returned {len(results)} results"
                )
            share = seconds / len(indices)  # the compute time of each run of a batch
            for i, arrays in zip(indices, results, strict=True):
                if arrays is None:  # failed: its batchmates are saved, then the error is raised
                    continue
                task = tasks[i]
                arrays = {k: np.asarray(v, dtype=float) for k, v in arrays.items()}
                bad = _shape_problem(arrays, task.shapes)
                if bad:
                    raise RunFailed(f"{task.label} returned wrong results: {bad}")
                header = {k: v for k, v in task.meta.items() if k not in NOT_SAVED}
                _save(task.path, arrays, {**header, "compute_s": share, "code": _code()})
                done[i] = arrays if keep else None
                if on_done:
                    on_done(i, arrays, share, False)
            bar.finished(indices[0], sum(r is not None for r in results))
            if error:
                raise RunFailed(error)
    finally:
        bar.close()
    return done


def _map(executor, work, on_progress):
    """``executor.map`` of the units, with their progress to ``on_progress`` where it can carry it."""
    if on_progress is None:
        return executor.map(_call, work)
    return executor.map(_call, work, on_progress=on_progress)


class _Bar:
    """The progress bar of :func:`compute`, in runs: the finished ones plus the finished share of
    each unit in flight (``sizes``: the runs of each unit, by key), with rate and ETA."""

    FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total_fmt} runs [{elapsed}<{remaining}, {rate_fmt}]"

    def __init__(self, total: int, initial: int, desc: str, show: bool, sizes: dict):
        self.sizes, self.inflight, self.complete = sizes, {}, float(initial)
        self.total, self.n = total, float(initial)
        self.tqdm = tqdm(
            total=total, initial=initial, desc=desc, unit="run", disable=not show, bar_format=self.FORMAT
        )

    def _show(self) -> None:
        n = min(self.total, self.complete + sum(self.inflight.values()))
        if n > self.n:  # never back (a late report of a unit)
            self.tqdm.update(n - self.n)
            self.n = n

    def partial(self, key, fraction: float) -> None:
        """The unit ``key`` has done ``fraction`` of its steps."""
        if key in self.sizes:
            self.inflight[key] = max(self.inflight.get(key, 0.0), fraction * self.sizes[key])
            self._show()

    def finished(self, key, runs: int) -> None:
        """The unit ``key`` is in, ``runs`` of its runs saved."""
        self.inflight.pop(key, None)
        self.complete += runs
        self._show()

    def close(self) -> None:
        self.tqdm.close()


@dataclass(frozen=True, eq=False)
class Point:
    """One Monte Carlo of a batch: a scenario and its run folder."""

    scenario: Scenario
    out: Path


def run_points(
    points: list[Point],
    executor=None,
    progress=True,
    on_run_done=None,
    on_point_done=None,
    figures=True,
    desc=None,
) -> list[dict]:
    """Run (or resume) the Monte Carlo of every point into its folder; the summaries, in order.

    All points' runs are tasks of one batch, so that workers stay busy across points; each point is
    summarised (``summary.json``, ``table.md``, ``curves.csv`` and, with ``figures``, its figures)
    as soon as its last run is in, then ``on_point_done(j, summary, results)`` is called and its
    results are released. ``on_run_done(j, r)`` is called after run r of point j has been saved.
    """
    t_start = time.perf_counter()
    tasks, owner = [], []
    for j, pt in enumerate(points):
        sc = pt.scenario
        runs = sc.config.monte_carlo.runs
        _check_size(runs, sc.experiment.outputs(sc.config), sc.labels)
        prepare_output(pt.out)
        for r in range(runs):
            tasks.append(run_task(sc, Path(pt.out), r))
            owner.append((j, r))
    results = [{} for _ in points]
    compute_s = [0.0] * len(points)
    resumed = [0] * len(points)
    summaries: list[dict | None] = [None] * len(points)

    def finish(j):
        pt = points[j]
        sc = pt.scenario
        runs = [results[j][r] for r in range(sc.config.monte_carlo.runs)]
        summary = sc.experiment.summarise(sc.config, runs)
        record = provenance_record(sc, resumed=resumed[j], wall=time.perf_counter() - t_start)
        record["compute_time_s"] = compute_s[j]
        summary = {**_header(sc), **summary, "provenance": record}
        write_outputs(Path(pt.out), sc, summary, runs, figures)
        summaries[j] = summary
        results[j] = {}
        if on_point_done:
            on_point_done(j, summary, runs)

    def arrived(i, arrays, seconds, was_saved):
        j, r = owner[i]
        results[j][r] = arrays
        compute_s[j] += seconds or 0.0  # a resumed run counts with the time it was computed in
        if was_saved:
            resumed[j] += 1
        elif on_run_done:
            on_run_done(j, r)
        if len(results[j]) == points[j].scenario.config.monte_carlo.runs:
            finish(j)

    name = desc or (points[0].scenario.name if len(points) == 1 else f"{len(points)} points")
    compute(tasks, executor, progress, name, arrived, keep=False)
    for j in range(len(points)):  # a point with no runs to wait for
        if summaries[j] is None:
            finish(j)
    return summaries


def run_scenario(scenario: Scenario, out, executor=None, progress=True, on_run_done=None) -> dict:
    """Run (or resume) the Monte Carlo of ``scenario`` into ``out``; returns the summary dict.

    ``executor``: where runs execute (:mod:`scenarios.executors`; default serial). ``on_run_done(r)``
    is called after run r has been saved (tests use it to interrupt a run).
    """
    hook = None if on_run_done is None else (lambda j, r: on_run_done(r))
    return run_points([Point(scenario, Path(out))], executor, progress, hook)[0]


def _header(scenario: Scenario) -> dict:
    cfg = scenario.config
    return {
        "scenario": scenario.name,
        "experiment": cfg.experiment,
        "description": scenario.description,
        "runs": cfg.monte_carlo.runs,
        "seed": cfg.monte_carlo.seed,
    }


def provenance_record(scenario: Scenario, resumed: int, wall: float) -> dict:
    """What produced a summary: the resolved config, the overrides, versions, revision, date, time."""
    return {
        "source": scenario.source,
        "overrides": list(scenario.overrides),
        "config": scenario.resolved(),
        "fingerprint": scenario.fingerprint(),
        "runs": scenario.config.monte_carlo.runs,
        "seed": scenario.config.monte_carlo.seed,
        "runs_resumed": resumed,
        "versions": provenance.versions(),
        "git": provenance.git_revision(),
        "date": provenance.now(),
        "wall_time_s": wall,
    }


# ---- outputs -------------------------------------------------------------------------------------
def json_ready(obj, path="", bad=None):
    """A copy with every non-finite float replaced by ``None``; their key paths are appended to ``bad``."""
    if isinstance(obj, dict):
        return {k: json_ready(v, f"{path}.{k}" if path else str(k), bad) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_ready(v, f"{path}[{i}]", bad) for i, v in enumerate(obj)]
    if isinstance(obj, float | np.floating) and not math.isfinite(obj):
        if bad is not None:
            bad.append(f"{path} = {obj}")
        return None
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def table_markdown(summary: dict, experiment) -> str:
    """``table.md``: what was run (the provenance header) and the experiment's table."""
    p = summary["provenance"]
    v, git = p["versions"], p["git"]
    rev = f" (git {git['commit'][:10]}{', modified' if git['dirty'] else ''})" if git.get("commit") else ""
    cfg = p["config"]
    overrides = ", ".join(f"`{o}`" for o in p["overrides"]) or "none"
    lines = [
        f"# {summary['scenario']}: {summary['runs']} runs, seed {summary['seed']}",
        "",
        summary.get("description", ""),
        "",
        f"- experiment `{summary['experiment']}` from `{p['source']}`; overrides: {overrides}",
        f"- {cfg['time']['duration']:g} s at dt = {cfg['time']['dt']:g} s per run; "
        f"{p['runs'] - p['runs_resumed']} runs computed, {p['runs_resumed']} resumed",
        f"- cooptrack {v['cooptrack']}{rev}, casadi {v['casadi']}, numpy {v['numpy']}, scipy {v['scipy']}; "
        f"{p['date']}, wall time {p['wall_time_s']:.1f} s, compute {p.get('compute_time_s', 0.0):.1f} s "
        "(all runs, each counted with the time it was computed in)",
        "",
        experiment.table(summary),
    ]
    return "\n".join(lines)


def write_outputs(out: Path, scenario: Scenario, summary: dict, results: list[dict], figures=True) -> None:
    """The figures (unless ``figures`` is false: ``cooptrack plot`` draws them later), then
    ``summary.json`` (listing them) and ``table.md``; ``summary`` gains ``figures``."""
    drawn = draw_figures(out, scenario, summary, results) if figures else []
    summary["figures"] = [str(p.relative_to(out)) for p in drawn]
    write_curves(
        out / "curves.csv", scenario.config.time.times, scenario.experiment.curves(scenario.config, results)
    )
    bad: list[str] = []
    clean = json_ready(summary, bad=bad)
    for b in bad:
        _warn(f"summary: {b} is not finite; written as null")
    text = json.dumps(clean, indent=2, allow_nan=False) + "\n"
    atomic_write(out / "summary.json", lambda f: f.write(text.encode()))
    table = table_markdown(summary, scenario.experiment)
    atomic_write(out / "table.md", lambda f: f.write(table.encode()))


def write_curves(path: Path, t, curves: dict) -> None:
    """``curves.csv``: a column ``t (s)`` and one per curve (RMSE over the runs at each time)."""
    names = ["t (s)", *curves]
    data = np.column_stack([t, *curves.values()])
    lines = [",".join(f'"{n}"' for n in names)] + [",".join(f"{v:.9g}" for v in row) for row in data]
    text = "\n".join(lines) + "\n"
    atomic_write(path, lambda f: f.write(text.encode()))


def draw_figures(out: Path, scenario: Scenario, summary: dict, results: list[dict]) -> list[Path]:
    folder = make_folder(Path(out) / "figures")
    return scenario.experiment.figures(scenario.config, summary, results, folder)


def replot(out) -> list[Path]:
    """Redraw the figures of a finished run folder from its saved runs and ``summary.json``."""
    out = Path(out)
    path = out / "summary.json"
    try:
        config, source, fingerprint = folder_config(out)
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    summary = json.loads(read_regular(path, MAX_SUMMARY_BYTES))
    try:
        scenario = from_data(config, source)
    except ScenarioError as e:
        raise ScenarioError(f"{path}: its configuration does not validate: {e}") from None
    if fingerprint not in scenario.fingerprints():
        found = summary_differences(config, scenario.resolved()).lstrip(":, ")
        raise ScenarioError(
            f"{path}: its configuration, read by this cooptrack, no longer gives the fingerprint its runs "
            f"were made with ({found or 'the same values; the fingerprint is of another schema'}); rerun "
            "the scenario into a new folder"
        )
    runs = scenario.config.monte_carlo.runs
    done = load_runs(scenario, out, runs, then="skipped")
    missing = [r for r in range(runs) if r not in done]
    if missing:
        raise ScenarioError(
            f"{out}: {len(missing)} of {runs} run files missing or unusable "
            f"(first: {run_file(out, missing[0])}); rerun the scenario into {out} first"
        )
    return draw_figures(out, scenario, summary, [done[r] for r in range(runs)])
