"""The ``cooptrack`` command line.

    cooptrack --version
    cooptrack list                                   the shipped scenarios
    cooptrack config SCENARIO [--set key=value ...]  the resolved configuration, as TOML
    cooptrack run SCENARIO [options]                 a scenario's Monte Carlo (resumes)
    cooptrack reproduce attitude|tracking [options]  every section 6.1 / 6.2 scenario and a report
    cooptrack demo [options]                         paper-6.2a, a few runs: the main job
    cooptrack compare SCENARIO --solvers A,B,... [--snapshots] [--budget iterations=N,time=T] [options]
                                                     the same runs under every solver
    cooptrack sweep SCENARIO --grid key=v1,v2 ... [--zip] [options]
                                                     a seeded Monte Carlo at every grid point
    cooptrack replay DIR [--set filter.key=value ...] [options]
                                                     a closed-loop run folder's paths flown again
    cooptrack plot DIR                               redraw the figures of a finished run folder
    cooptrack codegen SCENARIO --out DIR [--set ...]  the scenario's planner as self-contained C

options: --runs N, --seed S, --workers W, --executor serial|process|dask, --scheduler ADDRESS,
--scheduler-timeout SECONDS, --batch N, --out DIR, --set key=value (repeatable), --quiet.
Bad input is one line naming the key and exits with status 2; a failed run exits with 1.
"""

from __future__ import annotations

import argparse
import sys
from importlib import metadata
from pathlib import Path


def _int_at_least(name, low):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {low}, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {low}, got {v}")
        return v

    return parse


def _batch(text):
    """``--batch``: ``auto`` (None) or an integer >= 1."""
    if text == "auto":
        return None
    try:
        return _int_at_least("--batch", 1)(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"--batch must be auto or an integer >= 1, got {text!r}") from None


