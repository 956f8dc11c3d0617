"""``codegen``: the generated C planner (:mod:`nmpc.codegen`) behind the solver protocol.

At construction the planner of the problem's configuration is generated, built with ``make`` (a C
compiler and libm) into ``build_dir`` under the SHA-256 of its recipe (:func:`recipe_digest`), and
loaded with ctypes; a build already in the cache is reused without generating anything, so the
generator and the compiler run once per configuration and machine, never inside a solve. A solve
is one call of the C entry point, which solves like the ``sqp`` solver, iteration for iteration;
the workspace keeps the multipliers of its last converged solve for the next warm start (they are
not returned as ``duals``; a solve without a warm plan starts from zero multipliers).
``Solution.violation`` is the final iterate's, as the C planner reports it
(``{name}_last_violation``; 0 for a failed solve, as the Python solvers give). Joint mode only.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import casadi as ca
import numpy as np
from pydantic import Field

from estimation.config import Config, PositiveFloat
from nmpc import codegen
from nmpc.problem import Problem
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Solution, Trace, WarmStart
from nmpc.solvers._common import MaxTime, check_transcription, finish
from nmpc.solvers.sqp import SqpOptions

try:
    import fcntl
except ImportError:  # no POSIX file locks (Windows)
    fcntl = None

#: the C statuses that are solver statuses of the same name (the others are failures)
_STATUS = {"converged": "converged", "max_iter": "max_iter", "max_time": "max_time"}
#: generated solver memories per loaded library: several solvers of one configuration in a process
MAX_WORKSPACES = 16


class CodegenOptions(Config):
    """The generated SQP's iterations and tolerances (those of ``sqp``) and its build."""

    max_iter: Annotated[int, Field(ge=0)] = 50
    """SQP iterations per solve (a budget: status ``max_iter`` when spent)."""
    max_time: MaxTime = None
    """Wall-time budget per solve (s; unset: none), checked in C before every SQP iteration
    (the generated ``*_set_budget``; not part of the build); status ``max_time`` when spent."""
    trace: bool = False
    """Record the iterates (``Solution.trace``) by solving each state again from the same warm
    start at every smaller iteration budget (the C solve has no callback): iterate k's time is
    that of a solve stopped at k, and the solve returned is the one with the full budget (its
    ``wall_time`` leaves the re-solves out)."""
    tol_pr: PositiveFloat = 1e-8
    """Primal stopping tolerance (scaled problem)."""
    tol_du: PositiveFloat = 1e-6
    """Dual stopping tolerance (scaled problem)."""
    acceptable_du: PositiveFloat = 1e-4
    """A vanishing step counts as converged below this dual infeasibility."""
    regularization: Annotated[float, Field(ge=0)] = 1e-6
    """delta, the Hessian's regularisation of directions the cost does not see."""
    warm_after_max_iter: bool = False
    """Keep the multipliers of a solve stopped at ``max_iter`` for the next one (real-time
    iterations with ``max_iter`` 1 or 2; the default keeps a converged solve's only, as ``sqp``)."""
    build_dir: str = "codegen_cache"
    """Folder of the built planners."""
    cflags: str = "-O2"
    """Compiler flags."""

    def sqp(self) -> SqpOptions:
        return SqpOptions(
            max_iter=self.max_iter,
            tol_pr=self.tol_pr,
            tol_du=self.tol_du,
            acceptable_du=self.acceptable_du,
            regularization=self.regularization,
        )


#: what the generated C depends on besides the configuration: the generator and the models it poses
_SOURCES = [Path(__file__).resolve().parents[2] / pkg for pkg in ("nmpc", "estimation")]


