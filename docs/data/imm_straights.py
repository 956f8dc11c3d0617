"""How conservative a fused filter is on the straights of a noise-free target path, without planner,
localisation or offsets (docs/bias-aware-fusion.md, "Why the straights stay conservative").

    python docs/data/imm_straights.py [--filters 40]

The target flies paper-6.2a's path (its start, velocity, turn windows and sample time), exactly: its
straights have no process noise. Two sensors 100 km from the target's start, 90 deg apart, each on
an orbit of 3 km radius, give a position fix every step whose noise is the localisation's shape:
50 m along the line of sight, 0.28 deg across it (the corrected localisation's bearing noise at
115 km), its covariance R taken at the true geometry (so R is independent of the step's error). The
filters are the central fusion's: every fix is an update of one filter per run. Each row is a
filter setting; every run of every row has the same target, sensors and noise (seed 1). Printed: the
NEES of (x, vx, y, vy) averaged over the runs and the steps of each segment after the first 100 s,
and on the straights the velocity-only NEES (2 dof), the velocity RMSE, the manoeuvre modes' share
of the mixture and their velocity covariance (its trace, weighted by their probabilities) over CV's. The first
rows fly the path without its turns (one straight, cut at the same times).
"""

from __future__ import annotations

import argparse

import numpy as np

from estimation.filters import CvFilter, ImmFilter
from estimation.imm import IMM
from estimation.measurement import LinearPosition, Observation
from scenarios.scenario import load

SIGMA_ALONG, SIGMA_ACROSS = 50.0, np.radians(0.28)
#: (label, filter, whether the target turns); without its turns the target flies one straight
SETTINGS = [
    ("CV alone (q = 1e-6), no turns", CvFilter(), False),
    ("CV alone (q = 1e-8), no turns", CvFilter(q=1e-8), False),
    ("CV/CTR, no turns", ImmFilter(turn="rate"), False),
    ("CV/CA/CT(|Ω|), the default", ImmFilter(), True),
    ("CV/CTR (p_stay = [0.998, 0.97])", ImmFilter(turn="rate"), True),
    ("CV/CTR, q_rate = 1e-6", ImmFilter(turn="rate", q_rate=1e-6), True),
    ("CV/CTR, q_rate = 3e-7", ImmFilter(turn="rate", q_rate=3e-7), True),
    ("CV/CTR, CV q = 1e-8", ImmFilter(turn="rate", q=1e-8), True),
    ("CV/CTR, p_stay = [0.9995, 0.99]", ImmFilter(turn="rate", p_stay=(0.9995, 0.99)), True),
    ("CV/CTR, acc_floor = 1e-2, p_stay = [0.998, 0.99]",
     ImmFilter(turn="rate", acc_floor=1e-2, p_stay=(0.998, 0.99)), True),
]  # fmt: skip


def target_path(cfg, steps, turning=True):
    """The exact states ``(steps + 1, 6)`` of a constant-speed target turning at the windows' rates
    (``turning=False``: on the straight of its start)."""
    T, turns = cfg.time.dt, (cfg.target.turns if turning else [])

    def rate(t):
        return next((w.rate for w in turns if w.start <= t < w.end), 0.0)

    x = np.zeros((steps + 1, 6))
    (px, py), (vx, vy) = cfg.target.start, cfg.target.velocity
    speed, psi = np.hypot(vx, vy), np.arctan2(vy, vx)
    for k in range(steps + 1):
        w = rate(k * T)
        v = speed * np.array([np.cos(psi), np.sin(psi)])
        x[k] = [px, v[0], -w * v[1], py, v[1], w * v[0]]
        w = rate(k * T + 1e-9)
        if w == 0.0:
            px, py = px + v[0] * T, py + v[1] * T
        else:
            px += speed / w * (np.sin(psi + w * T) - np.sin(psi))
            py -= speed / w * (np.cos(psi + w * T) - np.cos(psi))
            psi += w * T
    return x


def segments(cfg):
    """``(label, start, end)`` of the straights and turns after the first 100 s."""
    out, t = [], 100.0
    for w in sorted(cfg.target.turns, key=lambda w: w.start):
        out += [("straight", t, w.start), ("turn", w.start, w.end)]
        t = w.end
    return out + [("straight", t, cfg.time.duration)]


