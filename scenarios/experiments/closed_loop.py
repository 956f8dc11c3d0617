"""The closed loop of the paper's section 6.2: several UAVs plan, observe, correct and fuse in one run.

The loop of :mod:`scenarios.experiments.loop` with these stages, every step ``t_k = k T_s`` and for
every run of a batch at once:

1. truth: the target on its coordinated-turn path; each UAV's state ``[x, y, psi, v, omega]`` at the
   planner's altitude, level with the heading of its velocity;
2. :class:`Sensing`: each UAV observes the target and the cooperative platforms in its body frame
   through its true attitude, with the systematic and random errors of its sensors; its RTK position
   and its navigation attitude carry their errors (``estimation.sensors``);
3. :class:`Correction`: each UAV corrects its attitude from the platforms (``estimation.attitude``,
   one mapped call for all runs and UAVs); :class:`Localisation`: each localises the target twice,
   with the navigation and with the corrected attitude, with first-order covariances turned into a
   range/bearing measurement from its RTK position;
4. filters: per UAV a local IMM-CIF on its navigation localisation and one on its corrected
   localisation (the single-UAV columns of the paper's tables; one stack over runs, methods and
   UAVs), and one central IMM-CIF per run that fuses all UAVs' corrected measurements model by model
   (``estimation.fusion.cif_update``);
5. the planner (``nmpc.controller.BatchController``) plans on the fused estimate and its covariance
   (with ``planner.measurement_noise = "localisation"`` also on the range/bearing noise of every
   UAV's corrected localisation, as the fused filter takes it); each UAV applies its first control
   through the UAV model (``nmpc.uav``, controls inside their box).

The stages are built once per batch; the planner's solver, the attitude corrector and the localiser
once per worker (:func:`~scenarios.experiments.common.planner_solver`,
:func:`~scenarios.experiments.common.correction_tools`). One run returns (:class:`Recorder`), per
UAV and method, the squared horizontal position and velocity errors of the local track and the
squared 3-D error of the raw localisation; for the fused track the same and its NEES and mode
probabilities; the UAV states and the planner's controls, solve times, iterations, failures,
fallbacks, plan costs and constraint violations.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, Field, model_validator
from scipy.linalg import block_diag
from scipy.stats import chi2

from estimation import sensors
from estimation.attitude import CorrectionConfig, ErrorModel, SystematicSplit, localise, pack_params
from estimation.augmented import BiasedMeasurement, bias_std_ratio
from estimation.config import Config, PositiveVec3, Vec3
from estimation.filters import FILTER_MODELS, ImmFilter
from estimation.imm import IMM
from estimation.measurement import Observation, RangeBearing
from nmpc.controller import BatchController
from nmpc.solvers import PlannerSettings
from scenarios import plots
from scenarios.config import Name, ScenarioConfig, unique_names
from scenarios.experiments import replay
from scenarios.experiments.common import (
    MIN_PLATFORM_RANGE,
    MIN_TARGET_RANGE,
    PLANNER_KEYS,
    ImmByDefault,
    Target,
    UavStart,
    check_geometry,
    command_variation,
    correction_tools,
    fill_planner,
    initial_states,
    los_separation,
    planner_solver,
    planner_summary,
    segment_masks,
)
from scenarios.experiments.loop import (
    ClosedLoop,
    Estimate,
    FilterBank,
    Measured,
    Planning,
    Step,
    UavDynamics,
    both,
)
from scenarios.metrics import nees, rmse, rmse_curve
from scenarios.tables import markdown_table

LOCAL = ("navigation", "corrected")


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
    """The local tracking filters, and the fused one unless ``fused_filter`` gives it other settings."""
    fused_filter: ImmByDefault | None = None
    """The fused filter's own settings where they differ from ``filter``'s: a ``[fused_filter]`` table
    whose keys replace those of ``[filter]`` for the fused filter alone, the local filters keeping
    ``filter`` (e.g. ``turn = "rate"`` with its ``p_stay`` and ``mu0`` for a fused covariance inside
    the NEES band while each UAV's own track keeps CA/CT; docs/bias-aware-fusion.md). Its ``bias`` is
    ``filter.bias``'s; with ``fusion = "local-information"`` the central filter takes the local
    filters' models, so there it must be left out."""
    systematic: Literal["fixed", "drawn"] = "fixed"
    """How the UAVs' systematic errors (sensor offsets, navigation-attitude offsets) are realised:
    ``fixed``, the configured offsets in every run (the paper's); ``drawn``, each offset drawn once
    per run from N(0, s^2), s the configured value, which is what the consider and estimate filters
    assume of them (their NEES over runs is then chi-square). One draw per sensor: a UAV's platform
    sensor has the same offset on every platform."""
    noise_point: Literal["measurements", "prediction"] = "prediction"
    """Where the localisation's noise R and bias Jacobians G are evaluated: at the prediction of the
    filter that takes the observation (``prediction``, the default), away from the step's own
    errors, or at the step's own measurements (``measurements``), where they follow the step's
    error and make every filter overconfident (:class:`Localisation`)."""
    fusion: Literal["central", "local-information"] = "central"
    """How the UAVs' observations are fused: ``central``, one central IMM-CIF on every UAV's
    corrected localisation, model by model, its mode likelihood the product over the UAVs;
    ``local-information``, the paper's structure (eq. 46-47): each UAV's local corrected IMM-CIF
    hands over its mode-weighted information contributions and one central IMM adds their sum to
    every model's prediction, its mode likelihoods those of the summed contributions
    (:class:`LocalInformation`; white filters only)."""
    planner: PlannerSettings
    """The receding-horizon planner; ``n_uav``, ``uav.T_s``, ``sigma_r`` and ``sigma_theta`` default to
    the number of UAVs, ``time.dt`` and the first UAV's target-sensor random errors. The UAVs fly at
    ``planner.uav.altitude``."""
    replay: str | None = None
    """A finished run folder of this scenario whose UAVs fly their recorded paths again instead of
    planning them: run r takes the folder's run r (the same seed, hence the same draws), and the
    sensing, correction, localisation and every filter run anew along its paths; the planner's
    outputs are the recorded ones. Only ``filter``, ``fused_filter``, ``fusion``, ``noise_point``,
    ``correction``, ``metrics`` and ``monte_carlo.runs`` (at most the folder's) may differ from the
    folder's configuration (``cooptrack replay``; :mod:`~scenarios.experiments.replay`)."""

    @model_validator(mode="before")
    @classmethod
    def _fused_over_filter(cls, data):
        """``fused_filter``: ``filter``'s table with the keys it gives replaced (``X`` and ``X_deg``
        are one key); with another ``model``, only the keys that model has."""
        if not isinstance(data, dict) or not isinstance(data.get("fused_filter"), dict):
            return data
        base = data.get("filter", {})
        if isinstance(base, BaseModel):
            base = base.model_dump()
        if not isinstance(base, dict):
            return data  # the field's own check names it
        over = data["fused_filter"]
        given = {k.removesuffix("_deg") for k in over}
        merged = {k: v for k, v in base.items() if k.removesuffix("_deg") not in given}
        model = over.get("model", base.get("model", "imm"))
        if model != base.get("model", "imm") and model in FILTER_MODELS:
            keys = FILTER_MODELS[model].model_fields
            merged = {k: v for k, v in merged.items() if k.removesuffix("_deg") in keys}
        return {**data, "fused_filter": {**merged, **over}}

    @property
    def fused(self):
        """The fused filter's settings: ``fused_filter``, or ``filter`` without one."""
        return self.filter if self.fused_filter is None else self.fused_filter

    @model_validator(mode="after")
    def _consistent(self):
        unique_names(self.uavs, "uavs")
        if self.fused.bias != self.filter.bias:
            raise ValueError(
                f'fused_filter.bias = "{self.fused.bias}": the fused filter takes filter.bias '
                f'("{self.filter.bias}"); set filter.bias for both'
            )
        if self.fusion == "local-information" and self.fused != self.filter:
            raise ValueError(
                'fusion = "local-information": the central filter takes the local filters\' models, '
                'so fused_filter must be left out (or use fusion = "central")'
            )
        s = self.uavs[0].target_sensor
        planner = fill_planner(
            self.planner, len(self.uavs), self.time.dt, s.range_random_std, s.angle_random_std[0]
        )
        object.__setattr__(self, "planner", planner)  # the derived defaults, filled in once
        h, t0 = planner.uav.altitude, (*self.target.start, 0.0)
        starts = [(f"uavs[{i}].start", (*u.start, h), (*u.start, h)) for i, u in enumerate(self.uavs)]
        check_geometry(
            starts,
            [(f"platforms[{i}].position", p.position, p.position) for i, p in enumerate(self.platforms)],
            ("target", t0, t0),
            "at t = 0",
        )
        if self.fusion == "local-information" and self.filter.bias != "white":
            raise ValueError(
                f'fusion = "local-information": the paper\'s fusion takes white filters only, '
                f'got filter.bias = "{self.filter.bias}" (use fusion = "central")'
            )
        if self.replay is not None:
            replay.check(self)
        return self


Config = ClosedLoopScenario


#: every track's NEES, stored per step: of (x, vx, y, vy) (4 dof), of (x, y) and of (vx, vy) (2 dof each),
#: with their indices in the 6-state [x, vx, ax, y, vy, ay]
NEES_KEYS = {"nees": [0, 1, 3, 4], "nees_pos": [0, 3], "nees_vel": [1, 4]}


def _nees_all(x, P, X) -> dict[str, np.ndarray]:
    """The NEES of :data:`NEES_KEYS` of 6-state estimates ``x (..., 6)``, ``P (..., 6, 6)``, truth ``X``."""
    return {k: nees(x[..., ix] - X[ix], P[..., ix, :][..., :, ix]) for k, ix in NEES_KEYS.items()}


def outputs(cfg: ClosedLoopScenario) -> dict[str, tuple[int, ...]]:
    K1, n, M = cfg.time.steps + 1, len(cfg.uavs), len(cfg.fused.names)
    per_track = ("pos2", "vel2", "loc3d2", *NEES_KEYS)
    out = {f"{m}/{u.name}/{k}": (K1,) for m in LOCAL for u in cfg.uavs for k in per_track}
    out.update({"fused/pos2": (K1,), "fused/vel2": (K1,), "fused/mu": (K1, M)})
    out.update({f"fused/{k}": (K1,) for k in NEES_KEYS})
    out.update({"fused/xy": (K1, 2), "truth/xy": (K1, 2), "uav/states": (K1, n, 5)})
    out.update({f"planner/{k}": (K1 - 1,) for k in PLANNER_KEYS})
    out["planner/controls"] = (K1 - 1, n, 2)
    if cfg.filter.bias == "estimate":  # how much the run told about each bias, at its end
        out["fused/bias_std_ratio"] = (len(bias_names(cfg)),)
    return out


def bias_names(cfg) -> list[str]:
    """The fused filter's biases in order: per UAV its target sensor's, its platform sensor's (one
    for all platforms) and its navigation attitude's offsets."""
    sph, att = ("range", "azimuth", "elevation"), ("yaw", "pitch", "roll")
    out = []
    for u in cfg.uavs:
        out += [f"{u.name} target {c}" for c in sph]
        out += [f"{u.name} platform {c}" for c in sph]
        out += [f"{u.name} attitude {c}" for c in att]
    return out


def _errors(est, X):
    """Squared horizontal position and velocity errors of ``est (..., 6)`` against ``X (..., 6)``."""
    e = est - X
    return e[..., 0] ** 2 + e[..., 3] ** 2, e[..., 1] ** 2 + e[..., 4] ** 2


# ---- the loop's stages ----------------------------------------------------------------------------
class _Draws:
    """Every run's standard normal draws, from its own seed's stream, in blocks of steps: one step's
    numbers are ``(R, width)``, the same whatever the batch."""

    def __init__(self, seeds, width: int, steps: int, block: int = 256):
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self.width, self.steps, self.block = width, steps, block
        self.k0, self.buffer = 0, None

    def at(self, k: int) -> np.ndarray:
        if self.buffer is None or not self.k0 <= k < self.k0 + self.block:
            self.k0 = k
            n = min(self.block, self.steps - k)
            self.buffer = np.stack([g.standard_normal((n, self.width)) for g in self.rngs], axis=1)
        return self.buffer[k - self.k0]


@dataclass(frozen=True)
class Seen:
    """What every UAV of every run measures at one step: the true target position ``target (3,)``,
    the UAVs' true positions and attitudes ``(R, n, 3)``, the body-frame spherical observations of
    the target ``z_target (R, n, 3)`` and of the platforms ``z_platform (R, n, n_p, 3)``, the RTK
    positions ``rtk (R, n, 3)`` and the navigation attitudes ``att_nav (R, n, 3)``."""

    target: np.ndarray
    uav_pos: np.ndarray
    attitude: np.ndarray
    z_target: np.ndarray
    z_platform: np.ndarray
    rtk: np.ndarray
    att_nav: np.ndarray


class Sensing:
    """Each UAV observes the target and the cooperative platforms in its body frame through its true
    attitude, with its sensors' systematic and random errors; its RTK position and navigation attitude
    carry theirs (:mod:`estimation.sensors`). A run's white errors are, per step, ``(n, 3)`` for the
    target, ``(n n_p, 3)`` for the platforms, then ``(n, 3)`` RTK and ``(n, 3)`` attitude numbers of
    its seed's stream; with ``systematic = "drawn"`` its offsets come once from a stream of their own
    (so that the white errors' draws stay the same)."""

    def __init__(self, cfg: ClosedLoopScenario, seeds):
        uavs, n = cfg.uavs, len(cfg.uavs)
        self.truth = cfg.target.truth(cfg.time)
        self.plats = np.array([p.position for p in cfg.platforms])  # (n_p, 3)
        n_p = len(self.plats)
        self.altitude = cfg.planner.uav.altitude
        self.err_t = sensors.ErrorRows.of([u.target_sensor for u in uavs])
        self.err_c = sensors.ErrorRows.of([u.platform_sensor for u in uavs])
        self.err_a = sensors.ErrorRows.of([u.attitude for u in uavs])
        if cfg.systematic == "drawn":  # (R, n, 3) offsets, one draw per sensor
            d = np.stack([_drawn_offsets(seed, n) for seed in seeds])  # (R, 3, n, 3)
            self.err_t = self.err_t._replace(systematic=d[:, 0] * self.err_t.systematic)
            self.err_c = self.err_c._replace(systematic=d[:, 1] * self.err_c.systematic)
            self.err_a = self.err_a._replace(systematic=d[:, 2] * self.err_a.systematic)
        self.rtk_std = np.array([u.rtk_std for u in uavs])
        self.held = np.array([u.attitude.random_model == "per-run" for u in uavs])
        self.held_error = None
        self.sizes = (3 * n, 3 * n * n_p, 3 * n, 3 * n)
        self.draws = _Draws(seeds, sum(self.sizes), cfg.time.steps + 1)
        self.n, self.n_p = n, n_p

    def step(self, k: int, states) -> Seen:
        R, n, n_p = states.shape[0], self.n, self.n_p
        w_t, w_c, w_r, w_a = np.split(self.draws.at(k), np.cumsum(self.sizes)[:-1], axis=1)
        pos = np.concatenate([states[..., :2], np.full((R, n, 1), self.altitude)], axis=-1)
        att = np.concatenate([states[..., 2:3], np.zeros((R, n, 2))], axis=-1)  # level, heading psi
        X = self.truth[k]
        target = np.array([X[0], X[3], 0.0])
        z_t = sensors.observe(
            np.broadcast_to(target, pos.shape), pos, att, self.err_t, noise=w_t.reshape(R, n, 3)
        )
        rows = (R, n, n_p, 3)
        err_c = sensors.ErrorRows(*(a[..., None, :] for a in self.err_c))  # one sensor for all platforms
        z_c = sensors.observe(
            np.broadcast_to(self.plats, rows),
            np.broadcast_to(pos[:, :, None], rows),
            np.broadcast_to(att[:, :, None], rows),
            err_c,
            noise=w_c.reshape(rows),
        )
        rtk = sensors.rtk_position(pos, self.rtk_std, noise=w_r.reshape(R, n, 3))
        att_nav = sensors.navigation_attitude(att, self.err_a, noise=w_a.reshape(R, n, 3))
        if self.held.any():  # the per-run random model: step 0's error held (same draws as white)
            if k == 0:
                self.held_error = att_nav - att
            att_nav[:, self.held] = att[:, self.held] + self.held_error[:, self.held]
        return Seen(target, pos, att, z_t, z_c, rtk, att_nav)


def _drawn_offsets(seed, n) -> np.ndarray:
    """``(3, n, 3)`` standard normal factors of a run's target-sensor, platform-sensor and attitude
    offsets, from a stream spawned from its seed."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    return np.stack([rng.standard_normal((n, 3)) for _ in range(3)])


class Correction:
    """Each UAV corrects its attitude from the platforms (:mod:`estimation.attitude`): one mapped call
    for every run and UAV. Returns the corrected attitudes ``(R, n, 3)`` and the parameter columns
    ``(n_par, R n)`` the localisation takes (run-major)."""

    def __init__(self, cfg: ClosedLoopScenario, corrector):
        n_p = len(cfg.platforms)
        self.corrector, self.weight = corrector, cfg.correction.prior_weight
        self.models = [
            ErrorModel.from_errors(u.rtk_std, u.target_sensor, [u.platform_sensor] * n_p, u.attitude)
            for u in cfg.uavs
        ]
        self.plats = np.array([p.position for p in cfg.platforms])

    def step(self, seen: Seen):
        R, n = seen.rtk.shape[:2]
        cols = [
            pack_params(
                seen.rtk[:, i], seen.att_nav[:, i], seen.z_platform[:, i], self.plats[None], m, self.weight
            )
            for i, m in enumerate(self.models)
        ]
        P = np.stack(cols, axis=-1).reshape(cols[0].shape[0], R * n)
        return self.corrector.correct_many(P).reshape(R, n, 3), P


class Localisation:
    """Each UAV localises the target with its navigation and with its corrected attitude and turns
    both into the filters' range/bearing observations from its RTK position, their noise white
    (``filter.bias = "white"``) or split into white noise and bias Jacobians (``consider``,
    ``estimate``; :class:`SystematicSplit`).

    The observation ``z`` comes from the step's measurements. Its noise ``R`` and bias Jacobians
    ``G`` (first order, one mapped call per method) are evaluated at those measurements too
    (``noise_point = "measurements"``) or, with ``"prediction"`` (the default), away from
    the step's own errors, at the prediction of the filter that takes the observation: the target
    where that filter predicts it (on the sea surface) seen through the attitude the method uses,
    and for the corrected method the platforms' observations that attitude expects. Evaluated at
    the noisy measurements, ``R`` and ``G`` correlate with the step's error (a long measured range
    gives a large ``R``) and the filters weight each step by its own error. The local filters take
    the noise at their own predictions, the fused filter at its prediction
    (:attr:`Measured.R_fused`).
    At the first step, before any prediction, the localised target is the point."""

    def __init__(self, cfg: ClosedLoopScenario, localiser, problem):
        self.localiser, self.problem = localiser, problem
        self.var_target = np.stack([u.target_sensor.second_moment for u in cfg.uavs])  # (n, 3)
        self.plats = np.array([p.position for p in cfg.platforms])  # (n_p, 3)
        self.white = cfg.filter.bias == "white"
        self.splits = systematic_splits(cfg, problem)
        self.uses_priors = cfg.noise_point == "prediction"  # the filters' predictions, or not

    def step(self, seen: Seen, corrected, priors=(None, None)) -> Measured:
        """``priors``: the local filters' and the fused filter's predictions to this step
        (:class:`~scenarios.experiments.loop.Estimate`, ``None`` at the first step); used with
        ``noise_point = "prediction"``."""
        if not self.uses_priors:
            return self._at_measurements(seen, corrected)
        att_cor, P = corrected
        local, fused = priors
        R, n = seen.rtk.shape[:2]
        atts = (seen.att_nav, att_cor)  # (R, n, 3) per method, in LOCAL's order
        X = np.stack([localise(seen.rtk, att, seen.z_target) for att in atts], axis=1)  # (R, L, n, 3)
        d = X[..., :2] - seen.rtk[:, None, :, :2]
        z = np.stack([np.hypot(d[..., 0], d[..., 1]), np.arctan2(d[..., 1], d[..., 0])], axis=-1)
        if local is None:  # the first step, before any prediction: the localised target
            points = (X[:, 0], X[:, 1], X[:, 1])
        else:  # per receiver: the local filters (navigation, corrected) and the fused filter
            points = (*(_on_surface(local.x[:, m]) for m in range(len(LOCAL))), _on_surface(fused.x)[:, None])
        nav = self._noise("navigation", seen.rtk, seen.att_nav, P, points[0])
        at = np.concatenate([points[1], np.broadcast_to(points[2], points[1].shape)])  # local, fused
        twice = (
            np.concatenate([seen.rtk] * 2),
            np.concatenate([att_cor] * 2),
            np.concatenate([P, P], axis=1),
        )
        cor = self._noise("corrected", *twice, at)
        Rz = np.stack([nav[0], cor[0][:R]], axis=1)
        sensor = seen.rtk[..., :2]
        if self.white:
            return Measured(z, Rz, sensor, None, X, R_fused=cor[0][R:])
        G = np.stack([nav[1], cor[1][:R]], axis=1)
        return Measured(z, Rz, sensor, G, X, R_fused=cor[0][R:], G_fused=cor[1][R:])

    def _at_measurements(self, seen: Seen, corrected) -> Measured:
        """Observations, noise and bias Jacobians all from the step's measurements (one mapped call
        per method); the fused filter takes the corrected method's."""
        att_cor, P = corrected
        R, n = seen.rtk.shape[:2]
        K = R * n
        vt = np.broadcast_to(self.var_target, (R, n, 3)).reshape(K, 3)
        z_t = seen.z_target.reshape(K, 3)
        locs = [
            self.localiser.localise(method, att.reshape(K, 3), P, z_t, vt, jacobian=not self.white)
            for method, att in (("navigation", seen.att_nav), ("corrected", att_cor))
        ]
        X = np.stack([loc.X.reshape(R, n, 3) for loc in locs], axis=1)
        z = np.stack([loc.z.reshape(R, n, 2) for loc in locs], axis=1)
        sensor = seen.rtk[..., :2]
        c = LOCAL.index("corrected")
        if self.white:
            Rz = np.stack([loc.R.reshape(R, n, 2, 2) for loc in locs], axis=1)
            return Measured(z, Rz, sensor, None, X, R_fused=Rz[:, c])
        Rz, G = zip(*(self._split(loc.J.reshape(R, n, *loc.J.shape[1:])) for loc in locs), strict=True)
        Rz, G = np.stack(Rz, axis=1), np.stack(G, axis=1)
        return Measured(z, Rz, sensor, G, X, R_fused=Rz[:, c], G_fused=G[:, c])

    def _noise(self, method, rtk, att, P, at):
        """``R (B, n, 2, 2)`` and ``G (B, n, 2, n_b)`` (``None`` for white filters) of ``method``'s
        localisations from the RTK positions ``rtk (B, n, 3)``, evaluated at the targets
        ``at (B, n, 3)`` seen through ``att (B, n, 3)``; ``P`` the correction's parameter columns
        (``n_par, B n``, run-major)."""
        B, n = att.shape[:2]
        K = B * n
        z_t = sensors.true_spherical(at, rtk, att)
        if method == "corrected":  # the platforms as the corrected attitude expects to see them
            rows = (B, n, len(self.plats), 3)
            zp = sensors.true_spherical(
                np.broadcast_to(self.plats, rows),
                np.broadcast_to(rtk[:, :, None], rows),
                np.broadcast_to(att[:, :, None], rows),
            )
            P = P.copy()
            P[self.problem.slices["z_platform"]] = zp.reshape(K, -1).T
        vt = np.broadcast_to(self.var_target, (B, n, 3)).reshape(K, 3)
        loc = self.localiser.localise(
            method, att.reshape(K, 3), P, z_t.reshape(K, 3), vt, jacobian=not self.white
        )
        if self.white:
            return loc.R.reshape(B, n, 2, 2), None
        return self._split(loc.J.reshape(B, n, *loc.J.shape[1:]))

    def _split(self, J):
        """Each UAV's white noise ``(B, n, 2, 2)`` and bias Jacobians ``(B, n, 2, n_b)`` from the
        sensitivities ``J (B, n, 2, 3 + n_par)`` (:class:`SystematicSplit`)."""
        parts = [split.split(J[:, i]) for i, split in enumerate(self.splits)]
        return np.stack([w for w, _ in parts], axis=1), np.stack([g for _, g in parts], axis=1)