def _out_dir(text):
    """``--out``: a folder path, not empty (``--out ''`` would write into the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("--out must be a folder path, got an empty string")
    return Path(text)


def _version() -> str:
    try:
        return metadata.version("cooptrack")
    except metadata.PackageNotFoundError:
        return "unknown"


def _set_option(p):
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario value in TOML syntax, e.g. --set planner.horizon=13 (repeatable)",
    )


def _run_options(p, out_help):
    p.add_argument("--runs", type=_int_at_least("--runs", 1), help="Monte-Carlo runs (default: the file's)")
    p.add_argument("--seed", type=_int_at_least("--seed", 0), help="base seed (default: the file's)")
    p.add_argument(
        "--workers",
        type=_int_at_least("--workers", 1),
        help="worker processes, of the pool or of the local Dask cluster (default 1)",
    )
    p.add_argument(
        "--executor",
        choices=["serial", "process", "dask"],
        help="where runs execute: this process, a pool of --workers processes (the default), or Dask",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a running Dask scheduler (tcp://host:8786); implies --executor dask. Without it, "
        "--executor dask starts a local cluster of --workers processes",
    )
    p.add_argument(
        "--scheduler-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="with --scheduler: how long connecting, and the scheduler's first answer, may each take "
        "(default 10 s)",
    )
    p.add_argument(
        "--batch",
        type=_batch,
        default=None,
        metavar="N",
        help="runs a worker steps together in lockstep, all of one scenario or sweep point (default "
        "auto: all missing runs in about 4 batches per worker, at most 32 runs each); results do not "
        "depend on it",
    )
    p.add_argument("--out", type=_out_dir, help=out_help)
    _set_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress messages")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cooptrack", description="Cooperative tracking of a maritime target by several UAVs."
    )
    p.add_argument("--version", action="version", version=f"cooptrack {_version()}")
    sub = p.add_subparsers(dest="command", required=True)

    sub.add_parser("list", help="list the shipped scenarios")

    c = sub.add_parser("config", help="print a scenario's resolved configuration (defaults included) as TOML")
    c.add_argument("scenario", help="a shipped scenario name or a TOML file")
    _set_option(c)

    r = sub.add_parser("run", help="run a scenario's Monte Carlo (resumes an interrupted run)")
    r.add_argument("scenario", help="a shipped scenario name (see `cooptrack list`) or a TOML file")
    _run_options(r, "output folder (default out/NAME)")

    rep = sub.add_parser(
        "reproduce",
        help="run a family of the paper's experiments and write a report",
        description="Run every scenario of a family of the paper's experiments into OUT/NAME and write "
        "OUT/report.md with their tables in the paper's layout. --runs, --seed and --set apply to each "
        "scenario; without --runs each uses the paper's run count.",
    )
    rep.add_argument(
        "family",
        choices=["attitude", "tracking"],
        help="attitude: the section 6.1 scenarios (Tables 2-7); "
        "tracking: the section 6.2 closed loop (Tables 11-13)",
    )
    _run_options(rep, "output folder (default out/reproduce-FAMILY)")

    d = sub.add_parser(
        "demo",
        help=f"the main job: the section 6.2(a) closed loop ({DEMO_SCENARIO}), {DEMO_RUNS} runs on 2 workers",
    )
    _run_options(d, "output folder (default out/demo)")
    d.set_defaults(workers=2)

    cmp = sub.add_parser(
        "compare",
        help="the same seeded runs under several solvers: one table and figures",
        description="Run the scenario's Monte Carlo under each solver with the same seeds into "
        "OUT/solvers/SOLVER, then write OUT/compare.md, OUT/compare.csv and OUT/figures/compare-*.png. "
        "A solver other than the file's starts from its default options.",
    )
    cmp.add_argument("scenario", help="a shipped scenario name or a TOML file with a [planner] table")
    cmp.add_argument(
        "--solvers",
        required=True,
        help="comma-separated solvers, e.g. ipopt,gradient,gradient-scaled,sqp,codegen",
    )
    cmp.add_argument(
        "--snapshots",
        action="store_true",
        help="record the closed loop under the scenario's own solver and plan from the same recorded "
        "states with every solver, each solve traced (cost reached vs time spent, anytime curves, "
        "budget shares and performance profiles; no closed-loop effects)",
    )
    cmp.add_argument(
        "--budget",
        action="append",
        default=[],
        metavar="KIND=VALUE",
        help="the same budget for every solver, repeatable or comma-separated: iterations=N per solve "
        "(unlimited: each solver to its own stopping rule) and time=T per solve (e.g. 10ms, 0.01); "
        "default: each solver's own max_iter and no time budget",
    )
    cmp.add_argument(
        "--options",
        action="append",
        default=[],
        metavar="SOLVER:KEY=VALUE",
        help="an option of one solver only (repeatable), e.g. ipopt:jit=true; --set applies to every solver",
    )
    _run_options(cmp, "output folder (default out/compare-NAME)")

    sw = sub.add_parser(
        "sweep",
        help="a seeded Monte Carlo at every point of a grid of scenario values",
        description="Run the scenario at every combination of the --grid values (or, with --zip, the "
        "i-th values together) into OUT/points/KEY=VALUE+..., then write the table OUT/sweep.csv, "
        "OUT/sweep.jsonl, OUT/sweep.md and OUT/figures/sweep-KEY.png. Every point is validated first.",
    )
    sw.add_argument("scenario", help="a shipped scenario name or a TOML file")
    sw.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="KEY=V1,V2,...",
        help="a scenario key and its values in TOML syntax, e.g. --grid planner.horizon=5,9,13 (repeatable)",
    )
    sw.add_argument("--zip", action="store_true", help="pair the grids' values instead of crossing them")
    _run_options(sw, "output folder (default out/sweep-NAME)")

    rp = sub.add_parser(
        "replay",
        help="fly a finished closed-loop run folder's recorded paths again, e.g. with other filter settings",
        description="Re-run the sensing, correction, localisation and filters of a finished closed-loop "
        "run folder along its recorded UAV paths, with its runs' own draws, into OUT (default "
        "FOLDER-replay). --set may change filter, fusion, noise_point, correction and metrics; --runs takes "
        "the folder's first runs. With no --set the replay reproduces the folder's runs exactly.",
    )
    rp.add_argument("folder", type=Path, help="a finished run folder of a closed-loop scenario")
    _run_options(rp, "output folder (default FOLDER-replay)")

    pl = sub.add_parser("plot", help="redraw the figures of a finished run folder from its saved runs")
    pl.add_argument("folder", type=Path, help="a folder written by run, demo or reproduce")

    cg = sub.add_parser(
        "codegen", help="generate the scenario's planner as self-contained C (build it with `make -C DIR`)"
    )
    cg.add_argument("scenario", help="a shipped scenario name or a TOML file with a [planner] table")
    cg.add_argument("--out", type=_out_dir, required=True, help="folder of the generated sources")
    cg.add_argument("--solver", choices=["sqp"], default="sqp", help="the generated solver (default sqp)")
    cg.add_argument("--name", default="ctp", help="C prefix of every symbol and file (default ctp)")
    _set_option(cg)
    return p


def _error(msg: str, code: int = 2) -> int:
    print(f"cooptrack: error: {msg}", file=sys.stderr)
    return code


DEMO_SCENARIO, DEMO_RUNS = "paper-6.2a", 6


def _overrides(args) -> tuple[list[str], dict[str, str]]:
    """The ``--set`` overrides plus those of ``--runs`` and ``--seed``, and which flag set what."""
    out, labels = list(args.overrides), {}
    for flag, key, value in (
        ("--runs", "monte_carlo.runs", args.runs),
        ("--seed", "monte_carlo.seed", args.seed),
    ):
        if value is not None:
            out.append(f"{key}={value}")
            labels[key] = flag
    return out, labels


def _executor(args):
    from scenarios.executors import make_executor

    return make_executor(args.workers, args.executor, args.scheduler, args.batch, args.scheduler_timeout)


def _run(name: str, args, default_out: Path | None = None) -> int:
    from scenarios.scenario import load

    sc = load(name, *_overrides(args))
    return _execute(sc, args.out or default_out or Path("out") / sc.name, args)


def _replay(args) -> int:
    from scenarios.config import ScenarioError
    from scenarios.scenario import replay

    sc = replay(args.folder, *_overrides(args))
    out = args.out or args.folder.with_name(args.folder.name + "-replay")
    if out.resolve() == args.folder.resolve():
        raise ScenarioError(f"--out {out}: the replayed folder itself; choose another folder")
    return _execute(sc, out, args)


def _execute(sc, out: Path, args) -> int:
    """Run ``sc``'s Monte Carlo into ``out`` and print its table and what it wrote."""
    from scenarios.runner import run_scenario

    with _executor(args) as executor:
        summary = run_scenario(sc, out, executor, progress=not args.quiet)
    print((out / "table.md").read_text())
    print(f"written: {out / 'summary.json'}, {out / 'table.md'}")
    print("figures: " + ", ".join(str(out / f) for f in summary["figures"]))
    return 0


