"""What the experiments share: the target's path and its segments, a UAV's start, the planner
table's derived defaults, per-segment means, and the CasADi objects a worker builds once: the
attitude-correction tools and the planners' solvers."""

from __future__ import annotations

import math
import threading
from functools import lru_cache
from typing import Annotated

import numpy as np

from estimation.attitude import AttitudeCorrector, CorrectionConfig, Localiser
from estimation.config import ANGLE, Config, PositiveFloat, Vec2
from estimation.filters import filter_config
from estimation.truth import TurnWindow, coordinated_turn_truth
from nmpc.controller import Controller
from nmpc.solvers import make_solver

ImmByDefault = filter_config("imm")


def correction_tools(config: CorrectionConfig, n_platforms: int) -> tuple[AttitudeCorrector, Localiser]:
    """The corrector and the localiser (one problem posed for both) of a run, built once per process
    and thread and reused by its runs, which carry no state from one call to the next."""
    return _correction_tools(config, n_platforms, threading.get_ident())


@lru_cache(maxsize=8)
def _correction_tools(config, n_platforms, thread):
    corrector = AttitudeCorrector(config, n_platforms)
    return corrector, Localiser(n_platforms, corrector.problem)


def planner_solver(settings):
    """The solver of planner ``settings`` (:data:`nmpc.solvers.PlannerSettings`), built once per process
    and thread: a worker running many runs (of one or of several sweep points) builds each distinct
    planner once. Solvers carry no state from one solve to the next (the warm start is an argument),
    so a reused solver gives the same results as a new one."""
    return _planner_solver(settings, threading.get_ident())


@lru_cache(maxsize=16)
def _planner_solver(settings, thread):
    return make_solver(settings)


#: Per planner step: wall time of the solve (ms), iterations, failed (0/1), fallback applied (0/1), the
#: cost J of the applied plan (NaN on a fallback), the violation of the solver's final iterate and
#: whether the plan applied is a budget stop's last iterate (0/1; runs saved before it: NaN).
PLANNER_KEYS = ("solve_ms", "iterations", "failed", "fallback", "cost", "violation", "budget_stop")


def planner_records(history) -> dict[str, np.ndarray]:
    """A controller's :attr:`~nmpc.controller.Controller.history` as the arrays of :data:`PLANNER_KEYS`."""
    return {
        "solve_ms": np.array([r.wall_time * 1e3 for r in history]),
        "iterations": np.array([r.iterations for r in history], dtype=float),
        "failed": np.array([r.status == "failed" for r in history], dtype=float),
        "fallback": np.array([r.fallback for r in history], dtype=float),
        "cost": np.array([r.cost for r in history]),
        "violation": np.array([r.violation for r in history]),
        "budget_stop": np.array([r.budget_stop for r in history], dtype=float),
    }


def planner_entries(result, prefix: str = "") -> dict[str, np.ndarray]:
    """The :data:`PLANNER_KEYS` arrays of a run file read directly (``result[prefix + key]``, e.g. a
    replay's recorded runs); a key the run was saved without (it predates the key) is NaN at every
    step. Runs read by the runner already have it so (``scenarios.runner.ADDED_ARRAYS``)."""
    steps = np.shape(result[prefix + "solve_ms"])
    return {k: result[prefix + k] if prefix + k in result else np.full(steps, np.nan) for k in PLANNER_KEYS}


def make_controller(settings) -> Controller:
    """A new receding-horizon controller (fresh plan and history) around the cached solver."""
    return Controller(
        planner_solver(settings), warm_start=settings.warm_start, max_violation=settings.max_violation
    )


class Target(Config):
    """The target: constant speed, heading rate piecewise constant in time."""

    start: Vec2
    """Position (x, y) at t = 0 (m)."""
    velocity: Vec2
    """Velocity (vx, vy) at t = 0 (m/s)."""
    turns: list[TurnWindow] = []
    """Turn windows (``[[target.turns]]`` with ``start``, ``end`` in s and ``rate_deg`` in deg/s)."""

    def truth(self, time) -> np.ndarray:
        """The true states ``(steps + 1, 6)`` ``[x, vx, ax, y, vy, ay]`` at ``time.times``."""
        return coordinated_turn_truth(*self.start, *self.velocity, time.dt, time.steps, self.turns)[1]


class UavStart(Config):
    """Where a UAV starts: position, heading (towards the target's start unless given) and speed."""

    start: Vec2
    """Position (x, y) at t = 0 (m)."""
    heading: Annotated[float | None, ANGLE] = None
    """Initial heading, counter-clockwise from east (rad); unset: towards the target's start."""
    speed: PositiveFloat = 100.0
    """Initial speed (m/s), kept when flying straight."""