def recipe_digest(config, options: CodegenOptions, name: str, flags: str) -> str:
    """SHA-256 of everything the built planner follows from: the configuration (its planner fields
    as :func:`nmpc.codegen.check_config` gives them to the generator, so planner settings and a
    bare configuration of the same planner share a build), the options but the build folder, the
    time budget and the trace (set at run time), the compiler flags, the CasADi version and the sources of
    ``nmpc`` and ``estimation`` (Python and C templates). Computed without generating, so that a
    cached build costs no generation."""
    digest = hashlib.sha256()
    recipe = (
        ca.__version__,
        flags,
        name,
        codegen.check_config(config).model_dump_json(),  # the planner's own fields, as generated
        options.model_dump_json(exclude={"build_dir", "max_time", "trace"}),  # set at run time
    )
    for part in recipe:
        digest.update(part.encode() + b"\0")
    for root in _SOURCES:
        for path in sorted(root.rglob("*")):
            if path.suffix in (".py", ".c", ".h") or path.name == "Makefile":
                digest.update(str(path.relative_to(root.parent)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def build(config, options: CodegenOptions, name: str = "ctp") -> Path:
    """The folder of the built planner for ``config`` (generated and compiled unless cached)."""
    cache = Path(options.build_dir)
    cache.mkdir(parents=True, exist_ok=True)
    flags = f"{options.cflags} -DCASADI_MAX_NUM_THREADS={MAX_WORKSPACES}"
    target = cache / f"{name}_{recipe_digest(config, options, name, flags)[:16]}"
    if (target / f"lib{name}.so").exists():
        return target
    if shutil.which("make") is None:
        raise RuntimeError("codegen needs make and a C compiler")
    # one build per recipe: workers starting together wait for the first one's build
    with open(cache / f".{target.name}.lock", "w") as lock:
        if fcntl is not None:  # without POSIX locks (Windows) two workers may build it twice
            fcntl.flock(lock, fcntl.LOCK_EX)
        if not (target / f"lib{name}.so").exists():
            _compile(config, options, name, flags, cache, target)
    return target


def _compile(config, options, name, flags, cache: Path, target: Path) -> None:
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        src = codegen.generate(config, Path(tmp) / "src", name, options.sqp(), options.warm_after_max_iter)
        run = subprocess.run(
            ["make", "-s", "-C", str(src), f"CFLAGS={flags}"], capture_output=True, text=True
        )
        if run.returncode != 0:
            raise RuntimeError(f"building the generated planner failed: {run.stderr.strip()[-500:]}")
        try:
            os.replace(src, target)  # atomic: a build on another machine sharing the folder may win
        except OSError:
            if not (target / f"lib{name}.so").exists():
                raise


class CodegenSolver:
    """The generated C planner of the problem's configuration; build once, call :meth:`solve`."""

    name = "codegen"
    Options = CodegenOptions
    transcriptions = ("condensed", "lifted-information")
    #: why it refuses the other transcription
    why_not = "it is the sqp solver generated as C"
    #: the planner modes it solves (checked when a scenario is loaded)
    modes = ("joint",)

    def __init__(self, problem: Problem, options: CodegenOptions | None = None):
        check_transcription(type(self), problem.config.transcription)
        if problem.fixed:
            raise ValueError("codegen generates the joint planner: planner.mode must be 'joint'")
        self.problem = problem
        self.options = o = options or CodegenOptions()
        self.ss = SingleShooting(problem)
        self.folder = build(problem.config, o)
        self.library = self.folder / "libctp.so"
        self._planner = None

    @property
    def planner(self) -> codegen.GeneratedPlanner:
        """The planner of :meth:`solve` on a workspace of its own (one solver memory of the
        library's :data:`MAX_WORKSPACES`), made at the first solve: a solver used only through
        :meth:`batch` takes none."""
        if self._planner is None:
            self._planner = codegen.GeneratedPlanner(self.library, self.problem.config)
            self._planner.set_budget(self.options.max_iter, self.options.max_time or 0.0)
        return self._planner

    def batch(self, runs: int) -> CodegenBatch:
        """A batch solver of ``runs`` problems per call on workspaces of its own (for
        :class:`nmpc.controller.BatchController`)."""
        return CodegenBatch(self, runs)

    def solve(self, snapshot, warm_start: WarmStart | None = None) -> Solution:
        t0 = time.perf_counter()
        pb = self.problem
        snap = pb.check_snapshot(snapshot)
        mean = np.asarray(snapshot.target_mean, dtype=float)
        cov = np.asarray(snapshot.target_cov, dtype=float)
        if mean.shape != (6,):
            raise ValueError(f"codegen takes the 6-state estimate [x, vx, ax, y, vy, ay], got {mean.shape}")
        warm = None
        if warm_start is not None and warm_start.plan is not None:
            warm = np.asarray(warm_start.plan, dtype=float)
            if warm.shape != (pb.n_free, pb.N, 2):
                raise ValueError(
                    f"warm_start.plan must have shape ({pb.n_free}, {pb.N}, 2), got {warm.shape}"
                )
        args = (snap.uav_states, mean, cov, warm, snap.measurement_cov)
        trace = None
        if self.options.trace:
            before = self.planner.state()
        t_call = time.perf_counter()
        r = self.planner.solve(*args)
        seconds = time.perf_counter() - t_call
        if self.options.trace:  # the re-solves are not part of this solve's time
            t_trace = time.perf_counter()
            trace = self._trace(args, before, r, seconds)
            t0 += time.perf_counter() - t_trace
        status = _STATUS.get(r["status"], "failed")
        return finish(
            self.ss,
            r["plan"],
            pb.pack(snap, checked=True),
            t0=t0,
            iterations=r["iterations"],
            status=status,
            success=status != "failed",  # a budget's stop returns its last iterate, to be flown
            solver=self.name,
            message=r["status"],
            violation=0.0 if status == "failed" else r["violation"],
            trace=trace,
        )

    def _trace(self, args, before: bytes, final: dict, seconds: float) -> Trace:
        """The iterates of the solve just made: the same solve from the same warm start (the saved
        workspace ``before``) at each smaller iteration budget, timed call by call; the workspace is
        left as the full solve left it."""
        o, g = self.options, self.planner
        after = g.state()
        its, secs, plans = [], [], []
        for k in range(final["iterations"]):
            g.restore(before)
            g.set_budget(k, o.max_time or 0.0)
            t = time.perf_counter()
            r = g.solve(*args)
            secs.append(time.perf_counter() - t)
            its.append(r["iterations"])
            plans.append(r["plan"])
        g.restore(after)
        g.set_budget(o.max_iter, o.max_time or 0.0)
        its.append(final["iterations"])
        secs.append(seconds)
        plans.append(final["plan"])
        return Trace(np.array(its, dtype=int), np.array(secs), np.stack(plans))


@dataclass(frozen=True, eq=False)
class BatchSolution:
    """The solves of one call for ``R`` problems: ``plan (R, n_uav, N, 2)`` (inside the input box),
    and per problem its ``status`` (:data:`~nmpc.solution.Status`), ``success`` (not failed),
    ``cost`` (the problem cost of the plan, evaluated in C by the same function as the Python
    solvers'), ``iterations``, ``wall_time`` (s: the C solve plus an equal share of the call's
    Python overhead) and ``violation`` (the final iterate's; 0 for a failed solve, as
    :class:`CodegenSolver` gives)."""

    plan: np.ndarray
    status: tuple
    success: np.ndarray
    cost: np.ndarray
    iterations: np.ndarray
    wall_time: np.ndarray
    violation: np.ndarray


class CodegenBatch:
    """The generated planner solving the ``runs`` problems of a step in one C call (no CasADi
    evaluation around it); each run's workspace keeps its multipliers for its next warm start."""

    def __init__(self, solver: CodegenSolver, runs: int):
        self.problem, self.runs = solver.problem, int(runs)
        self.generated = codegen.GeneratedBatch(solver.library, solver.problem.config, self.runs)
        self.generated.set_budget(solver.options.max_iter, solver.options.max_time or 0.0)

    def solve(
        self, uav_states, target_mean, target_cov, warm_plans=None, measurement_cov=None
    ) -> BatchSolution:
        t0 = time.perf_counter()
        r = self.generated.solve(uav_states, target_mean, target_cov, warm_plans, measurement_cov)
        status = tuple(_STATUS.get(s, "failed") for s in r["status"])
        wall = r["seconds"] + (time.perf_counter() - t0 - r["seconds"].sum()) / self.runs
        success = np.array([s != "failed" for s in status])
        violation = np.where(success, r["violation"], 0.0)
        return BatchSolution(r["plan"], status, success, r["cost"], r["iterations"], wall, violation)
