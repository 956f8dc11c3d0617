"""The closed loop of the paper's section 6.2: several UAVs plan, observe, correct and fuse in one run.

Every step ``t_k = k T_s``:

1. truth: the target on its coordinated-turn path; each UAV's state ``[x, y, psi, v, omega]`` at the
   planner's altitude, level with the heading of its velocity;
2. each UAV observes the target and the cooperative platforms in its body frame through its true
   attitude, with the systematic and random errors of its sensors; its RTK position and its
   navigation attitude carry their errors (``estimation.sensors``);
3. each UAV corrects its attitude from the platforms (``estimation.attitude``, one mapped call for
   all UAVs) and localises the target twice, with the navigation and with the corrected attitude,
   with first-order covariances turned into a range/bearing measurement from its RTK position;
4. filters: per UAV a local IMM-CIF on its navigation localisation and one on its corrected
   localisation (the single-UAV columns of the paper's tables), and one central IMM-CIF that fuses
   all UAVs' corrected measurements model by model (``estimation.fusion.cif_update``);
5. the planner (``nmpc.controller.Controller``) plans on the fused estimate and its covariance (with
   ``planner.measurement_noise = "localisation"`` also on the range/bearing noise of every UAV's
   corrected localisation, as the fused filter takes it); each UAV applies its first control through
   the UAV model (``nmpc.uav``, controls inside their box).

The filters and the controller are built once per run; the planner's solver, the attitude corrector
and the localiser once per worker (:func:`~scenarios.experiments.common.planner_solver`,
:func:`~scenarios.experiments.common.correction_tools`).
One run returns, per UAV and method, the squared horizontal position and velocity errors of the
local track and the squared 3-D error of the raw localisation; for the fused track the same and its
NEES and mode probabilities; the UAV states and the planner's controls, solve times, iterations,
failures, fallbacks, plan costs and constraint violations.
"""

from __future__ import annotations

import time as _time
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator
from scipy.linalg import block_diag
from scipy.stats import chi2

from estimation import sensors
from estimation.attitude import CorrectionConfig, ErrorModel, SystematicSplit, pack_params
from estimation.augmented import BiasedMeasurement, bias_std_ratio
from estimation.config import Config, PositiveVec3, Vec3
from estimation.filters import ImmFilter
from estimation.measurement import Observation, RangeBearing
from nmpc import uav as uav_model
from nmpc.solvers import PlannerSettings
from scenarios import plots
from scenarios.config import Name, ScenarioConfig, unique_names
from scenarios.experiments.common import (
    PLANNER_KEYS,
    ImmByDefault,
    Target,
    UavStart,
    correction_tools,
    fill_planner,
    initial_states,
    los_separation,
    make_controller,
    planner_records,
    planner_summary,
    segment_masks,
)
from scenarios.metrics import nees, rmse, rmse_curve
from scenarios.tables import markdown_table

LOCAL = ("navigation", "corrected")
STAGES = ("sensing", "correction", "localisation", "local filters", "fused filter", "planner", "dynamics")


class Platform(Config):
    """A cooperative platform at a known, fixed position."""

    position: Vec3
    """Position (m, ENU)."""


class Uav(UavStart):
    """A UAV of the loop: where it starts, its RTK, its two sensors and its navigation attitude."""

    name: Name = "uav"
    """UAV name (``navigation/NAME`` and ``corrected/NAME`` in the summary)."""
    rtk_std: PositiveVec3 = (1.0, 1.0, 1.0)
    """RTK position noise std per axis (m)."""
    target_sensor: sensors.SphericalErrors = sensors.SphericalErrors()
    """Errors of the target observation."""
    platform_sensor: sensors.SphericalErrors = sensors.SphericalErrors()
    """Errors of the platform observations."""
    attitude: sensors.AttitudeErrors = sensors.AttitudeErrors()
    """Navigation-attitude error (constant offset plus white error)."""