def _on_surface(x) -> np.ndarray:
    """The target positions ``(..., 3)`` of estimates ``x (..., 6+)`` on the sea surface (z = 0)."""
    return np.stack([x[..., 0], x[..., 3], np.zeros(x.shape[:-1])], axis=-1)


def systematic_splits(cfg, problem) -> list[SystematicSplit]:
    """Each UAV's errors split into white noise and biases (target sensor, platform sensors, navigation
    attitude; :class:`~estimation.attitude.SystematicSplit`): one bias per sensor axis, the platform
    sensor's shared by every platform it observes, as :class:`Sensing` applies its offset."""
    return [
        SystematicSplit.of(problem, u.rtk_std, u.target_sensor, u.platform_sensor, u.attitude)
        for u in cfg.uavs
    ]


def fused_bias_prior(splits) -> np.ndarray:
    """The fused filter's bias covariance: every UAV's biases, stacked (:func:`bias_names`)."""
    return block_diag(*[np.diag(s.var_bias) for s in splits])


class _Filters:
    """How the filters of ``filter.bias`` take a step's observations and start from the first ones.

    ``white``: the localisations' second-moment noise; ``consider``: each UAV's systematic errors
    (target sensor, platform sensors, navigation attitude) as biases with their own prior in its local
    filters, all UAVs' stacked in the fused one; ``estimate``: the same biases appended to the filters'
    states. The local filters are one stack over (run, method, UAV), the fused one a stack over runs.
    """

    def __init__(self, cfg: ClosedLoopScenario, splits):
        self.f, self.f_fused, self.T, self.mode = cfg.filter, cfg.fused, cfg.time.dt, cfg.filter.bias
        self.rb = RangeBearing()
        self.B = np.stack([np.diag(s.var_bias) for s in splits])  # (n, n_b, n_b)
        self.B_fused = fused_bias_prior(splits)
        self.offsets = np.cumsum([0] + [s.n_bias for s in splits])

    def _model(self, G):
        return BiasedMeasurement(self.rb, G) if self.mode == "estimate" else self.rb

    def _observation(self, z, R, sensor, G):
        if self.mode == "white":
            return Observation(z, R, sensor, self.rb)
        return Observation(z, R, sensor, self._model(G), G=G)

    def local(self, m: Measured) -> list[Observation]:
        sensor = np.broadcast_to(m.sensor[:, None], m.z.shape)
        return [self._observation(m.z, m.R, sensor, m.G)]

    def fused(self, m: Measured) -> list[Observation]:
        c = LOCAL.index("corrected")
        out = []
        for i in range(m.z.shape[2]):
            G = None
            if m.G_fused is not None:
                G = np.zeros(m.G_fused.shape[:1] + (2, self.offsets[-1]))
                G[..., self.offsets[i] : self.offsets[i + 1]] = m.G_fused[:, i]
            out.append(self._observation(m.z[:, c, i], m.R_fused[:, i], m.sensor[:, i], G))
        return out

    def start(self, first: Observation, B, f) -> IMM:
        """The filters of settings ``f`` started from their first observation (``B``: the biases'
        prior per filter)."""
        T = self.T
        if self.mode == "white":
            return f.build(T, *f.initial(first.z, first.sensor, first.R))
        x0, P0, C0 = f.initial_consider(first.z, first.sensor, first.R, first.G, B)
        if self.mode == "estimate":
            return f.build_augmented(T, x0, P0, C0, B)
        return f.build(T, x0, P0, B, C0)

    def start_local(self, observations) -> IMM:
        (o,) = observations
        B = (
            None
            if self.mode == "white"
            else np.broadcast_to(self.B[None, None], o.z.shape[:3] + self.B.shape[1:])
        )
        return self.start(o, B, self.f)

    def start_fused(self, observations) -> IMM:
        return self.start(observations[0], self.B_fused, self.f_fused)


