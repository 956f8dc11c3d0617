"""Fisher information of the fused target estimate over a planning horizon (paper section 4).

The single source of the planner's information model: ``nmpc`` builds its cost from these functions
and never re-derives them. Every function is written once and evaluates with numpy arrays or builds
CasADi symbols (``estimation.backend``), so the optimiser differentiates exactly what the
simulator and the tests evaluate.

For m = k+1 ... k+N_p, with the target predicted by the planning model ``(F, Q)``:

    Y_{m|m-1} = (F Y_{m-1|m-1}^-1 F^T + Q)^-1,      Y_{m|m} = Y_{m|m-1} + sum_i H_{i,m}^T R_i^-1 H_{i,m},

``H_{i,m}`` the range/bearing Jacobian at UAV i's planned and the target's predicted position.
Because H only touches the two position components, ``sum_i H^T R^-1 H = E^T A E`` with ``E`` the
position selector and the 2x2 block

    A_m = sum_i J_i^T R_i^-1 J_i,  J_i = [[dx/r, dy/r], [-dy/r^2, dx/r^2]]  (= u u^T/s_r^2 + t t^T/(s_t r)^2)

so the covariance form used by :func:`horizon_covariance` needs no n x n inverse at all:

    P_{m|m-1} = F P F^T + Q,    P_{m|m} = P - P E^T A (I + E P E^T A)^-1 E P       (Woodbury)

and only a 2x2 inverse per step, whatever the number of UAVs. :func:`horizon_information` is the
literal information recursion above (kept as the reference; the two are tested equal).

**Bounded at short range.** ``J`` grows like 1/r and is undefined at r = 0, so a plan that takes a
UAV over the target would make the information unbounded (and NaN at the target). The information
uses ``J`` with the range softened to ``s = sqrt(r^2 + r_0^2)``, ``r_0 =`` :data:`RANGE_FLOOR` = 1 m:
``[[dx/s, dy/s], [-dy/s^2, dx/s^2]]``. It is smooth everywhere, zero at r = 0 (no direction to
observe), its bearing row at most ``1/(2 r_0)``, and equal to the exact form to ``(r_0/r)^2``
(10^-10 relative at 100 km). The filters' measurement Jacobians stay exact.

Criteria (all *minimised*; they are functions of the posterior covariance ``P = Y^-1``):
``"D"``: ``log det P = -log det Y`` (D-optimal, default); ``"A"``: ``trace P = trace Y^-1``;
``"D-pos"``/``"A-pos"``: the same on the 2x2 marginal position covariance. The paper writes
"minimise |sum Y|", which would minimise information; the intent (and this code) maximises it.

Shapes: ``x0 (n,)``, ``P0``/``Y0`` ``(n, n)``, ``uav_xy (N_p, 2 n_uav)`` with columns
``[x_1, y_1, x_2, y_2, ...]`` (m), ``R`` one ``(2, 2)`` or a sequence of one per UAV. With CasADi
arguments ``x0`` is n x 1 and ``uav_xy`` an N_p x 2 n_uav matrix. Numeric arguments are checked
(:mod:`estimation.checks`: finite, covariances SPD); symbols are the caller's to get right.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from estimation.backend import is_symbolic, ops
from estimation.checks import InvalidInputError, covariance, finite
from estimation.measurement import range_bearing_jacobian_xy

CRITERIA = ("D", "A", "D-pos", "A-pos")
#: m: the range in the information is sqrt(r^2 + RANGE_FLOOR^2) (see the module docstring)
RANGE_FLOOR = 1.0


def _selector(n, pos_index):
    E = np.zeros((2, n))
    E[0, pos_index[0]] = 1.0
    E[1, pos_index[1]] = 1.0
    return E


def _per_uav_R(R, n_uav, step="fim"):
    R = [R] if (hasattr(R, "shape") and len(R.shape) == 2) else list(R)
    if len(R) == 1:
        R = R * n_uav
    if len(R) != n_uav:
        raise InvalidInputError(f"{step}: R must be one 2x2 matrix or one per UAV ({n_uav}), got {len(R)}")
    if not is_symbolic(*R):
        R = [covariance(Ri, "R" if len(R) == 1 else f"R[{i}]", step, 2) for i, Ri in enumerate(R)]
    return R


def _n_uav(uav_xy, step="fim"):
    if len(uav_xy.shape) != 2 or uav_xy.shape[1] % 2:
        raise InvalidInputError(f"{step}: uav_xy must be (N_p, 2 n_uav), got shape {uav_xy.shape}")
    return uav_xy.shape[1] // 2


def _bounded_jacobian(dx, dy, floor):
    """The range/bearing Jacobian with the range softened to ``s = sqrt(r^2 + floor^2)``:
    ``[[dx/s, dy/s], [-dy/s^2, dx/s^2]]``; the exact one (:func:`range_bearing_jacobian_xy`) for 0."""
    if floor == 0:
        if not is_symbolic(dx, dy) and np.any(np.asarray(dx * dx + dy * dy) == 0.0):
            raise InvalidInputError(
                "position_information: a UAV at the target position (zero range) with range_floor = 0"
            )
        return range_bearing_jacobian_xy(dx, dy)
    o = ops(dx, dy)
    s2 = dx * dx + dy * dy + floor * floor
    s = o.sqrt(s2)
    return o.matrix([[dx / s, dy / s], [-dy / s2, dx / s2]])


def position_information(uav_xy_row, target_xy, R_inv, range_floor=RANGE_FLOOR):
    """``A = sum_i J_i^T R_i^-1 J_i`` (2x2): the information all UAVs add on the target position.

    ``uav_xy_row``: one row ``[x_1, y_1, ...]``; ``target_xy``: (x, y); ``R_inv``: list per UAV;
    ``range_floor`` (m): see the module docstring (0 gives the exact, unbounded form).
    """
    o = ops(uav_xy_row, target_xy[0])
    A = None
    for i, Ri in enumerate(R_inv):
        dx, dy = target_xy[0] - uav_xy_row[2 * i], target_xy[1] - uav_xy_row[2 * i + 1]
        J = _bounded_jacobian(dx, dy, range_floor)
        Ai = o.mm(o.tr(J), o.mm(Ri, J))
        A = Ai if A is None else A + Ai
    return A


def _target_xy(x, pos_index):
    return (x[pos_index[0]], x[pos_index[1]])


def horizon_position_information(x0, uav_xy, F, R, pos_index):
    """Predicted target means and the position information all UAVs add: ``[(x_m, A_m)]``, m = 1..N_p."""
    step = "horizon_position_information"
    if not is_symbolic(x0, uav_xy):
        x0 = finite(x0, "x0", step, (F.shape[0],))
        uav_xy = finite(uav_xy, "uav_xy", step)
    o = ops(x0, uav_xy)
    F = o.const(F)
    R_inv = [o.inv(o.const(Ri)) for Ri in _per_uav_R(R, _n_uav(uav_xy, step), step)]
    idx = list(pos_index)
    x = x0
    out = []
    for m in range(uav_xy.shape[0]):
        x = o.mm(F, x)
        out.append((x, position_information(uav_xy[m, :], _target_xy(x, idx), R_inv)))
    return out


def covariance_recursion(P0, A_seq, F, Q, pos_index):
    """Posterior covariances ``[P_{m|m}]`` from ``P0`` given each step's 2x2 position information
    ``A_m`` (the Woodbury form of the module docstring). Solvers that need the criterion as a
    function of the ``A_m`` (e.g. a generalised Gauss-Newton Hessian) call this directly."""
    step = "covariance_recursion"
    if not is_symbolic(P0, *A_seq):
        P0 = covariance(P0, "P0", step, F.shape[0])
        A_seq = [covariance(A, f"A[{m}]", step, 2, semidefinite=True) for m, A in enumerate(A_seq)]
    o = ops(P0, *A_seq)
    F, Q = o.const(F), o.const(Q)
    idx = list(pos_index)
    I2 = o.const(np.eye(2))
    P = P0
    out = []
    for A in A_seq:
        P = o.mm(F, o.mm(P, o.tr(F))) + Q
        Pc = P[:, idx]  # P E^T, (n, 2)
        Pp = Pc[idx, :]  # E P E^T, (2, 2)
        gain = o.mm(A, o.inv(I2 + o.mm(Pp, A)))  # A (I + P_pos A)^-1 = (A^-1 + P_pos)^-1
        P = o.sym(P - o.mm(Pc, o.mm(gain, o.tr(Pc))))
        out.append(P)
    return out


def horizon_covariance(x0, P0, uav_xy, F, Q, R, pos_index):
    """Predicted target means and posterior covariances ``[(x_m, P_{m|m})]`` for m = 1..N_p."""
    xa = horizon_position_information(x0, uav_xy, F, R, pos_index)
    Ps = covariance_recursion(P0, [A for _, A in xa], F, Q, pos_index)
    return [(x, P) for (x, _), P in zip(xa, Ps, strict=True)]


def horizon_information(x0, Y0, uav_xy, F, Q, R, pos_index):
    """The literal information recursion: ``[Y_{m|m}]`` for m = 1..N_p (reference form)."""
    step, n = "horizon_information", F.shape[0]
    if not is_symbolic(x0, Y0, uav_xy):
        x0, uav_xy = finite(x0, "x0", step, (n,)), finite(uav_xy, "uav_xy", step)
        Y0 = covariance(Y0, "Y0", step, n)
    o = ops(x0, Y0, uav_xy)
    F, Q = o.const(F), o.const(Q)
    E = o.const(_selector(n, pos_index))
    R_inv = [o.inv(o.const(Ri)) for Ri in _per_uav_R(R, _n_uav(uav_xy, step), step)]
    x, Y = x0, Y0
    out = []
    for m in range(uav_xy.shape[0]):
        x = o.mm(F, x)
        Y = o.inv(o.mm(F, o.mm(o.inv(Y), o.tr(F))) + Q)
        A = position_information(uav_xy[m, :], _target_xy(x, list(pos_index)), R_inv)
        Y = o.sym(Y + o.mm(o.tr(E), o.mm(A, E)))
        out.append(Y)
    return out


def criterion(P, kind="D", pos_index=(0, 3)):
    """Scalar criterion of a posterior covariance (to be minimised); see the module docstring."""
    if kind not in CRITERIA:
        raise InvalidInputError(f"criterion: kind must be one of {CRITERIA}, got {kind!r}")
    if not is_symbolic(P):
        P = covariance(P, "P", "criterion")
    o = ops(P)
    if kind.endswith("-pos"):
        idx = list(pos_index)
        P = P[:, idx][idx, :]
    return o.logdet_spd(P) if kind.startswith("D") else o.trace(P)


def horizon_cost(x0, P0, uav_xy, F, Q, R, pos_index, kind="D"):
    """``J = sum_m c(P_{m|m})`` over the horizon (numpy float or CasADi scalar)."""
    total = 0.0
    for _, P in horizon_covariance(x0, P0, uav_xy, F, Q, R, pos_index):
        total = total + criterion(P, kind, pos_index)
    return total


def horizon_cost_function(model, n_uav, horizon, R, kind="D", name="fim_cost"):
    """CasADi ``Function(x0 (n,1), P0 (n,n), uav_xy (N_p, 2 n_uav)) -> J`` built from SX symbols."""
    n = model.n
    x0 = ca.SX.sym("x0", n)
    P0 = ca.SX.sym("P0", n, n)
    U = ca.SX.sym("uav_xy", horizon, 2 * n_uav)
    J = horizon_cost(x0, P0, U, model.F, model.Q, R, model.pos_index, kind)
    return ca.Function(name, [x0, P0, U], [J], ["x0", "P0", "uav_xy"], ["J"])
