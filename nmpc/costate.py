"""The costate (adjoint) recursion for dJ/du of a single-shooting cost (paper eq. 33-46).

With the discrete dynamics ``x_{k+1} = f(x_k, u_k)`` (:func:`nmpc.uav.step`) and a cost
``J(U) = Phi(p_1 .. p_N) + E(U)`` (``p_m`` the planned positions, ``Phi`` the information criterion
plus soft hinges, ``E`` the effort terms of :mod:`nmpc.single_shooting`), define the Hamiltonian
``H_k = L_k(x_k) + E_k(u_k) + lambda_{k+1}^T f(x_k, u_k)``. Then

    lambda_N = dL_N/dx_N,
    lambda_k = dL_k/dx_k + (df/dx)(x_k, u_k)^T lambda_{k+1},       k = N-1 .. 1,
    dH/du_k  = dE/du_k + (df/du)(x_k, u_k)^T lambda_{k+1},          k = N-1 .. 0,

with ``dL_m/dx_m = [g_m, 0, 0, 0]`` and ``g_m`` a "stage" derivative with respect to the position
``p_m``, given by a *position cost* Function ``(xy, p) -> (Phi, g)``. Which ``g_m`` makes the
recursion what:

* ``exact`` (:attr:`nmpc.single_shooting.SingleShooting.position_cost_gradient`, or
  :func:`position_cost` with ``costate="exact"``): ``g_m = dPhi/dp_m``, the partial derivative of the
  whole horizon cost, including the dependence of every later ``Y_n`` (n > m) on ``p_m`` through the
  information recursion. The recursion is then the exact gradient ``dJ/dU`` (tested against AD and
  central differences) — our correction of the paper.
* ``stagewise`` (:func:`position_cost` with ``costate="stagewise"``, the paper's eq. 33-39):
  ``g_m`` differentiates only stage m's own term ``L_m(Y_m|m)``, holding its prior
  ``Y_m|m-1`` fixed. The recursion is then the gradient of the *frozen-prior* cost
  ``sum_m L_m(A_m(U), P_m|m-1(U_bar))`` at ``U = U_bar``, not of ``J``.

The stage costs of the paper's criterion (Algorithm 1, eq. 26-46) on the information
``Y_m|m = Y_m|m-1 + E A_m E^T`` (``A_m`` the 2x2 position information all UAVs add at m, ``E`` the
position selector) use the matrix determinant lemma ``|Y_m|m| = |I + A_m P_pos| / |P_m|m-1|``
(``P_pos`` the position block of the prior covariance):

* ``det``: ``L_m = -|Y_m|m|`` (the paper's ``|Y|``, sign corrected to maximise information);
* ``logdet``: ``L_m = -log |Y_m|m| = log |P_m|m|`` (the planner's ``D`` criterion).

Everything is written out in CasADi SX and compiled into one Function per problem.
"""

from __future__ import annotations

from typing import Literal

import casadi as ca

from estimation import fim
from nmpc import uav
from nmpc.problem import Problem
from nmpc.single_shooting import SingleShooting
from nmpc.uav import NU, NX

STAGE_COSTS = ("det", "logdet")
COSTATES = ("stagewise", "exact")


def stage_cost(A, P_prior, kind: Literal[STAGE_COSTS], pos_index):
    """``L_m`` of the module docstring from the 2x2 position information ``A`` added at step m and
    the prior covariance ``P_prior = P_m|m-1`` (CasADi SX)."""
    if kind not in STAGE_COSTS:
        raise ValueError(f"stage cost must be one of {STAGE_COSTS}, got {kind!r}")
    idx = list(pos_index)
    M = ca.DM.eye(2) + ca.mtimes(A, P_prior[idx, idx])
    det_M = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    logdet_P = 2.0 * ca.sum1(ca.log(ca.diag(ca.chol(P_prior))))
    if kind == "logdet":
        return logdet_P - ca.log(det_M)
    return -det_M * ca.exp(-logdet_P)


def priors_and_increments(problem: Problem, positions):
    """``([A_m], [P_m|m-1])`` over the horizon for the free UAVs' planned ``positions`` (per free
    UAV an N x 2 SX matrix), from :mod:`estimation.fim` with the problem's planning model."""
    model = problem.model
    A_seq = [A for _, A in problem.information_increments(problem.uav_xy(positions))]
    posts = fim.covariance_recursion(problem.p_target_cov, A_seq, model.F, model.Q, model.pos_index)
    F, Q = ca.DM(model.F), ca.DM(model.Q)
    priors = [ca.mtimes(F, ca.mtimes(P, F.T)) + Q for P in [problem.p_target_cov] + posts[:-1]]
    return A_seq, priors


