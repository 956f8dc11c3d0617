"""Lifted transcription of the planning problem: the horizon's covariances become stage variables.

Multiple shooting (:mod:`nmpc.shooting`) lifts the UAV states but not the target covariance: step m's
criterion ``c(P_{m|m})`` is an expression of every earlier position through the recursion
``P_{m|m} = W(F P_{m-1|m-1} F^T + Q, A_m)`` (:func:`estimation.fim.covariance_recursion`), so the
Hessian over the positions is dense and building and factorising it grows like N_p^2. Here each
step's covariance is a decision variable and the recursion one equality per stage, so every stage
couples only to its neighbours and the KKT system is banded.

Decision vector, stage by stage (k = 0 .. N_p - 1), in the order a stage-wise (optimal-control)
solver such as ``fatrop`` reads it:

    w = [U_0, X_1, U_1, X_2, ..., U_{N-1}, X_N]
    U_k     = [u~_{j,k} (2 per free UAV), s_{k+1} (the soft constraints' slacks)]
    X_{k+1} = [x~_{j,k+1} (5 per free UAV), c_{j,k+1} (2 per free UAV, with a rate weight only),
               vech(P~_{k+1}) (n_b (n_b + 1) / 2, the lower triangle column by column)]

and per stage the constraints ``[X_{k+1} - f_k(X_k, U_k) (equalities), h_{k+1} + s_{k+1} >= 0]``.

* ``u~``, ``x~``, the defects' scaling, the slacks and the cost scale and offset are those of
  :mod:`nmpc.shooting`.
* ``P`` is the covariance of the states :func:`nmpc.problem.lifted_block` names (``n_b`` of them):
  the position/velocity block with the ``cv6`` model, whose acceleration is reset by every
  prediction (``P_m = blockdiag(P_pv, Q_acc)`` exactly for m >= 1; 10 entries per stage instead of
  21, and the criterion's constant from ``Q_acc``), every state otherwise.
* ``P~ = D^-1 P D^-1`` with ``D = diag(sqrt(diag(P_0)))`` the current standard deviations (parameter
  ``cov_scale``): ``P~_0`` is the current correlation matrix and every entry is O(1) whatever the
  units of the planning model's states. (Whitening by the Cholesky factor of ``P_0`` would make
  ``P~_0 = I`` but every product dense: three times the instructions per stage.)
* The covariance defect is ``P~_{k+1} - D^-1 W(D P~_k D, A_{k+1}) D^-1``, the same Woodbury step
  as the condensed cost, with ``A_{k+1}`` the position information at the UAVs' next positions
  ``f_k(X_k, U_k)``; the soft residuals ``h_{k+1}`` are evaluated there too, so that every constraint
  of stage k depends on ``X_k`` and ``U_k`` alone.
* ``c_{j,k}`` carries the previous scaled control for the rate term ``|u~_k - c_k|^2`` (``c_0`` the
  current ``(v, omega)``), which makes the cost stage-wise; it is only there with ``rate_weight > 0``.
* The cost is ``sum_m c(D P~_m D) + effort + rho sum s``, every term that of
  :meth:`nmpc.problem.Problem.objective`, so at a feasible point it equals the condensed cost
  (:func:`lifted_criterion`: ``D`` as ``log det P~ + 2 sum log d``, a tenth fewer instructions).

The start of a solve is the plan's rollout with the covariances of the recursion (a feasible point).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from estimation import fim
from nmpc import uav
from nmpc.problem import Problem
from nmpc.transcription import Transcription
from nmpc.uav import NU, NX


def vech_index(n: int) -> list[tuple[int, int]]:
    """``(i, j)`` of the lower triangle of an n x n matrix, column by column (the order of ``vech``)."""
    return [(i, j) for j in range(n) for i in range(j, n)]


def unvech(v, n: int):
    """The symmetric n x n SX matrix whose lower triangle is ``v`` (:func:`vech_index` order)."""
    M = ca.SX(n, n)
    for t, (i, j) in enumerate(vech_index(n)):
        M[i, j] = v[t]
        M[j, i] = v[t]
    return M


def vech(M, n: int):
    """The lower triangle of ``M`` as a column (:func:`vech_index` order)."""
    return ca.vertcat(*[M[i, j] for i, j in vech_index(n)])


def lifted_criterion(Pt, d, kind: str, pos_index):
    """:func:`estimation.fim.criterion` of ``P = D Pt D``, ``D = diag(d)``: for ``D`` written as
    ``log det Pt + 2 sum log d`` (the same number; the Cholesky factor of ``Pt`` alone)."""
    if kind == "D":
        return fim.criterion(Pt, "D") + 2.0 * ca.sum1(ca.log(d))
    return fim.criterion(Pt * ca.mtimes(d, d.T), kind, pos_index)


def rest_criterion(Q_rest: np.ndarray, kind: str) -> float:
    """The criterion's constant part from the states outside the carried block, whose covariance is
    ``Q_rest`` at every step (:func:`nmpc.problem.lifted_block`): ``log det`` for ``D``, the trace
    for ``A``, nothing for the position criteria."""
    if Q_rest.size == 0 or kind.endswith("-pos"):
        return 0.0
    return float(np.linalg.slogdet(Q_rest)[1]) if kind == "D" else float(np.trace(Q_rest))


class LiftedShooting(Transcription):
    """The lifted NLP ``{x: w, p, f, g}``, a :class:`nmpc.transcription.Transcription` like
    :class:`nmpc.shooting.MultipleShooting` (bounds, index maps, :meth:`initial_guess`,
    :meth:`plan_from`, :meth:`violation`, :meth:`shift`, :attr:`equality`), with the covariances
    as stage variables."""

    def __init__(self, problem: Problem):
        if not problem.lifted:
            raise ValueError(f"{type(self).__name__} needs a Problem built with a lifted transcription")
        super().__init__(problem)
        cfg, c = problem.uav, problem.config
        N, nf, ns = problem.N, problem.n_free, problem.n_soft_per_step
        model = problem.model
        idx = list(problem.lifted_index)  # the carried block, in block coordinates below
        rest = [i for i in range(model.n) if i not in idx]
        n = len(idx)
        nP = n * (n + 1) // 2
        rate = c.rate_weight > 0
        nc = NU * nf if rate else 0
        S = ca.DM(self.state_scale)
        center, half = ca.DM(cfg.u_center), ca.DM(cfg.u_halfwidth)
        self._scaling(problem, idx)
        refs = [ca.vertcat(x0[0], x0[1], x0[2], cfg.v0, 0.0) for x0 in problem.p_x_init]
        self.nu_stage, self.nx_stage = NU * nf + ns, NX * nf + nc + nP
        nU, nX = self.nu_stage, self.nx_stage
        self.iu = np.zeros((nf, N, NU), dtype=int)
        self.ix = np.zeros((nf, N, NX), dtype=int)
        self.ic = np.zeros((nf, N, NU), dtype=int)
        self.iP = np.zeros((N, nP), dtype=int)
        self.is_ = np.zeros((N, ns), dtype=int)
        self.gd = np.zeros((N, nX), dtype=int)
        self.gx = np.zeros((N, NX * nf), dtype=int)  # the UAV states' defects among gd
        self.gs = np.zeros((N, ns), dtype=int)
        stride, gstride = nU + nX, nX + ns
        blocks, gs_rows, scaled, controls, states, covs, cs, slacks = [], [], [], [], [], [], [], []
        for k in range(N):
            base = k * stride
            for j in range(nf):
                self.iu[j, k] = base + NU * j + np.arange(NU)
                self.ix[j, k] = base + nU + NX * j + np.arange(NX)
                self.ic[j, k] = base + nU + NX * nf + NU * j + np.arange(NU)
            self.is_[k] = base + NU * nf + np.arange(ns)
            self.iP[k] = base + nU + NX * nf + nc + np.arange(nP)
            self.gd[k] = k * gstride + np.arange(nX)
            self.gx[k] = k * gstride + np.arange(NX * nf)
            self.gs[k] = k * gstride + nX + np.arange(ns)
            us = ca.SX.sym(f"u_{k}", NU * nf)
            s = ca.SX.sym(f"s_{k + 1}", ns)
            xs = ca.SX.sym(f"x_{k + 1}", NX * nf)
            cv = ca.SX.sym(f"c_{k + 1}", nc)
            Pv = ca.SX.sym(f"P_{k + 1}", nP)
            blocks += [us, s, xs, cv, Pv]
            scaled.append(us)
            controls.append([center + half * us[NU * j : NU * (j + 1)] for j in range(nf)])
            states.append([refs[j] + S * xs[NX * j : NX * (j + 1)] for j in range(nf)])
            cs.append(cv)
            covs.append(Pv)
            slacks.append(s)
        # next states f_k(X_k, U_k) of every free UAV: A_{k+1} and h_{k+1} are evaluated there (the
        # fixed UAVs' positions and the target means are parameters)
        nxt = []
        for k in range(N):
            prev = problem.p_x_init if k == 0 else states[k - 1]
            nxt.append([uav.step(prev[j], controls[k][j], cfg) for j in range(nf)])
        seen = self._seen_from(states, nxt)
        positions_next = [ca.vertcat(*[ca.horzcat(x[j][0], x[j][1]) for x in seen]) for j in range(nf)]
        uav_xy = problem.uav_xy(positions_next)
        increments = problem.information_increments(uav_xy)
        soft = problem.soft_residuals(positions_next, uav_xy, [xm for xm, _ in increments])
        F, Q = model.F[np.ix_(idx, idx)], model.Q[np.ix_(idx, idx)]
        pos = tuple(idx.index(i) for i in model.pos_index)
        const = rest_criterion(model.Q[np.ix_(rest, rest)], c.criterion)
        J = 0.0
        self._recursion(problem, idx, F, Q)
        carried = self._carried_start(problem, idx)
        free = carried  # the carried block rolled out from the start (initial guesses)
        defects, free_covs = [], []
        for k in range(N):
            A = increments[k][1]
            nxt_carried = self._advance(carried, A, F, Q, pos)
            free = self._advance(free, A, F, Q, pos)
            free_covs.append(vech(self._to_variable(free), n))
            dk = [(states[k][j] - nxt[k][j]) / S for j in range(nf)]
            if rate:  # c_{k+1} = u~_k, and the rate term |u~_k - c_k|^2 (c_0: the current v, omega)
                dk.append(cs[k] - scaled[k])
                prev = cs[k - 1] if k else ca.vertcat(*[(x0[3:5] - center) / half for x0 in problem.p_x_init])
                J = J + c.rate_weight * ca.sumsqr(scaled[k] - prev)
            dk.append(covs[k] - vech(self._to_variable(nxt_carried), n))
            defects.append(ca.vertcat(*dk))
            gs_rows.append(soft[k, :].T + slacks[k] if ns else ca.SX(0, 1))
            V = unvech(covs[k], n)
            J = J + self._criterion(V, c.criterion, pos) + const
            if c.effort_weight > 0:
                J = J + c.effort_weight * ca.sumsqr(scaled[k])
            if ns:
                J = J + c.soft_weight * ca.sum1(slacks[k])
            carried = self._from_variable(V)
        w = ca.vertcat(*blocks)
        g = ca.vertcat(*[ca.vertcat(defects[k], gs_rows[k]) for k in range(N)])
        self.positions = [ca.vertcat(*[ca.horzcat(x[j][0], x[j][1]) for x in states]) for j in range(nf)]
        self.controls = [ca.vertcat(*[u[j].T for u in controls]) for j in range(nf)]
        self._finalise(w, g, J, ca.vec(soft))
        self.covariance_rollout = ca.Function(
            "covariance_rollout", [w, problem.p], [ca.horzcat(*free_covs)], ["w", "p"], ["P"]
        )

    # -- what is carried and what the stage variables are (LiftedInformation changes these) -------
    def _scaling(self, problem: Problem, idx) -> None:
        """The stage variable is ``P~ = D^-1 P D^-1``, ``D = diag(d)``, ``d`` the parameter
        ``cov_scale``."""
        self._d = problem.p_cov_scale
        self._DD = ca.mtimes(self._d, self._d.T)  # P = P~ * DD entrywise

    def _recursion(self, problem: Problem, idx, F, Q) -> None:
        """Whatever :meth:`_advance` needs that depends on the parameters alone (nothing here)."""

    def _carried_start(self, problem: Problem, idx):
        """What the recursion carries at the current step: the covariance ``P_0`` of the block."""
        return problem.p_target_cov[idx, idx]

    def _advance(self, carried, A, F, Q, pos):
        """One step of the recursion with the position information ``A``: the covariance's."""
        return fim.covariance_recursion(carried, [A], F, Q, pos)[0]

    def _to_variable(self, P):
        """The stage variable of a carried covariance ``P``."""
        return P / self._DD

    def _from_variable(self, V):
        """What the recursion carries, from a stage variable ``V``."""
        return V * self._DD

    def _criterion(self, V, kind: str, pos):
        """The criterion of the covariance of ``V`` (the carried block's part)."""
        return lifted_criterion(V, self._d, kind, pos)

    def _seen_from(self, states, nxt):
        """Where each stage's position information and soft residuals are evaluated: the next states
        ``f_k(X_k, U_k)``, so that every constraint of stage k depends on ``X_k`` and ``U_k`` alone."""
        return nxt

    def initial_guess(self, plan, states, p) -> np.ndarray:
        """``w`` for a free-UAV plan ``(n_free, N, 2)`` and its rollout ``states``: the UAV states, the
        previous controls and the covariances of the recursion (a feasible point), and the
        smallest feasible slacks."""
        w = self._uav_guess(plan, states)
        if self.problem.config.rate_weight > 0:
            w[self.ic] = w[self.iu]
        w[self.iP] = np.asarray(self.covariance_rollout(w, p)).T
        return self._feasible_slacks(w, p)

    def shift(self, lam_x, lam_g, steps: int):
        """Multipliers shifted along the stage axis by ``steps`` (the last stage repeated)."""
        N = self.problem.N
        k = np.minimum(np.arange(N) + steps, N - 1)
        lx, lg = np.array(lam_x, dtype=float).ravel(), np.array(lam_g, dtype=float).ravel()
        nx, ng = self.nu_stage + self.nx_stage, self.nx_stage + self.problem.n_soft_per_step
        stage_x = np.arange(N)[:, None] * nx + np.arange(nx)  # (N, variables per stage)
        stage_g = np.arange(N)[:, None] * ng + np.arange(ng)
        out_x, out_g = lx.copy(), lg.copy()
        out_x[stage_x] = lx[stage_x[k]]
        out_g[stage_g] = lg[stage_g[k]]
        return out_x, out_g