class ClosedLoopScenario(ScenarioConfig):
    """Section 6.2: the planned UAVs observe, correct their attitude, localise and fuse."""

    experiment: Literal["closed-loop"]
    """``"closed-loop"``: the section 6.2 closed loop."""
    target: Target
    """The target's path."""
    platforms: Annotated[list[Platform], Field(min_length=1)]
    """Cooperative platforms (``[[platforms]]``, at least one)."""
    uavs: Annotated[list[Uav], Field(min_length=1)]
    """The UAVs (``[[uavs]]``, at least one)."""
    correction: CorrectionConfig = CorrectionConfig()
    """How each UAV's attitude is corrected (the fast Gauss-Newton path by default)."""
    filter: ImmByDefault = ImmFilter()
    """The local and fused tracking filters."""
    systematic: Literal["fixed", "drawn"] = "fixed"
    """How the UAVs' systematic errors (sensor offsets, navigation-attitude offsets) are realised:
    ``fixed``, the configured offsets in every run (the paper's); ``drawn``, each offset drawn once
    per run from N(0, s^2), s the configured value, which is what the consider and estimate filters
    assume of them (their NEES over runs is then chi-square). One draw per sensor: a UAV's platform
    sensor has the same offset on every platform."""
    planner: PlannerSettings
    """The receding-horizon planner; ``n_uav``, ``uav.T_s``, ``sigma_r`` and ``sigma_theta`` default to
    the number of UAVs, ``time.dt`` and the first UAV's target-sensor random errors. The UAVs fly at
    ``planner.uav.altitude``."""

    @model_validator(mode="after")
    def _consistent(self):
        unique_names(self.uavs, "uavs")
        s = self.uavs[0].target_sensor
        planner = fill_planner(
            self.planner, len(self.uavs), self.time.dt, s.range_random_std, s.angle_random_std[0]
        )
        object.__setattr__(self, "planner", planner)  # the derived defaults, filled in once
        return self


Config = ClosedLoopScenario


def outputs(cfg: ClosedLoopScenario) -> dict[str, tuple[int, ...]]:
    K1, n, M = cfg.time.steps + 1, len(cfg.uavs), len(cfg.filter.names)
    per_track = ("pos2", "vel2", "loc3d2", "nees")
    out = {f"{m}/{u.name}/{k}": (K1,) for m in LOCAL for u in cfg.uavs for k in per_track}
    out.update({"fused/pos2": (K1,), "fused/vel2": (K1,), "fused/nees": (K1,), "fused/mu": (K1, M)})
    out.update({"fused/xy": (K1, 2), "truth/xy": (K1, 2), "uav/states": (K1, n, 5)})
    out.update({f"planner/{k}": (K1 - 1,) for k in PLANNER_KEYS})
    out["planner/controls"] = (K1 - 1, n, 2)
    if cfg.filter.bias == "estimate":  # how much the run told about each bias, at its end
        out["fused/bias_std_ratio"] = (len(bias_names(cfg)),)
    return out


def bias_names(cfg) -> list[str]:
    """The fused filter's biases in order: per UAV its target sensor's, each platform sensor's and
    its navigation attitude's offsets."""
    sph, att = ("range", "azimuth", "elevation"), ("yaw", "pitch", "roll")
    out = []
    for u in cfg.uavs:
        out += [f"{u.name} target {c}" for c in sph]
        out += [f"{u.name} platform{j + 1} {c}" for j in range(len(cfg.platforms)) for c in sph]
        out += [f"{u.name} attitude {c}" for c in att]
    return out


def _errors(est, X):
    """Squared horizontal position and velocity errors of ``est (..., 6)`` against ``X (..., 6)``."""
    e = est - X
    return e[..., 0] ** 2 + e[..., 3] ** 2, e[..., 1] ** 2 + e[..., 4] ** 2


class _Clock:
    """Seconds spent per stage of the loop (only when asked for)."""

    def __init__(self, totals):
        self.totals, self.t = totals, _time.perf_counter()

    def lap(self, stage):
        if self.totals is not None:
            now = _time.perf_counter()
            self.totals[stage] = self.totals.get(stage, 0.0) + now - self.t
            self.t = now


