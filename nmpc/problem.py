"""The receding-horizon observation-planning problem (paper section 4; docs/nmpc.md).

At step k, given every UAV's state, the fused target estimate ``x_hat`` and its covariance ``P``
(``= Y^-1``), choose the controls ``u_{i,0..N_p-1}`` of the *free* UAVs to minimise

    J = sum_{m=1}^{N_p} c(P_{m|m})                                    (information criterion)
      + w_e sum_{i,k} |u~_{i,k}|^2 + w_r sum_{i,k} |u~_{i,k} - u~_{i,k-1}|^2        (effort / rate)
      + rho sum max(0, 1 - r_{i,m}^2 / r_min^2) + rho sum max(0, 1 - d_{ij,m}^2 / d_min^2)   (soft)

subject to the UAV dynamics (:mod:`nmpc.uav`) and the input box. ``P_{m|m}`` is the covariance of
:func:`estimation.fim.horizon_covariance` (the single definition of the Fisher information; its
covariance form needs no n x n symbolic inverse), evaluated as its two halves
:func:`~estimation.fim.horizon_position_information` (the 2x2 information ``A_m`` the UAVs add) and
:func:`~estimation.fim.covariance_recursion` (so the ``sqp`` solver can differentiate the criterion
with respect to the ``A_m``), and ``c`` is :func:`estimation.fim.criterion`:
``"D"`` ``log det P = -log det Y`` (default), ``"A"`` ``trace P``, ``"D-pos"``/``"A-pos"`` on the
position block. All criteria are *minimised*, i.e. information is *maximised* (the paper prints
"minimise |sum Y|", which taken literally would minimise information).

``u~ = (u - [v0, 0]) / [dv_max, omega_max]`` are the controls in units of their bounds; ``u~_{i,-1}``
is the current (v, omega) of UAV i. ``r_{i,m}`` is the horizontal range from UAV i's planned position
to the predicted target mean, ``d_{ij,m}`` the distance between two UAVs. The two soft constraints
are off by default (``standoff = separation = 0``); solvers with constraints pose them as
``h + s >= 0, s >= 0`` with the L1 penalty ``rho sum s`` (an exact penalty: for ``rho`` above the
multipliers the slack is zero whenever the constraint can be met), single-shooting solvers use the
equivalent hinge above.

The target is predicted with the planning model: the filter's 6-state CV model (``"cv6"``) or the
reduced ``[x, vx, y, vy]`` white-noise-acceleration model (``"cv4"``, :func:`estimation.models.cv4`).

**Free and fixed UAVs.** A problem optimises the UAVs in ``free``; the others follow their latest
plans, whose positions enter as parameters. Joint mode is one problem with every UAV free;
distributed mode (the paper's J_i) is one problem per UAV (:mod:`nmpc.solvers.distributed`).

**Parameters** (one flat vector ``p``, laid out by :class:`nmpc.parameters.ParameterLayout`, packed
from a snapshot by :meth:`Problem.pack`): the free UAVs' states, the fixed UAVs' planned positions,
the target mean and covariance in the planning model's layout, every UAV's measurement covariance
``R_i`` when the configuration takes it from the localisation, and a cost scale and offset that
constrained solvers use to normalise the objective per solve.

Shapes: ``uav_states (n_uav, 5)``, ``plan (n_uav, N_p, 2)`` controls, ``target_mean (6,)`` (or
``(4,)`` with ``cv4``), ``target_cov (n, n)``, ``measurement_cov (n_uav, 2, 2)`` (only with
``measurement_noise = "localisation"``). SI units throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import casadi as ca
import numpy as np
from pydantic import Field

from estimation import fim, models
from estimation.config import ANGLE, Config, NonNegativeFloat, PositiveFloat
from estimation.measurement import range_bearing_noise
from nmpc import uav
from nmpc.parameters import ParameterLayout
from nmpc.uav import NU, NX, UavConfig

CRITERIA = fim.CRITERIA
PLANNING_MODELS = ("cv6", "cv4")
MODES = ("joint", "distributed")
MEASUREMENT_NOISE = ("fixed", "localisation")
TRANSCRIPTIONS = ("auto", "condensed", "lifted", "lifted-information")
#: ``transcription = "auto"`` lifts the covariance from this horizon on: measured on the 6.2(a) loop,
#: lifted IPOPT is as fast as condensed at N_p = 9 and faster from 12, for 2 and 3 UAVs (docs/nmpc.md)
LIFTED_FROM = 12
POSITION_SCALE = 1000.0  # m: constrained solvers measure positions in km from the current state


class PlannerConfig(Config):
    """The planning problem (SI units; angles in rad)."""

    n_uav: Annotated[int, Field(ge=1, le=16)] = 2
    """Number of UAVs."""
    horizon: Annotated[int, Field(ge=1, le=200)] = 9
    """Prediction horizon N_p (steps of ``uav.T_s``)."""
    criterion: Literal[CRITERIA] = "D"
    """Information criterion, minimised: ``D`` (log det P), ``A`` (trace P), ``D-pos``/``A-pos``
    (the same on the position block)."""
    planning_model: Literal[PLANNING_MODELS] = "cv6"
    """Target model of the prediction: the filter's 6-state CV (``cv6``) or the 4-state ``cv4``."""
    target_q: NonNegativeFloat = 1e-6
    """White acceleration variance of the planning model (m^2/s^4)."""
    sigma_r: PositiveFloat = 5.0
    """Range noise std of each UAV assumed by the Fisher information (m)."""
    sigma_theta: Annotated[PositiveFloat, ANGLE] = math.radians(0.2)
    """Bearing noise std of each UAV assumed by the Fisher information (rad)."""
    measurement_noise: Literal[MEASUREMENT_NOISE] = "fixed"
    """Where each UAV's range/bearing noise R_i in the Fisher information comes from: ``fixed``, the
    constant ``sigma_r``, ``sigma_theta`` for every UAV; ``localisation``, a parameter of every solve
    (``Snapshot.measurement_cov``, one 2x2 per UAV; the closed loop passes the covariance of each UAV's
    latest localisation, held over the horizon)."""
    effort_weight: NonNegativeFloat = 0.0
    """Weight on the squared controls in units of their bounds (cost units)."""
    rate_weight: NonNegativeFloat = 0.0
    """Weight on the squared control increments in units of their bounds (cost units)."""
    standoff: NonNegativeFloat = 0.0
    """Minimum horizontal range r_min to the predicted target (m, 0 = off)."""
    separation: NonNegativeFloat = 0.0
    """Minimum distance d_min between UAVs (m, 0 = off)."""
    soft_weight: PositiveFloat = 1e3
    """L1 penalty rho per unit of relative violation of the stand-off and separation."""
    mode: Literal[MODES] = "joint"
    """``joint`` (one problem over all UAVs) or ``distributed`` (the paper's J_i, one UAV at a time)."""
    transcription: Literal[TRANSCRIPTIONS] = "auto"
    """How the constrained solvers pose the horizon: ``condensed``, the target covariance of every
    step an expression of all earlier positions (a dense Hessian); ``lifted``, each step's
    covariance a decision variable with its recursion as a constraint, so every stage couples only
    to its neighbours (``nmpc.lifted``); ``lifted-information``, the same with each step's whitened
    information as the variable, in which every criterion is convex (``sqp`` solves it with a
    positive semidefinite Gauss-Newton Hessian; ``nmpc.lifted.LiftedInformation``); ``auto``, for
    ``ipopt`` lifted from N_p >= 12 (``LIFTED_FROM``) and condensed below, for ``sqp`` condensed.
    ``fatrop`` takes ``lifted`` only, the gradient solvers and ``codegen`` ``condensed`` only; each
    refuses the other values."""
    uav: UavConfig = UavConfig()
    """The UAV model: speed and turn-rate bounds, time constants, sample time."""

    @property
    def R(self) -> np.ndarray:
        return range_bearing_noise(self.sigma_r, self.sigma_theta)

    @property
    def lifted(self) -> bool:
        """Whether the constrained solvers use a lifted transcription (``transcription`` resolved as
        ``ipopt`` resolves ``auto``): ``lifted`` or ``lifted-information``."""
        if self.transcription == "auto":
            return self.horizon >= LIFTED_FROM
        return self.transcription in ("lifted", "lifted-information")

    @property
    def information_form(self) -> bool:
        """Whether the lifted variables are the whitened informations (``lifted-information``)."""
        return self.transcription == "lifted-information"

    def motion_model(self) -> models.MotionModel:
        T = self.uav.T_s
        return models.cv(T, self.target_q) if self.planning_model == "cv6" else models.cv4(T, self.target_q)


