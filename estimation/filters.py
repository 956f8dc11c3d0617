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
Probabilities = Annotated[tuple[Probability, ...], BeforeValidator(as_tuple)]
Stay = Annotated[float, Field(gt=0.0, le=1.0)]
StayProbabilities = Annotated[tuple[Stay, ...], BeforeValidator(as_tuple)]
#: the modes beside CV of each ``turn``
TURN_MODES = {"axis": ("CA", "CT"), "signed": ("CT+", "CT-"), "rate": ("CTR",)}


def _equal(v) -> bool:
    """A list of numbers, all the same."""
    return (
        isinstance(v, list | tuple)
        and len(v) > 0
        and all(isinstance(x, int | float) and x == v[0] for x in v)
    )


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
    """The IMM-CIF over CV, CA and CT(|Omega|); with ``turn = "signed"`` over CV and the coordinated
    turns CT(+Omega), CT(-Omega); with ``turn = "rate"`` over CV and the coordinated turn CTR whose
    rate is a state. The defaults of ``acc_floor``, ``q_ca``, ``q_ct``, ``q_rate`` and ``p_stay`` are
    those of the consistency studies in docs/estimation.md."""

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
    """|turn rate| Omega of the CT model(s) (rad/s; ``turn = "axis"`` or ``"signed"``)."""
    turn: Literal["axis", "signed", "rate"] = "axis"
    """The manoeuvre models beside CV: ``axis``, CA and CT(|Omega|), which per axis obeys
    d^3x/dt^3 = -Omega^2 dx/dt and follows a turn of either sign through its acceleration states
    (``q_ca``, ``q_ct``); ``signed``, the coordinated turns CT(+Omega) and CT(-Omega), whose velocity
    turns at the known rate, to the left and to the right, with white acceleration noise ``q_turn``
    and no acceleration state; ``rate``, the one coordinated turn CTR whose rate is a state (a random
    walk, ``q_rate``), which on a straight is CV and needs no rate given (docs/estimation.md)."""
    q_turn: PositiveFloat = 1e-5
    """White acceleration variance of the signed turns CT(+Omega), CT(-Omega) (m^2/s^4; ``turn =
    "signed"``): it covers the difference between the target's turn rate and Omega, about (|v|
    dOmega)^2."""
    q_ctr: PositiveFloat = 1e-5
    """White acceleration variance of CTR (m^2/s^4; ``turn = "rate"``): the speed's only noise, and
    the room for the speed errors a rate learnt from the data leaves (docs/estimation.md)."""
    q_rate: PositiveFloat = 3e-6
    """Random-walk variance of CTR's turn rate (rad^2/s^3; ``turn = "rate"``): in t seconds the rate
    may drift by ``sqrt(t q_rate)`` (3e-6: 0.1 deg/s in 1 s; docs/estimation.md has the study)."""
    p_stay: StayProbabilities = (0.998, 0.97, 0.97)
    """Probability of keeping the mode over one step (the rest is shared equally by the other
    modes): one value for all modes (or a list of equal values, whatever its length), or one per
    mode (CV, CA, CT; CV, CT+, CT-; or CV, CTR). Default (0.998, 0.97, 0.97), or (0.998, 0.97)
    with ``turn = "rate"``."""
    mu0: Probabilities = (1 / 3, 1 / 3, 1 / 3)
    """Initial mode probabilities, one per mode, summing to 1. Default: equal, (0.5, 0.5) with
    ``turn = "rate"`` (and equal ones of another length are taken as equal for its modes)."""

    @model_validator(mode="before")
    @classmethod
    def _per_mode_defaults(cls, data):
        """``p_stay`` and ``mu0`` as one entry per mode of ``turn`` (a single ``p_stay`` for all)."""
        if not isinstance(data, dict):
            return data
        turn = data.get("turn", "axis")
        if turn not in TURN_MODES:
            return data  # the field's own check names it
        M = 1 + len(TURN_MODES[turn])
        out = dict(data)
        p, mu0 = out.get("p_stay"), out.get("mu0")
        if p is None:  # the field's default is that of the three modes of "axis" and "signed"
            out["p_stay"] = (0.998,) + (0.97,) * (M - 1)
        elif isinstance(p, int | float) and not isinstance(p, bool):
            out["p_stay"] = (p,) * M
        elif _equal(p):  # one value for all modes, e.g. a resolved file whose turn is changed
            out["p_stay"] = (p[0],) * M
        if mu0 is None or (_equal(mu0) and len(mu0) != M):  # equal: equal for any number of modes
            out["mu0"] = (1 / M,) * M
        return out

    @property
    def names(self) -> tuple[str, ...]:
        return ("CV", *TURN_MODES[self.turn])

    @model_validator(mode="after")
    def _one_per_mode(self):
        M = len(self.names)
        for key in ("p_stay", "mu0"):
            v = getattr(self, key)
            if len(v) != M:
                raise ValueError(
                    f"{key} = {list(v)}: needs one value per mode {', '.join(self.names)} "
                    f"(turn = {self.turn!r}), got {len(v)}"
                )
        if not math.isclose(sum(self.mu0), 1.0, abs_tol=1e-9):
            raise ValueError(f"mu0 = {list(self.mu0)}: must sum to 1 (sums to {sum(self.mu0):.6g})")
        return self

    def motion_models(self, T: float):
        cv = models.cv(T, self.q, self.acc_floor)
        if self.turn == "signed":
            w, q = self.ct_rate, self.q_turn
            return [cv, models.ct_signed(T, w, q, self.acc_floor), models.ct_signed(T, -w, q, self.acc_floor)]
        if self.turn == "rate":
            return [cv, models.ct_rate(T, self.q_ctr, self.q_rate, self.acc_floor)]
        return [cv, models.ca(T, self.q_ca), models.ct(T, self.ct_rate, self.q_ct)]

    def transition(self) -> np.ndarray:
        M = len(self.names)
        stay = np.asarray(self.p_stay, dtype=float)
        off = (1.0 - stay) / (M - 1)
        return off[:, None] * (1.0 - np.eye(M)) + np.diag(stay)


#: the variants of a ``[filter]`` table by its ``model`` tag (:func:`filter_config`)
FILTER_MODELS = {"cv": CvFilter, "imm": ImmFilter}


def filter_config(default: str = "cv"):
    """The type of a ``[filter]`` table: :class:`CvFilter` or :class:`ImmFilter` by ``model``; a table
    without ``model`` is the ``default`` variant (use the same one as the field's default)."""
    return Annotated[Annotated[CvFilter, Tag("cv")] | Annotated[ImmFilter, Tag("imm")], model_tag(default)]


FilterConfig = filter_config("cv")