class _White:
    """``filter.bias = "white"``: the filters take the localisations' second-moment noise."""

    jacobian = False

    def local_observations(self, loc, rtk, rb):
        return [Observation(loc.z[i], loc.R[i], rtk[i, :2], rb) for i in range(len(rtk))]

    def fused_observations(self, local):
        return local

    def build(self, f, T, first, i):
        return f.build(T, *f.initial(first.z, first.sensor, first.R))


class _Biases:
    """``filter.bias = "consider"``: each UAV's systematic errors (target sensor, platform sensors,
    navigation attitude) are biases with their own prior in its local filters, all UAVs' stacked in
    the fused one."""

    jacobian = True

    def __init__(self, cfg, problem):
        n_p = len(cfg.platforms)
        self.splits = [
            SystematicSplit.of(problem, u.rtk_std, u.target_sensor, [u.platform_sensor] * n_p, u.attitude)
            for u in cfg.uavs
        ]
        self.B = [np.diag(s.var_bias) for s in self.splits]
        self.B_fused = block_diag(*self.B)
        self.offsets = np.cumsum([0] + [s.n_bias for s in self.splits])

    def local_observations(self, loc, rtk, rb):
        out = []
        for i, split in enumerate(self.splits):
            R_white, G = split.split(loc.J[i : i + 1])
            out.append(Observation(loc.z[i], R_white[0], rtk[i, :2], rb, G=G[0]))
        return out

    def fused_observations(self, local):
        out = []
        for i, o in enumerate(local):
            G = np.zeros((2, self.offsets[-1]))
            G[:, self.offsets[i] : self.offsets[i + 1]] = o.G
            out.append(Observation(o.z, o.R, o.sensor, o.model, G=G))
        return out

    def build(self, f, T, first, i):
        """The consider filter of UAV ``i`` (``None``: the fused one) started from ``first``."""
        B = self.B_fused if i is None else self.B[i]
        x0, P0, C0 = f.initial_consider(first.z, first.sensor, first.R, first.G, B)
        return f.build(T, x0, P0, B, C0)


class _EstimatedBiases(_Biases):
    """``filter.bias = "estimate"``: the same biases appended to the filters' states."""

    def local_observations(self, loc, rtk, rb):
        return [
            Observation(o.z, o.R, o.sensor, BiasedMeasurement(rb, o.G), G=o.G)
            for o in super().local_observations(loc, rtk, rb)
        ]

    def fused_observations(self, local):
        return [
            Observation(o.z, o.R, o.sensor, BiasedMeasurement(o.model.model, o.G), G=o.G)
            for o in super().fused_observations(local)
        ]

    def build(self, f, T, first, i):
        B = self.B_fused if i is None else self.B[i]
        x0, P0, C0 = f.initial_consider(first.z, first.sensor, first.R, first.G, B)
        return f.build_augmented(T, x0, P0, C0, B)


