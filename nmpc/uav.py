"""UAV kinematics at autopilot level (paper eq. 1-4).

State ``x = [x, y, psi, v, omega]`` (m, m, rad, m/s, rad/s), control ``u = [u_v, u_omega]`` (m/s, rad/s):

    xdot = v cos psi,  ydot = v sin psi,  psidot = omega,
    vdot = (u_v - v) / tau_v,  omegadot = (u_omega - omega) / tau_omega.

Bounds ``|u_v - v0| <= dv_max`` and ``|u_omega| <= omega_max``. The discrete model is explicit Euler
``x+ = x + T_s f(x, u)`` (the paper's choice) or classical RK4 (option). The UAV flies at a fixed
altitude ``h``; the planner only uses the horizontal position.

One definition serves both worlds (``estimation.backend``): called with numpy arrays the functions
are vectorised over leading axes (``x (..., 5)``, ``u (..., 2)``); called with CasADi symbols (5x1,
2x1) they build the expression the optimisers differentiate.
"""

from __future__ import annotations

from typing import Annotated, Literal

import casadi as ca
import numpy as np
from pydantic import model_validator

from estimation.backend import is_symbolic, ops
from estimation.config import ANGLE, Config, PositiveFloat

NX = 5
NU = 2
INTEGRATORS = ("euler", "rk4")


class UavConfig(Config):
    """Kinematic limits and discretisation of one UAV (SI units)."""

    v0: PositiveFloat = 100.0
    """Nominal speed; the speed command is bounded to v0 +- dv_max (m/s)."""
    dv_max: PositiveFloat = 10.0
    """Allowed speed-command deviation from v0, below v0 (m/s)."""
    omega_max: Annotated[PositiveFloat, ANGLE] = 0.35
    """Turn-rate command bound (rad/s)."""
    tau_v: PositiveFloat = 0.5
    """Autopilot speed time constant (s)."""
    tau_omega: PositiveFloat = 0.5
    """Autopilot turn-rate time constant (s)."""
    T_s: PositiveFloat = 0.5
    """Sample time: a control is held for T_s (s)."""
    integrator: Literal[INTEGRATORS] = "euler"
    """Discretisation: ``euler`` (the paper's) or ``rk4``."""
    altitude: float = 2000.0
    """Flight level h (m); the planner uses only the horizontal position."""

    @model_validator(mode="after")
    def _speed_band(self):
        if self.dv_max >= self.v0:
            raise ValueError(f"dv_max = {self.dv_max:g} m/s: must be below v0 ({self.v0:g} m/s)")
        return self

    @property
    def u_lower(self) -> np.ndarray:
        """Lower control bounds ``[v0 - dv_max, -omega_max]`` (2,)."""
        return np.array([self.v0 - self.dv_max, -self.omega_max])

    @property
    def u_upper(self) -> np.ndarray:
        """Upper control bounds ``[v0 + dv_max, omega_max]`` (2,)."""
        return np.array([self.v0 + self.dv_max, self.omega_max])

    @property
    def u_center(self) -> np.ndarray:
        return np.array([self.v0, 0.0])

    @property
    def u_halfwidth(self) -> np.ndarray:
        return np.array([self.dv_max, self.omega_max])

    @property
    def u_nominal(self) -> np.ndarray:
        """Straight flight at the nominal speed ``[v0, 0]`` (the paper's initial sequence)."""
        return self.u_center


def _get(a, i):
    return a[i] if is_symbolic(a) else a[..., i]


def rhs(x, u, tau_v, tau_omega):
    """Continuous-time right-hand side ``f(x, u)`` of paper eq. 1-4 (numpy (..., 5) or CasADi 5x1)."""
    o = ops(x, u)
    psi, v, w = _get(x, 2), _get(x, 3), _get(x, 4)
    return o.vector(
        [
            v * o.cos(psi),
            v * o.sin(psi),
            w,
            (_get(u, 0) - v) / tau_v,
            (_get(u, 1) - w) / tau_omega,
        ]
    )


def step(x, u, cfg: UavConfig):
    """One discrete step ``x_{k+1}`` from ``x_k`` under the control ``u_k`` held for ``T_s``."""

    def f(s):
        return rhs(s, u, cfg.tau_v, cfg.tau_omega)

    T = cfg.T_s
    if cfg.integrator == "euler":
        return x + T * f(x)
    k1 = f(x)
    k2 = f(x + 0.5 * T * k1)
    k3 = f(x + 0.5 * T * k2)
    k4 = f(x + T * k3)
    return x + (T / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rollout(x0, U, cfg: UavConfig):
    """States ``x_0 .. x_N`` under the control sequence ``U``.

    numpy: ``x0 (..., 5)``, ``U (..., N, 2)`` -> ``(..., N + 1, 5)``. CasADi: ``x0`` 5x1, ``U`` N x 2
    -> a list of N + 1 state columns.
    """
    if is_symbolic(x0, U):
        xs = [x0]
        for k in range(U.shape[0]):
            xs.append(step(xs[-1], U[k, :].T, cfg))
        return xs
    x0 = np.asarray(x0, dtype=float)
    U = np.asarray(U, dtype=float)
    out = np.empty(np.broadcast_shapes(x0.shape[:-1], U.shape[:-2]) + (U.shape[-2] + 1, NX))
    out[..., 0, :] = x0
    for k in range(U.shape[-2]):
        out[..., k + 1, :] = step(out[..., k, :], U[..., k, :], cfg)
    return out


def step_function(cfg: UavConfig, name="uav_step") -> ca.Function:
    """CasADi ``Function(x (5), u (2)) -> x_next (5)`` of :func:`step` (SX, for solvers and codegen)."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    return ca.Function(name, [x, u], [step(x, u, cfg)], ["x", "u"], ["x_next"])


def clip_controls(U, cfg: UavConfig) -> np.ndarray:
    """Project controls ``(..., 2)`` onto the box ``[u_lower, u_upper]``."""
    return np.clip(np.asarray(U, dtype=float), cfg.u_lower, cfg.u_upper)


def check_state(x, name="uav state") -> np.ndarray:
    """A finite ``(..., 5)`` state array, or a ValueError naming it."""
    x = np.asarray(x, dtype=float)
    if x.shape[-1:] != (NX,):
        raise ValueError(f"{name} must have shape (..., {NX}) = [x, y, psi, v, omega], got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite, got {x}")
    return x