def position_cost(
    single: SingleShooting, kind: Literal[STAGE_COSTS], costate: Literal[COSTATES]
) -> ca.Function:
    """``(xy (N x 2 n_free), p) -> (Phi, g)``: ``Phi = sum_m L_m`` (``kind``) + the problem's soft
    hinges, and the stage derivatives ``g`` that drive the recursion (``costate``)."""
    if costate not in COSTATES:
        raise ValueError(f"costate must be one of {COSTATES}, got {costate!r}")
    pb = single.problem
    n = pb.model.n
    xy = ca.SX.sym("xy", pb.N, 2 * pb.n_free)
    positions = [xy[:, 2 * j : 2 * j + 2] for j in range(pb.n_free)]
    A_seq, priors = priors_and_increments(pb, positions)
    _, _, soft = pb.objective(positions, [])
    hinge = single.hinge(soft)

    def total(P_seq):
        J = hinge
        for A, P in zip(A_seq, P_seq, strict=True):
            J = J + stage_cost(A, P, kind, pb.model.pos_index)
        return J

    Phi = total(priors)
    if costate == "exact":
        g = ca.gradient(Phi, xy)
    else:  # differentiate with the priors as free symbols, then put the priors back
        frozen = [ca.SX.sym(f"P_prior_{m}", n, n) for m in range(pb.N)]
        g_frozen = ca.gradient(total(frozen), xy)
        g = ca.substitute([g_frozen], [ca.vec(P) for P in frozen], [ca.vec(P) for P in priors])[0]
    return ca.Function(f"position_cost_{kind}_{costate}", [xy, pb.p], [Phi, g], ["xy", "p"], ["J", "g"])


def costate_gradient_function(single: SingleShooting, positions: ca.Function | None = None) -> ca.Function:
    """``(U, p) -> (J, dH/dU)`` by the costate recursion; ``U`` the flattened ``(n_free, N, 2)``.

    ``positions``: the position cost ``(xy, p) -> (Phi, g)`` that supplies the stage derivatives
    (:func:`position_cost`); by default the problem's own, which makes ``dH/dU`` the exact ``dJ/dU``
    of :attr:`SingleShooting.cost_function`.
    """
    problem = single.problem
    positions = single.position_cost_gradient if positions is None else positions
    N = problem.N
    cfg = problem.uav
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    xn = uav.step(x, u, cfg)
    jac = ca.Function("uav_step_jac", [x, u], [ca.jacobian(xn, x), ca.jacobian(xn, u)])
    U = ca.SX.sym("U", problem.n_free * N * NU)
    rollouts, controls = [], []
    for j in range(problem.n_free):
        Uj = ca.reshape(U[j * N * NU : (j + 1) * N * NU], NU, N).T
        controls.append(Uj)
        rollouts.append(uav.rollout(problem.p_x_init[j], Uj, cfg))
    xy = ca.horzcat(*[ca.horzcat(*[ca.vertcat(s[0], s[1]) for s in xs[1:]]).T for xs in rollouts])
    J_pos, dPhi = positions(xy, problem.p)  # dPhi: N x 2 n_free
    J_eff, dE = single.effort_gradient(U, problem.p)
    grads = []
    for j, xs in enumerate(rollouts):
        Uj = controls[j]
        lam = ca.vertcat(dPhi[N - 1, 2 * j], dPhi[N - 1, 2 * j + 1], 0, 0, 0)
        g = [None] * N
        for k in range(N - 1, -1, -1):
            A, B = jac(xs[k], Uj[k, :].T)
            g[k] = ca.mtimes(B.T, lam)
            if k >= 1:
                lam = ca.vertcat(dPhi[k - 1, 2 * j], dPhi[k - 1, 2 * j + 1], 0, 0, 0) + ca.mtimes(A.T, lam)
        grads.append(ca.vertcat(*g))
    grad = ca.vertcat(*grads) + dE
    return ca.Function("costate_gradient", [U, problem.p], [J_pos + J_eff, grad], ["U", "p"], ["J", "g"])