def run_once(
    cfg: ClosedLoopScenario, seed: int, timings: dict | None = None, record: list | None = None
) -> dict[str, np.ndarray]:
    """One seeded run: the arrays of :func:`outputs`. ``timings``, if given, accumulates the seconds
    spent in each of :data:`STAGES` (the benchmark's breakdown); ``record``, if given, receives the
    planner's input at every step (:class:`nmpc.problem.Snapshot`, for replays through other solvers)."""
    rng = np.random.default_rng(seed)
    K, T = cfg.time.steps, cfg.time.dt
    X = cfg.target.truth(cfg.time)
    uavs, n = cfg.uavs, len(cfg.uavs)
    plats = np.array([p.position for p in cfg.platforms])  # (n_p, 3)
    n_p = len(plats)
    altitude = cfg.planner.uav.altitude
    corrector, localiser = correction_tools(cfg.correction, n_p)
    controller = make_controller(cfg.planner, record=record is not None)
    plan_noise = cfg.planner.measurement_noise == "localisation"  # R of the latest localisations
    models = [
        ErrorModel.from_errors(u.rtk_std, u.target_sensor, [u.platform_sensor] * n_p, u.attitude)
        for u in uavs
    ]
    var_target = np.stack([m.var_target for m in models])  # (n, 3)
    # every UAV's errors as rows, so that one call draws for all UAVs
    err_t = sensors.ErrorRows.of([u.target_sensor for u in uavs])
    err_c = sensors.ErrorRows(
        *(np.repeat(a, n_p, axis=0) for a in sensors.ErrorRows.of([u.platform_sensor for u in uavs]))
    )
    err_a = sensors.ErrorRows.of([u.attitude for u in uavs])
    if cfg.systematic == "drawn":  # from their own stream: the white errors' draws stay the same
        bias_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
        d_t, d_c, d_a = (bias_rng.standard_normal((n, 3)) for _ in range(3))
        err_t = err_t._replace(systematic=d_t * err_t.systematic)
        err_c = err_c._replace(systematic=np.repeat(d_c, n_p, axis=0) * err_c.systematic)
        err_a = err_a._replace(systematic=d_a * err_a.systematic)
    held_run = np.array([u.attitude.random_model == "per-run" for u in uavs])
    held = None
    rtk_std = np.array([u.rtk_std for u in uavs])
    plats_rows = np.tile(plats, (n, 1))  # (n n_p, 3): UAV 0's platforms, then UAV 1's, ...
    rb = RangeBearing()
    f = cfg.filter
    noise = {"white": _White, "consider": _Biases, "estimate": _EstimatedBiases}[f.bias]
    noise = noise() if f.bias == "white" else noise(cfg, corrector.problem)
    out = {k: np.empty(shape) for k, shape in outputs(cfg).items()}
    local = fused = None
    states = initial_states(uavs, cfg.target)
    clock = _Clock(timings)
    for k in range(K + 1):
        out["uav/states"][k] = states
        pos = np.column_stack([states[:, :2], np.full(n, altitude)])
        att = np.column_stack([states[:, 2], np.zeros((n, 2))])  # level, heading psi
        target = np.array([[X[k, 0], X[k, 3], 0.0]])
        z_t = sensors.observe(np.repeat(target, n, axis=0), pos, att, err_t, rng)
        z_c = sensors.observe(
            plats_rows, np.repeat(pos, n_p, axis=0), np.repeat(att, n_p, axis=0), err_c, rng
        )
        z_c = z_c.reshape(n, n_p, 3)
        rtk = sensors.rtk_position(pos, rtk_std, rng)
        att_nav = sensors.navigation_attitude(att, err_a, rng)
        if held_run.any():  # the per-run random model: step 0's error held (same draws as white)
            held = att_nav - att if k == 0 else held
            att_nav[held_run] = att[held_run] + held[held_run]
        clock.lap("sensing")
        P = np.hstack(
            [
                pack_params(
                    rtk[i : i + 1],
                    att_nav[i : i + 1],
                    z_c[i : i + 1],
                    plats[None],
                    models[i],
                    cfg.correction.prior_weight,
                )
                for i in range(n)
            ]
        )
        att_cor = corrector.correct_many(P)
        clock.lap("correction")
        J = noise.jacobian
        locs = {
            "navigation": localiser.localise("navigation", att_nav, P, z_t, var_target, jacobian=J),
            "corrected": localiser.localise("corrected", att_cor, P, z_t, var_target, jacobian=J),
        }
        clock.lap("localisation")
        obs = {m: noise.local_observations(locs[m], rtk, rb) for m in LOCAL}
        obs_fused = noise.fused_observations(obs["corrected"])
        if k == 0:
            local = {(m, i): noise.build(f, T, o, i) for m in LOCAL for i, o in enumerate(obs[m])}
            fused = noise.build(f, T, obs_fused[0], None)
        else:
            for (m, i), filt in local.items():
                filt.predict()
                filt.update(obs[m][i])
        ix = [0, 1, 3, 4]
        for (m, i), filt in local.items():
            xs, Ps = filt.x[:6], filt.P[:6, :6]  # the target part of an augmented state
            pos2, vel2 = _errors(xs, X[k])
            key = f"{m}/{uavs[i].name}"
            out[f"{key}/pos2"][k], out[f"{key}/vel2"][k] = pos2, vel2
            out[f"{key}/loc3d2"][k] = np.sum((locs[m].X[i] - target[0]) ** 2)
            out[f"{key}/nees"][k] = nees(xs[ix] - X[k, ix], Ps[np.ix_(ix, ix)])
        clock.lap("local filters")
        if k > 0:
            fused.predict()
            fused.update(obs_fused)
        x, Pf = fused.x[:6], fused.P[:6, :6]
        out["fused/pos2"][k], out["fused/vel2"][k] = _errors(x, X[k])
        out["fused/nees"][k] = nees(x[ix] - X[k, ix], Pf[np.ix_(ix, ix)])
        out["fused/mu"][k] = fused.mu
        out["fused/xy"][k] = x[[0, 3]]
        out["truth/xy"][k] = X[k, [0, 3]]
        clock.lap("fused filter")
        if k == K:
            if f.bias == "estimate":
                out["fused/bias_std_ratio"] = bias_std_ratio(fused.P, noise.B_fused)
            break
        R_plan = np.stack([o.R for o in obs_fused]) if plan_noise else None
        u = controller.step(states, x, Pf, measurement_cov=R_plan)
        out["planner/controls"][k] = u
        clock.lap("planner")
        states = uav_model.step(states, u, cfg.planner.uav)
        clock.lap("dynamics")
    out.update({f"planner/{k}": v for k, v in planner_records(controller.history).items()})
    if record is not None:
        record.extend(controller.snapshots)
    return out