@dataclass(frozen=True, eq=False)
class Snapshot:
    """What the planner is given at one step.

    ``uav_states (n_uav, 5)``: ``[x, y, psi, v, omega]`` per UAV; ``target_mean``: the fused estimate
    in the filter's 6-state layout ``[x, vx, ax, y, vy, ay]`` (or the 4-state layout when planning
    with ``cv4``); ``target_cov``: its covariance ``P = Y^-1``; ``plan (n_uav, N_p, 2)``: the previous
    plan shifted to this step (the others' trajectories in distributed mode), ``None`` = straight
    flight ``[v0, 0]``; ``measurement_cov (n_uav, 2, 2)``: each UAV's range/bearing noise covariance
    (m^2, m rad, rad^2), required with ``measurement_noise = "localisation"`` and refused otherwise.
    """

    uav_states: np.ndarray
    target_mean: np.ndarray
    target_cov: np.ndarray
    plan: np.ndarray | None = None
    measurement_cov: np.ndarray | None = None

    @classmethod
    def from_information(
        cls, uav_states, target_mean, target_information, plan=None, measurement_cov=None
    ) -> Snapshot:
        """Build from the information matrix ``Y`` (inverted once, numerically)."""
        Y = np.asarray(target_information, dtype=float)
        if Y.ndim != 2 or Y.shape[0] != Y.shape[1] or not np.all(np.isfinite(Y)):
            raise ValueError(f"target_information must be a finite square matrix, got shape {Y.shape}")
        try:
            np.linalg.cholesky(0.5 * (Y + Y.T))
        except np.linalg.LinAlgError:
            raise ValueError("target_information must be symmetric positive definite") from None
        return cls(uav_states, target_mean, np.linalg.inv(Y), plan, measurement_cov)