#: Closest a UAV may be to a cooperative platform (m, 3-D): nearer, the RTK's metre of position
#: error is more than 0.06 deg of the line of sight the attitude correction turns on (and at zero the
#: line of sight is undefined).
MIN_PLATFORM_RANGE = 1000.0
#: Closest a UAV may be to the target, horizontally (m): nearer, the bearing to the target turns on
#: metres of error (and straight over it is undefined).
MIN_TARGET_RANGE = 1000.0


def closest_approach(a0, a1, b0, b1) -> float:
    """The smallest distance between two points moving in straight lines from ``a0``, ``b0`` to ``a1``,
    ``b1`` over the same span (any dimension; a point that stays put has its end equal its start)."""
    d0 = np.asarray(a0, float) - np.asarray(b0, float)
    v = (np.asarray(a1, float) - np.asarray(a0, float)) - (np.asarray(b1, float) - np.asarray(b0, float))
    vv = float(v @ v)
    s = 0.0 if vv == 0.0 else min(1.0, max(0.0, -float(d0 @ v) / vv))
    return float(np.linalg.norm(d0 + s * v))


def check_geometry(uav_paths, platform_paths, target_path, when: str) -> None:
    """ValueError naming the key if a UAV comes within :data:`MIN_PLATFORM_RANGE` of a platform or
    :data:`MIN_TARGET_RANGE` of the target (horizontally). Paths are ``(key, start, end)``, 3-D for
    the UAVs and platforms, the target's first two coordinates used; ``when``: over what span."""
    for ukey, u0, u1 in uav_paths:
        for pkey, p0, p1 in platform_paths:
            d = closest_approach(u0, u1, p0, p1)
            if d < MIN_PLATFORM_RANGE:
                raise ValueError(
                    f"{pkey} is {d:.4g} m from {ukey} {when}: a platform must be at least "
                    f"{MIN_PLATFORM_RANGE:g} m from every UAV (its line of sight corrects the attitude)"
                )
        _, t0, t1 = target_path
        d = closest_approach(u0[:2], u1[:2], t0[:2], t1[:2])
        if d < MIN_TARGET_RANGE:
            raise ValueError(
                f"{ukey} is {d:.4g} m from the target horizontally {when}: a UAV must stay at least "
                f"{MIN_TARGET_RANGE:g} m from it (over it, the bearing is undefined)"
            )


#: The example instance's target standard deviations per axis: position (m), velocity (m/s),
#: acceleration (m/s^2).
EXAMPLE_STD = (100.0, 5.0, 0.1)


def example_instances(path, cfg, planner) -> None:
    """``instances.txt`` beside a generated planner (``cooptrack codegen``): the planning instance
    at the scenario's start, for its example program: the UAVs' initial states, the target's start
    and velocity with the standard deviations :data:`EXAMPLE_STD` on every axis, no warm plan, and
    with ``measurement_noise = "localisation"`` the planner's own range/bearing noise per UAV."""
    from nmpc import codegen
    from nmpc.problem import Snapshot

    (x, y), (vx, vy) = cfg.target.start, cfg.target.velocity
    sp, sv, sa = EXAMPLE_STD
    states = initial_states(cfg.uavs, cfg.target)
    meas = np.stack([planner.R] * len(cfg.uavs)) if planner.measurement_noise == "localisation" else None
    snap = Snapshot(
        states,
        np.array([x, vx, 0.0, y, vy, 0.0]),
        np.diag([sp**2, sv**2, sa**2] * 2),
        measurement_cov=meas,
    )
    codegen.write_instances(path, planner, [snap])


def initial_states(uavs, target: Target) -> np.ndarray:
    """``(n_uav, 5)`` UAV states ``[x, y, psi, v, omega]`` at t = 0 (no turn)."""
    tx, ty = target.start
    rows = []
    for u in uavs:
        psi = math.atan2(ty - u.start[1], tx - u.start[0]) if u.heading is None else u.heading
        rows.append([u.start[0], u.start[1], psi, u.speed, 0.0])
    return np.array(rows)


def white_filter_only(filt, experiment: str):
    """ValueError unless ``filter.bias`` is ``"white"``: only the closed loop models the systematic
    errors as biases (its localisations give their Jacobians)."""
    if filt.bias != "white":
        raise ValueError(
            f'filter.bias = "{filt.bias}": the {experiment} experiment takes only "white"; '
            '"consider" and "estimate" are the closed loop\'s (experiment = "closed-loop")'
        )