#: The headline numbers of a summary, as flattened keys (``scenarios.sweep.flatten``): what a sweep
#: plots and what a comparison gives intervals for ("rms": an RMSE, "mean": a mean over runs).
HEADLINE = {
    "metrics.fused.rmse_pos_m": ("fused position RMSE (m)", "rms"),
    "metrics.fused.rmse_vel_mps": ("fused velocity RMSE (m/s)", "rms"),
    "nees.fused_mean": ("fused NEES (4 if consistent)", "mean"),
    "planner.solve_ms_median": ("planner solve time, median (ms)", None),
}


def planner_view(cfg: ClosedLoopScenario, result: dict) -> dict[str, np.ndarray]:
    """One run as a solver comparison reads it: the fused track's squared errors, the UAVs' and the
    target's paths, and the planner's per-step records (:data:`PLANNER_KEYS`)."""
    view = {"pos2": result["fused/pos2"], "vel2": result["fused/vel2"]}
    view.update({"uav_xy": result["uav/states"][..., :2], "truth_xy": result["truth/xy"]})
    view.update({k: result[f"planner/{k}"] for k in PLANNER_KEYS})
    return view


# ---- summary ---------------------------------------------------------------------------------------
def _tracks(cfg):
    """``[(summary key, stored prefix)]``: every local track, then the fused one."""
    return [(f"{m}/{u.name}", f"{m}/{u.name}") for m in LOCAL for u in cfg.uavs] + [("fused", "fused")]


def _stack(results, key):
    return np.stack([r[key] for r in results])


def curves(cfg: ClosedLoopScenario, results: list[dict]) -> dict[str, np.ndarray]:
    """Per-time RMSE over the runs: ``TRACK pos (m)`` and ``TRACK vel (m/s)`` for every track."""
    out = {}
    for name, prefix in _tracks(cfg):
        out[f"{name} pos (m)"] = rmse_curve(_stack(results, f"{prefix}/pos2"))
        out[f"{name} vel (m/s)"] = rmse_curve(_stack(results, f"{prefix}/vel2"))
    return out