def _compare(args) -> int:
    from scenarios.compare import parse_budget, parse_options, parse_solvers, run_compare

    solvers = parse_solvers(args.solvers)
    budget = parse_budget(args.budget)
    options = parse_options(args.options, solvers)
    out = args.out or Path("out") / f"compare-{Path(args.scenario).stem}"
    overrides, labels = _overrides(args)
    with _executor(args) as executor:
        result = run_compare(
            args.scenario,
            solvers,
            out,
            executor,
            not args.quiet,
            overrides,
            labels,
            args.snapshots,
            budget,
            options,
        )
    print(result["table"])
    print(f"written: {out / 'compare.md'}, {out / 'compare.csv'}, {out / 'compare.json'}")
    print("figures: " + ", ".join(str(p) for p in result["figures"]))
    return 0


def _sweep(args) -> int:
    from scenarios.sweep import parse_grid, run_sweep, sweep_points

    grid = parse_grid(args.grid)
    overrides, labels = _overrides(args)
    sweep_points(args.scenario, grid, args.zip, overrides, labels)  # every point valid before any work
    out = args.out or Path("out") / f"sweep-{Path(args.scenario).stem}"
    with _executor(args) as executor:
        rows, figures = run_sweep(
            args.scenario, grid, out, executor, not args.quiet, args.zip, overrides, labels
        )
    print((out / "sweep.md").read_text())
    print(f"written: {out / 'sweep.csv'}, {out / 'sweep.jsonl'}, {out / 'sweep.md'}, {out / 'sweep.json'}")
    print("figures: " + ", ".join(str(p) for p in figures))
    return 0


