"""What a solver reaches within a budget: anytime curves, budget shares and performance profiles
from the traces of a snapshot comparison (``cooptrack compare --snapshots``).

Every replayed solve leaves a trace (:class:`nmpc.solution.Trace`): the iterates it passed
through, when each was reached and its cost (the problem's, of the plan projected onto the box, as
a stopped solve would return it). Traces are stored padded with NaN to :data:`TRACE_POINTS` points,
``(states, points)`` per solver. Stopped at a budget (a time or an iteration count) a solver returns
its last iterate within the budget, or its start when it reached none: that is the cost it is
credited with at that budget (:func:`at_budget`).

- **Anytime curves**: the cost above the best known cost of the state (the lowest any solver
  reached at any point), against wall time and against iterations, median and 10th/90th
  percentiles over the states of each window of the loop (:data:`WINDOWS`).
- **Budget shares**: at each budget, the share of the reference solver's gain over straight
  flight, ``(J_straight - J(budget)) / (J_straight - J_ref)``, with ``J_ref`` the reference's final
  cost (IPOPT's when it is compared); median over a window's states.
- **Performance profiles** (Dolan & More 2002): the time each solver needs to come within a
  tolerance of the best known cost, divided by the fastest solver's time on that state; the share
  of states a solver solves within a ratio alpha, against alpha. The tolerance is a fraction tau of
  the state's gain over straight flight (the test of More & Wild 2009, ``J - J_best <= tau
  (J_straight - J_best)``), so that it means the same on a state where planning gains 10^-6 and on
  one where it gains 10^-1 (log det units); states with no gain above 10^-9 are left out. A start
  already within the tolerance takes no time (ratio 1 for every solver that has one on that state,
  infinite for the others); a state no solver solves to the tolerance is left out; a solver that
  never reaches it has an infinite ratio.
"""

from __future__ import annotations

import numpy as np

#: Points kept per solve: every iterate up to 10, then about 20 per decade (nmpc.solvers._common.Recorder)
#: reaches 10^6 iterations in about 110; beyond, the earliest after the first 10 are dropped.
TRACE_POINTS = 128
#: The windows of the loop a state belongs to, by the time of its step.
WINDOWS = ("start", "spreading", "turns", "steady")
#: The budgets of the shares table (s).
BUDGETS_S = (1e-3, 1e-2, 1e-1, 1.0)


def padded(values, n: int = TRACE_POINTS) -> np.ndarray:
    """``values (k,)`` as ``(n,)`` padded with NaN; with k > n the first 10 and the last n - 10 are kept."""
    v = np.asarray(values, dtype=float)
    if v.size > n:
        v = np.concatenate([v[:10], v[v.size - (n - 10) :]])
    out = np.full(n, np.nan)
    out[: v.size] = v
    return out


def windows(times, transient_s: float, turns) -> np.ndarray:
    """The window (:data:`WINDOWS`) of every step time: ``start`` before the transient's end, ``turns``
    inside a turn window (objects with ``start`` and ``end``), ``spreading`` before the first turn,
    ``steady`` after it."""
    t = np.asarray(times, dtype=float)
    first = min((w.start for w in turns), default=np.inf)
    label = np.where(t < first, "spreading", "steady").astype(object)
    for w in turns:
        label[(t >= w.start) & (t < w.end)] = "turns"
    label[t < transient_s] = "start"
    return label.astype(str)


def at_budget(axis: np.ndarray, cost: np.ndarray, budget: float) -> np.ndarray:
    """The cost each state's solve is credited with at ``budget``: that of its last trace point with
    ``axis <= budget`` (``axis``: seconds or iterations, ``(states, points)`` NaN-padded like
    ``cost``), else of its first point (the start, which a solve stopped before any iterate
    returns)."""
    ok = np.isfinite(axis) & np.isfinite(cost) & (axis <= budget)
    last = np.where(ok.any(axis=1), axis.shape[1] - 1 - np.argmax(ok[:, ::-1], axis=1), 0)
    return cost[np.arange(cost.shape[0]), last]


def best_known(costs: list[np.ndarray]) -> np.ndarray:
    """The lowest cost any solver reached at any trace point, per state (``(states, points)`` each)."""
    return np.nanmin(
        np.stack([np.nanmin(np.where(np.isfinite(c), c, np.nan), axis=1) for c in costs]), axis=0
    )


def gap_curve(axis: np.ndarray, cost: np.ndarray, best: np.ndarray, grid) -> dict[str, np.ndarray]:
    """Median, 10th and 90th percentile over the states of the cost above ``best`` at each budget of
    ``grid`` (on ``axis``: seconds or iterations)."""
    gaps = np.stack([at_budget(axis, cost, b) - best for b in grid], axis=1)  # (states, budgets)
    q = np.nanpercentile(gaps, [50, 10, 90], axis=0) if gaps.size else np.full((3, len(grid)), np.nan)
    return {"median": q[0], "p10": q[1], "p90": q[2]}