def summarise(cfg: ClosedLoopScenario, results: list[dict]) -> dict:
    """SPEC section 6's numbers for every track, the fused NEES per segment, planner and geometry."""
    t, tr = cfg.time.times, cfg.metrics.transient_s
    metrics = {}
    for name, prefix in _tracks(cfg):
        _, pos, pos_final = rmse(_stack(results, f"{prefix}/pos2"), t, tr)
        _, vel, vel_final = rmse(_stack(results, f"{prefix}/vel2"), t, tr)
        loc = f"{prefix}/loc3d2"
        pos3d = rmse(_stack(results, loc), t, tr)[1] if prefix != "fused" else pos
        metrics[name] = {
            "rmse_pos_m": pos,
            "rmse_vel_mps": vel,
            "rmse_pos_final_m": pos_final,
            "rmse_vel_final_mps": vel_final,
            "rmse_pos_3d_m": pos3d,
        }
    nees_all = _stack(results, "fused/nees")
    mu = _stack(results, "fused/mu").mean(axis=0)
    segs = [
        {
            "segment": label,
            "start_s": a,
            "end_s": b,
            "nees_mean": float(nees_all[:, sel & (t >= tr)].mean()) if (sel & (t >= tr)).any() else None,
            "mode_probabilities": dict(zip(cfg.filter.names, mu[sel].mean(axis=0).tolist(), strict=True)),
        }
        for label, a, b, sel in segment_masks(cfg)
    ]
    states = _stack(results, "uav/states")  # (runs, K1, n, 5)
    truth = _stack(results, "truth/xy")  # (runs, K1, 2)
    ranges = np.hypot(*(truth[:, :, None, :] - states[..., :2]).transpose(3, 0, 1, 2))
    summary = {
        "transient_s": tr,
        "duration_s": float(t[-1]),
        "uavs": [u.name for u in cfg.uavs],
        "metrics": metrics,
        "nees": {"fused_mean": float(nees_all[:, t >= tr].mean()), "segments": segs},
        "planner": {
            "solver": cfg.planner.solver,
            **planner_summary([planner_view(cfg, r) for r in results]),
        },
        "geometry": {"min_range_m": float(ranges.min())},
        "definitions": {
            "rmse_pos_m": "horizontal position of the track, over runs and steps with t >= transient_s",
            "rmse_vel_mps": "horizontal velocity of the track, t >= transient_s",
            "rmse_pos_final_m": "horizontal position at the final time",
            "rmse_pos_3d_m": "local tracks: the raw 3-D localisation, t >= transient_s; fused: its "
            "horizontal position, the target's height (0, the sea surface) being known",
            "nees": "fused track, (x, vx, y, vy), 4 degrees of freedom: 4 if consistent; t >= transient_s",
            "consistency": "every track's NEES as above, on the straight segments and in the turns; "
            "inside_band: share of steps whose NEES averaged over the runs is inside band_95",
            "los_separation_deg": "angle between two UAVs' lines of sight to the target, per UAV pair",
            "min_range_m": "smallest horizontal UAV-target range over all runs, UAVs and steps",
            "cost_mean": "planner: mean over runs and solved steps of the cost J of the applied plan",
            "violation_max": "planner: largest constraint violation of a solver's final iterate "
            "(before its plan is projected onto the input box)",
        },
    }
    if len(cfg.uavs) > 1:
        sep = los_separation(states[..., :2], truth)  # (runs, K1, pairs)
        names = [u.name for u in cfg.uavs]
        summary["geometry"].update(
            {
                "pairs": [f"{a}-{b}" for i, a in enumerate(names) for b in names[i + 1 :]],
                "los_separation_initial_deg": sep[:, 0].mean(axis=0).tolist(),
                "los_separation_final_deg": sep[:, -1].mean(axis=0).tolist(),
                "los_separation_mean_deg": sep[:, t >= tr].mean(axis=(0, 1)).tolist(),
            }
        )
    summary["platform_angle"] = _by_platform_angle(cfg, results, states, truth, t >= tr)
    summary["consistency"] = _consistency(cfg, results)
    return summary


def nees_band(runs: int, dof: int = 4, p: float = 0.95) -> tuple[float, float]:
    """The two-sided ``p`` band of a NEES averaged over ``runs`` independent runs (chi-square)."""
    a = (1.0 - p) / 2.0
    return float(chi2.ppf(a, dof * runs) / runs), float(chi2.ppf(1.0 - a, dof * runs) / runs)


