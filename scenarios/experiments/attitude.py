"""The localisation experiments of the paper's section 6.1 (docs/attitude.md): one or more UAVs localise a
distant target from body-frame observations, with the navigation attitude, the true attitude (static)
or the attitude corrected from cooperative platforms; a tracking filter runs on each method's
localised positions.

One Monte-Carlo run (:func:`run_once`):

1. truth: target, platforms and UAVs move in straight lines at constant speed from ``start`` to
   ``end`` over the duration; the UAVs fly level with the heading of their velocity;
2. errors (seeded): RTK positions, navigation attitudes (constant offset + white error, or the
   time-varying error of a simulated MARG sensor and Madgwick filter), body-frame observations of
   the target and the platforms with systematic and random errors;
3. localisation per method with first-order covariances (``estimation.attitude``), converted into
   range/bearing from the UAV's measured position;
4. per method, a tracking filter (the CV cubature information filter by default, or the IMM-CIF)
   on those measurements.

It returns the per-step squared errors that the runner aggregates into RMSE curves and numbers.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, Tag, model_validator

from estimation import sensors
from estimation.attitude import METHODS, CorrectionConfig, ErrorModel, pack_params
from estimation.config import ANGLE, Config, PositiveVec2, PositiveVec3, Vec2, Vec3, model_tag
from estimation.cubature import predict
from estimation.filters import CvFilter, FilterConfig
from estimation.fusion import cif_update
from estimation.imu import ImuAttitudeErrors
from estimation.measurement import Observation, RangeBearing
from scenarios import plots
from scenarios.config import Name, ScenarioConfig, unique_names
from scenarios.experiments.common import check_geometry, correction_tools, white_filter_only
from scenarios.metrics import rmse, rmse_curve, rmse_end
from scenarios.progress import advance
from scenarios.tables import markdown_table


class Mover(Config):
    """A point moving in a straight line at constant speed over the run."""

    start: Vec3
    """Position at t = 0 (m, ENU)."""
    end: Vec3
    """Position at t = duration (m, ENU)."""


class PlatformSensorErrors(sensors.SphericalErrors):
    """Errors of the UAV's observation of the cooperative platforms (defaults: the paper's 6.1)."""

    angle_systematic: Annotated[Vec2, ANGLE] = (math.radians(0.01), math.radians(0.01))
    """Constant offsets added to (azimuth, elevation) (rad)."""
    angle_random_std: Annotated[PositiveVec2, ANGLE] = (math.radians(0.01), math.radians(0.01))
    """Standard deviations of the white (azimuth, elevation) errors (rad)."""


AttitudeModel = Annotated[
    Annotated[sensors.AttitudeErrors, Tag("constant")] | Annotated[ImuAttitudeErrors, Tag("imu")],
    model_tag(default="constant"),
]


class Uav(Mover):
    """A UAV on a straight level path, observing the target and the platforms."""

    name: Name = "UAV"
    """UAV name (in tables and figure names)."""
    rtk_std: PositiveVec3 = (1.0, 1.0, 1.0)
    """RTK position noise std per axis (m)."""
    target_sensor: sensors.SphericalErrors = sensors.SphericalErrors()
    """Errors of the target observation."""
    platform_sensor: PlatformSensorErrors = PlatformSensorErrors()
    """Errors of the platform observations."""
    attitude: AttitudeModel = sensors.AttitudeErrors()
    """Navigation-attitude error: ``model = "constant"`` (offset + white) or ``"imu"`` (MARG + Madgwick)."""


class AttitudeScenario(ScenarioConfig):
    """Section 6.1: localisation by the navigation, corrected and static attitudes, then tracking."""

    experiment: Literal["attitude"]
    """``"attitude"``: the section 6.1 localisation experiment."""
    target: Mover
    """The target (straight, constant speed)."""
    platforms: Annotated[list[Mover], Field(min_length=1)]
    """Cooperative platforms at known positions (``[[platforms]]``, at least one)."""
    uavs: Annotated[list[Uav], Field(min_length=1)]
    """The UAVs (``[[uavs]]``, at least one)."""
    correction: CorrectionConfig = CorrectionConfig()
    """How the attitude correction is solved."""
    filter: FilterConfig = CvFilter()
    """The tracking filter run on each method's localised positions."""

    @model_validator(mode="after")
    def _names(self):
        unique_names(self.uavs, "uavs")
        white_filter_only(self.filter, "attitude")
        check_geometry(
            [(f"uavs[{i}]", u.start, u.end) for i, u in enumerate(self.uavs)],
            [(f"platforms[{i}]", p.start, p.end) for i, p in enumerate(self.platforms)],
            ("target", self.target.start, self.target.end),
            "at its closest over the run",
        )
        return self