def fix_noise(sensor, p):
    """The position fix's covariance from ``sensor (2,)`` of a target at ``p (2,)``."""
    d = p - sensor
    u = d / np.hypot(*d)
    n = np.array([-u[1], u[0]])
    return SIGMA_ALONG**2 * np.outer(u, u) + (np.hypot(*d) * SIGMA_ACROSS) ** 2 * np.outer(n, n)


def run(setting, cfg, runs, turning):
    """Per step, the runs' means of: the NEES (4 dof), the velocity NEES (2 dof), the squared
    velocity error, the manoeuvre modes' probability and the ratio of their probability-weighted
    velocity covariance (trace) to CV's."""
    T, steps = cfg.time.dt, cfg.time.steps
    truth = target_path(cfg, steps, turning)
    rng = np.random.default_rng(1)
    P0 = np.diag([100.0**2, 1.0, 0.01**2, 100.0**2, 1.0, 0.01**2])
    x0 = truth[0] + rng.multivariate_normal(np.zeros(6), P0, size=runs)
    imm = IMM(setting.motion_models(T), setting.transition(), setting.mu0, x0, np.repeat(P0[None], runs, 0))
    centre = truth[0, [0, 3]]
    base = centre + 100e3 * np.array([[-1.0, 0.0], [0.0, -1.0]])
    out = np.zeros((steps, 5))
    for k in range(1, steps + 1):
        imm.predict()
        p = truth[k, [0, 3]]
        a = 2 * np.pi * k * T / 600.0
        observations = []
        for s, phase in zip(base, (0.0, 1.0), strict=True):
            R = fix_noise(s + 3e3 * np.array([np.cos(a + phase), np.sin(a + phase)]), p)
            z = p + rng.multivariate_normal(np.zeros(2), R, size=runs)
            observations.append(Observation(z, np.repeat(R[None], runs, 0), None, LinearPosition()))
        imm.update(observations)
        e = (imm.x - truth[k])[:, [0, 1, 3, 4]]
        P = imm.P[:, [0, 1, 3, 4]][:, :, [0, 1, 3, 4]]
        nees = np.einsum("bi,bi->b", e, np.linalg.solve(P, e[..., None])[..., 0])
        ev, Pv = e[:, [1, 3]], P[:, [1, 3]][:, :, [1, 3]]
        nees_v = np.einsum("bi,bi->b", ev, np.linalg.solve(Pv, ev[..., None])[..., 0])
        trace_v = np.trace(imm.P_models[..., [1, 4], :][..., [1, 4]], axis1=-2, axis2=-1)  # (runs, M)
        turn = imm.mu[:, 1:]
        ratio = (turn * trace_v[:, 1:]).sum(axis=1) / np.maximum(turn.sum(axis=1), 1e-300) / trace_v[:, 0]
        out[k - 1] = (
            nees.mean(),
            nees_v.mean(),
            (ev**2).sum(axis=1).mean(),
            turn.sum(axis=1).mean(),
            ratio.mean(),
        )
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--filters", type=int, default=40, help="runs per setting (default 40)")
    args = parser.parse_args(argv)
    cfg = load("paper-6.2a").config
    t = np.arange(1, cfg.time.steps + 1) * cfg.time.dt
    segs = segments(cfg)
    straight = np.zeros_like(t, dtype=bool)
    for label, a, b in segs:
        straight |= (label == "straight") & (t >= a) & (t < b)
    names = [f"{label} {a:.0f}–{b:.0f} s" for label, a, b in segs]
    extra = [
        "velocity NEES",
        "velocity RMSE (m/s)",
        "manoeuvre modes' share",
        "their velocity covariance / CV's",
    ]
    print("| setting | " + " | ".join(names + [f"{e}, straights" for e in extra]) + " |")
    print("|---|" + "---:|" * (len(names) + len(extra)))
    for label, setting, turning in SETTINGS:
        out = run(setting, cfg, args.filters, turning)
        cells = [f"{out[(t >= a) & (t < b), 0].mean():.2f}" for _, a, b in segs]
        cells += [f"{out[straight, 1].mean():.2f}", f"{np.sqrt(out[straight, 2].mean()):.3f}"]
        cells += (
            [f"{out[straight, 3].mean():.3f}", f"{out[straight, 4].mean():.1f}"]
            if len(setting.mu0) > 1
            else ["—"] * 2
        )
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