def _consistency(cfg, results) -> dict:
    """Every track's NEES on (x, vx, y, vy) on the straight segments and in the turns (averaged over
    runs and steps after the transient), and the share of steps whose run-averaged NEES lies in the
    95 % band of the run count."""
    t, keep = cfg.time.times, cfg.time.times >= cfg.metrics.transient_s
    masks = segment_masks(cfg)
    straight = np.any([sel for label, _, _, sel in masks if label == "straight"], axis=0) & keep
    turns = np.any([sel for label, _, _, sel in masks if label != "straight"] or [t < 0], axis=0) & keep
    lo, hi = nees_band(len(results))
    out = {"filter_bias": cfg.filter.bias, "dof": 4, "band_95": [lo, hi]}
    if cfg.filter.bias == "estimate":  # 1: nothing learnt about the bias; small: observable
        ratio = np.nanmean(_stack(results, "fused/bias_std_ratio"), axis=0)
        out["bias_std_ratio"] = dict(
            zip(bias_names(cfg), [None if np.isnan(r) else float(r) for r in ratio], strict=True)
        )
    for name, prefix in _tracks(cfg):
        e = _stack(results, f"{prefix}/nees")
        per_step = e.mean(axis=0)[keep]
        out[name] = {
            "nees_straight": float(e[:, straight].mean()) if straight.any() else None,
            "nees_turns": float(e[:, turns].mean()) if turns.any() else None,
            "inside_band": float(np.mean((per_step >= lo) & (per_step <= hi))),
        }
    return out


ANGLE_BINS = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0)


def _by_platform_angle(cfg, results, states, truth, keep):
    """Each UAV's local-track position RMSE (horizontal; navigation and corrected) by the angle at the
    UAV between its lines of sight to the first platform and to the target, in :data:`ANGLE_BINS`
    (after the transient). Rotations about the line of sight to the platform are not observable: the
    nearer the target to that line, the less such a rotation moves the corrected target."""
    plat = np.asarray(cfg.platforms[0].position)
    h = cfg.planner.uav.altitude
    out = {"bins_deg": list(ANGLE_BINS)}
    for i, u in enumerate(cfg.uavs):
        uav3 = np.concatenate([states[..., i, :2], np.full(states.shape[:2] + (1,), h)], axis=-1)
        to_p = plat - uav3
        to_t = np.concatenate([truth, np.zeros(truth.shape[:2] + (1,))], axis=-1) - uav3
        cos = np.sum(to_p * to_t, axis=-1) / (np.linalg.norm(to_p, axis=-1) * np.linalg.norm(to_t, axis=-1))
        angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))[:, keep]
        which = np.digitize(angle, ANGLE_BINS[1:-1])
        row = {"share": [float(np.mean(which == b)) for b in range(len(ANGLE_BINS) - 1)]}
        for m in LOCAL:
            sq = _stack(results, f"{m}/{u.name}/pos2")[:, keep]
            row[f"{m}_rmse_pos_m"] = [
                float(np.sqrt(sq[which == b].mean())) if np.any(which == b) else None
                for b in range(len(ANGLE_BINS) - 1)
            ]
        out[u.name] = row
    return out


def table(summary: dict) -> str:
    m, T, end = summary["metrics"], summary["transient_s"], summary["duration_s"]
    rows = [
        (
            name.replace("/", " "),
            f"{v['rmse_pos_m']:.1f}",
            f"{v['rmse_pos_final_m']:.1f}",
            f"{v['rmse_vel_mps']:.3f}",
            f"{v['rmse_pos_3d_m']:.1f}",
        )
        for name, v in m.items()
    ]
    header = (
        "track",
        f"position RMSE, horizontal, t >= {T:g} s (m)",
        f"at t = {end:g} s (m)",
        "velocity RMSE (m/s)",
        "localisation RMSE, 3-D (m)",
    )
    segs = summary["nees"]["segments"]
    names = list(segs[0]["mode_probabilities"]) if segs else []
    seg_rows = [
        (
            s["segment"],
            f"{s['start_s']:g}-{s['end_s']:g} s",
            "-" if s["nees_mean"] is None else f"{s['nees_mean']:.2f}",
            *(f"{s['mode_probabilities'][n]:.3f}" for n in names),
        )
        for s in segs
    ]
    p, g = summary["planner"], summary["geometry"]
    lines = [
        markdown_table(header, rows),
        "",
        f"Fused NEES (4 if consistent) {summary['nees']['fused_mean']:.2f}; per segment, with the mean mode "
        "probabilities:",
        "",
        markdown_table(("segment", "span", "NEES", *names), seg_rows),
        "",
        f"Planner ({p['solver']}), {p['steps']} solves: median {p['solve_ms_median']:.2f} ms, "
        f"p95 {p['solve_ms_p95']:.2f} ms, {p['iterations_median']:g} iterations (median), "
        f"{p['failures']} failures, {p['fallbacks']} fallbacks.",
    ]
    if "pairs" in g:
        seps = ", ".join(
            f"{pair} {a:.0f}° -> {b:.0f}° (mean {c:.0f}°)"
            for pair, a, b, c in zip(
                g["pairs"],
                g["los_separation_initial_deg"],
                g["los_separation_final_deg"],
                g["los_separation_mean_deg"],
                strict=True,
            )
        )
        lines += ["", f"Line-of-sight separation, start -> end (mean after the transient): {seps}."]
    lines += ["", f"Closest horizontal approach to the target: {g['min_range_m'] / 1e3:.1f} km."]
    lines += ["", platform_angle_table(summary)]
    return "\n".join(lines) + "\n"


