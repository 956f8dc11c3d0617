"""One model definition, two numeric worlds.

The models of this package (rotations, measurement functions, the Fisher information) are written
once against the small set of operations below. Called with numpy arrays they evaluate numerically
(vectorised over leading axes where the function says so); called with CasADi ``SX``/``MX`` symbols
they build the symbolic expression the optimiser differentiates and the code generator emits.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from estimation import linalg

_SYMBOLIC = (ca.SX, ca.MX, ca.DM)


def is_symbolic(*args) -> bool:
    """True if any argument is a CasADi matrix (SX, MX or DM)."""
    return any(isinstance(a, _SYMBOLIC) for a in args)


class _Numpy:
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)
    atan2 = staticmethod(np.arctan2)
    log = staticmethod(np.log)

    @staticmethod
    def matrix(rows):
        """Assemble a matrix from rows of (broadcastable) entries; batch axes lead."""
        return np.stack([np.stack(np.broadcast_arrays(*row), axis=-1) for row in rows], axis=-2)

    @staticmethod
    def vector(entries):
        return np.stack(np.broadcast_arrays(*entries), axis=-1)

    @staticmethod
    def mm(a, b):
        return a @ b

    @staticmethod
    def tr(a):
        return np.swapaxes(a, -1, -2)

    @staticmethod
    def const(a):
        return np.asarray(a, dtype=float)

    @staticmethod
    def inv(a):
        return np.linalg.inv(a)

    @staticmethod
    def logdet_spd(a):
        sign, logdet = np.linalg.slogdet(a)
        return np.where(sign > 0, logdet, np.nan)

    @staticmethod
    def trace(a):
        return np.trace(a, axis1=-2, axis2=-1)

    sym = staticmethod(linalg.sym)


class _Casadi:
    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    sqrt = staticmethod(ca.sqrt)
    atan2 = staticmethod(ca.atan2)
    log = staticmethod(ca.log)

    @staticmethod
    def matrix(rows):
        return ca.vertcat(*[ca.horzcat(*row) for row in rows])

    @staticmethod
    def vector(entries):
        return ca.vertcat(*entries)

    @staticmethod
    def mm(a, b):
        return ca.mtimes(a, b)

    @staticmethod
    def tr(a):
        return a.T

    @staticmethod
    def const(a):
        return ca.DM(np.asarray(a, dtype=float)) if not isinstance(a, _SYMBOLIC) else a

    @staticmethod
    def inv(a):
        if a.shape == (2, 2):  # closed form: no symbolic LU for the common 2x2 case
            det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
            return ca.vertcat(ca.horzcat(a[1, 1], -a[0, 1]), ca.horzcat(-a[1, 0], a[0, 0])) / det
        return ca.inv(a)

    @staticmethod
    def logdet_spd(a):
        # chol returns the upper factor R with R'R = a; log det a = 2 sum log diag R.
        return 2.0 * ca.sum1(ca.log(ca.diag(ca.chol(a))))

    @staticmethod
    def trace(a):
        return ca.trace(a)

    @staticmethod
    def sym(a):
        return 0.5 * (a + a.T)


def ops(*args):
    """The operation set matching the arguments: CasADi if any is symbolic, else numpy."""
    return _Casadi if is_symbolic(*args) else _Numpy
