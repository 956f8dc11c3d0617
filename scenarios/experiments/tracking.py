"""Tracking a manoeuvring target from UAVs with ideal localisation (docs/estimation.md).

The target follows a coordinated-turn path (:func:`estimation.truth.coordinated_turn_truth`). Each
UAV measures its range and bearing with white noise (no attitude or sensor bias: the localisation
of section 6.1 is taken as done), and one filter (the CV CIF or the IMM-CIF) fuses all UAVs'
measurements additively. Without a ``[planner]`` table every UAV flies straight at constant speed;
with one, the receding-horizon planner (:mod:`nmpc`) steers the UAVs on the fused estimate and its
covariance at every step, and each UAV follows its first control through the UAV model. It is the
loop of :mod:`scenarios.experiments.loop` without attitude correction and local filters, the runs of
a batch stepped together.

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
from nmpc.controller import BatchController
from nmpc.solvers import PlannerSettings
from scenarios import plots
from scenarios.config import Name, ScenarioConfig, unique_names
from scenarios.experiments.common import (
    PLANNER_KEYS,
    ImmByDefault,
    Target,
    UavStart,
    check_geometry,
    fill_planner,
    initial_states,
    planner_solver,
    planner_summary,
    segment_masks,
    white_filter_only,
)
from scenarios.experiments.loop import (
    ClosedLoop,
    FilterBank,
    Measured,
    Planning,
    Skip,
    Step,
    StraightFlight,
    UavDynamics,
    both,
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
        t0 = (*self.target.start, 0.0)
        starts = [(f"uavs[{i}].start", (*u.start, 0.0), (*u.start, 0.0)) for i, u in enumerate(self.uavs)]
        check_geometry(starts, [], ("target", t0, t0), "at t = 0")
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
        out.update({k: (K1 - 1,) for k in PLANNER_KEYS})
        out["controls"] = (K1 - 1, n, 2)
    return out


class RangeBearingSensing:
    """Each UAV measures the target's range and bearing from its position with white noise (the ideal
    localisation: no attitude or sensor bias); a run's noise ``(steps + 1, n, 2)`` is drawn at once
    from its seed's stream."""

    def __init__(self, cfg: TrackingScenario, seeds):
        self.truth = cfg.target.truth(cfg.time)
        sd = np.array([[u.sensor.sigma_r, u.sensor.sigma_theta] for u in cfg.uavs])
        shape = (cfg.time.steps + 1, len(cfg.uavs), 2)
        self.noise = np.stack([np.random.default_rng(s).normal(size=shape) * sd for s in seeds])
        self.rb = RangeBearing()

    def step(self, k: int, states):
        sensor = states[..., :2]
        return self.rb.h(self.truth[k], sensor, check=False) + self.noise[:, k], sensor


class IdealLocalisation:
    """The measurement is the filter's observation: ``z (R, 1, n, 2)`` with each UAV's noise ``R``."""

    def __init__(self, cfg: TrackingScenario):
        self.R = np.stack([u.sensor.R for u in cfg.uavs])  # (n, 2, 2)

    def step(self, seen, attitude, priors=None) -> Measured:
        z, sensor = seen
        return Measured(z[:, None], np.broadcast_to(self.R, z.shape[:1] + (1,) + self.R.shape), sensor)


def build(cfg: TrackingScenario, seeds) -> ClosedLoop:
    """The tracking loop of ``cfg`` for the runs of ``seeds`` (one batch)."""
    runs, n = len(seeds), len(cfg.uavs)
    rb, R = RangeBearing(), [u.sensor.R for u in cfg.uavs]
    f, T = cfg.filter, cfg.time.dt

    def observe(m: Measured):
        return [Observation(m.z[:, 0, i], R[i], m.sensor[:, i], rb) for i in range(n)]

    def start(observations):
        first = observations[0]  # the first UAV's first measurement
        return f.build(T, *f.initial(first.z, first.sensor, R[0]))

    start_states = np.repeat(initial_states(cfg.uavs, cfg.target)[None], runs, axis=0)
    if cfg.planner is None:
        planning, dynamics = Skip(), StraightFlight(start_states, cfg.time.times)
    else:
        controller = BatchController(
            planner_solver(cfg.planner), runs, cfg.planner.warm_start, cfg.planner.max_violation
        )
        planning = Planning(controller, cfg.planner.measurement_noise == "localisation")
        dynamics = UavDynamics(cfg.planner.uav)
    return ClosedLoop(
        steps=cfg.time.steps,
        start=start_states,
        sensing=RangeBearingSensing(cfg, seeds),
        correction=Skip(),
        localisation=IdealLocalisation(cfg),
        local_filters=Skip(),
        fusion=FilterBank(start, observe),
        planning=planning,
        dynamics=dynamics,
    )


class Recorder:
    """The arrays of :func:`outputs` for every run of a batch, from each :class:`Step`."""

    def __init__(self, cfg: TrackingScenario, runs: int):
        self.cfg, K1, n, M = cfg, cfg.time.steps + 1, len(cfg.uavs), len(cfg.filter.names)
        self.est, self.P = np.empty((runs, K1, 6)), np.empty((runs, K1, 6, 6))
        self.mu, self.uav_xy = np.empty((runs, K1, M)), np.empty((runs, K1, n, 2))
        planned = (*PLANNER_KEYS, "controls")
        self.planner = {k: np.empty((runs,) + s) for k, s in outputs(cfg).items() if k in planned}

    def __call__(self, step: Step) -> None:
        k = step.k
        self.est[:, k], self.P[:, k], self.mu[:, k] = step.fused.x, step.fused.P, step.fused.mu
        self.uav_xy[:, k] = step.uav_states[..., :2]
        if step.plan is not None:
            for key, a in self.planner.items():
                a[:, k] = getattr(step.plan, key)

    def results(self) -> list[dict[str, np.ndarray]]:
        X = self.cfg.target.truth(self.cfg.time)
        ix = [0, 1, 3, 4]  # x, vx, y, vy
        err = self.est[..., ix] - X[:, ix]
        nees_ = nees(err, self.P[..., ix, :][..., :, ix])
        out = []
        for r in range(len(self.est)):
            run = {
                "pos2": err[r, :, 0] ** 2 + err[r, :, 2] ** 2,
                "vel2": err[r, :, 1] ** 2 + err[r, :, 3] ** 2,
                "nees": nees_[r],
                "mu": self.mu[r],
                "est_xy": self.est[r][:, [0, 3]],
                "truth_xy": X[:, [0, 3]],
                "uav_xy": self.uav_xy[r],
            }
            run.update({k: a[r] for k, a in self.planner.items()})
            out.append(run)
        return out


def run_batch(cfg: TrackingScenario, seeds, observer=None) -> list[dict[str, np.ndarray]]:
    """The runs of ``seeds`` stepped together: for each, the arrays of :func:`outputs` (each run's the
    same as alone). ``observer``, if given, also receives every step's record
    (:class:`~scenarios.experiments.loop.Step`: planner inputs, stage times)."""
    recorder = Recorder(cfg, len(seeds))
    build(cfg, list(seeds)).run(recorder if observer is None else both(recorder, observer))
    return recorder.results()


def run_once(cfg: TrackingScenario, seed: int, observer=None) -> dict[str, np.ndarray]:
    """One seeded Monte-Carlo run (the arrays of :func:`outputs`; see :func:`run_batch`). At step k
    the UAVs measure from their positions at t_k, the filter updates, and the planner chooses the
    controls held until t_k+1."""
    return run_batch(cfg, [seed], observer)[0]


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
