"""The solvers, one module each, all behind :class:`nmpc.solution.Solver`:

* ``ipopt`` (:mod:`nmpc.solvers.ipopt`): interior point, multiple shooting, warm-started primal and dual;
* ``gradient`` (:mod:`nmpc.solvers.gradient`): the paper's Algorithm 1, penalty gradient descent;
* ``gradient-scaled`` (:mod:`nmpc.solvers.gradient_scaled`): projected spectral gradient on the box;
* ``sqp`` (:mod:`nmpc.solvers.sqp`): sqpmethod + qrqp with a Gauss-Newton-type Hessian;
* ``fatrop`` (:mod:`nmpc.solvers.fatrop`): structure-exploiting interior point on the lifted
  transcription (:mod:`nmpc.lifted`);
* ``codegen`` (:mod:`nmpc.solvers.codegen`): the ``sqp`` solver generated as self-contained C
  (:mod:`nmpc.codegen`), built once and called through ctypes.

Each solver class declares its name, options, the transcriptions it can solve and why it refuses
the others (:data:`CLASSES`); ``ipopt`` poses the problem in the configuration's ``transcription``,
fatrop always lifts, ``sqp`` and ``codegen`` condense or take the information-form lifted
transcription, the gradient solvers always condense, and each refuses the other choices with a
one-line error (:func:`check_transcription`, also run when a scenario is loaded; ``auto`` resolves
to their choice, :func:`nmpc.solvers._common.resolve_transcription`).

:func:`make_solver` builds one for a configuration: joint, or distributed per the paper's J_i (section 4)
(:class:`~nmpc.solvers.distributed.DistributedSolver` runs one of them per UAV in turn).
:data:`PlannerSettings` is a whole planner — the problem (:class:`nmpc.problem.PlannerConfig`), the
solver by name, its options and the warm-start switch — as one typed object, a discriminated union
on ``solver`` so that the options are those of the chosen solver (a scenario's ``[planner]`` table).
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, Tag, create_model, model_validator

from estimation.config import PositiveFloat, model_tag
from nmpc.problem import PlannerConfig, Problem
from nmpc.solvers import _common
from nmpc.solvers.codegen import CodegenOptions, CodegenSolver
from nmpc.solvers.distributed import DistributedSolver
from nmpc.solvers.fatrop import FatropOptions, FatropSolver
from nmpc.solvers.gradient import GradientOptions, GradientSolver
from nmpc.solvers.gradient_scaled import ScaledGradientOptions, ScaledGradientSolver
from nmpc.solvers.ipopt import IpoptOptions, IpoptSolver
from nmpc.solvers.sqp import SqpOptions, SqpSolver

#: The solver classes, in the order they are listed to a user. Each declares its ``name``, its
#: ``Options`` (the settings class of ``[planner.options]``), the ``transcriptions`` it can solve and
#: ``why_not`` the others; everything below is built from this list. A new solver is one module
#: with such a class, and one entry here.
CLASSES = (IpoptSolver, GradientSolver, ScaledGradientSolver, SqpSolver, FatropSolver, CodegenSolver)
#: ``{name: (solver class, options class)}``
SOLVERS = {c.name: (c, c.Options) for c in CLASSES}
DEFAULT_SOLVER = "ipopt"


def solver_class(name: str):
    """The solver class registered as ``name`` (ValueError naming the allowed ones)."""
    if name not in SOLVERS:
        raise ValueError(f"solver must be one of {tuple(SOLVERS)}, got {name!r}")
    return SOLVERS[name][0]


def check_transcription(solver: str, transcription: str) -> None:
    """:func:`nmpc.solvers._common.check_transcription` for the solver named ``solver``."""
    _common.check_transcription(solver_class(solver), transcription)


class _PlannerTable(PlannerConfig):
    warm_start: bool = True
    """Start each solve from the previous plan shifted by one step (and the solver's multipliers);
    false solves every step cold from straight flight."""
    max_violation: PositiveFloat | None = None
    """A solve stopped by its budget (``max_iter``, ``max_time``: real-time iterations stop so every
    step) is flown only if its final iterate's constraint violation (dynamics defects and soft rows
    in scaled units, the control box in units of its half-width) is at most this; otherwise the
    controller flies its fallback, the previous plan shifted. Unset: every budget stop with a finite
    cost is flown. A converged solve is flown whatever this is (nmpc.controller)."""

    @model_validator(mode="after")
    def _transcription(self):
        check_transcription(self.solver, self.transcription)
        modes = getattr(solver_class(self.solver), "modes", None)
        if modes is not None and self.mode not in modes:
            raise ValueError(
                f'mode = "{self.mode}": the {self.solver} solver plans in mode {" or ".join(modes)} only '
                f'(set planner.mode = "{modes[0]}" or choose another solver)'
            )
        return self


def _settings_class(cls):
    """The settings of a planner solved by ``cls``: the problem, ``solver = cls.name`` and its options."""
    name, opt_cls = cls.name, cls.Options
    settings = create_model(
        opt_cls.__name__.replace("Options", "Planner"),
        __base__=_PlannerTable,
        __module__=__name__,
        __doc__=f"A planner solved by ``{name}``.",
        solver=(Literal[name], Field(name, description="The solver, by name: " + ", ".join(SOLVERS) + ".")),
        options=(opt_cls, Field(opt_cls(), description=f"Options of ``{name}``: {opt_cls.__doc__}")),
    )
    globals()[settings.__name__] = settings  # importable by name, so that settings pickle (process pools)
    return Annotated[settings, Tag(name)]


#: A whole planner's settings (a scenario's ``[planner]`` table), discriminated by ``solver``.
PlannerSettings = Annotated[
    Union[tuple(_settings_class(c) for c in CLASSES)],  # noqa: UP007 - a union built from the list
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
    cls = solver_class(name)
    opt_cls = cls.Options
    if isinstance(options, dict):
        options = opt_cls(**options)
    elif options is not None and not isinstance(options, opt_cls):
        raise ValueError(f"options for {name!r} must be a {opt_cls.__name__} or a dict")
    config = _common.resolve_transcription(cls, config)
    if config.mode == "distributed":
        return DistributedSolver(config, lambda problem: cls(problem, options))
    return cls(Problem(config), options)


__all__ = [
    "CLASSES",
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
    "solver_class",
]
