"""The costate (adjoint) recursion for dJ/du of the single-shooting cost (paper eq. 33-46, corrected).

With the discrete dynamics ``x_{k+1} = f(x_k, u_k)`` (:func:`nmpc.uav.step`) and the cost
``J(U) = Phi(p_1 .. p_N) + E(U)`` of :mod:`nmpc.single_shooting` (``p_m`` the planned positions,
``Phi`` the information criterion plus soft hinges, ``E`` the effort terms), define the
Hamiltonian ``H_k = L_k(x_k) + E_k(u_k) + lambda_{k+1}^T f(x_k, u_k)``. Then

    lambda_N = dL_N/dx_N,
    lambda_k = dL_k/dx_k + (df/dx)(x_k, u_k)^T lambda_{k+1},       k = N-1 .. 1,
    dJ/du_k  = dH_k/du_k = dE/du_k + (df/du)(x_k, u_k)^T lambda_{k+1},  k = N-1 .. 0,

with ``dL_m/dx_m = [dPhi/dp_m, 0, 0, 0]``. **Correction to the paper:** its stage cost
``-log det Y_m`` is treated as a function of ``x_m`` alone, but ``Y_m`` depends on *every* earlier
position through ``Y_{m-1}``; here ``dL_m/dx_m`` is the partial derivative of the whole horizon cost
``Phi`` with respect to ``p_m`` (from CasADi AD of :mod:`estimation.fim`), which makes the recursion
the exact gradient (tested against AD and central differences).

The recursion is written out in CasADi SX with the Jacobians ``df/dx``, ``df/du`` of the UAV model
and compiled into one Function built once per problem.
"""

from __future__ import annotations

import casadi as ca

from nmpc import uav
from nmpc.single_shooting import SingleShooting
from nmpc.uav import NU, NX


def costate_gradient_function(single: SingleShooting) -> ca.Function:
    """``(U, p) -> (J, dJ/dU)`` by the costate recursion; ``U`` the flattened ``(n_free, N, 2)``."""
    problem = single.problem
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
    J_pos, dPhi = single.position_cost_gradient(xy, problem.p)  # dPhi: N x 2 n_free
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
