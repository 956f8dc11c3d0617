"""Tracking a manoeuvring target from UAVs with ideal localisation (the demo; SPEC sections 3-4).

The target follows a coordinated-turn path (:func:`estimation.truth.coordinated_turn_truth`). Each
UAV measures its range and bearing with white noise (no attitude or sensor bias: the localisation
of section 6.1 is taken as done), and one filter (the CV CIF or the IMM-CIF) fuses all UAVs'
measurements additively. Without a ``[planner]`` table every UAV flies straight at constant speed;
with one, the receding-horizon planner (:mod:`nmpc`) steers the UAVs on the fused estimate and its
covariance at every step, and each UAV follows its first control through the UAV model.

One run returns the per-step squared position and velocity errors, the NEES of position and
velocity, the mode probabilities, run-0-style trajectories, and with a planner its statistics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from estimation.filters import ImmFilter
from estimation.measurement import Observation, RangeBearing, RangeBearingNoise
from nmpc import uav as uav_model
from nmpc.solvers import PlannerSettings
from scenarios import plots
from scenarios.config import Name, ScenarioConfig, unique_names
from scenarios.experiments.common import (
    PLANNER_KEYS,
    ImmByDefault,
    Target,
    UavStart,
    fill_planner,
    initial_states,
    make_controller,
    planner_records,
    planner_summary,
    segment_masks,
    white_filter_only,
)
from scenarios.metrics import nees, rmse, rmse_curve
from scenarios.tables import markdown_table


class Uav(UavStart):
    """A UAV at the planner's altitude: straight flight, or steered by the planner."""

    name: Name = "UAV"
    """UAV name."""
    sensor: RangeBearingNoise = RangeBearingNoise()
    """Range/bearing noise of the UAV's measurement of the target."""


class TrackingScenario(ScenarioConfig):
    """UAVs observe a manoeuvring target by range and bearing; one filter fuses them."""

    experiment: Literal["tracking"]
    """``"tracking"``: UAVs on straight paths or steered by the planner track a manoeuvring target."""
    target: Target
    """The target's path."""
    uavs: Annotated[list[Uav], Field(min_length=1)]
    """The UAVs (``[[uavs]]``, at least one)."""
    filter: ImmByDefault = ImmFilter()
    """The fused tracking filter (the IMM unless ``model = "cv"``)."""
    planner: PlannerSettings | None = None
    """The receding-horizon planner; without this table the UAVs fly straight. ``n_uav``,
    ``uav.T_s``, ``sigma_r`` and ``sigma_theta`` default to the number of UAVs, ``time.dt`` and the
    first UAV's sensor; ``measurement_noise = "localisation"`` gives the planner each UAV's own
    sensor noise instead."""

    @model_validator(mode="after")
    def _consistent(self):
        unique_names(self.uavs, "uavs")
        white_filter_only(self.filter, "tracking")
        if self.planner is not None:
            s = self.uavs[0].sensor
            planner = fill_planner(self.planner, len(self.uavs), self.time.dt, s.sigma_r, s.sigma_theta)
            object.__setattr__(self, "planner", planner)  # the derived defaults, filled in once
        return self


Config = TrackingScenario


def outputs(cfg: TrackingScenario) -> dict[str, tuple[int, ...]]:
    K1, n, M = cfg.time.steps + 1, len(cfg.uavs), len(cfg.filter.names)
    out = {
        "pos2": (K1,),
        "vel2": (K1,),
        "nees": (K1,),
        "mu": (K1, M),
        "est_xy": (K1, 2),
        "truth_xy": (K1, 2),
        "uav_xy": (K1, n, 2),
    }
    if cfg.planner is not None:
        out.update(
            {
                "solve_ms": (K1 - 1,),
                "iterations": (K1 - 1,),
                "failed": (K1 - 1,),
                "fallback": (K1 - 1,),
                "cost": (K1 - 1,),
                "violation": (K1 - 1,),
                "controls": (K1 - 1, n, 2),
            }
        )
    return out