Config = AttitudeScenario
KEYS = ("track_pos2", "track_vel2", "loc_pos2", "loc_pos3d2")


def outputs(cfg: AttitudeScenario) -> dict[str, tuple[int, ...]]:
    """Per UAV and method the squared errors per step; per UAV the navigation attitude error."""
    K1 = cfg.time.steps + 1
    out = {f"{u.name}/{m}/{k}": (K1,) for u in cfg.uavs for m in METHODS for k in KEYS}
    out.update({f"{u.name}/attitude/nav_err": (K1, 3) for u in cfg.uavs})
    return out


def _track(t, start, end):
    a = np.asarray(start, dtype=float)
    b = np.asarray(end, dtype=float)
    return a + (b - a) * (t / t[-1])[:, None]


def _attitude_truth(pos):
    v = np.gradient(pos, axis=0)
    psi = np.arctan2(v[:, 1], v[:, 0])
    return np.column_stack([psi, np.zeros_like(psi), np.zeros_like(psi)])


def _nav_attitude(u: Uav, t, att, rng):
    """Navigation attitude (K, 3): the constant-offset model (its random error white or held for the
    run), or the Madgwick error of a simulated MARG sensor along the UAV's path at the IMU rate,
    held to the sample times."""
    a = u.attitude
    if a.model == "constant":
        nav = sensors.navigation_attitude(att, a, rng)
        return sensors.hold_first_error(nav, att) if a.random_model == "per-run" else nav
    from estimation import flight, imu

    rate = a.imu_rate_hz
    t_imu = np.arange(int(round(t[-1] * rate)) + 1) / rate
    _, vel = flight.straight_line(t_imu, u.start, u.end, t[-1])
    att_imu, acc_imu = flight.flight_attitude(t_imu, vel)
    series = imu.attitude_error_series(t_imu, att_imu, acc_imu, a.spec, rng, a.madgwick_gain, init=a.init)
    return sensors.navigation_attitude(att, a, rng, series=imu.error_at(t_imu, series, t))


def _track_all(cfg: AttitudeScenario, locs, pos_meas, T):
    """Run one tracking filter per method on its localised measurements; estimates (M, K+1, 6).

    The CV filter runs all methods at once as one stack of cubature information filters (the
    filters are independent; stacking only shares the numpy calls).
    """
    rb = RangeBearing()
    f = cfg.filter
    K = pos_meas.shape[0] - 1
    if f.model != "cv":
        out = []
        for L in locs:
            filt = f.build(T, *f.initial(L.z[0], pos_meas[0], L.R[0]))
            est = np.empty((K + 1, 6))
            est[0] = filt.x
            for k in range(1, K + 1):
                filt.predict()
                filt.update(Observation(L.z[k], L.R[k], pos_meas[k], rb))
                est[k] = filt.x
            out.append(est)
        return np.stack(out)
    (m,) = f.motion_models(T)
    init = [f.initial(L.z[0], pos_meas[0], L.R[0]) for L in locs]
    x = np.stack([a for a, _ in init])
    Pm = np.stack([b for _, b in init])
    Z = np.stack([L.z for L in locs], axis=1)  # (K+1, M, 2)
    R = np.stack([L.R for L in locs], axis=1)
    est = np.empty((K + 1,) + x.shape)
    est[0] = x
    for k in range(1, K + 1):
        x, Pm = predict(x, Pm, m.F, m.Q)
        x, Pm, _, _ = cif_update(x, Pm, [Observation(Z[k], R[k], pos_meas[k], rb)])
        est[k] = x
    return est.transpose(1, 0, 2)