def _codegen(args) -> int:
    from nmpc import codegen
    from nmpc.solvers import SqpOptions
    from scenarios.experiments.common import example_instances
    from scenarios.output import prepare_output
    from scenarios.scenario import load

    sc = load(args.scenario, args.overrides)
    planner = getattr(sc.config, "planner", None)
    if planner is None:
        return _error(f"{sc.name} has no [planner] table to generate")
    options = planner.options if planner.solver == args.solver else SqpOptions()
    prepare_output(args.out, runs=False)  # a folder that can be written, before any work
    try:
        out = codegen.generate(planner, args.out, args.name, options)
    except ValueError as e:
        return _error(str(e))
    except OSError as e:
        return _error(f"--out {args.out}: cannot write there ({e.strerror or e})")
    example_instances(out / "instances.txt", sc.config, planner)
    print(f"written: {out} ({', '.join(sorted(p.name for p in out.iterdir()))})")
    print(f"build:   make -C {out}   (a C compiler and libm; see {out / 'README.md'})")
    print(f"run:     {out / 'example'} {out / 'instances.txt'}   (the planning instance at t = 0)")
    return 0


def main(argv=None) -> int:
    """The command line; every user error is one line (exit 2; a failed run 1), and Ctrl-C at any
    moment, from parsing the arguments on, is the one "interrupted" line (exit 130)."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("\ninterrupted: finished runs are saved; rerun the same command to resume", file=sys.stderr)
        return 130


def _main(argv) -> int:
    args = build_parser().parse_args(argv)
    from scenarios.config import ScenarioError
    from scenarios.executors import ExecutorError, WorkerDied
    from scenarios.output import OutputError
    from scenarios.runner import RunFailed

    try:
        if args.command == "list":
            from scenarios.scenario import load, shipped

            for name in shipped():
                print(f"{name:<16} {load(name).description}")
            return 0
        if args.command == "config":
            from estimation.config import to_toml
            from scenarios.scenario import load

            sc = load(args.scenario, args.overrides)
            header = f"{sc.name}: resolved from {sc.source}" + (
                f" with {' '.join(args.overrides)}" if args.overrides else ""
            )
            header += "\nSI units; angles in rad (their degrees in comments). Loads as a scenario file."
            sys.stdout.write(to_toml(sc.config, header))
            return 0
        if args.command == "run":
            return _run(args.scenario, args)
        if args.command == "demo":
            if args.runs is None:
                args.runs = DEMO_RUNS
            return _run(DEMO_SCENARIO, args, Path("out/demo"))
        if args.command == "replay":
            return _replay(args)
        if args.command == "compare":
            return _compare(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "reproduce":
            from scenarios import report

            out = args.out or Path(f"out/reproduce-{args.family}")
            overrides, labels = _overrides(args)
            reproduce = {"attitude": report.reproduce_attitude, "tracking": report.reproduce_tracking}[
                args.family
            ]
            with _executor(args) as executor:
                reproduce(out, overrides, executor, not args.quiet, labels)
            return 0
        if args.command == "codegen":
            return _codegen(args)
        if args.command == "plot":
            from scenarios.runner import replot

            for path in replot(args.folder):
                print(path)
            return 0
    except (ScenarioError, ExecutorError) as e:
        return _error(str(e))
    except (RunFailed, OutputError, WorkerDied) as e:
        return _error(f"{e}; finished runs are saved", code=1)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