def lifted_block(model: models.MotionModel) -> tuple[int, ...]:
    """The states whose covariance the lifted transcription carries (``nmpc.lifted``).

    The position/velocity block when the other states are decoupled from it and reset by every
    prediction — their rows of ``F`` zero, ``F`` and ``Q`` without cross terms, ``Q`` positive
    definite on them (the CV model's acceleration) — so that for m >= 1 the horizon's covariance is
    exactly ``blockdiag(P_pv,m, Q_rest)`` (in the state order); every state otherwise.
    """
    n = model.n
    pv = sorted({*model.pos_index, *model.vel_index})
    rest = [i for i in range(n) if i not in pv]
    F, Q = model.F, model.Q
    if rest and not F[np.ix_(pv, rest)].any() and not F[rest, :].any() and not Q[np.ix_(pv, rest)].any():
        if np.all(np.linalg.eigvalsh(Q[np.ix_(rest, rest)]) > 0):
            return tuple(pv)
    return tuple(range(n))


def shift_plan(plan, steps=1) -> np.ndarray:
    """Drop the first ``steps`` controls of ``(..., N, 2)`` and repeat the last one."""
    plan = np.asarray(plan, dtype=float)
    N = plan.shape[-2]
    idx = np.minimum(np.arange(N) + steps, N - 1)
    return plan[..., idx, :]