def share_of_gain(cost: np.ndarray, straight: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``(J_straight - J) / (J_straight - J_ref)`` per state; NaN where the reference gains nothing."""
    gain = straight - reference
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(gain) > 1e-12, (straight - cost) / gain, np.nan)


def time_to_tolerance(seconds: np.ndarray, cost: np.ndarray, best: np.ndarray, tol) -> np.ndarray:
    """Per state, the first trace time at which the cost is within ``tol`` (a number, or one per
    state) of ``best`` (inf if never); 0 when the start already is (it is there before the solve,
    as :func:`at_budget` credits it)."""
    tol = np.broadcast_to(np.asarray(tol, dtype=float), best.shape)
    hit = np.isfinite(cost) & np.isfinite(seconds) & (cost - best[:, None] <= tol[:, None])
    first = np.argmax(hit, axis=1)
    t = np.where(first == 0, 0.0, seconds[np.arange(seconds.shape[0]), first])
    return np.where(hit.any(axis=1), t, np.inf)


def performance_profile(times: np.ndarray, alphas) -> np.ndarray:
    """Dolan-More profiles: ``times (solvers, states)`` to the tolerance (inf: never) -> the share of
    the states solved by some solver on which each solver is within ``alpha`` times the fastest,
    ``(solvers, len(alphas))``."""
    times = np.asarray(times, dtype=float)
    fastest = times.min(axis=0)
    solved = np.isfinite(fastest)
    if not solved.any():
        return np.zeros((times.shape[0], len(alphas)))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(
            fastest[solved] > 0,
            times[:, solved] / fastest[solved],
            np.where(times[:, solved] > 0, np.inf, 1.0),
        )
    return np.stack([(ratio <= a).mean(axis=1) for a in alphas], axis=1)


#: The anytime curves' budgets: wall time (s) and iterations.
TIME_GRID = np.logspace(-4, 1, 51)
ITERATION_GRID = np.unique(np.concatenate([[0], np.round(np.logspace(0, 6, 61))])).astype(int)
#: The tolerances of the performance profiles: fractions of the state's gain over straight flight.
TOLERANCES = (1e-1, 1e-3)
#: Gains over straight flight below this (log det units) leave a state out of the profiles.
MIN_GAIN = 1e-9
#: The ratios at which the profiles are tabulated.
ALPHAS = np.logspace(0, 4, 41)


def summarise(traces: dict[str, dict], labels: np.ndarray, reference: str | None) -> dict:
    """Everything the comparison reports from the traces of every solver: ``traces[solver]`` holds
    ``seconds``, ``iterations``, ``cost`` ``(states, points)`` and ``straight (states,)``; ``labels``
    the window of every state; ``reference`` the solver whose final cost the shares divide by (else
    the best known cost). Returns ``{"curves", "shares", "profiles", "reference"}`` as lists of rows."""
    solvers = list(traces)
    best = best_known([traces[s]["cost"] for s in solvers])
    final = {s: at_budget(traces[s]["iterations"], traces[s]["cost"], np.inf) for s in solvers}
    ref = final[reference] if reference in final else best
    straight = traces[solvers[0]]["straight"]
    curves, shares, profiles = [], [], []
    for w in WINDOWS:
        sel = labels == w
        if not sel.any():
            continue
        for s in solvers:
            tr = traces[s]
            for axis, grid in (("time_s", TIME_GRID), ("iterations", ITERATION_GRID)):
                key = "seconds" if axis == "time_s" else "iterations"
                c = gap_curve(tr[key][sel], tr["cost"][sel], best[sel], grid)
                curves += [
                    {"solver": s, "window": w, "axis": axis, "x": float(x), "states": int(sel.sum()),
                     "gap_median": float(c["median"][i]), "gap_p10": float(c["p10"][i]),
                     "gap_p90": float(c["p90"][i])}
                    for i, x in enumerate(grid)
                ]  # fmt: skip
            row = {"solver": s, "window": w, "states": int(sel.sum())}
            for b in BUDGETS_S:
                cost = at_budget(tr["seconds"][sel], tr["cost"][sel], b)
                share = share_of_gain(cost, straight[sel], ref[sel])
                row[f"share_at_{b:g}s"] = float(np.nanmedian(share)) if np.isfinite(share).any() else None
            shares.append(row)
    gain = straight - best
    kept = gain > MIN_GAIN
    for tol in TOLERANCES:
        times = np.stack(
            [
                time_to_tolerance(
                    traces[s]["seconds"][kept], traces[s]["cost"][kept], best[kept], tol * gain[kept]
                )
                for s in solvers
            ]
        )
        rho = performance_profile(times, ALPHAS)
        n = int(np.isfinite(times.min(axis=0)).sum())  # the states some solver solves to it
        for i, s in enumerate(solvers):
            profiles += [
                {"solver": s, "tolerance": tol, "states": n, "alpha": float(a), "share": float(rho[i, j])}
                for j, a in enumerate(ALPHAS)
            ]
    return {"curves": curves, "shares": shares, "profiles": profiles, "reference": reference or "best known"}