def run_once(
    cfg: TrackingScenario, seed: int, on_step=None, record: list | None = None
) -> dict[str, np.ndarray]:
    """One seeded Monte-Carlo run (the arrays of :func:`outputs`). At step k the UAVs measure from
    their positions at t_k, the filter updates, and the planner chooses the controls held until t_k+1.
    ``on_step(k, uav_states, filter, plan)`` is called after the filter update of every step, before
    the planner, with the planner's previous plan (unshifted; None at the first step and without a
    planner): benchmarks record the planner's inputs with it. ``record``, if given, receives the
    planner's input at every step (:class:`nmpc.problem.Snapshot`, for replays through other solvers)."""
    rng = np.random.default_rng(seed)
    T, K = cfg.time.dt, cfg.time.steps
    X = cfg.target.truth(cfg.time)
    n = len(cfg.uavs)
    R = [u.sensor.R for u in cfg.uavs]
    sd = np.array([[u.sensor.sigma_r, u.sensor.sigma_theta] for u in cfg.uavs])
    noise = rng.normal(size=(K + 1, n, 2)) * sd
    states = initial_states(cfg.uavs, cfg.target)
    planned = cfg.planner is not None
    if planned:
        controller = make_controller(cfg.planner, record=record is not None)
        R_plan = np.stack(R) if cfg.planner.measurement_noise == "localisation" else None
        uav_xy = np.empty((K + 1, n, 2))
        uav_xy[0] = states[:, :2]
    else:
        velocity = states[:, 3:4] * np.column_stack([np.cos(states[:, 2]), np.sin(states[:, 2])])
        uav_xy = states[None, :, :2] + cfg.time.times[:, None, None] * velocity[None]
    rb = RangeBearing()
    z0 = rb.h(X[0], uav_xy[0, 0]) + noise[0, 0]
    filt = cfg.filter.build(T, *cfg.filter.initial(z0, uav_xy[0, 0], R[0]))
    est = np.empty((K + 1, 6))
    P = np.empty((K + 1, 6, 6))
    mu = np.empty((K + 1, len(filt.mu)))
    est[0], P[0], mu[0] = filt.x, filt.P, filt.mu
    controls = np.empty((K, n, 2))
    for k in range(K + 1):
        if k > 0:
            filt.predict()
            z = [rb.h(X[k], uav_xy[k, i]) + noise[k, i] for i in range(n)]
            filt.update([Observation(z[i], R[i], uav_xy[k, i], rb) for i in range(n)])
            est[k], P[k], mu[k] = filt.x, filt.P, filt.mu
        if on_step is not None:
            on_step(k, states, filt, controller.plan if planned else None)
        if planned and k < K:
            controls[k] = u = controller.step(states, est[k], P[k], measurement_cov=R_plan)
            states = uav_model.step(states, u, cfg.planner.uav)
            uav_xy[k + 1] = states[:, :2]
    ix = [0, 1, 3, 4]  # x, vx, y, vy
    err = est[:, ix] - X[:, ix]
    out = {
        "pos2": err[:, 0] ** 2 + err[:, 2] ** 2,
        "vel2": err[:, 1] ** 2 + err[:, 3] ** 2,
        "nees": nees(err, P[:, ix][:, :, ix]),
        "mu": mu,
        "est_xy": est[:, [0, 3]],
        "truth_xy": X[:, [0, 3]],
        "uav_xy": uav_xy,
    }
    if planned:
        out.update(planner_records(controller.history))
        if record is not None:
            record.extend(controller.snapshots)
        out["controls"] = controls
    return out


#: The headline numbers of a summary (see :data:`scenarios.experiments.closed_loop.HEADLINE`).
HEADLINE = {
    "metrics.rmse_pos_m": ("fused position RMSE (m)", "rms"),
    "metrics.rmse_vel_mps": ("fused velocity RMSE (m/s)", "rms"),
    "metrics.nees_mean": ("fused NEES (4 if consistent)", "mean"),
    "planner.solve_ms_median": ("planner solve time, median (ms)", None),
}


def planner_view(cfg: TrackingScenario, result: dict) -> dict[str, np.ndarray]:
    """One run as a solver comparison reads it (as :func:`closed_loop.planner_view`); with a planner."""
    view = {"pos2": result["pos2"], "vel2": result["vel2"], "uav_xy": result["uav_xy"]}
    view["truth_xy"] = result["truth_xy"]
    view.update({k: result[k] for k in PLANNER_KEYS})
    return view


def curves(cfg: TrackingScenario, results: list[dict]) -> dict[str, np.ndarray]:
    """Per-time RMSE over the runs of the fused position and velocity."""
    return {
        "pos (m)": rmse_curve([r["pos2"] for r in results]),
        "vel (m/s)": rmse_curve([r["vel2"] for r in results]),
    }


