"""Throughput of one IMM-CIF cycle (3 models, 6 states, 1 range/bearing sensor) against filterpy's
IMMEstimator over three cubature-equivalent UKFs (JulierSigmaPoints(6, kappa=0)), same data, same run.
"""

from __future__ import annotations

import time

import numpy as np
from filterpy.kalman import IMMEstimator, JulierSigmaPoints, UnscentedKalmanFilter

from estimation.frames import wrap_angle
from estimation.measurement import Observation, RangeBearing
from estimation.truth import coordinated_turn_truth
from scenarios.scenario import load


def _data(cfg, steps, seed=0):
    """Range/bearing measurements ``Z (steps + 1, 2)`` of the demo scenario's target by its UAV,
    flying straight, and the UAV's positions ``(steps + 1, 2)``."""
    rng = np.random.default_rng(seed)
    T, u = cfg.time.dt, cfg.uavs[0]
    _, X = coordinated_turn_truth(*cfg.target.start, *cfg.target.velocity, T, steps, cfg.target.turns)
    t = np.arange(steps + 1) * T
    uav = np.asarray(u.start) + t[:, None] * u.speed * np.array([np.cos(u.heading), np.sin(u.heading)])
    rb = RangeBearing()
    Z = np.stack([rb.h(X[k], uav[k]) for k in range(steps + 1)])
    return Z + rng.normal(size=Z.shape) * [u.sensor.sigma_r, u.sensor.sigma_theta], uav


def _ours(cfg, Z, uav, R):
    rb = RangeBearing()
    f = cfg.filter
    imm = f.build(cfg.time.dt, *f.initial(Z[0], uav[0], R))
    t0 = time.perf_counter()
    for k in range(1, len(Z)):
        imm.predict()
        imm.update(Observation(Z[k], R, uav[k], rb))
        x, _P = imm.x, imm.P  # read the combined output every step, as a tracker does
    return time.perf_counter() - t0, x


def _filterpy(cfg, Z, uav, R):
    rb = RangeBearing()
    fc = cfg.filter
    x0, P0 = fc.initial(Z[0], uav[0], R)

    def residual_z(a, b):
        d = np.subtract(a, b)
        d[1] = wrap_angle(d[1])
        return d

    filters = []
    for m in fc.motion_models(cfg.time.dt):
        f = UnscentedKalmanFilter(
            6,
            2,
            cfg.time.dt,
            hx=lambda s, sensor: rb.h(s, sensor),
            fx=lambda s, dt, F=m.F: F @ s,
            points=JulierSigmaPoints(6, kappa=0.0),
            residual_z=residual_z,
        )
        f.x, f.P, f.Q, f.R = x0.copy(), P0.copy(), m.Q.copy(), R.copy()
        filters.append(f)
    imm = IMMEstimator(filters, np.array(fc.mu0), fc.transition())
    t0 = time.perf_counter()
    for k in range(1, len(Z)):
        imm.predict()
        for f in filters:  # IMMEstimator.update passes only z; give each UKF its sensor position
            f.update(Z[k], sensor=uav[k])
            imm.likelihood[filters.index(f)] = f.likelihood
        imm.mu = imm.cbar * imm.likelihood
        imm.mu /= imm.mu.sum()
        imm._compute_mixing_probabilities()
        imm._compute_state_estimate()
    return time.perf_counter() - t0, imm.x


def main(steps=2000):
    cfg = load("tracking-1uav").config  # the scenario file: its target, UAV, sensor and IMM settings
    R = cfg.uavs[0].sensor.R
    Z, uav = _data(cfg, steps)
    _ours(cfg, Z[:50], uav[:50], R)  # warm-up
    t_ours, x_ours = min((_ours(cfg, Z, uav, R) for _ in range(3)), key=lambda r: r[0])
    t_fp, x_fp = min((_filterpy(cfg, Z, uav, R) for _ in range(3)), key=lambda r: r[0])
    rate_ours, rate_fp = steps / t_ours, steps / t_fp
    print(f"IMM predict+update, 3 models x 6 states, 1 range/bearing sensor ({steps} steps, best of 3)")
    print(f"  {'implementation':<34}{'steps/s':>10}{'us/step':>10}")
    print(f"  {'cooptrack IMM-CIF':<34}{rate_ours:>10.0f}{1e6 / rate_ours:>10.1f}")
    print(f"  {'filterpy IMMEstimator + 3 UKF':<34}{rate_fp:>10.0f}{1e6 / rate_fp:>10.1f}")
    print(
        f"  ratio: {rate_ours / rate_fp:.1f}x   (final estimates differ by "
        f"{np.abs(x_ours - x_fp)[[0, 3]].max():.2e} m)"
    )
    return rate_ours, rate_fp


if __name__ == "__main__":
    main()
