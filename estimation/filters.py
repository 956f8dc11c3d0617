"""Tracking-filter settings (paper sections 3.3, 4.1): the CV cubature information filter or the IMM-CIF over
{CV, CA, CT(|Omega|)} or {CV, CT(+Omega), CT(-Omega)}, and how a filter is started from a first
range/bearing measurement.

``FilterConfig`` is a discriminated union on ``model``: :class:`CvFilter` (``"cv"``) or
:class:`ImmFilter` (``"imm"``); a key that only one of them has is an error in the other
(:func:`filter_config` makes the union with another default variant). Both build
their motion models for a sample time (:meth:`motion_models`), the Markov chain (:meth:`transition`,
:attr:`mu0`) and the initial estimate (:meth:`initial`): position from inverting the first
measurement, velocity 0 +- ``init_vel_std``, acceleration 0 +- ``init_acc_std``. ``bias`` says how
the sensors' systematic errors are treated: as white noise of the same variance (``"white"``, what
the paper does), as constant biases the filter considers (``"consider"``, :mod:`estimation.consider`)
or estimates (``"estimate"``, :mod:`estimation.augmented`).
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import BeforeValidator, Field, Tag, model_validator

from estimation import models
from estimation.augmented import augmented_models, augmented_prior
from estimation.config import ANGLE, Config, PositiveFloat, as_tuple, model_tag
from estimation.imm import IMM
from estimation.measurement import RangeBearing

Probability = Annotated[float, Field(ge=0.0, le=1.0)]
Probabilities3 = Annotated[tuple[Probability, Probability, Probability], BeforeValidator(as_tuple)]
Stay = Annotated[float, Field(gt=0.0, le=1.0)]


def _per_mode(v):
    """One number for every mode, or one per mode."""
    return (v, v, v) if isinstance(v, int | float) and not isinstance(v, bool) else as_tuple(v)


StayProbabilities = Annotated[tuple[Stay, Stay, Stay], BeforeValidator(_per_mode)]


class _Start(Config):
    bias: Literal["white", "consider", "estimate"] = "white"
    """The sensors' systematic errors: ``white`` adds their square to the white noise (the paper);
    ``consider`` carries them as constant biases whose effect the covariance includes; ``estimate``
    appends them to the state and estimates them."""
    init_vel_std: PositiveFloat = 5.0
    """Prior std of the (unobserved) initial velocity (m/s)."""
    init_acc_std: PositiveFloat = 0.01
    """Prior std of the initial acceleration (m/s^2)."""

    def initial(self, z, sensor, R):
        """``(x0 (6,), P0 (6, 6))`` from one range/bearing ``z`` taken at ``sensor`` with noise ``R``
        (or a batch: ``(..., 6)``, ``(..., 6, 6)`` from ``(..., 2)``, ``(..., 2)``, ``(..., 2, 2)``)."""
        return models.initial_state(
            *RangeBearing().invert(z, sensor, R), self.init_vel_std, self.init_acc_std
        )

    def initial_consider(self, z, sensor, R_white, G, B):
        """``(x0, P0, C0)`` from one range/bearing ``z`` whose error is white (``R_white``) plus the
        biases ``G b``, ``b ~ N(0, B)``: ``P0`` as :meth:`initial` with the total noise, and the
        initial error's cross-covariance with the biases ``C0 = -d(x, y)/dz G B`` on the position
        (each with the batch axes of ``z`` in front, for a batch)."""
        x0, P0 = self.initial(z, sensor, R_white + G @ B @ G.swapaxes(-1, -2))
        C0 = np.zeros(np.shape(z)[:-1] + (6, B.shape[-1]))
        C0[..., [0, 3], :] = -RangeBearing.inverse_jacobian(z) @ G @ B
        return x0, P0, C0

    def build_augmented(self, T: float, x0, P0, C0, B) -> IMM:
        """The filter on the target state augmented with constant biases (prior ``B``, ``C0``)."""
        models_ = augmented_models(self.motion_models(T), B.shape[-1])
        return IMM(models_, self.transition(), self.mu0, *augmented_prior(x0, P0, C0, B))

    def build(self, T: float, x0, P0, bias_cov=None, C0=None) -> IMM:
        """The filter for sample time ``T`` (s) started at ``(x0, P0)`` (one model: a plain CIF);
        with ``bias_cov`` (and ``C0``) in consider mode."""
        return IMM(self.motion_models(T), self.transition(), self.mu0, x0, P0, bias_cov=bias_cov, C0=C0)


class CvFilter(_Start):
    """The constant-velocity cubature information filter."""

    model: Literal["cv"] = "cv"
    """One CV model (the other choice is ``"imm"``)."""
    q: PositiveFloat = 1e-6
    """White acceleration variance of the CV model (m^2/s^4)."""

    names: ClassVar[tuple[str, ...]] = ("CV",)
    mu0: ClassVar[tuple[float, ...]] = (1.0,)

    def motion_models(self, T: float):
        return [models.cv(T, self.q)]

    def transition(self) -> np.ndarray:
        return np.ones((1, 1))


class ImmFilter(_Start):
    """The IMM-CIF over CV, CA and CT(|Omega|), or with ``turn = "signed"`` over CV and the coordinated
    turns CT(+Omega), CT(-Omega). The defaults of ``acc_floor``, ``q_ca``, ``q_ct`` and ``p_stay`` are
    those of the consistency study in docs/estimation.md."""

    model: Literal["imm"] = "imm"
    """The interacting multiple model filter (the other choice is ``"cv"``)."""
    q: PositiveFloat = 1e-6
    """CV white acceleration variance (m^2/s^4)."""
    acc_floor: PositiveFloat = 1e-3
    """CV acceleration floor (m^2/s^4): the variance of the CV model's (zeroed) acceleration. The
    mixing hands it to CA and CT as the acceleration a CV target may start a manoeuvre with, so it
    should be of the order of the manoeuvres' acceleration squared (1e-3: 0.03 m/s^2)."""
    q_ca: PositiveFloat = 1e-6
    """CA white jerk variance (m^2/s^6)."""
    q_ct: PositiveFloat = 1e-6
    """CT white jerk variance (m^2/s^6)."""
    ct_rate: Annotated[float, Field(gt=0.0, le=math.pi / 2), ANGLE] = math.radians(0.2)
    """|turn rate| Omega of the CT model(s) (rad/s)."""
    turn: Literal["axis", "signed"] = "axis"
    """The manoeuvre models beside CV: ``axis``, CA and CT(|Omega|), which per axis obeys
    d^3x/dt^3 = -Omega^2 dx/dt and follows a turn of either sign through its acceleration states
    (``q_ca``, ``q_ct``); ``signed``, the coordinated turns CT(+Omega) and CT(-Omega), whose velocity
    turns at the known rate, to the left and to the right, with white acceleration noise ``q_turn``
    and no acceleration state (docs/estimation.md)."""
    q_turn: PositiveFloat = 1e-5
    """White acceleration variance of the signed turns CT(+Omega), CT(-Omega) (m^2/s^4; ``turn =
    "signed"``): it covers the difference between the target's turn rate and Omega, about (|v|
    dOmega)^2."""
    p_stay: StayProbabilities = (0.998, 0.97, 0.97)
    """Probability of keeping the mode over one step (the rest is shared equally by the other two
    modes): one value for all modes, or one per mode (CV, CA, CT; or CV, CT+, CT-)."""
    mu0: Probabilities3 = (1 / 3, 1 / 3, 1 / 3)
    """Initial mode probabilities of (CV, CA, CT), or (CV, CT+, CT-); they sum to 1."""

    @property
    def names(self) -> tuple[str, ...]:
        return ("CV", "CA", "CT") if self.turn == "axis" else ("CV", "CT+", "CT-")

    @model_validator(mode="after")
    def _mu0_sums_to_one(self):
        if not math.isclose(sum(self.mu0), 1.0, abs_tol=1e-9):
            raise ValueError(f"mu0 = {list(self.mu0)}: must sum to 1 (sums to {sum(self.mu0):.6g})")
        return self

    def motion_models(self, T: float):
        cv = models.cv(T, self.q, self.acc_floor)
        if self.turn == "signed":
            w, q = self.ct_rate, self.q_turn
            return [cv, models.ct_signed(T, w, q, self.acc_floor), models.ct_signed(T, -w, q, self.acc_floor)]
        return [cv, models.ca(T, self.q_ca), models.ct(T, self.ct_rate, self.q_ct)]

    def transition(self) -> np.ndarray:
        stay = np.asarray(self.p_stay, dtype=float)
        off = (1.0 - stay) / 2
        return off[:, None] * (1.0 - np.eye(3)) + np.diag(stay)


def filter_config(default: str = "cv"):
    """The type of a ``[filter]`` table: :class:`CvFilter` or :class:`ImmFilter` by ``model``; a table
    without ``model`` is the ``default`` variant (use the same one as the field's default)."""
    return Annotated[Annotated[CvFilter, Tag("cv")] | Annotated[ImmFilter, Tag("imm")], model_tag(default)]


FilterConfig = filter_config("cv")
