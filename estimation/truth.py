"""Ground truth for a manoeuvring surface target: a coordinated-turn trajectory (paper eq. 5-8).

The truth is *not* produced with the filters' models. The target keeps its speed and turns at a
heading rate that is piecewise constant in time (a schedule of windows, positive = counter-clockwise
= left in ENU); each sample interval is integrated exactly, split at the window boundaries:

    psi(t) = psi0 + w t,  x(t) = x0 + (v/w)(sin psi(t) - sin psi0),  y(t) = y0 - (v/w)(cos psi(t) - cos psi0)

(the straight-line limit w -> 0 is evaluated without division by zero). The returned state uses the
filters' layout ``[x, vx, ax, y, vy, ay]`` with the centripetal acceleration ``a = w x v``.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import model_validator

from estimation.config import ANGLE, Config


class TurnWindow(Config):
    """Heading rate ``rate`` over ``start <= t < end``."""

    start: float
    """Start of the window (s)."""
    end: float
    """End of the window (s), after ``start``."""
    rate: Annotated[float, ANGLE]
    """Heading rate (rad/s; > 0 turns left, < 0 right)."""

    @model_validator(mode="after")
    def _ordered(self):
        if not self.end > self.start:
            raise ValueError(f"end = {self.end:g} s: must be after start ({self.start:g} s)")
        return self


def _rate_at(windows, t):
    for w in windows:
        if w.start <= t < w.end:
            return w.rate
    return 0.0


def _arc(x, y, psi, v, w, dt):
    """Exact constant-rate arc of duration dt."""
    dpsi = w * dt
    # (sin(psi+dpsi) - sin psi)/w and -(cos(psi+dpsi) - cos psi)/w via sinc, safe at w = 0
    half = 0.5 * dpsi
    chord = dt * np.sinc(half / np.pi)  # 2 sin(dpsi/2)/w
    mid = psi + half
    return x + v * chord * np.cos(mid), y + v * chord * np.sin(mid), psi + dpsi


def coordinated_turn_truth(x0, y0, vx0, vy0, T, n_steps, windows=()):
    """Sample a constant-speed trajectory with a heading-rate schedule.

    Returns ``(t, X)``: times ``(n_steps + 1,)`` starting at 0 and states ``(n_steps + 1, 6)`` in the
    layout ``[x, vx, ax, y, vy, ay]`` (m, m/s, m/s^2).
    """
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"T must be finite and > 0, got {T!r}")
    if int(n_steps) != n_steps or n_steps < 0:
        raise ValueError(f"n_steps must be a non-negative integer, got {n_steps!r}")
    windows = tuple(
        w if isinstance(w, TurnWindow) else TurnWindow(start=w[0], end=w[1], rate=w[2]) for w in windows
    )
    v = float(np.hypot(vx0, vy0))
    psi = float(np.arctan2(vy0, vx0))
    x, y = float(x0), float(y0)
    edges = sorted({e for w in windows for e in (w.start, w.end)})
    t = np.arange(n_steps + 1) * T
    X = np.empty((n_steps + 1, 6))

    def state(x, y, psi, w):
        vx, vy = v * np.cos(psi), v * np.sin(psi)
        return (x, vx, -w * vy, y, vy, w * vx)

    X[0] = state(x, y, psi, _rate_at(windows, 0.0))
    for k in range(n_steps):
        t0, t1 = t[k], t[k + 1]
        cuts = [t0] + [e for e in edges if t0 < e < t1] + [t1]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            x, y, psi = _arc(x, y, psi, v, _rate_at(windows, a), b - a)
        X[k + 1] = state(x, y, psi, _rate_at(windows, t1))
    return t, X