def summarise(cfg: TrackingScenario, results: list[dict]) -> dict:
    """Position and velocity RMSE, NEES and mode probabilities per segment, planner statistics."""
    t = cfg.time.times
    tr = cfg.metrics.transient_s
    _, pos, pos_final = rmse(np.stack([r["pos2"] for r in results]), t, tr)
    _, vel, vel_final = rmse(np.stack([r["vel2"] for r in results]), t, tr)
    nees_all = np.stack([r["nees"] for r in results])
    mu = np.stack([r["mu"] for r in results]).mean(axis=0)
    segs = []
    for label, a, b, sel in segment_masks(cfg):
        segs.append(
            {
                "segment": label,
                "start_s": a,
                "end_s": b,
                "mode_probabilities": dict(zip(cfg.filter.names, mu[sel].mean(axis=0).tolist(), strict=True)),
                "nees_mean": float(nees_all[:, sel & (t >= tr)].mean()) if (sel & (t >= tr)).any() else None,
            }
        )
    summary = {
        "transient_s": tr,
        "duration_s": float(t[-1]),
        "uavs": len(cfg.uavs),
        "metrics": {
            "rmse_pos_m": pos,
            "rmse_vel_mps": vel,
            "rmse_pos_final_m": pos_final,
            "rmse_vel_final_mps": vel_final,
            "nees_mean": float(nees_all[:, t >= tr].mean()),
        },
        "segments": segs,
        "definitions": {
            "rmse_pos_m": "fused estimate, horizontal position, over runs and steps with t >= transient_s",
            "rmse_vel_mps": "fused estimate, horizontal velocity, t >= transient_s",
            "rmse_pos_final_m": "fused estimate, horizontal position, at the final time",
            "rmse_vel_final_mps": "fused estimate, horizontal velocity, at the final time",
            "nees_mean": "mean NEES of (x, vx, y, vy), 4 degrees of freedom (4 if consistent), "
            "t >= transient_s",
        },
    }
    if cfg.planner is not None:
        summary["planner"] = {
            "solver": cfg.planner.solver,
            **planner_summary([planner_view(cfg, r) for r in results]),
        }
    return summary


def table(summary: dict) -> str:
    m, T = summary["metrics"], summary["transient_s"]
    rows = [
        (f"position RMSE (horizontal), t >= {T:g} s", f"{m['rmse_pos_m']:.1f} m"),
        (f"velocity RMSE, t >= {T:g} s", f"{m['rmse_vel_mps']:.2f} m/s"),
        (f"position RMSE (horizontal) at t = {summary['duration_s']:g} s", f"{m['rmse_pos_final_m']:.1f} m"),
        (f"velocity RMSE at t = {summary['duration_s']:g} s", f"{m['rmse_vel_final_mps']:.2f} m/s"),
        (f"NEES of (x, vx, y, vy), t >= {T:g} s (4 = consistent)", f"{m['nees_mean']:.2f}"),
    ]
    segs = summary["segments"]
    names = list(segs[0]["mode_probabilities"]) if segs else []
    seg_rows = [
        (
            s["segment"],
            f"{s['start_s']:g}-{s['end_s']:g} s",
            *(f"{s['mode_probabilities'][n]:.3f}" for n in names),
            "-" if s["nees_mean"] is None else f"{s['nees_mean']:.2f}",
        )
        for s in segs
    ]
    lines = [
        f"Fused estimate of {summary['uavs']} UAV(s).",
        "",
        markdown_table(("metric", "value"), rows),
        "",
        "Mean mode probabilities and NEES per segment (over runs and steps; NEES after the transient):",
        "",
        markdown_table(("segment", "span", *names, "NEES"), seg_rows),
    ]
    if "planner" in summary:
        p = summary["planner"]
        lines += [
            "",
            f"Planner ({p['solver']}), {p['steps']} solves:",
            "",
            markdown_table(
                ("solve time median", "p95", "iterations median", "fallbacks"),
                [
                    (
                        f"{p['solve_ms_median']:.2f} ms",
                        f"{p['solve_ms_p95']:.2f} ms",
                        f"{p['iterations_median']:g}",
                        p["fallbacks"],
                    )
                ],
            ),
        ]
    return "\n".join(lines) + "\n"


def figures(cfg: TrackingScenario, summary: dict, results: list[dict], folder: Path) -> list[Path]:
    """``tracking.png`` (run 0 against the truth, RMSE over time) and, for the IMM, ``modes.png``."""
    t = cfg.time.times
    pos = rmse_curve([r["pos2"] for r in results])
    vel = rmse_curve([r["vel2"] for r in results])
    turns = cfg.target.turns
    paths = [plots.tracking_figure(folder / "tracking.png", results[0], t, pos, vel, turns, len(results))]
    if len(cfg.filter.names) > 1:
        mu = np.stack([r["mu"] for r in results]).mean(axis=0)
        paths.append(
            plots.modes_figure(
                folder / "modes.png", t, mu, results[0]["mu"], cfg.filter.names, turns, len(results)
            )
        )
    return paths
