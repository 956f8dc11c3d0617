"""Shared fixtures: snapshots of the paper's section 6.2(a) geometry and solvers built once."""

import numpy as np
import pytest

from estimation import models
from estimation.imm import IMM
from estimation.measurement import Observation, RangeBearing, range_bearing_noise
from estimation.truth import TurnWindow, coordinated_turn_truth
from nmpc.problem import PlannerConfig, Problem, Snapshot
from nmpc.uav import UavConfig

T = 0.5
UAV_STARTS = np.array([[16200.0, 11700.0], [11700.0, 16200.0], [13950.0, 13950.0]])
TARGET = (95e3, 95e3, 10.0, 10.0)


def fused_track(n_uav=2, steps=120, seed=0):
    """IMM-CIF fused over ``n_uav`` UAVs flying straight at the target's start; returns the UAV
    states, the fused estimate and covariance after ``steps`` steps, and the target truth."""
    rng = np.random.default_rng(seed)
    turns = (
        TurnWindow(start=350.0, end=650.0, rate=-np.deg2rad(0.2)),
        TurnWindow(start=850.0, end=1150.0, rate=np.deg2rad(0.2)),
    )
    t, X = coordinated_turn_truth(*TARGET, T, steps, turns)
    starts = UAV_STARTS[:n_uav]
    heading = np.arctan2(TARGET[1] - starts[:, 1], TARGET[0] - starts[:, 0])
    R = range_bearing_noise(5.0, np.deg2rad(0.2))
    sd = np.sqrt(np.diag(R))
    rb = RangeBearing()
    z0 = rb.h(X[0], starts[0]) + rng.normal(size=2) * sd
    xy, Pxy = rb.invert(z0, starts[0], R)
    x0 = np.array([xy[0], 0.0, 0.0, xy[1], 0.0, 0.0])
    P0 = np.diag([0.0, 400.0, 0.01, 0.0, 400.0, 0.01])
    P0[np.ix_([0, 3], [0, 3])] = Pxy
    ms = [models.cv(T, 1e-6), models.ca(T, 1e-5), models.ct(T, np.deg2rad(0.2), 1e-5)]
    Pi = np.full((3, 3), 0.025) + np.eye(3) * 0.925
    imm = IMM(ms, Pi, [0.3, 0.3, 0.4], x0, P0)
    pos = starts + t[-1] * 100.0 * np.column_stack([np.cos(heading), np.sin(heading)])
    for k in range(1, steps + 1):
        pk = starts + t[k] * 100.0 * np.column_stack([np.cos(heading), np.sin(heading)])
        imm.predict()
        imm.update([Observation(rb.h(X[k], s) + rng.normal(size=2) * sd, R, s, rb) for s in pk])
    states = np.column_stack([pos, heading, np.full(n_uav, 100.0), np.zeros(n_uav)])
    return states, imm.x, imm.P, X[-1]


@pytest.fixture(scope="session")
def snapshot2():
    """Two UAVs of section 6.2(a) after 60 s of straight flight, straight-flight guess."""
    states, x, P, _ = fused_track(2, 120)
    return Snapshot(states, x, P)


@pytest.fixture(scope="session")
def turned_snapshot2():
    """The steady phase of the closed loop: both UAVs at full speed flying across their lines of
    sight, turning slowly apart; the optimum has interior turn rates."""
    states, x, P, _ = fused_track(2, 120, seed=1)
    los = np.arctan2(x[3] - states[:, 1], x[0] - states[:, 0])
    states = states.copy()
    states[:, 2] = los + np.array([-1.565, 1.565])
    states[:, 3] = 110.0
    states[:, 4] = [0.001, -0.001]
    return Snapshot(states, x, P)


@pytest.fixture(scope="session")
def problem2():
    return Problem(PlannerConfig())


def small_config(**kw):
    """A quick configuration: 2 UAVs, a short horizon."""
    base = dict(n_uav=2, horizon=6, uav=UavConfig())
    base.update(kw)
    return PlannerConfig(**base)


def central_differences(f, U, h):
    """Central differences of the scalar ``f`` at the flat ``U`` with per-component steps ``h``."""
    g = np.zeros_like(U)
    for i in range(U.size):
        e = np.zeros_like(U)
        e[i] = h[i]
        g[i] = (f(U + e) - f(U - e)) / (2 * h[i])
    return g