def fill_planner(planner, n_uav: int, dt: float, sigma_r: float, sigma_theta: float):
    """The planner settings with what the scenario determines filled in unless given: ``n_uav``,
    ``uav.T_s`` (the sample time) and the noise the Fisher information assumes; ValueError if a given
    ``n_uav`` or ``T_s`` disagrees with the scenario."""
    given = planner.model_fields_set
    derived = {"n_uav": n_uav, "sigma_r": sigma_r, "sigma_theta": sigma_theta}
    changes = {k: v for k, v in derived.items() if k not in given}
    if "T_s" not in planner.uav.model_fields_set:
        changes["uav"] = planner.uav.replace(T_s=dt)
    p = planner.replace(**changes) if changes else planner
    if p.n_uav != n_uav:
        raise ValueError(f"planner.n_uav = {p.n_uav}: must equal the number of [[uavs]] ({n_uav})")
    if not math.isclose(p.uav.T_s, dt, rel_tol=1e-12):
        raise ValueError(f"planner.uav.T_s = {p.uav.T_s:g} s: must equal time.dt ({dt:g} s)")
    return p


def planner_summary(views: list[dict]) -> dict:
    """The planner's statistics over runs given as ``planner_view`` dictionaries: ``steps``, the solve
    time's median and p95 (ms), the median iterations, ``failures``, ``fallbacks``,
    ``budget_stops`` (steps that flew a budget stop's last iterate; ``None`` when no view records
    them), ``cost_mean`` (over the steps a plan was solved) and ``violation_max`` (``None`` when no
    step has one)."""
    get = {k: np.concatenate([v[k] for v in views]) for k in PLANNER_KEYS}
    stops = get["budget_stop"]
    ms, cost, viol = get["solve_ms"], get["cost"], get["violation"]
    solved = np.isfinite(cost)
    return {
        "steps": int(ms.size),
        "solve_ms_median": float(np.median(ms)),
        "solve_ms_p95": float(np.percentile(ms, 95)),
        "iterations_median": float(np.median(get["iterations"])),
        "failures": int(get["failed"].sum()),
        "fallbacks": int(get["fallback"].sum()),
        "budget_stops": int(np.nansum(stops)) if np.isfinite(stops).any() else None,
        "cost_mean": float(cost[solved].mean()) if solved.any() else None,
        "violation_max": float(np.nanmax(viol)) if np.isfinite(viol).any() else None,
    }


def command_variation(controls, uav, t, transient_s: float) -> dict[str, float]:
    """How much the applied commands change from step to step: the mean of ``|u_k - u_(k-1)|`` over
    runs, UAVs and the steps with ``t_k >= transient_s``, per command, in units of its range
    (``2 dv_max`` for the speed, ``2 omega_max`` for the turn rate). ``controls (runs, K, n_uav, 2)``,
    the command applied at ``t[:K]``. 0: constant commands; 1: a jump between the bounds every step."""
    du = np.abs(np.diff(np.asarray(controls, dtype=float), axis=1))  # the change arriving at t[1:K]
    keep = np.asarray(t)[1 : du.shape[1] + 1] >= transient_s
    if not keep.any():
        return {"speed": None, "turn_rate": None}
    mean = du[:, keep].mean(axis=(0, 1, 2))
    return {"speed": float(mean[0] / (2 * uav.dv_max)), "turn_rate": float(mean[1] / (2 * uav.omega_max))}


def segments(cfg) -> list[tuple[str, float, float]]:
    """``[(label, start, end)]``: the straight stretches and the turn windows, in time order."""
    end = cfg.time.duration
    out, t0 = [], 0.0
    for w in sorted(cfg.target.turns, key=lambda w: w.start):
        a, b = max(w.start, 0.0), min(w.end, end)
        if a >= end or b <= t0:
            continue
        if a > t0:
            out.append(("straight", t0, a))
        out.append(("right turn" if w.rate < 0 else "left turn", max(a, t0), b))
        t0 = b
    if t0 < end:
        out.append(("straight", t0, end))
    return out


def segment_masks(cfg):
    """``[(label, start, end, mask over time.times)]`` for the segments that hold a sample."""
    t = cfg.time.times
    out = []
    for label, a, b in segments(cfg):
        sel = (t >= a) & (t < b) if b < t[-1] else (t >= a)
        if sel.any():  # a window shorter than a step holds no sample
            out.append((label, a, b, sel))
    return out


def los_separation(uav_xy, target_xy) -> np.ndarray:
    """Angles (deg, in [0, 180]) between the UAVs' lines of sight to the target, per UAV pair:
    ``uav_xy (..., n, 2)``, ``target_xy (..., 2)`` -> ``(..., n (n - 1) / 2)`` in the order (0, 1),
    (0, 2), ..., (1, 2), ..."""
    d = np.asarray(target_xy)[..., None, :] - np.asarray(uav_xy)
    b = np.arctan2(d[..., 1], d[..., 0])
    n = b.shape[-1]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    diff = np.stack([b[..., i] - b[..., j] for i, j in pairs], axis=-1)
    return np.degrees(np.abs(np.angle(np.exp(1j * diff))))