def run_once(cfg: AttitudeScenario, seed: int) -> dict[str, np.ndarray]:
    """One seeded Monte-Carlo run: the arrays of :func:`outputs` (``UAV/method/key``): per-step squared
    errors ``track_pos2`` (horizontal), ``track_vel2``, ``loc_pos2`` (horizontal) and ``loc_pos3d2``
    of the raw localisation, and ``UAV/attitude/nav_err``, the navigation attitude error (rad)."""
    rng = np.random.default_rng(seed)
    T = cfg.time.dt
    t = cfg.time.times
    target = _track(t, cfg.target.start, cfg.target.end)
    target_vel = (np.asarray(cfg.target.end) - np.asarray(cfg.target.start)) / t[-1]
    plats = np.stack([_track(t, p.start, p.end) for p in cfg.platforms], axis=1)  # (K, n_p, 3)
    n_p = plats.shape[1]
    corrector, localiser = correction_tools(cfg.correction, n_p)
    out = {}
    for i, u in enumerate(cfg.uavs):
        pos = _track(t, u.start, u.end)
        att = _attitude_truth(pos)
        pos_meas = sensors.rtk_position(pos, u.rtk_std, rng)
        att_nav = _nav_attitude(u, t, att, rng)
        z_t = sensors.observe(target, pos, att, u.target_sensor, rng)
        z_c = np.stack(
            [sensors.observe(plats[:, j], pos, att, u.platform_sensor, rng) for j in range(n_p)], axis=1
        )
        em = ErrorModel.from_errors(u.rtk_std, u.target_sensor, [u.platform_sensor] * n_p, u.attitude)
        P = pack_params(pos_meas, att_nav, z_c, plats, em, cfg.correction.prior_weight)
        used = {"navigation": att_nav, "static": att, "corrected": corrector.correct_many(P)}
        locs = [localiser.localise(m, used[m], P, z_t, em.var_target) for m in METHODS]
        ests = _track_all(cfg, locs, pos_meas, T)
        for method, L, est in zip(METHODS, locs, ests, strict=True):
            d_loc = L.X - target
            key = f"{u.name}/{method}"
            out[f"{key}/track_pos2"] = (est[:, 0] - target[:, 0]) ** 2 + (est[:, 3] - target[:, 1]) ** 2
            out[f"{key}/track_vel2"] = (est[:, 1] - target_vel[0]) ** 2 + (est[:, 4] - target_vel[1]) ** 2
            out[f"{key}/loc_pos2"] = d_loc[:, 0] ** 2 + d_loc[:, 1] ** 2
            out[f"{key}/loc_pos3d2"] = np.sum(d_loc**2, axis=1)
        out[f"{u.name}/attitude/nav_err"] = att_nav - att
        advance(i + 1, len(cfg.uavs))  # the progress bar's share of this run (its UAVs are vectorised)
    return out


DEFINITIONS = {
    "rmse_pos_end_m": "tracked target, horizontal position, over runs and the last 10 % of the run "
    "(the headline figure: the converged error)",
    "rmse_pos_m": "tracked target, horizontal position, over runs and steps with t >= transient_s",
    "rmse_pos_3d_m": "raw localisation, 3-D position, over runs and steps with t >= transient_s",
    "rmse_vel_mps": "tracked target, horizontal velocity, t >= transient_s",
    "rmse_pos_final_m": "tracked target, horizontal position, at the final time",
    "rmse_vel_final_mps": "tracked target, horizontal velocity, at the final time",
    "rmse_loc_pos_m": "raw localisation, horizontal position, t >= transient_s",
}


def curves(cfg: AttitudeScenario, results: list[dict]) -> dict[str, np.ndarray]:
    """Per-time RMSE over the runs of every UAV, method and error."""
    units = {"track_pos2": "tracked pos (m)", "track_vel2": "tracked vel (m/s)", "loc_pos2": "loc pos (m)"}
    units["loc_pos3d2"] = "loc pos 3-D (m)"
    return {
        f"{u.name}/{m} {units[k]}": np.sqrt(
            np.mean(np.stack([r[f"{u.name}/{m}/{k}"] for r in results]), axis=0)
        )
        for u in cfg.uavs
        for m in METHODS
        for k in KEYS
    }