def platform_angle_table(summary: dict) -> str:
    """Markdown: the local tracks' RMSE by the platform-UAV-target angle (see ``_by_platform_angle``)."""
    pa = summary["platform_angle"]
    edges = pa["bins_deg"]
    header = ("UAV", "", *(f"{a:g}-{b:g}°" for a, b in zip(edges[:-1], edges[1:], strict=True)))
    rows = []
    for name in summary["uavs"]:
        row = pa[name]
        rows.append((name, "share of steps", *(f"{100 * s:.0f} %" for s in row["share"])))
        for m in LOCAL:
            vals = row[f"{m}_rmse_pos_m"]
            rows.append(("", f"{m} track RMSE (m)", *("-" if v is None else f"{v:.0f}" for v in vals)))
    return (
        "Each UAV's local-track position RMSE by the angle at the UAV between its lines of sight to the "
        "platform and to the target (after the transient):\n\n" + markdown_table(header, rows)
    )


def figures(cfg: ClosedLoopScenario, summary: dict, results: list[dict], folder: Path) -> list[Path]:
    """Trajectories, line-of-sight separation, RMSE, controls, mode probabilities, solve times."""
    t, n_runs, run0 = cfg.time.times, len(results), results[0]
    names = [u.name for u in cfg.uavs]
    c = curves(cfg, results)
    paths = [
        plots.trajectories_figure(
            folder / "trajectories.png",
            t,
            run0["uav/states"][..., :2],
            run0["truth/xy"],
            run0["fused/xy"],
            np.array([p.position[:2] for p in cfg.platforms]),
            names,
            f"{cfg.name}: run 0",
        ),
        plots.rmse_tracks_figure(
            folder / "rmse.png", t, c, names, summary["transient_s"], f"{cfg.name}", n_runs
        ),
        plots.controls_figure(
            folder / "controls.png", t[:-1], run0["planner/controls"], names, cfg.planner.uav, cfg.name
        ),
        plots.modes_figure(
            folder / "modes.png",
            t,
            _stack(results, "fused/mu").mean(axis=0),
            run0["fused/mu"],
            cfg.filter.names,
            cfg.target.turns,
            n_runs,
        ),
        plots.solve_time_figure(
            folder / "solve-time.png",
            t[:-1],
            _stack(results, "planner/solve_ms"),
            cfg.planner.solver,
            cfg.name,
        ),
        plots.nees_figure(
            folder / "nees.png",
            t,
            {name: _stack(results, f"{prefix}/nees").mean(axis=0) for name, prefix in _tracks(cfg)},
            names,
            nees_band(n_runs),
            cfg.target.turns,
            summary["transient_s"],
            f"{cfg.name} (filter.bias = {cfg.filter.bias})",
            n_runs,
        ),
    ]
    if len(names) > 1:
        sep = los_separation(_stack(results, "uav/states")[..., :2], _stack(results, "truth/xy"))
        paths.append(
            plots.los_figure(folder / "los-separation.png", t, sep, summary["geometry"]["pairs"], cfg.name)
        )
    return paths
