"""The solvers, one module each, all behind :class:`nmpc.solution.Solver`:

* ``ipopt`` (:mod:`nmpc.solvers.ipopt`): interior point, multiple shooting, warm-started primal and dual;
* ``gradient`` (:mod:`nmpc.solvers.gradient`): the paper's Algorithm 1, penalty gradient descent;
* ``gradient-scaled`` (:mod:`nmpc.solvers.gradient_scaled`): projected spectral gradient on the box;
* ``sqp`` (:mod:`nmpc.solvers.sqp`): sqpmethod + qrqp with a Gauss-Newton-type Hessian;
* ``fatrop`` (:mod:`nmpc.solvers.fatrop`): structure-exploiting interior point on the lifted
  transcription (:mod:`nmpc.lifted`);
* ``codegen`` (:mod:`nmpc.solvers.codegen`): the ``sqp`` solver generated as self-contained C
  (:mod:`nmpc.codegen`), built once and called through ctypes.

``ipopt`` poses the problem in the configuration's ``transcription``; fatrop always lifts, the others
always condense, and refuse the other choice with a one-line error (:func:`check_transcription`, also
run when a scenario is loaded; ``auto`` resolves to their one choice).

:func:`make_solver` builds one for a configuration: joint, or distributed per the paper's J_i (section 4)
(:class:`~nmpc.solvers.distributed.DistributedSolver` runs one of them per UAV in turn).
:data:`PlannerSettings` is a whole planner — the problem (:class:`nmpc.problem.PlannerConfig`), the
solver by name, its options and the warm-start switch — as one typed object, a discriminated union
on ``solver`` so that the options are those of the chosen solver (a scenario's ``[planner]`` table).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, Tag, create_model, model_validator

from estimation.config import model_tag
from nmpc.problem import PlannerConfig, Problem
from nmpc.solvers._common import check_transcription, resolve_transcription
from nmpc.solvers.codegen import CodegenOptions, CodegenSolver
from nmpc.solvers.distributed import DistributedSolver
from nmpc.solvers.fatrop import FatropOptions, FatropSolver
from nmpc.solvers.gradient import GradientOptions, GradientSolver
from nmpc.solvers.gradient_scaled import ScaledGradientOptions, ScaledGradientSolver
from nmpc.solvers.ipopt import IpoptOptions, IpoptSolver
from nmpc.solvers.sqp import SqpOptions, SqpSolver

SOLVERS = {
    "ipopt": (IpoptSolver, IpoptOptions),
    "gradient": (GradientSolver, GradientOptions),
    "gradient-scaled": (ScaledGradientSolver, ScaledGradientOptions),
    "sqp": (SqpSolver, SqpOptions),
    "fatrop": (FatropSolver, FatropOptions),
    "codegen": (CodegenSolver, CodegenOptions),
}
DEFAULT_SOLVER = "ipopt"


class _PlannerTable(PlannerConfig):
    warm_start: bool = True
    """Start each solve from the previous plan shifted by one step (and the solver's multipliers);
    false solves every step cold from straight flight."""

    @model_validator(mode="after")
    def _transcription(self):
        check_transcription(self.solver, self.transcription)
        return self


def _settings_class(name, opt_cls):
    cls_name = opt_cls.__name__.replace("Options", "Planner")
    cls = create_model(
        cls_name,
        __base__=_PlannerTable,
        __module__=__name__,
        __doc__=f"A planner solved by ``{name}``.",
        solver=(Literal[name], Field(name, description="The solver, by name: " + ", ".join(SOLVERS) + ".")),
        options=(opt_cls, Field(opt_cls(), description=f"Options of ``{name}``: {opt_cls.__doc__}")),
    )
    globals()[cls_name] = cls  # importable by name, so that settings pickle (process pools)
    return Annotated[cls, Tag(name)]


PlannerSettings = Annotated[
    _settings_class("ipopt", IpoptOptions)
    | _settings_class("gradient", GradientOptions)
    | _settings_class("gradient-scaled", ScaledGradientOptions)
    | _settings_class("sqp", SqpOptions)
    | _settings_class("fatrop", FatropOptions)
    | _settings_class("codegen", CodegenOptions),
    model_tag(default=DEFAULT_SOLVER, key="solver"),
]


def make_solver(config: PlannerConfig, name: str | None = None, options=None):
    """Build the solver ``name`` once for ``config`` (``config.mode`` picks joint or distributed).

    ``config``: a :class:`PlannerConfig`, or planner settings (:data:`PlannerSettings`), whose
    ``solver`` and ``options`` are then the defaults of ``name`` and ``options``. ``options``: the
    solver's options object (e.g. :class:`IpoptOptions`) or a dict of its fields.
    """
    if name is None:
        name = getattr(config, "solver", DEFAULT_SOLVER)
        if options is None:
            options = getattr(config, "options", None)
    if name not in SOLVERS:
        raise ValueError(f"solver must be one of {tuple(SOLVERS)}, got {name!r}")
    cls, opt_cls = SOLVERS[name]
    if isinstance(options, dict):
        options = opt_cls(**options)
    elif options is not None and not isinstance(options, opt_cls):
        raise ValueError(f"options for {name!r} must be a {opt_cls.__name__} or a dict")
    config = resolve_transcription(name, config)
    if config.mode == "distributed":
        return DistributedSolver(config, lambda problem: cls(problem, options))
    return cls(Problem(config), options)


__all__ = [
    "SOLVERS",
    "CodegenOptions",
    "CodegenSolver",
    "DistributedSolver",
    "FatropOptions",
    "FatropSolver",
    "GradientOptions",
    "GradientSolver",
    "IpoptOptions",
    "IpoptSolver",
    "PlannerSettings",
    "ScaledGradientOptions",
    "ScaledGradientSolver",
    "SqpOptions",
    "SqpSolver",
    "check_transcription",
    "make_solver",
]