class LocalInformation(FilterBank):
    """The paper's fusion structure (Step 3.4 and Step 4, eq. 46-47): each UAV's local corrected
    IMM-CIF weights its models' information contributions by its updated mode probabilities,
    ``i_u = sum_j mu_j i_j``, ``I_u = sum_j mu_j I_j``, and the central filter adds their sum over the
    UAVs, ``Y+ = Y- + sum_u I_u``, ``y+ = y- + sum_u i_u``. The paper does not say how the central
    filter predicts: here it is an IMM over the same models, mixing and predicting as every IMM does,
    each of its models updated with the same summed contributions, its mode probabilities following
    each model's likelihood of them (:func:`estimation.fusion.information_update`). It starts, like
    the central filter, from the first step's corrected localisations."""

    def __init__(self, start, observe, local: FilterBank, method: int):
        super().__init__(start, observe)
        self.local, self.method = local, method

    def step(self, k: int, measured: Measured) -> Estimate:
        if self.filter is None:
            return super().step(k, measured)
        i, I = self.local.filter.mode_weighted_contributions()  # (R, L, n, 6), (R, L, n, 6, 6)
        self.filter.update_information(i[:, self.method].sum(axis=1), I[:, self.method].sum(axis=1))
        f = self.filter
        return Estimate(f.x, f.P, f.mu)


