"""The tracking loop as small steppers, with R Monte-Carlo runs advancing together in lockstep.

One step ``t_k = k T_s`` of every run of a batch, each stage one object with one job:

    seen = sensing.step(k, states)                    # what each UAV measures (each run's own draws)
    attitude = correction.step(seen)                  # the attitudes corrected from the platforms
    priors = local_filters.predict(k), fusion.predict(k)  # the filters' predictions to t_k
    measured = localisation.step(seen, attitude, priors)  # the filters' range/bearing observations
    local = local_filters.step(k, measured)           # per run, UAV and method: the update
    fused = fusion.step(k, measured)                  # per run: the central filter's update
    plan = planning.step(k, states, fused, measured)  # the controls to t_k+1 (None at the last step)
    observer(Step(k, states, seen, measured, local, fused, plan, seconds))
    states = dynamics.step(k, states, plan)

Every stage works on arrays with the run axis first (UAV states ``(R, n, 5)``, filter estimates
``(R, ..., 6)``), and a run draws its random numbers from its own seed's stream only, so a run gives
the same numbers alone or in any batch. The closed loop of section 6.2 (:mod:`closed_loop`) and the
ideal-localisation tracking experiment (:mod:`tracking`) are the same loop with other stages. The
observer receives the typed record of each step (:class:`Step`), from which an experiment derives the
arrays a run returns; the stage times of the step are part of it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from estimation.imm import IMM
from estimation.measurement import Observation
from nmpc import uav as uav_model
from nmpc.controller import BatchController, BatchStep
from nmpc.problem import Snapshot
from scenarios.progress import advance

#: the stages of one step, in order (the keys of :attr:`Step.seconds`)
STAGES = ("sensing", "correction", "localisation", "local filters", "fused filter", "planner", "dynamics")


@dataclass(frozen=True)
class Measured:
    """The range/bearing observations of one step that the filters take, per run, method and UAV.

    ``z (R, L, n, 2)``, ``R (R, L, n, 2, 2)`` (the white part with bias-aware filters),
    ``G (R, L, n, 2, n_b)`` the bias Jacobians (``None`` for white filters), ``sensor (R, n, 2)`` the
    UAVs' measured positions; ``X (R, L, n, 3)`` the localised target positions (``None`` when the
    observation is the range/bearing itself). ``L`` indexes the methods (navigation, corrected).
    ``R_fused (R, n, 2, 2)`` and ``G_fused (R, n, 2, n_b)``: the corrected observations' noise and
    bias Jacobians as the fused filter takes them (evaluated at its own prediction; ``None`` when the
    noise does not depend on the receiving filter).
    """

    z: np.ndarray
    R: np.ndarray
    sensor: np.ndarray
    G: np.ndarray | None = None
    X: np.ndarray | None = None
    R_fused: np.ndarray | None = None
    G_fused: np.ndarray | None = None


@dataclass(frozen=True)
class Estimate:
    """A stack of filters' combined estimates: ``x (B..., n)``, ``P (B..., n, n)``, ``mu (B..., M)``
    (``n`` > 6 when the biases are estimated as states; the target is ``[..., :6]``)."""

    x: np.ndarray
    P: np.ndarray
    mu: np.ndarray


@dataclass(frozen=True)
class Step:
    """Everything one step of a batch produced: the step index, the UAV states at ``t_k`` ``(R, n,
    5)``, the sensing stage's output, the filters' observations, the local filters' estimates (or
    ``None``), the fused estimate, the planner's step (``None`` at the last step or without a planner)
    and the seconds each stage took (all runs of the batch together, :data:`STAGES`)."""

    k: int
    uav_states: np.ndarray
    seen: object
    measured: Measured
    local: Estimate | None
    fused: Estimate
    plan: BatchStep | None
    seconds: dict[str, float] = field(default_factory=dict)

    def snapshot(self, r: int = 0) -> Snapshot:
        """Run ``r``'s planner input at this step: the UAV states, the fused estimate of the target's
        6 states and its covariance, and the measurement noise the planner was given (for replays)."""
        R = (
            None
            if self.plan is None or self.plan.measurement_cov is None
            else self.plan.measurement_cov[r].copy()
        )
        x, P = self.fused.x[r, :6], self.fused.P[r, :6, :6]
        return Snapshot(self.uav_states[r].copy(), x.copy(), P.copy(), None, R)


class ClosedLoop:
    """The loop of :data:`STAGES` over ``steps + 1`` samples for the runs of a batch; see the module
    docstring. ``start (R, n, 5)``: the UAV states at t = 0."""

    def __init__(
        self, steps, start, sensing, correction, localisation, local_filters, fusion, planning, dynamics
    ):
        self.steps, self.start = steps, np.asarray(start, dtype=float)
        self.sensing, self.correction, self.localisation = sensing, correction, localisation
        self.local_filters, self.fusion, self.planning, self.dynamics = (
            local_filters,
            fusion,
            planning,
            dynamics,
        )

    def run(self, observer: Callable[[Step], None]) -> None:
        """Step every run from t = 0 to the end, handing each step's record to ``observer``."""
        try:
            self._run(observer)
        finally:  # the planner's solver memory back at once, also when a run fails
            close = getattr(self.planning, "close", None)
            if close is not None:
                close()

    @property
    def localisation_uses_priors(self) -> bool:
        """Whether the localisation takes the filters' predictions (else they are not combined)."""
        return bool(getattr(self.localisation, "uses_priors", False))

    def _run(self, observer) -> None:
        states, last = self.start, self.steps
        for k in range(last + 1):
            t = _Clock()
            seen = t.lap("sensing", self.sensing.step(k, states))
            attitude = t.lap("correction", self.correction.step(seen))
            wanted = self.localisation_uses_priors
            prior_local = t.lap("local filters", self.local_filters.predict(k, wanted))
            prior_fused = t.lap("fused filter", self.fusion.predict(k, wanted))
            priors = (prior_local, prior_fused)
            measured = t.lap("localisation", self.localisation.step(seen, attitude, priors))
            local = t.lap("local filters", self.local_filters.step(k, measured))
            fused = t.lap("fused filter", self.fusion.step(k, measured))
            plan = t.lap("planner", self.planning.step(k, states, fused, measured) if k < last else None)
            after = t.lap("dynamics", self.dynamics.step(k, states, plan) if k < last else states)
            observer(Step(k, states, seen, measured, local, fused, plan, t.seconds))
            states = after
            advance(k + 1, last + 1)  # the progress bar's share of this batch's runs


