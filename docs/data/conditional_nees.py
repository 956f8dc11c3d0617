"""The fused NEES a consider filter expects given the offsets each run realised, beside the NEES
realised (docs/bias-aware-fusion.md, "What the realised offsets allow").

    python docs/data/conditional_nees.py FOLDER [FOLDER ...]

FOLDER is a finished closed-loop run folder with ``filter.bias = "consider"``. Its runs are replayed
(the recorded paths, the same seeds, so the same NEES as recorded) and at every step the fused
filter's own ``P`` and ``C = cov(x - x_hat, b)`` give the error the realised offsets ``b`` leave,
``m = -C B^-1 b``, and the white part ``W = P - C B^-1 C^T``. Then the NEES expected given ``b`` is

    E[e^T P^-1 e | b] = tr(P^-1 W) + m^T P^-1 m

(4 dof, (x, vx, y, vy); the same for the velocity alone, 2 dof). Averaged over the runs of a
folder with drawn offsets it is about 4: the NEES over runs is chi-square only then. With the
paper's fixed offsets every run realises the same ``b``, and the NEES a consistent filter would
show is this conditional one, not 4. Printed per segment after the transient: the realised NEES,
the expected one, and the same for the velocity. With fixed offsets also the realised NEES split
into the error common to all runs (what the offsets did) and the run-to-run scatter.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from scenarios.experiments import closed_loop as cl
from scenarios.runner import run_seed
from scenarios.scenario import replay

IDX, VEL = [0, 1, 3, 4], [1, 3]


def offsets(sensing, runs, n_uav):
    """The realised offsets ``(runs, n_b)`` in the fused filter's bias order (:func:`bias_names`)."""
    rows = [
        np.broadcast_to(e.systematic, (runs, n_uav, 3)) for e in (sensing.err_t, sensing.err_c, sensing.err_a)
    ]
    return np.concatenate([np.concatenate([r[:, i] for r in rows], axis=-1) for i in range(n_uav)], axis=-1)


def record(folder: Path):
    """Replay ``folder``; per step and run the fused error, P and C on (x, vx, y, vy), the offsets and
    their prior, and the configuration."""
    cfg = replay(folder).config
    if cfg.filter.bias != "consider":
        raise SystemExit(f"{folder}: filter.bias = {cfg.filter.bias!r}; this needs 'consider'")
    runs = cfg.monte_carlo.runs
    loop = cl.build(cfg, [run_seed(cfg.monte_carlo.seed, r) for r in range(runs)])
    X = cfg.target.truth(cfg.time)
    e, P, C = [], [], []

    def observe(step):
        e.append(step.fused.x[:, IDX] - X[step.k][IDX])
        P.append(step.fused.P[:, IDX][:, :, IDX])
        C.append(loop.fusion.filter.C[:, IDX])

    loop.run(observe)
    problem = cl.correction_tools(cfg.correction, len(cfg.platforms))[0].problem
    B = cl.fused_bias_prior(cl.systematic_splits(cfg, problem))
    return cfg, np.array(e), np.array(P), np.array(C), offsets(loop.sensing, runs, len(cfg.uavs)), B


def quad(a, M, b):
    return np.einsum("...i,...ij,...j->...", a, M, b)


def segments(cfg):
    t0, out = cfg.metrics.transient_s, []
    for w in sorted(cfg.target.turns, key=lambda w: w.start):
        out += [("straight", t0, w.start), ("turn", w.start, w.end)]
        t0 = w.end
    return out + [("straight", t0, cfg.time.duration)]


def table(folder: Path) -> str:
    cfg, e, P, C, b, B = record(folder)
    m = -np.einsum("krij,rj->kri", C @ np.linalg.inv(B), b)  # the error the offsets leave
    W = P - C @ np.linalg.solve(B, C.swapaxes(-1, -2))
    Pi = np.linalg.inv(P)
    Pv, Wv = P[..., VEL, :][..., VEL], W[..., VEL, :][..., VEL]
    Pvi = np.linalg.inv(Pv)
    got, got_v = quad(e, Pi, e), quad(e[..., VEL], Pvi, e[..., VEL])
    want = np.einsum("...ii->...", Pi @ W) + quad(m, Pi, m)
    want_v = np.einsum("...ii->...", Pvi @ Wv) + quad(m[..., VEL], Pvi, m[..., VEL])
    t = np.arange(len(e)) * cfg.time.dt
    fixed = cfg.systematic == "fixed"
    head = "| segment | NEES | expected given the offsets | velocity NEES | expected |"
    head += " common to all runs | run-to-run |" if fixed else ""
    rule = "|---|" + "---:|" * (head.count("|") - 2)
    lines = [f"{folder.name} ({cfg.monte_carlo.runs} runs):", "", head, rule]
    for label, a, z in segments(cfg):
        k = (t >= a) & (t < z)
        row = f"| {label} {a:.0f}–{z:.0f} s | {got[k].mean():.2f} | {want[k].mean():.2f} |"
        row += f" {got_v[k].mean():.2f} | {want_v[k].mean():.2f} |"
        if fixed:  # every run has the same offsets: their error is the runs' mean error
            mean = e[k].mean(axis=1, keepdims=True)
            d = e[k] - mean
            common = quad(np.broadcast_to(mean, d.shape), Pi[k], np.broadcast_to(mean, d.shape)).mean()
            scatter = quad(d, Pi[k], d).mean() * e.shape[1] / (e.shape[1] - 1)
            row += f" {common:.2f} | {scatter:.2f} |"
        lines.append(row)
    return "\n".join(lines)


def main(argv=None):
    folders = [Path(f) for f in (sys.argv[1:] if argv is None else argv)]
    if not folders:
        raise SystemExit(__doc__.split("\n\n")[1])
    print("\n\n".join(table(f) for f in folders))


if __name__ == "__main__":
    main()
