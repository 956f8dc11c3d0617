"""Attitude correction from cooperative platforms and target localisation (paper section 3; docs/attitude.md).

Per UAV and time step the target is localised as ``X_t = X* + M(theta) s(z_t)`` with the
navigation attitude ``theta*``, the true attitude (static, a simulation-only reference) or the
corrected attitude ``theta_hat``, the solution of a small NLP over the platforms' residuals.

* :mod:`~estimation.attitude.problem`: the NLP, posed once per number of platforms, its parameter
  vector and the error model;
* :mod:`~estimation.attitude.solvers`: its solvers (a protocol and a registry) and
  :class:`AttitudeCorrector`, which solves it per call;
* :mod:`~estimation.attitude.covariance`: the localised position's first-order covariance per method;
* :mod:`~estimation.attitude.localisation`: localisation, with covariances by :class:`Localiser`.
"""

from estimation.attitude.covariance import METHODS
from estimation.attitude.localisation import Localisation, Localiser, SystematicSplit, localise
from estimation.attitude.problem import CorrectionProblem, ErrorModel, pack_params
from estimation.attitude.solvers import SOLVERS, AttitudeCorrector, Correction, CorrectionConfig

__all__ = [
    "METHODS",
    "SOLVERS",
    "AttitudeCorrector",
    "Correction",
    "CorrectionConfig",
    "CorrectionProblem",
    "ErrorModel",
    "Localisation",
    "Localiser",
    "SystematicSplit",
    "localise",
    "pack_params",
]