def both(*observers) -> Callable[[Step], None]:
    """One observer that hands each step to every one of ``observers`` in turn."""

    def observe(step: Step) -> None:
        for o in observers:
            o(step)

    return observe


class _Clock:
    """The seconds each stage of one step took."""

    def __init__(self):
        self.seconds, self.t = {}, time.perf_counter()

    def lap(self, stage, value):
        now = time.perf_counter()
        self.seconds[stage] = self.seconds.get(stage, 0.0) + now - self.t
        self.t = now
        return value


# ---- stages shared by the experiments -----------------------------------------------------------
class Skip:
    """A stage the loop does not have (no attitude correction, no local filters): returns ``None``."""

    def step(self, *args):
        return None

    def predict(self, k, estimate=True):
        return None


class FilterBank:
    """A stack of IMM filters started from the first step's observations and stepped with each later
    step's. ``start(observations) -> IMM`` builds the stack; ``observe(measured) -> observations``
    picks what this bank takes from a step."""

    def __init__(self, start: Callable[[list[Observation]], IMM], observe: Callable[[Measured], list]):
        self.start, self.observe = start, observe
        self.filter: IMM | None = None

    def predict(self, k: int, estimate: bool = True) -> Estimate | None:
        """Predict the stack to step ``k``; its combined prediction if ``estimate`` (``None`` before
        its first step, or when not asked for): where the step's observations' noise may be
        evaluated (``noise_point = "prediction"``)."""
        if self.filter is None:
            return None
        f = self.filter
        f.predict()
        return Estimate(f.x, f.P, f.mu) if estimate else None

    def step(self, k: int, measured: Measured) -> Estimate:
        """The stack started from, or updated with, step ``k``'s observations (after :meth:`predict`)."""
        observations = self.observe(measured)
        if self.filter is None:
            self.filter = self.start(observations)
        else:
            self.filter.update(observations)
        f = self.filter
        return Estimate(f.x, f.P, f.mu)


class Planning:
    """The receding-horizon planner of every run on its fused estimate (the target's 6 states) and,
    with ``measurement_noise = "localisation"``, each UAV's range/bearing noise as the fused filter
    takes it (:attr:`Measured.R_fused`, or index ``method`` of :attr:`Measured.R`)."""

    def __init__(self, controller: BatchController, localisation_noise: bool, method: int = 0):
        self.controller, self.localisation_noise, self.method = controller, localisation_noise, method

    def close(self) -> None:
        self.controller.close()

    def step(self, k, states, fused: Estimate, measured: Measured) -> BatchStep:
        R = None
        if self.localisation_noise:
            R = measured.R[:, self.method] if measured.R_fused is None else measured.R_fused
        return self.controller.step(states, fused.x[:, :6], fused.P[:, :6, :6], measurement_cov=R)


class UavDynamics:
    """Each UAV applies its first control through the UAV model (``nmpc.uav``)."""

    def __init__(self, config):
        self.config = config

    def step(self, k, states, plan: BatchStep):
        return uav_model.step(states, plan.controls, self.config)


class StraightFlight:
    """Each UAV flies straight at its initial speed and heading: its position at ``t_k+1`` is
    ``start + t_k+1 v``."""

    def __init__(self, start, times):
        self.start, self.times = np.asarray(start, dtype=float), np.asarray(times, dtype=float)
        psi, v = self.start[..., 2], self.start[..., 3]
        self.velocity = v[..., None] * np.stack([np.cos(psi), np.sin(psi)], axis=-1)

    def step(self, k, states, plan):
        out = states.copy()
        out[..., :2] = self.start[..., :2] + self.times[k + 1] * self.velocity
        return out