class Problem:
    """The planning problem for the UAVs in ``free`` (default: all), built once per configuration.

    Holds the CasADi parameter vector and the symbolic objective (:meth:`objective`) that the two
    transcriptions, :class:`nmpc.single_shooting.SingleShooting` and
    :class:`nmpc.shooting.MultipleShooting`, are built from, and turns snapshots into parameters.
    """

    def __init__(self, config: PlannerConfig, free=None):
        if not isinstance(config, PlannerConfig):
            raise ValueError(f"config must be a PlannerConfig, got {type(config).__name__}")
        self.config = config
        n = config.n_uav
        free = tuple(range(n)) if free is None else tuple(int(i) for i in free)
        if not free or len(set(free)) != len(free) or any(i < 0 or i >= n for i in free):
            raise ValueError(f"free must be distinct UAV indices in [0, {n - 1}], got {free}")
        self.free = free
        self.fixed = tuple(i for i in range(n) if i not in free)
        self.N = config.horizon
        self.n_free = len(free)
        self.uav = config.uav
        self.model = config.motion_model()
        nt = self.model.n
        n_meas = n if config.measurement_noise == "localisation" else 0
        self.lifted = config.lifted
        self.lifted_index = lifted_block(self.model) if self.lifted else ()
        self.layout = lay = ParameterLayout.of(
            self.n_free, len(self.fixed), self.N, nt, n_meas, len(self.lifted_index)
        )
        self.p = ca.SX.sym("p", lay.size)
        self.p_x_init = [self.p[lay.x_init.slice][NX * j : NX * (j + 1)] for j in range(self.n_free)]
        self.p_fixed_xy = ca.reshape(self.p[lay.fixed_xy.slice], self.N, 2 * len(self.fixed))
        self.p_target_mean = self.p[lay.target_mean.slice]
        self.p_target_cov = ca.reshape(self.p[lay.target_cov.slice], nt, nt)
        self.p_cov_scale = self.p[lay.cov_scale.slice]
        # the R_i of the Fisher information: constants, or 2x2 blocks of p
        self.R = (
            [ca.reshape(self.p[lay.meas_cov.slice][4 * i : 4 * i + 4], 2, 2) for i in range(n)]
            if n_meas
            else config.R
        )
        self.p_cost_scale = self.p[lay.cost_scale.slice]
        self.p_cost_offset = self.p[lay.cost_offset.slice]
        self.n_soft_per_step = self._n_soft_per_step()

    # -- symbolic pieces ---------------------------------------------------------------------
    def _n_soft_per_step(self) -> int:
        c = self.config
        n = 0
        if c.standoff > 0:
            n += self.n_free
        if c.separation > 0:
            n += len(self._pairs())
        return n

    def _pairs(self):
        """UAV pairs whose separation the free UAVs can change."""
        n = self.config.n_uav
        return [(i, j) for i in range(n) for j in range(i + 1, n) if i in self.free or j in self.free]

    def scaled_controls(self, U):
        """``(u - [v0, 0]) / [dv_max, omega_max]`` for an N x 2 control matrix (CasADi or numpy)."""
        c, h = self.uav.u_center, self.uav.u_halfwidth
        if isinstance(U, ca.SX | ca.MX | ca.DM):
            return (U - ca.repmat(ca.DM(c).T, U.shape[0], 1)) / ca.repmat(ca.DM(h).T, U.shape[0], 1)
        return (np.asarray(U) - c) / h

    def uav_xy(self, positions):
        """N x 2 n_uav matrix ``[x_1, y_1, x_2, y_2, ...]`` of every UAV's planned positions."""
        cols = [None] * self.config.n_uav
        for j, i in enumerate(self.free):
            cols[i] = positions[j]
        for j, i in enumerate(self.fixed):
            cols[i] = self.p_fixed_xy[:, 2 * j : 2 * j + 2]
        return ca.horzcat(*cols)

    def information_increments(self, uav_xy):
        """``[(x_m, A_m)]``: predicted target mean and the 2x2 position information all UAVs add at
        step m (:func:`estimation.fim.horizon_position_information`)."""
        return fim.horizon_position_information(
            self.p_target_mean, uav_xy, self.model.F, self.R, self.model.pos_index
        )

    def information_cost(self, A_seq):
        """``sum_m c(P_{m|m})`` for given increments ``A_m`` (:func:`estimation.fim.covariance_recursion`
        and :func:`estimation.fim.criterion`); with :meth:`information_increments` this is exactly
        ``sum_m c`` of :func:`estimation.fim.horizon_covariance`."""
        Ps = fim.covariance_recursion(
            self.p_target_cov, A_seq, self.model.F, self.model.Q, self.model.pos_index
        )
        J = 0.0
        for P in Ps:
            J = J + fim.criterion(P, self.config.criterion, self.model.pos_index)
        return J

    def objective(self, positions, controls):
        """Symbolic objective terms.

        ``positions``: per free UAV an N x 2 SX matrix of its planned positions at steps 1..N;
        ``controls``: per free UAV an N x 2 SX matrix of its physical controls. Returns
        ``(J_info, J_effort, soft)``: the information criterion summed over the horizon, the
        effort/rate terms, and the soft-constraint residuals ``h`` (N x n_soft; ``h >= 0`` holds
        the constraint), using the parameters :attr:`p`.
        """
        uav_xy = self.uav_xy(positions)
        increments = self.information_increments(uav_xy)
        J_info = self.information_cost([A for _, A in increments])
        J_effort = self.effort(controls)
        soft = self.soft_residuals(positions, uav_xy, [xm for xm, _ in increments])
        return J_info, J_effort, soft

    def soft_residuals(self, positions, uav_xy, means):
        """The soft-constraint residuals ``h`` (N x n_soft, ``h >= 0`` holds the constraint) of the
        free UAVs' ``positions`` (N x 2 each), every UAV's ``uav_xy`` (:meth:`uav_xy`) and the
        predicted target means (one per step); row m depends on step m alone."""
        c = self.config
        rows = []
        pi, pj = self.model.pos_index
        for m, xm in enumerate(means):
            h = []
            if c.standoff > 0:
                for j in range(self.n_free):
                    d = positions[j][m, :].T - ca.vertcat(xm[pi], xm[pj])
                    h.append(ca.sumsqr(d) / c.standoff**2 - 1.0)
            if c.separation > 0:
                for a, b in self._pairs():
                    d = uav_xy[m, 2 * a : 2 * a + 2] - uav_xy[m, 2 * b : 2 * b + 2]
                    h.append(ca.sumsqr(d) / c.separation**2 - 1.0)
            if h:
                rows.append(ca.horzcat(*h))
        return ca.vertcat(*rows) if rows else ca.SX(self.N, 0)

    def effort(self, controls):
        """Effort and rate terms of per-UAV N x 2 physical control matrices (0.0 when unweighted)."""
        c = self.config
        J = 0.0
        for j, U in enumerate(controls):
            Us = self.scaled_controls(U)
            if c.effort_weight > 0:
                J = J + c.effort_weight * ca.sumsqr(Us)
            if c.rate_weight > 0:
                x0 = self.p_x_init[j]
                prev = self.scaled_controls(ca.horzcat(x0[3], x0[4]))
                dU = ca.vertcat(Us[0, :] - prev, Us[1:, :] - Us[:-1, :])
                J = J + c.rate_weight * ca.sumsqr(dU)
        return J

    # -- numeric helpers ---------------------------------------------------------------------
    def check_snapshot(self, snap: Snapshot) -> Snapshot:
        """Validate shapes and values; returns a Snapshot of float arrays (ValueError names the field)."""
        c = self.config
        nt = self.model.n
        X = np.asarray(snap.uav_states, dtype=float)
        if X.shape != (c.n_uav, NX):
            raise ValueError(
                f"uav_states must have shape ({c.n_uav}, {NX}) = [x, y, psi, v, omega], got {X.shape}"
            )
        if not np.all(np.isfinite(X)):
            raise ValueError("uav_states must be finite")
        x = np.asarray(snap.target_mean, dtype=float)
        P = np.asarray(snap.target_cov, dtype=float)
        if x.shape == (6,) and nt == 4:
            x, P = models.reduce_to_cv4(x, P)
        if x.shape != (nt,):
            raise ValueError(
                f"target_mean must have shape (6,) or ({nt},) for {c.planning_model}, got {x.shape}"
            )
        if P.shape != (nt, nt):
            raise ValueError(f"target_cov must have shape ({nt}, {nt}) matching target_mean, got {P.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise ValueError("target_mean and target_cov must be finite")
        P = 0.5 * (P + P.T)
        try:
            np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            raise ValueError("target_cov must be symmetric positive definite") from None
        plan = snap.plan
        if plan is not None:
            plan = np.asarray(plan, dtype=float)
            if plan.shape != (c.n_uav, self.N, NU):
                raise ValueError(f"plan must have shape ({c.n_uav}, {self.N}, {NU}), got {plan.shape}")
            if not np.all(np.isfinite(plan)):
                raise ValueError("plan must be finite")
        return Snapshot(X, x, P, plan, self.check_measurement_cov(snap.measurement_cov))

    def check_measurement_cov(self, R):
        """``measurement_cov`` validated against the configuration: ``None`` with fixed noise, else
        ``(n_uav, 2, 2)`` symmetric positive definite (ValueError naming the field otherwise)."""
        c = self.config
        if c.measurement_noise == "fixed":
            if R is not None:
                raise ValueError(
                    "measurement_cov is a parameter only with measurement_noise = 'localisation' "
                    "(this planner uses the fixed sigma_r, sigma_theta)"
                )
            return None
        if R is None:
            raise ValueError(
                f"measurement_cov (n_uav, 2, 2) = ({c.n_uav}, 2, 2) is required with "
                "measurement_noise = 'localisation'"
            )
        R = np.asarray(R, dtype=float)
        if R.shape != (c.n_uav, 2, 2):
            raise ValueError(f"measurement_cov must have shape ({c.n_uav}, 2, 2), got {R.shape}")
        if not np.all(np.isfinite(R)):
            raise ValueError("measurement_cov must be finite")
        R = 0.5 * (R + R.transpose(0, 2, 1))
        for i, Ri in enumerate(R):
            if not (Ri[0, 0] > 0 and np.linalg.det(Ri) > 0):
                raise ValueError(
                    f"measurement_cov[{i}] must be symmetric positive definite, got {Ri.tolist()}"
                )
        return R

    def full_plan(self, snap: Snapshot) -> np.ndarray:
        """The snapshot's plan for every UAV ``(n_uav, N, 2)``, straight flight where missing."""
        if snap.plan is not None:
            return uav.clip_controls(snap.plan, self.uav)
        return np.tile(self.uav.u_nominal, (self.config.n_uav, self.N, 1))

    def pack(self, snap: Snapshot, checked=False) -> np.ndarray:
        """The parameter vector (:attr:`layout`) of a (validated) snapshot, cost scale 1 and offset 0."""
        if not checked:
            snap = self.check_snapshot(snap)
        fixed_xy = np.zeros((self.N, 0))
        if self.fixed:
            plan = self.full_plan(snap)
            xs = uav.rollout(snap.uav_states[list(self.fixed)], plan[list(self.fixed)], self.uav)
            fixed_xy = np.concatenate([xs[j, 1:, :2] for j in range(len(self.fixed))], axis=1)
        R = np.zeros((0, 2, 2)) if snap.measurement_cov is None else snap.measurement_cov
        scale = np.sqrt(np.diag(snap.target_cov))[list(self.lifted_index)]
        return self.layout.pack(
            x_init=snap.uav_states[list(self.free)].T,
            fixed_xy=fixed_xy,
            target_mean=snap.target_mean,
            target_cov=snap.target_cov,
            meas_cov=R.transpose(1, 2, 0),
            cov_scale=scale,
            cost_scale=1.0,
            cost_offset=0.0,
        )

    def straight_plan(self) -> np.ndarray:
        """``[v0, 0]`` for every free UAV and step ``(n_free, N, 2)`` (the paper's U0)."""
        return np.tile(self.uav.u_nominal, (self.n_free, self.N, 1))

    def free_plan(self, snap: Snapshot) -> np.ndarray:
        """The snapshot's plan restricted to the free UAVs ``(n_free, N, 2)``."""
        return self.full_plan(snap)[list(self.free)]