def build(cfg: ClosedLoopScenario, seeds) -> ClosedLoop:
    """The closed loop of ``cfg`` for the runs of ``seeds`` (one batch); with ``cfg.replay``, along the
    recorded paths of that folder's runs of ``seeds``, without a planner."""
    runs, n_p = len(seeds), len(cfg.platforms)
    corrector, localiser = correction_tools(cfg.correction, n_p)
    localisation = Localisation(cfg, localiser, corrector.problem)
    filters = _Filters(cfg, localisation.splits)
    local = FilterBank(filters.start_local, filters.local)
    if cfg.fusion == "local-information":
        fusion = LocalInformation(filters.start_fused, filters.fused, local, LOCAL.index("corrected"))
    else:
        fusion = FilterBank(filters.start_fused, filters.fused)
    if cfg.replay is not None:  # the recorded paths flown again, no planner
        flown = replay.recorded_runs(cfg.replay, seeds)
        planning, dynamics = replay.FlownPlans(flown), replay.FlownPaths(flown)
        start = dynamics.start
    else:
        controller = BatchController(
            planner_solver(cfg.planner), runs, cfg.planner.warm_start, cfg.planner.max_violation
        )
        plan_noise = cfg.planner.measurement_noise == "localisation"
        planning = Planning(controller, plan_noise, method=LOCAL.index("corrected"))
        dynamics = UavDynamics(cfg.planner.uav)
        start = np.repeat(initial_states(cfg.uavs, cfg.target)[None], runs, axis=0)
    return ClosedLoop(
        steps=cfg.time.steps,
        start=start,
        sensing=Sensing(cfg, seeds),
        correction=Correction(cfg, corrector),
        localisation=localisation,
        local_filters=local,
        fusion=fusion,
        planning=planning,
        dynamics=dynamics,
    )