#: The headline numbers of a summary (see :data:`scenarios.experiments.closed_loop.HEADLINE`): the
#: first UAV's tracked position over the last 10 % of the run, by method.
HEADLINE = {
    "metrics.navigation.rmse_pos_end_m": ("navigation track RMSE, last 10 % (m)", "rms"),
    "metrics.corrected.rmse_pos_end_m": ("corrected track RMSE, last 10 % (m)", "rms"),
    "metrics.static.rmse_pos_end_m": ("static track RMSE, last 10 % (m)", "rms"),
}


def summarise(cfg: AttitudeScenario, results: list[dict]) -> dict:
    """RMSE numbers per UAV and method (docs/attitude.md); ``metrics`` is the first UAV's."""
    t = cfg.time.times
    transient = cfg.metrics.transient_s
    per_uav = {}
    for u in cfg.uavs:
        per_uav[u.name] = {}
        for m in METHODS:
            sq = {k: np.stack([res[f"{u.name}/{m}/{k}"] for res in results]) for k in KEYS}
            _, pos, pos_final = rmse(sq["track_pos2"], t, transient)
            pos_end = rmse_end(sq["track_pos2"], t)
            _, vel, vel_final = rmse(sq["track_vel2"], t, transient)
            _, loc, _ = rmse(sq["loc_pos2"], t, transient)
            _, loc3, _ = rmse(sq["loc_pos3d2"], t, transient)
            per_uav[u.name][m] = {
                "rmse_pos_end_m": pos_end,
                "rmse_pos_m": pos,
                "rmse_pos_3d_m": loc3,
                "rmse_vel_mps": vel,
                "rmse_pos_final_m": pos_final,
                "rmse_vel_final_mps": vel_final,
                "rmse_loc_pos_m": loc,
            }
    return {
        "transient_s": transient,
        "duration_s": float(t[-1]),
        "metrics": per_uav[cfg.uavs[0].name],
        "per_uav": per_uav,
        "definitions": DEFINITIONS,
    }


def table(summary: dict) -> str:
    """Per UAV: tracked and raw-localisation RMSE of each method, the headline figure first."""
    lines = [
        f"Tracked = after the tracking filter; localisation = the raw localised positions. Headline: "
        f"the tracked horizontal position over the last 10 % of the run (the converged error); then "
        f"over the steps with t >= {summary['transient_s']:g} s (the start-up transient excluded) and "
        f"at the final time t = {summary['duration_s']:g} s.",
        "",
    ]
    header = (
        "method",
        "tracked pos. last 10 % (m)",
        f"tracked pos. t >= {summary['transient_s']:g} s (m)",
        "tracked pos. final (m)",
        "tracked vel. (m/s)",
        "localisation horizontal (m)",
        "localisation 3-D (m)",
    )
    for uav, methods in summary["per_uav"].items():
        rows = [
            (
                m,
                f"{v['rmse_pos_end_m']:.1f}",
                f"{v['rmse_pos_m']:.1f}",
                f"{v['rmse_pos_final_m']:.1f}",
                f"{v['rmse_vel_mps']:.3f}",
                f"{v['rmse_loc_pos_m']:.1f}",
                f"{v['rmse_pos_3d_m']:.1f}",
            )
            for m, v in methods.items()
        ]
        lines += [f"## {uav}", "", markdown_table(header, rows), ""]
    return "\n".join(lines)


def figures(cfg: AttitudeScenario, summary: dict, results: list[dict], folder: Path) -> list[Path]:
    """Per UAV: RMSE over time per method, and the navigation attitude error."""
    t = cfg.time.times
    paths = []
    for u in cfg.uavs:
        curves = {
            m: {
                k: rmse_curve([res[f"{u.name}/{m}/{k}"] for res in results])
                for k in ("track_pos2", "loc_pos3d2")
            }
            for m in METHODS
        }
        errs = np.stack([res[f"{u.name}/attitude/nav_err"] for res in results])
        title = f"{cfg.name}, {u.name}"
        paths.append(
            plots.attitude_error_figure(
                folder / f"attitude-error-{u.name}.png", t, errs, f"{title}: navigation attitude error"
            )
        )
        paths.append(
            plots.rmse_methods_figure(
                folder / f"rmse-{u.name}.png", t, curves, summary["transient_s"], title, len(results)
            )
        )
    return paths
