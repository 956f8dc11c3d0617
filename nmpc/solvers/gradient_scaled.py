"""``gradient-scaled``: the paper's gradient method made sound — projected gradient on the box.

The same single-shooting cost and costate gradient as ``gradient`` (:mod:`nmpc.costate`), but

* controls in units of their bounds, ``z = (u - [v0, 0]) / [dv_max, omega_max] in [-1, 1]``, and the
  cost normalised per solve, ``f(z) = scale (J(u(z)) - J(start))`` with ``scale = 1/|df/dz|_inf`` at the
  start (:meth:`nmpc.single_shooting.SingleShooting.scaling`), so one step size fits both controls;
* the bounds handled by projection ``z+ = Pi(z - t grad f)`` instead of penalties;
* the step ``t`` from the Barzilai-Borwein rule ``t = s's / s'y`` (clipped), reduced by backtracking
  until the Armijo condition ``f(z+) <= f(z) + c grad f'(z+ - z)`` holds (spectral projected gradient,
  Birgin, Martinez & Raydan 2000, monotone variant);
* stop when the projected-gradient step ``|Pi(z - grad f) - z|_inf < tol`` (first-order optimality on
  the box), or when the iteration or time budget is spent. Starts from the warm start (default) or
  straight flight.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from estimation.config import Config, PositiveFloat
from nmpc.costate import costate_gradient_function
from nmpc.problem import Problem
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Solution, WarmStart
from nmpc.solvers._common import MaxTime, Recorder, check_transcription, finish, start_plan


class ScaledGradientOptions(Config):
    """Stopping rule, line search and start of the projected spectral gradient."""

    max_iter: Annotated[int, Field(ge=0)] = 100
    """Gradient iterations per solve (a budget: status ``max_iter`` when spent)."""
    max_time: MaxTime = None
    """Wall-time budget per solve call (s; unset: none), checked before every iteration; status
    ``max_time`` when spent."""
    trace: bool = False
    """Record the iterates and when each was reached (``Solution.trace``, for anytime curves)."""
    tol: PositiveFloat = 1e-6
    """Stop when the projected-gradient step is below tol (scaled units)."""
    armijo: PositiveFloat = 1e-4
    """Sufficient-decrease constant."""
    backtrack: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.5
    """Step reduction factor of the backtracking."""
    max_backtracks: Annotated[int, Field(ge=0)] = 30
    """Backtracking steps per iteration."""
    step_min: PositiveFloat = 1e-6
    """Lower clip of the Barzilai-Borwein step."""
    step_max: PositiveFloat = 1e3
    """Upper clip of the Barzilai-Borwein step."""
    warm: bool = True
    """Start from the warm start (else from straight flight)."""


class ScaledGradientSolver:
    """Spectral projected gradient on the scaled controls; build once per problem."""

    name = "gradient-scaled"
    Options = ScaledGradientOptions
    transcriptions = ("condensed",)
    #: why it refuses the other transcription
    why_not = "it plans by single shooting"

    def __init__(self, problem: Problem, options: ScaledGradientOptions | None = None):
        check_transcription(type(self), problem.config.transcription)
        self.problem = problem
        self.options = options or ScaledGradientOptions()
        self.ss = SingleShooting(problem)
        self.gradient = costate_gradient_function(self.ss)
        shape = (problem.n_free, problem.N, 2)
        self._c = np.broadcast_to(problem.uav.u_center, shape).ravel()
        self._h = np.broadcast_to(problem.uav.u_halfwidth, shape).ravel()

    def solve(self, snapshot, warm_start: WarmStart | None = None) -> Solution:
        pb, o = self.problem, self.options
        rec = Recorder(o.max_time, o.trace)
        t0 = rec.t0
        snap = pb.check_snapshot(snapshot)
        p = pb.pack(snap, checked=True)
        plan0 = start_plan(pb, snap, warm_start) if o.warm else pb.straight_plan()
        J0, scale = self.ss.scaling(plan0, p)
        c, h = self._c, self._h

        def f(z):
            J, g = self.gradient(c + h * z, p)
            return scale * (float(J) - J0), scale * h * np.asarray(g).ravel()

        z = np.clip((plan0.ravel() - c) / h, -1.0, 1.0)
        rec.keep(0, c + h * z)
        fz, gz = f(z)
        t, it, status, message = 1.0, 0, "max_iter", ""
        if not np.isfinite(fz):
            status = "failed"
        while status == "max_iter" and it < o.max_iter:
            if np.max(np.abs(np.clip(z - gz, -1.0, 1.0) - z)) < o.tol:
                status = "converged"
                break
            if rec.spent():
                status, message = (
                    "max_time",
                    f"time budget of {o.max_time * 1e3:g} ms spent after {it} iterations",
                )
                break
            it += 1
            for _ in range(o.max_backtracks + 1):
                z_new = np.clip(z - t * gz, -1.0, 1.0)
                f_new, g_new = f(z_new)
                if np.isfinite(f_new) and f_new <= fz + o.armijo * gz @ (z_new - z):
                    break
                t *= o.backtrack
            else:  # no decrease along the projected arc within floating-point precision
                status = "converged" if np.isfinite(fz) else "failed"
                message = "line search stalled"
                break
            s, y = z_new - z, g_new - gz
            sy = s @ y
            t = float(np.clip(s @ s / sy, o.step_min, o.step_max)) if sy > 0 else o.step_max
            z, fz, gz = z_new, f_new, g_new
            rec.keep(it, c + h * z)
        else:
            if status == "max_iter" and np.max(np.abs(np.clip(z - gz, -1.0, 1.0) - z)) < o.tol:
                status = "converged"
        rec.keep(it, c + h * z, last=True)
        return finish(
            self.ss,
            (c + h * z).reshape(pb.n_free, pb.N, 2),
            p,
            t0=t0,
            iterations=it,
            status=status,
            success=status != "failed",
            solver=self.name,
            message=message,
            trace=rec.result((pb.n_free, pb.N, 2)),
        )