class LiftedInformation(LiftedShooting):
    """The lifted NLP in information form (``transcription = "lifted-information"``): the stage
    variables of :class:`LiftedShooting`, except that each step's carried block is held as its
    whitened information ``Y^ = L^T P^-1 L``, ``L`` the Cholesky factor of the current covariance's
    block (``P_0 = L L^T``, so ``Y^_0 = I`` and every entry is O(1)), and that each step's position
    information (and soft residuals) is evaluated at the UAV state variables ``X_{k+1}`` rather
    than at ``f_k(X_k, U_k)``.

    Every criterion is convex in ``Y^`` (``D``: ``-log det Y^`` plus a constant; ``A``: the trace
    of ``L Y^-1 L^T``; their position variants through the Schur complement), so the cost's own
    Hessian is positive semidefinite, and the position information enters the recursion
    ``Y_{k+1} = (F Y_k^-1 F^T + Q)^-1 + A(X_{k+1})`` additively at a variable. A Gauss-Newton
    Hessian that keeps the cost's curvature and drops the constraints' (the prediction's is
    ~1e-8 of it at the paper's Q) is then PSD and a good model: the ``sqp`` solver's on this
    transcription (:func:`nmpc.solvers.sqp.information_gauss_newton_hessian`). With ``A`` at
    ``f_k(X_k, U_k)`` instead the dynamics' curvature sits inside the covariance defects and that
    Hessian misses it (SQP then stalls at the iteration limit). The KKT system stays banded: stage
    k's constraints touch stages k and k + 1 only, though not in the strict stage-wise form
    ``fatrop`` reads."""

    def _scaling(self, problem: Problem, idx) -> None:
        self._L = ca.chol(problem.p_target_cov[idx, idx]).T  # chol gives R with P = R^T R
        self._logdet_L = 2.0 * ca.sum1(ca.log(ca.diag(self._L)))

    def _recursion(self, problem: Problem, idx, F, Q) -> None:
        """The whitened information step ``V' = B^T (V - V G (q^-1 + G^T V G)^-1 G^T V) B + (E L)^T A
        (E L)`` with ``B = L^-1 F^-1 L`` and ``G = L^-1 F^-1 U``, ``Q = U diag(q) U^T`` of rank r: the
        information filter's prediction through an r x r inverse (r = 2 for the paper's white
        acceleration) instead of two inverses of the block. A singular ``F`` or a full-rank ``Q``
        takes the covariance route (:meth:`_advance`)."""
        F, Q = np.asarray(F, dtype=float), np.asarray(Q, dtype=float)
        vals, vecs = np.linalg.eigh(Q)
        keep = vals > 1e-12 * max(vals.max(), 1e-300)
        self._via_info = bool(keep.sum() < len(vals) and np.linalg.cond(F) < 1e12)
        if self._via_info:
            Li = ca.inv(self._L)
            Finv = np.linalg.inv(F)
            self._B = ca.mtimes([Li, ca.DM(Finv), self._L])
            self._G = ca.mtimes(Li, ca.DM(Finv @ vecs[:, keep]))
            self._q_inv = ca.DM(np.diag(1.0 / vals[keep]))

    def _carried_start(self, problem: Problem, idx):
        return ca.SX.eye(self._L.shape[0])  # Y^_0 = L^T P_0^-1 L = I

    def _advance(self, V, A, F, Q, pos):
        if not self._via_info:
            P = super()._advance(self._covariance(V), A, F, Q, pos)
            return ca.mtimes([self._L.T, ca.inv(P), self._L])
        VG = ca.mtimes(V, self._G)
        inner = self._q_inv + ca.mtimes(self._G.T, VG)
        predicted = V - ca.mtimes([VG, ca.inv(inner), VG.T])
        EL = self._L[list(pos), :]  # the position rows of L: E L
        return ca.mtimes([self._B.T, predicted, self._B]) + ca.mtimes([EL.T, A, EL])

    def _to_variable(self, V):
        return V

    def _from_variable(self, V):
        return V

    def _covariance(self, V):
        return ca.mtimes([self._L, ca.inv(V), self._L.T])

    def _criterion(self, V, kind: str, pos):
        if kind == "D":  # log det P = 2 log det L - log det Y^
            return self._logdet_L - fim.criterion(V, "D")
        return fim.criterion(self._covariance(V), kind, pos)

    def _seen_from(self, states, nxt):
        return states