class Recorder:
    """The arrays of :func:`outputs` for every run of a batch, filled from each :class:`Step`."""

    def __init__(self, cfg: ClosedLoopScenario, runs: int):
        self.cfg, self.X = cfg, cfg.target.truth(cfg.time)
        self.out = {k: np.empty((runs,) + shape) for k, shape in outputs(cfg).items()}
        self.B_fused = None
        if cfg.filter.bias == "estimate":  # how much a run told about each bias, at its end
            corrector, _ = correction_tools(cfg.correction, len(cfg.platforms))
            self.B_fused = fused_bias_prior(systematic_splits(cfg, corrector.problem))

    def __call__(self, step: Step) -> None:
        out, k, X = self.out, step.k, self.X[step.k]
        x, P = step.local.x[..., :6], step.local.P[..., :6, :6]  # the target part of an augmented state
        pos2, vel2 = _errors(x, X)
        nees_local = _nees_all(x, P, X)
        loc3d2 = np.sum((step.measured.X - step.seen.target) ** 2, axis=-1)
        for m, method in enumerate(LOCAL):
            for i, u in enumerate(self.cfg.uavs):
                key = f"{method}/{u.name}"
                out[f"{key}/pos2"][:, k], out[f"{key}/vel2"][:, k] = pos2[:, m, i], vel2[:, m, i]
                out[f"{key}/loc3d2"][:, k] = loc3d2[:, m, i]
                for name, e in nees_local.items():
                    out[f"{key}/{name}"][:, k] = e[:, m, i]
        xf, Pf = step.fused.x[:, :6], step.fused.P[:, :6, :6]
        out["fused/pos2"][:, k], out["fused/vel2"][:, k] = _errors(xf, X)
        for name, e in _nees_all(xf, Pf, X).items():
            out[f"fused/{name}"][:, k] = e
        out["fused/mu"][:, k] = step.fused.mu
        out["fused/xy"][:, k] = xf[:, [0, 3]]
        out["truth/xy"][:, k] = X[[0, 3]]
        out["uav/states"][:, k] = step.uav_states
        if step.plan is not None:
            for key in PLANNER_KEYS:
                out[f"planner/{key}"][:, k] = getattr(step.plan, key)
            out["planner/controls"][:, k] = step.plan.controls
        if k == self.cfg.time.steps and self.B_fused is not None:
            out["fused/bias_std_ratio"][:] = bias_std_ratio(step.fused.P, self.B_fused)

    def results(self) -> list[dict[str, np.ndarray]]:
        return [{k: v[r] for k, v in self.out.items()} for r in range(next(iter(self.out.values())).shape[0])]


