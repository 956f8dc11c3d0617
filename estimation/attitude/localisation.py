"""Target localisation from a UAV's observation, by each method's attitude (paper section 3).

``X_t = X* + M(theta) s(z_t)`` with ``X*`` the RTK-measured UAV position, ``z_t`` the body-frame
spherical observation of the target and ``theta`` the attitude the method uses: ``theta*`` the
navigation attitude (navigation), the true attitude (static, a simulation-only reference) or
``theta_hat`` from the correction (corrected).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimation.attitude.covariance import METHODS, covariance_functions
from estimation.attitude.problem import CorrectionProblem
from estimation.checks import InvalidInputError, finite
from estimation.frames import rotation, spherical_to_cartesian


def localise(uav_pos, attitude, z_target):
    """``X_t = X* + M(theta) s(z_t)`` for ``(K, 3)`` arrays (any of the three methods)."""
    M = rotation(finite(attitude, "attitude", "localise"))
    s = spherical_to_cartesian(finite(z_target, "z_target", "localise"))
    return finite(uav_pos, "uav_pos", "localise") + np.einsum("...ij,...j->...i", M, s)


@dataclass(frozen=True)
class Localisation:
    """Localised target positions ``X (K, 3)`` and covariances ``cov (K, 3, 3)``, and the local
    filter's measurement: range/bearing from the UAV's measured position ``z (K, 2)``, ``R (K, 2, 2)``."""

    X: np.ndarray
    cov: np.ndarray
    z: np.ndarray
    R: np.ndarray
    J: np.ndarray | None = None
    """(K, 2, 3 + n_par) when asked for: the sensitivity of ``z`` to the errors of ``(z_target, p)``."""


class Localiser:
    """Localisation with first-order covariances (:mod:`estimation.attitude.covariance`) for a
    number of platforms (or the given problem, e.g. a corrector's); its CasADi Functions are built
    once and mapped once per batch size."""

    def __init__(self, n_platforms: int = 1, problem: CorrectionProblem | None = None):
        problem = CorrectionProblem(n_platforms) if problem is None else problem
        if problem.n_platforms != n_platforms:
            raise ValueError(f"problem has {problem.n_platforms} platforms, not n_platforms = {n_platforms}")
        self.n_platforms = problem.n_platforms
        self._functions = covariance_functions(problem)
        self._mapped = {}  # (method, batch size) -> mapped Function

    def localise(self, method, attitude_used, P, z_target, var_target, jacobian=False) -> Localisation:
        """Localise K observations with the attitude the method uses.

        ``attitude_used`` (K, 3): theta* (navigation), the true attitude (static) or theta_hat
        (corrected); ``P`` (n_par, K) from :func:`~estimation.attitude.problem.pack_params`;
        ``z_target`` (K, 3); ``var_target`` (3,) or one row per call (K, 3). ``jacobian`` also
        returns ``J`` (for :class:`SystematicSplit`).
        """
        step = "Localiser.localise"
        if method not in METHODS:
            raise InvalidInputError(f"{step}: method must be one of {METHODS}, got {method!r}")
        z_target = finite(z_target, "z_target", step)
        if z_target.ndim != 2 or z_target.shape[1] != 3:
            raise InvalidInputError(f"{step}: z_target must be (K, 3), got {z_target.shape}")
        K = z_target.shape[0]
        attitude_used = finite(attitude_used, "attitude_used", step, (K, 3))
        P = finite(P, "P", step)
        if P.shape != (self._functions[method].size1_in(1), K):
            raise InvalidInputError(
                f"{step}: P must be (n_par, K) = {(self._functions[method].size1_in(1), K)}, got {P.shape}"
            )
        vt = finite(var_target, "var_target", step)
        if np.any(vt <= 0):
            raise InvalidInputError(f"{step}: var_target must be > 0, got {vt}")
        key = (f"{method}/jacobian" if jacobian else method, K)
        f = self._mapped.get(key)
        if f is None:
            f = self._mapped[key] = self._functions[key[0]].map(K)
        vt = np.broadcast_to(vt.T if vt.ndim == 2 else vt.reshape(3, 1), (3, K))
        X, S, z, R, *J = f(attitude_used.T, P, z_target.T, vt)
        X = np.array(X).T
        S = np.array(S).reshape(3, K, 3).transpose(1, 0, 2)
        z = np.array(z).T
        R = np.array(R).reshape(2, K, 2).transpose(1, 0, 2)
        J = np.array(J[0]).reshape(2, K, -1).transpose(1, 0, 2) if jacobian else None
        return Localisation(X, S, z, R, J)


@dataclass(frozen=True)
class SystematicSplit:
    """A UAV's errors split into their white and systematic parts, for a consider filter
    (:mod:`estimation.consider`).

    The inputs ``w = (z_target, p)`` of a localisation carry errors. Their random parts stay white
    noise, ``R_white = J diag(var_white) J^T``, and the constant offsets become biases ``b``: one per
    physical sensor axis, ``G = J bias_map`` with prior variances ``var_bias`` (the systematic errors
    squared). The biases, in order: the target sensor's (range, azimuth, elevation), the platform
    sensor's and the navigation attitude's (yaw, pitch, roll). A UAV observes every platform with its
    one platform sensor, so that sensor's offset moves every platform's observation alike: its column
    of ``G`` is the sum of the platforms' columns of ``J``. With one platform,
    ``R_white + G diag(var_bias) G^T`` is the localisation's second-moment noise ``R_rb``.
    """

    var_white: np.ndarray
    """(3 + n_par,) the random errors' variances of ``(z_target, p)``."""
    bias_map: np.ndarray
    """(3 + n_par, n_bias): how each bias enters ``(z_target, p)`` (ones and zeros)."""
    var_bias: np.ndarray
    """(n_bias,) the biases' prior variances."""

    @classmethod
    def of(cls, problem: CorrectionProblem, rtk_std, target, platform, attitude) -> SystematicSplit:
        """From the error objects (:class:`estimation.sensors.SensorErrors`) of one UAV: its target
        sensor, its platform sensor (which observes every platform) and its navigation attitude."""
        sl = {k: slice(3 + v.start, 3 + v.stop) for k, v in problem.slices.items()}  # p after z_target
        n_p = problem.n_platforms
        rtk_std = finite(rtk_std, "rtk_std", "SystematicSplit.of", (3,))
        if np.any(rtk_std <= 0):
            raise InvalidInputError(f"SystematicSplit.of: rtk_std must be > 0 per axis (m), got {rtk_std}")
        var_white = np.zeros(3 + problem.n_par)
        var_white[:3] = np.asarray(target.random_std, dtype=float) ** 2
        var_white[sl["uav_pos"]] = rtk_std**2
        var_white[sl["att_nav"]] = np.asarray(attitude.random_std, dtype=float) ** 2
        var_white[sl["z_platform"]] = np.tile(np.asarray(platform.random_std, dtype=float) ** 2, n_p)
        bias_map = np.zeros((3 + problem.n_par, 9))
        bias_map[:3, :3] = np.eye(3)
        bias_map[sl["z_platform"], 3:6] = np.tile(np.eye(3), (n_p, 1))
        bias_map[sl["att_nav"], 6:9] = np.eye(3)
        var_bias = np.concatenate(
            [np.asarray(e.systematic, dtype=float) ** 2 for e in (target, platform, attitude)]
        )
        return cls(var_white, bias_map, var_bias)

    @property
    def n_bias(self) -> int:
        return self.bias_map.shape[1]

    def split(self, J) -> tuple[np.ndarray, np.ndarray]:
        """``(R_white (..., 2, 2), G (..., 2, n_bias))`` from the sensitivities ``J (..., 2, 3 + n_par)``."""
        J = finite(J, "J", "SystematicSplit.split")
        if J.ndim < 2 or J.shape[-2:] != (2, self.var_white.size):
            raise InvalidInputError(
                f"SystematicSplit.split: J must be (..., 2, {self.var_white.size}) (range and bearing by the "
                f"errors of (z_target, p)), got shape {J.shape}"
            )
        R_white = np.einsum("...ij,j,...lj->...il", J, self.var_white, J)
        return R_white, J @ self.bias_map