def run_batch(cfg: ClosedLoopScenario, seeds, observer=None) -> list[dict[str, np.ndarray]]:
    """The runs of ``seeds`` stepped together: for each, the arrays of :func:`outputs` (each run's the
    same as alone). ``observer``, if given, also receives every step's record
    (:class:`~scenarios.experiments.loop.Step`: planner inputs, stage times)."""
    recorder = Recorder(cfg, len(seeds))
    build(cfg, list(seeds)).run(recorder if observer is None else both(recorder, observer))
    return recorder.results()


def run_once(cfg: ClosedLoopScenario, seed: int, observer=None) -> dict[str, np.ndarray]:
    """One seeded run: the arrays of :func:`outputs` (see :func:`run_batch`)."""
    return run_batch(cfg, [seed], observer)[0]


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
def _min_platform_range(cfg, states) -> float:
    """The smallest 3-D distance between a UAV (at ``planner.uav.altitude``) and a platform, over
    ``states (runs, K1, n_uav, 5)``."""
    uav = np.concatenate([states[..., :2], np.full(states.shape[:-1] + (1,), cfg.planner.uav.altitude)], -1)
    plats = np.array([p.position for p in cfg.platforms])  # (n_p, 3)
    return float(np.linalg.norm(uav[..., None, :] - plats, axis=-1).min())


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
    """The paper's Tables 11-13 numbers for every track, the fused NEES per segment, planner, geometry."""
    t, tr = cfg.time.times, cfg.metrics.transient_s
    metrics = {}
    for name, prefix in _tracks(cfg):
        pos2, vel2 = _stack(results, f"{prefix}/pos2"), _stack(results, f"{prefix}/vel2")
        _, pos, pos_final = rmse(pos2, t, tr)
        _, vel, vel_final = rmse(vel2, t, tr)
        loc = f"{prefix}/loc3d2"
        pos3d = rmse(_stack(results, loc), t, tr)[1] if prefix != "fused" else pos
        metrics[name] = {
            "rmse_pos_m": pos,
            "rmse_vel_mps": vel,
            "rmse_pos_final_m": pos_final,
            "rmse_vel_final_mps": vel_final,
            "rmse_pos_3d_m": pos3d,
            "rmse_pos_whole_m": float(np.sqrt(pos2.mean())),
            "rmse_vel_whole_mps": float(np.sqrt(vel2.mean())),
        }
    nees_all = _stack(results, "fused/nees")
    mu = _stack(results, "fused/mu").mean(axis=0)
    segs = [
        {
            "segment": label,
            "start_s": a,
            "end_s": b,
            "nees_mean": float(nees_all[:, sel & (t >= tr)].mean()) if (sel & (t >= tr)).any() else None,
            "mode_probabilities": dict(zip(cfg.fused.names, mu[sel].mean(axis=0).tolist(), strict=True)),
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
            "replayed_from": cfg.replay,  # the planner's numbers are that folder's (not solved again)
            **planner_summary([planner_view(cfg, r) for r in results]),
            "command_variation": command_variation(
                _stack(results, "planner/controls"), cfg.planner.uav, t, tr
            ),
        },
        "geometry": {
            "min_range_m": float(ranges.min()),
            "min_platform_range_m": _min_platform_range(cfg, states),
        },
        "definitions": {
            "rmse_pos_m": "horizontal position of the track, over runs and steps with t >= transient_s",
            "rmse_vel_mps": "horizontal velocity of the track, t >= transient_s",
            "rmse_pos_final_m": "horizontal position at the final time",
            "rmse_pos_whole_m": "horizontal position over runs and every step from t = 0, the start-up "
            "included (the paper's tables mention no start-up exclusion)",
            "rmse_vel_whole_mps": "horizontal velocity, every step from t = 0",
            "rmse_pos_3d_m": "local tracks: the raw 3-D localisation, t >= transient_s; fused: its "
            "horizontal position, the target's height (0, the sea surface) being known",
            "nees": "fused track, (x, vx, y, vy), 4 degrees of freedom: 4 if consistent; t >= transient_s",
            "consistency": "every track's NEES as above, on the straight segments and in the turns; "
            "inside_band: share of steps whose NEES averaged over the runs is inside band_95 (all, "
            "straight, turns); "
            "nees_pos_*, nees_vel_*: of (x, y) and of (vx, vy) alone, 2 degrees of freedom each "
            "(2 if consistent, band band_95_2dof)",
            "los_separation_deg": "angle between two UAVs' lines of sight to the target, per UAV pair",
            "min_range_m": "smallest horizontal UAV-target range over all runs, UAVs and steps",
            "min_platform_range_m": "smallest 3-D UAV-platform distance over all runs, UAVs, platforms "
            "and steps (the UAVs at planner.uav.altitude)",
            "cost_mean": "planner: mean over runs and solved steps of the cost J of the applied plan",
            "command_variation": "planner: mean |u_k - u_(k-1)| of the applied speed and turn-rate "
            "commands over runs, UAVs and steps with t >= transient_s, in units of each command's "
            "range (2 dv_max, 2 omega_max): 0 for constant commands, 1 for a jump between the bounds "
            "at every step",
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
    out = {
        "filter_bias": cfg.filter.bias,
        "dof": 4,
        "band_95": [lo, hi],
        "band_95_2dof": list(nees_band(len(results), 2)),
    }
    if cfg.filter.bias == "estimate":  # 1: nothing learnt about the bias; small: observable
        ratio = np.nanmean(_stack(results, "fused/bias_std_ratio"), axis=0)
        out["bias_std_ratio"] = dict(
            zip(bias_names(cfg), [None if np.isnan(r) else float(r) for r in ratio], strict=True)
        )

    def mean_over(a, sel):
        return float(a[..., sel].mean()) if sel.any() else None

    for name, prefix in _tracks(cfg):
        row = out[name] = {}
        for key in NEES_KEYS:  # the 4-dof NEES, and the position's and velocity's (2 dof each)
            e = _stack(results, f"{prefix}/{key}")
            row[f"{key}_straight"], row[f"{key}_turns"] = mean_over(e, straight), mean_over(e, turns)
        per_step = _stack(results, f"{prefix}/nees").mean(axis=0)
        inside = (per_step >= lo) & (per_step <= hi)
        row["inside_band"] = mean_over(inside, keep)
        row["inside_band_straight"] = mean_over(inside, straight)
        row["inside_band_turns"] = mean_over(inside, turns)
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
        ("Recorded planner, not solved again in this replay " if p.get("replayed_from") else "Planner ")
        + f"({p['solver']}), {p['steps']} solves: median {p['solve_ms_median']:.2f} ms, "
        f"p95 {p['solve_ms_p95']:.2f} ms, {p['iterations_median']:g} iterations (median), "
        f"{p['failures']} failures, {p['fallbacks']} fallbacks"
        + (f", {p['budget_stops']} budget stops flown." if p.get("budget_stops") else ".")
        + (
            f" Commands change by {cv['speed']:.3f} (speed) and {cv['turn_rate']:.3f} (turn rate) of "
            f"their range per step (mean |Δu|, t >= {T:g} s)."
            if (cv := p.get("command_variation"))
            else ""
        ),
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
    near = [
        f"{what} came within {g[key]:.0f} m (less than the {limit:g} m a scenario may start at)"
        for what, key, limit in (
            ("a UAV and the target", "min_range_m", MIN_TARGET_RANGE),
            ("a UAV and a platform", "min_platform_range_m", MIN_PLATFORM_RANGE),
        )
        if g.get(key) is not None and g[key] < limit
    ]
    if near:
        lines += ["", f"**Warning**: {'; '.join(near)}: the geometry was degenerate during the run."]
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


#: how the NEES figure's title names a turn model other than the default CA/CT(|W|)
TURN_TITLES = {"signed": ", signed turns", "rate": ", CV and CTR"}
#: and how it names the fused filter's models where ``fused_filter`` gives it others
FUSED_TURN_TITLES = {"axis": ", fused: CV, CA, CT", "signed": ", fused: signed turns", "rate": ", fused: CTR"}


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
            cfg.fused.names,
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
            f"{cfg.name} (filter.bias = {cfg.filter.bias}, noise at the {cfg.noise_point}"
            + TURN_TITLES.get(getattr(cfg.filter, "turn", None), "")
            + (
                FUSED_TURN_TITLES.get(getattr(cfg.fused, "turn", None), ", fused: other settings")
                if cfg.fused_filter is not None and cfg.fused != cfg.filter
                else ""
            )
            + ")",
            n_runs,
        ),
    ]
    if len(names) > 1:
        sep = los_separation(_stack(results, "uav/states")[..., :2], _stack(results, "truth/xy"))
        paths.append(
            plots.los_figure(folder / "los-separation.png", t, sep, summary["geometry"]["pairs"], cfg.name)
        )
    return paths
