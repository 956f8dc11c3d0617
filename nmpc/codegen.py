"""C code generation of the planner for embedded MPC: self-contained C, no Python, CasADi or IPOPT.

:func:`generate` writes, for one planner configuration (joint mode), a folder that a C compiler and
libm turn into a library:

* ``{name}_casadi.c/.h`` — the functions CasADi generates from the problem of :mod:`nmpc.shooting`:
  ``{name}_step``, one iteration of ``sqpmethod`` + ``qrqp`` with the Gauss-Newton-type Hessian of
  :mod:`nmpc.solvers.sqp`; ``{name}_kkt``, the dual and primal infeasibility of an iterate;
  ``{name}_constraint_violation``, an iterate's largest constraint violation (as
  :meth:`nmpc.transcription.Transcription.violation`); ``{name}_cost_grad``, the problem cost and
  its gradient (the cost every solver reports, and the per-solve scaling); ``{name}_rollout``, the
  UAV model's rollout of a plan; ``{name}_soft``, the soft constraints' residuals (with stand-off or
  separation only);
* ``{name}_data.h`` — every constant the solve needs: dimensions, the parameter layout
  (:class:`nmpc.parameters.ParameterLayout`, the object Python packs with, so the two cannot drift),
  the index maps of the decision vector, the bounds and the tolerances;
* ``{name}.h`` / ``{name}.c`` — the entry point ``{name}_solve`` (from the templates in ``nmpc/c/``,
  ``pfx`` standing for ``name``):
  the same solve as :func:`nmpc.solvers._common.solve_multiple_shooting` — validate, pack, start from
  the warm plan or straight flight, scale, re-simulate, iterate, project, report;
* ``main.c`` — an example program: it solves the instances of a text file (one per line,
  :func:`write_instances`) and prints each result and its solve time;
* ``Makefile`` — ``make`` builds ``lib{name}.so``, ``lib{name}.a`` and ``example``;
* ``README.md`` — inputs, outputs, units, status codes, memory, threads, and the configuration.

The C driver runs the SQP iterations itself (one generated ``sqpmethod`` iteration per call) so it
can count them, stop on its own test and report a status; the iterations and tolerances are those of
:class:`nmpc.solvers.sqp.SqpOptions`.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np

from estimation.config import to_toml
from nmpc.lifted import LiftedInformation
from nmpc.problem import PlannerConfig, Problem
from nmpc.shooting import MultipleShooting
from nmpc.single_shooting import SingleShooting
from nmpc.solvers._common import transcription
from nmpc.solvers.sqp import SqpOptions, sqpmethod_options
from nmpc.uav import NU, NX

TEMPLATE_DIR = Path(__file__).with_name("c")
NAME = re.compile(r"^[a-z][a-z0-9_]{0,30}$")
#: a vanishing step at a point this close to a KKT point counts as converged (as ``sqp``'s Python path)
ACCEPTABLE_PR = 1e-6
#: the transcriptions the generator poses (``auto``: condensed), those of the ``sqp`` solver
GENERATED = ("auto", "condensed", "lifted-information")


def _c_double(x: float) -> str:
    if np.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return repr(float(x))


def _c_array(name: str, values, ctype: str = "double") -> str:
    v = np.asarray(values).ravel()
    if v.size == 0:
        return f"/* {name}: empty */\n"
    if ctype == "int":
        body = ", ".join(str(int(x)) for x in v)
    else:
        body = ", ".join(
            "INFINITY" if x == np.inf else "-INFINITY" if x == -np.inf else repr(float(x)) for x in v
        )
    return f"static const {ctype} {name}[{v.size}] = {{{body}}};\n"


#: what each block of the parameter vector holds, and its units (nmpc.parameters)
BLOCK_NOTES = {
    "x_init": "the UAVs' states [x, y, psi, v, omega] (m, m, rad, m/s, rad/s), one column per UAV",
    "fixed_xy": "the fixed UAVs' planned positions (m)",
    "target_mean": "the target mean in the planning model's layout (m, m/s, m/s^2)",
    "target_cov": "its covariance (SI)",
    "meas_cov": "each UAV's range/bearing covariance (m^2, m rad, rad^2)",
    "cov_scale": "the lifted transcription's standard deviations",
    "cost_scale": "the objective's per-solve scale",
    "cost_offset": "the objective's per-solve offset (the start's cost)",
}


def layout_defines(problem: Problem, prefix: str) -> str:
    """``#define``s of the parameter layout: per block its offset, size, shape (column-major) and
    what it holds, with units."""
    P = prefix.upper()
    out = [f"#define {P}_NP {problem.layout.size} /* length of the parameter vector p */\n"]
    for b in problem.layout.blocks:
        shape = "x".join(str(s) for s in b.shape) or "scalar"
        note = f"/* {b.name} ({shape}, column-major): {BLOCK_NOTES[b.name]} */"
        out.append(f"#define {P}_P_{b.name.upper()}_OFFSET {b.offset} {note}\n")
        out.append(f"#define {P}_P_{b.name.upper()}_SIZE {b.size}\n")
    return "".join(out)


def _kkt_function(ms: MultipleShooting, name: str) -> ca.Function:
    """``(w, p, lam_x, lam_g) -> (du, pr)``: the infinity norms of the scaled NLP's Lagrangian gradient
    and of its constraint and bound violations."""
    w, p = ms.w, ms.problem.p
    lam_x = ca.SX.sym("lam_x", ms.nw)
    lam_g = ca.SX.sym("lam_g", ms.ng)
    grad = ca.gradient(ms.nlp["f"] + ca.dot(lam_g, ms.g), w) + lam_x
    viol = [ca.fmax(0.0, ca.DM(ms.lbg) - ms.g), ca.fmax(0.0, ms.g - ca.DM(np.minimum(ms.ubg, 1e300)))]
    lbx, ubx = np.maximum(ms.lbx, -1e300), np.minimum(ms.ubx, 1e300)
    viol += [ca.fmax(0.0, ca.DM(lbx) - w), ca.fmax(0.0, w - ca.DM(ubx))]
    du = ca.norm_inf(grad)
    pr = ca.norm_inf(ca.vertcat(*viol))
    return ca.Function(
        f"{name}_kkt", [w, p, lam_x, lam_g], [du, pr], ["w", "p", "lam_x", "lam_g"], ["du", "pr"]
    )


def _violation_function(ms: MultipleShooting, name: str) -> ca.Function:
    """``(w, p) -> v``: the largest constraint violation of an iterate as
    :meth:`nmpc.transcription.Transcription.violation` computes it (equality defects, soft-constraint
    rows below zero, the control box in bound units; 0 when there is none)."""
    w, p, g = ms.w, ms.problem.p, ms.g
    parts = [ca.DM(0.0)]
    for index, term in ((ms.gd, lambda e: ca.fabs(e)), (ms.gs, lambda e: -e)):
        index = np.asarray(index, dtype=int).ravel().tolist()
        if index:
            parts.append(ca.mmax(term(g[index])))
    parts.append(ca.mmax(ca.fabs(w[np.asarray(ms.iu, dtype=int).ravel().tolist()]) - 1.0))
    v = parts[0]
    for part in parts[1:]:
        v = ca.fmax(v, part)
    return ca.Function(f"{name}_constraint_violation", [w, p], [v], ["w", "p"], ["violation"])


def _lifted_start_function(li: LiftedInformation, name: str) -> ca.Function:
    """``(w, p) -> w``: a lifted start whose controls and UAV states are set, with the rest of
    :meth:`nmpc.lifted.LiftedShooting.initial_guess` filled in (the previous controls of the rate
    term, every step's information of the recursion; not the slacks, which the C driver sets)."""
    w, p = li.w, li.problem.p
    out = ca.SX(w)
    if li.problem.config.rate_weight > 0:
        out[li.ic.ravel().tolist()] = w[li.iu.ravel().tolist()]
    out[li.iP.ravel().tolist()] = ca.vec(li.covariance_rollout(out, p))
    return ca.Function(f"{name}_lifted_start", [w, p], [out], ["w", "p"], ["w_start"])


def check_config(config: PlannerConfig) -> PlannerConfig:
    """The configuration the generator supports: a PlannerConfig in joint mode (ValueError otherwise)."""
    if not isinstance(config, PlannerConfig):
        raise ValueError(f"config must be a PlannerConfig or planner settings, got {type(config).__name__}")
    if config.mode != "joint":
        raise ValueError("codegen generates the joint planner: planner.mode must be 'joint'")
    config = PlannerConfig.model_validate(config.model_dump(include=set(PlannerConfig.model_fields)))
    if config.transcription not in GENERATED:
        raise ValueError(
            f"planner.transcription = {config.transcription!r}: codegen generates {' or '.join(GENERATED)}"
            " (auto: condensed)"
        )
    chosen = "condensed" if config.transcription == "auto" else config.transcription
    return config.replace(transcription=chosen)


def generate(
    config: PlannerConfig,
    out_dir,
    name: str = "ctp",
    options: SqpOptions | None = None,
    warm_after_max_iter: bool = False,
) -> Path:
    """Write the C planner for ``config`` into ``out_dir`` (created); returns the folder.

    ``name``: the C prefix of every symbol and file (lower case, ``[a-z][a-z0-9_]*``). ``options``:
    the SQP's iterations and tolerances (:class:`~nmpc.solvers.sqp.SqpOptions`; its ``hessian`` must
    be ``gauss-newton``, the convex one). ``warm_after_max_iter``: keep the multipliers of a solve
    stopped at the iteration limit for the next warm start (real-time iterations, ``max_iter`` 1 or
    2); by default only a converged solve's are kept, as the Python ``sqp`` solver does.
    """
    if not NAME.match(name):
        raise ValueError(f"name must match [a-z][a-z0-9_]{{0,30}}, got {name!r}")
    o = options or SqpOptions()
    if o.hessian != "gauss-newton":
        raise ValueError("codegen needs options.hessian = 'gauss-newton' (qrqp needs a convex QP)")
    config = check_config(config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pb = Problem(config)
    ss, ms = SingleShooting(pb), transcription(pb)
    step = ca.nlpsol(
        f"{name}_step", "sqpmethod", ms.nlp, dict(sqpmethod_options(pb, ms, o), max_iter=1, calc_lam_p=False)
    )
    U = ss.U
    J, g = ss.cost_gradient(U, pb.p)
    functions = [
        step,
        _kkt_function(ms, name),
        _violation_function(ms, name),
        ca.Function(f"{name}_cost_grad", [U, pb.p], [J, g], ["U", "p"], ["J", "g"]),
        ca.Function(f"{name}_rollout", [U, pb.p], [ss.rollout_function(U, pb.p)], ["U", "p"], ["X"]),
    ]
    if ms.soft_function is not None:
        functions.append(ca.Function(f"{name}_soft", [ms.w, pb.p], [ms.soft_function(ms.w, pb.p)]))
    if isinstance(ms, LiftedInformation):
        functions.append(_lifted_start_function(ms, name))
    cg = ca.CodeGenerator(f"{name}_casadi.c", {"with_header": True})
    for f in functions:
        cg.add(f)
    cg.generate(str(out) + "/")
    _write_data(out / f"{name}_data.h", name, pb, ms, o, warm_after_max_iter)
    fill = {
        "@N_UAV@": str(config.n_uav),
        "@HORIZON@": str(config.horizon),
        "@T_S@": f"{config.uav.T_s:g}",
        "@CRITERION@": config.criterion,
        "@MODEL@": config.planning_model,
        "@NOISE@": config.measurement_noise,
        "@CONFIG@": _toml(config, o),
    }
    for template in ("pfx.h", "pfx.c", "main.c", "Makefile", "README.md"):
        text = (TEMPLATE_DIR / template).read_text().replace("PFX", name.upper()).replace("pfx", name)
        for key, value in fill.items():
            text = text.replace(key, value)
        (out / template.replace("pfx", name)).write_text(text)
    return out


def _toml(config: PlannerConfig, o: SqpOptions) -> str:
    """The planner configuration and the SQP options, as the ``[planner]`` tables of a scenario file."""
    planner = to_toml(config, table="planner").replace("[planner]\n", '[planner]\nsolver = "sqp"\n', 1)
    return planner + "\n" + to_toml(o, table="planner.options")


def _write_data(path: Path, name: str, pb: Problem, ms: MultipleShooting, o: SqpOptions, warm_max: bool):
    c, cfg = pb.config, pb.uav
    P = name.upper()
    nt = pb.model.n
    target_index = [0, 1, 3, 4] if nt == 4 else list(range(6))
    ns = pb.n_soft_per_step
    text = [
        f"/* Constants of the generated planner {name} (nmpc.codegen; do not edit). SI units. */\n",
        f"#ifndef {P}_DATA_H\n#define {P}_DATA_H\n#include <math.h>\n\n",
        f"#define {P}_N_UAV {c.n_uav} /* UAVs, all planned (joint) */\n",
        f"#define {P}_HORIZON {pb.N} /* N_p, steps of T_s = {cfg.T_s:g} s */\n",
        f"#define {P}_NX {NX} /* UAV state [x, y, psi, v, omega] (m, m, rad, m/s, rad/s) */\n",
        f"#define {P}_NU {NU} /* control [u_v, u_omega] (m/s, rad/s) */\n",
        f"#define {P}_N_TARGET_IN 6 /* the estimate's layout [x, vx, ax, y, vy, ay] */\n",
        f"#define {P}_NT {nt} /* the planning model's states ({c.planning_model}) */\n",
        f"#define {P}_LOCALISATION {int(c.measurement_noise == 'localisation')}"
        " /* 1: the solve takes each UAV's 2x2 range/bearing covariance */\n",
        f"#define {P}_NW {ms.nw} /* decision variables of the scaled NLP */\n",
        f"#define {P}_NG {ms.ng} /* constraints of the scaled NLP */\n",
        f"#define {P}_NS {ns} /* soft constraints per step */\n",
        f"#define {P}_LIFTED {int(isinstance(ms, LiftedInformation))}"
        " /* 1: the information-form lifted transcription (nmpc.lifted.LiftedInformation) */\n",
        f"#define {P}_SQP_MAX_ITER {int(o.max_iter)}\n",
        f"#define {P}_SQP_TOL_PR {o.tol_pr!r}\n",
        f"#define {P}_SQP_TOL_DU {o.tol_du!r}\n",
        f"#define {P}_SQP_ACCEPTABLE_DU {o.acceptable_du!r}\n",
        f"#define {P}_SQP_ACCEPTABLE_PR {ACCEPTABLE_PR!r}\n",
        f"#define {P}_WARM_AFTER_MAX_ITER {int(warm_max)} /* 1: keep the multipliers at the limit */\n",
        f"#define {P}_V0 {cfg.v0!r}\n",
        layout_defines(pb, P),
        _c_array(f"{name}_target_index", target_index, "int"),
        _c_array(f"{name}_iu", ms.iu, "int"),
        _c_array(f"{name}_ix", ms.ix, "int"),
        _c_array(f"{name}_is", ms.is_.T, "int"),
        _c_array(f"{name}_lbx", ms.lbx),
        _c_array(f"{name}_ubx", ms.ubx),
        _c_array(f"{name}_lbg", ms.lbg),
        _c_array(f"{name}_ubg", ms.ubg),
        _c_array(f"{name}_u_center", cfg.u_center),
        _c_array(f"{name}_u_half", cfg.u_halfwidth),
        _c_array(f"{name}_state_scale", ms.state_scale),
        "\n#endif\n",
    ]
    path.write_text("".join(text))


STATUSES = ("converged", "max_iter", "failed", "bad_input", "max_time")  # the C enum's values, in order


def write_instances(path, config: PlannerConfig, snapshots, warm_plans=None) -> None:
    """Write planning instances in the example program's text format (``main.c``): per line the UAV
    states, the 6-state estimate, its covariance, a warm flag and plan, and with localisation noise
    each UAV's measurement covariance (``Snapshot.measurement_cov``), all row-major."""
    config = check_config(config)
    warm_plans = [None] * len(snapshots) if warm_plans is None else list(warm_plans)
    if len(warm_plans) != len(snapshots):
        raise ValueError(
            f"warm_plans must have one entry per snapshot ({len(snapshots)}), got {len(warm_plans)}"
        )
    n, N = config.n_uav, config.horizon
    lines = [f"# {len(snapshots)} instances: {n} UAVs, N_p = {N} (nmpc.codegen.write_instances)"]
    for snap, warm in zip(snapshots, warm_plans, strict=True):
        parts = [np.ravel(snap.uav_states), np.ravel(snap.target_mean), np.ravel(snap.target_cov)]
        parts += [[0.0]] if warm is None else [[1.0], np.ravel(warm)]
        if config.measurement_noise == "localisation":
            parts.append(np.ravel(snap.measurement_cov))
        lines.append(
            " ".join(repr(float(x)) for x in np.concatenate([np.asarray(p, dtype=float) for p in parts]))
        )
    Path(path).write_text("\n".join(lines) + "\n")


def parse_results(text: str) -> list[dict]:
    """The example program's output, one dict per line: ``status``, ``iterations``, ``cost``,
    ``time_us``, ``u0`` (n_uav, 2) and, with ``--plan``, ``plan`` (flat, row-major)."""
    out = []
    for line in text.splitlines():
        fields = dict(kv.split("=", 1) for kv in line.split())
        r = {
            "status": fields["status"],
            "iterations": int(fields["iterations"]),
            "cost": float(fields["cost"]),
            "time_us": float(fields["time_us"]),
            "u0": np.array([[float(v) for v in u.split(",")] for u in fields["u0"].split(";")]),
        }
        if "plan" in fields:
            r["plan"] = np.array([float(v) for v in fields["plan"].split(",")])
        out.append(r)
    return out


def _budget_function(lib, name: str):
    import ctypes

    fn = getattr(lib, f"{name}_set_budget")
    fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, ctypes.c_double]
    return fn


def _violation_getter(lib, name: str):
    import ctypes

    fn = getattr(lib, f"{name}_last_violation")
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_void_p]
    return fn


def _set_budget(fn, work, max_iter: int, max_seconds: float, offset: int = 0) -> None:
    import ctypes

    if int(max_iter) != max_iter or max_iter < 0 or not (0.0 <= max_seconds < float("inf")):
        raise ValueError(
            f"a budget needs max_iter >= 0 and 0 <= max_seconds < inf, got {max_iter}, {max_seconds}"
        )
    if fn(ctypes.c_void_p(ctypes.addressof(work) + offset), int(max_iter), float(max_seconds)) != 0:
        raise ValueError(f"the generated planner refused the budget {max_iter}, {max_seconds}")


class GeneratedPlanner:
    """The generated planner's library loaded with ctypes: ``solve`` calls ``{name}_solve`` on one
    workspace (its previous converged multipliers are reused with a warm plan, as in C)."""

    def __init__(self, library, config: PlannerConfig, name: str = "ctp"):
        import ctypes

        self.config = check_config(config)
        self.library, self.name = str(library), name
        self.lib = lib = ctypes.CDLL(self.library)
        self._solve = getattr(lib, f"{name}_solve")
        self._solve.restype = ctypes.c_int
        dbl = ctypes.POINTER(ctypes.c_double)
        self._solve.argtypes = [
            ctypes.c_void_p,
            dbl,
            dbl,
            dbl,
            dbl,
            dbl,
            dbl,
            dbl,
            dbl,
            ctypes.POINTER(ctypes.c_int),
        ]
        size = getattr(lib, f"{name}_work_size")
        size.restype = ctypes.c_size_t
        self._work = (ctypes.c_double * (size() // 8 + 1))()
        self._release = getattr(lib, f"{name}_release")
        if getattr(lib, f"{name}_init")(self._work) != 0:
            raise RuntimeError(
                f"{name}_init: no solver memory left (one workspace per CASADI_MAX_NUM_THREADS)"
            )
        self._ctypes = ctypes
        self._budget = _budget_function(lib, name)
        self._violation = _violation_getter(lib, name)

    def set_budget(self, max_iter: int, max_seconds: float = 0.0) -> None:
        """The budget of the following solves (``{name}_set_budget``): at most ``max_iter`` SQP
        iterations and, for ``max_seconds > 0``, no new iteration after ``max_seconds``."""
        _set_budget(self._budget, self._work, max_iter, max_seconds)

    def state(self) -> bytes:
        """The workspace's bytes (its warm start: the last solve's multipliers), for :meth:`restore`."""
        return bytes(self._work)

    def restore(self, state: bytes) -> None:
        """Put back a workspace saved by :meth:`state` (in the same workspace): the next solve starts as
        the one after the save would have."""
        self._ctypes.memmove(self._work, state, len(state))

    def close(self):
        if self._work is not None:
            self._release(self._work)
            self._work = None

    def __del__(self):
        self.close()

    def batch(self, count: int) -> GeneratedBatch:
        """``count`` workspaces solved together by ``{name}_solve_batch`` (each keeps its own problem's
        multipliers from one call to the next)."""
        return GeneratedBatch(self.library, self.config, count, self.name)

    def solve(self, uav_states, target_mean, target_cov, warm_plan=None, measurement_cov=None) -> dict:
        """``{"status", "u0", "plan", "cost", "iterations", "violation"}`` for one snapshot (numpy arrays
        in, out; ``violation``: ``{name}_last_violation``)."""
        if self._work is None:
            raise RuntimeError("this GeneratedPlanner was closed")
        ct = self._ctypes
        c = self.config
        n, N = c.n_uav, c.horizon

        def arr(a, shape):
            return None if a is None else np.ascontiguousarray(np.asarray(a, dtype=float).reshape(shape))

        ins = [
            arr(uav_states, (n, NX)),
            arr(target_mean, (6,)),
            arr(target_cov, (6, 6)),
            arr(warm_plan, (n, N, NU)),
            arr(measurement_cov, (n, 2, 2)),
        ]
        u0, plan = np.zeros((n, NU)), np.zeros((n, N, NU))
        cost, it = ct.c_double(), ct.c_int()

        def ptr(a):
            return None if a is None else a.ctypes.data_as(ct.POINTER(ct.c_double))

        status = self._solve(
            self._work, *[ptr(a) for a in ins], ptr(u0), ptr(plan), ct.byref(cost), ct.byref(it)
        )
        return {
            "status": STATUSES[status],
            "u0": u0,
            "plan": plan,
            "cost": cost.value,
            "iterations": it.value,
            "violation": float(self._violation(self._work)),
        }


class GeneratedBatch:
    """``count`` planning problems solved in one call of ``{name}_solve_batch`` (the runs of a Monte
    Carlo at one step), each on its own workspace, all of them on one solver memory; see
    :meth:`GeneratedPlanner.batch`. ``library``: the built planner's shared library (loaded once
    per process, whoever loads it)."""

    def __init__(self, library, config: PlannerConfig, count: int, name: str = "ctp"):
        import ctypes

        self._work = None  # nothing to release until the workspaces are initialised
        if int(count) != count or count < 1:
            raise ValueError(f"count must be an integer >= 1, got {count!r}")
        self.config, self.count, self._ctypes = check_config(config), int(count), ctypes
        lib = ctypes.CDLL(str(library))
        self._solve = getattr(lib, f"{name}_solve_batch")
        self._solve.restype = ctypes.c_int
        dbl, i32 = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
        self._solve.argtypes = [ctypes.c_void_p, ctypes.c_int, *[dbl] * 8, i32, i32, dbl]
        size = getattr(lib, f"{name}_work_size")
        size.restype = ctypes.c_size_t
        self._release = getattr(lib, f"{name}_release_batch")
        work = (ctypes.c_double * (self.count * size() // 8 + 1))()
        if getattr(lib, f"{name}_init_batch")(work, self.count) != 0:
            raise RuntimeError(f"{name}_init_batch: no solver memory left (one per CASADI_MAX_NUM_THREADS)")
        self._work, self._size = work, size()
        self._budget = _budget_function(lib, name)
        self._violation = _violation_getter(lib, name)

    def set_budget(self, max_iter: int, max_seconds: float = 0.0) -> None:
        """The budget of every problem's following solves (see :meth:`GeneratedPlanner.set_budget`)."""
        for r in range(self.count):
            _set_budget(self._budget, self._work, max_iter, max_seconds, r * self._size)

    def close(self):
        if self._work is not None:
            self._release(self._work, self.count)
            self._work = None

    def __del__(self):
        self.close()

    def solve(self, uav_states, target_mean, target_cov, warm_plans=None, measurement_cov=None) -> dict:
        """``{"status" (count,) str, "plan" (count, n, N, 2), "cost", "iterations", "seconds",
        "violation" (count,)}``
        for the problems' states ``(count, n, 5)``, means ``(count, 6)``, covariances ``(count, 6,
        6)``, warm plans ``(count, n, N, 2)`` or ``None`` and measurement covariances ``(count, n, 2,
        2)`` or ``None``."""
        if self._work is None:
            raise RuntimeError("this GeneratedBatch was closed")
        ct, R = self._ctypes, self.count
        c = self.config
        n, N = c.n_uav, c.horizon

        def arr(a, shape):
            return (
                None if a is None else np.ascontiguousarray(np.asarray(a, dtype=float).reshape((R, *shape)))
            )

        ins = [
            arr(uav_states, (n, NX)),
            arr(target_mean, (6,)),
            arr(target_cov, (6, 6)),
            arr(warm_plans, (n, N, NU)),
            arr(measurement_cov, (n, 2, 2)),
        ]
        u0, plan = np.zeros((R, n, NU)), np.zeros((R, n, N, NU))
        cost, seconds = np.zeros(R), np.zeros(R)
        iterations, status = np.zeros(R, dtype=np.intc), np.zeros(R, dtype=np.intc)

        def ptr(a, kind=ct.c_double):
            return None if a is None else a.ctypes.data_as(ct.POINTER(kind))

        self._solve(
            self._work,
            R,
            *[ptr(a) for a in ins],
            ptr(u0),
            ptr(plan),
            ptr(cost),
            ptr(iterations, ct.c_int),
            ptr(status, ct.c_int),
            ptr(seconds),
        )
        return {
            "status": [STATUSES[s] for s in status],
            "plan": plan,
            "cost": cost,
            "iterations": iterations.astype(int),
            "seconds": seconds,
            "violation": np.array(
                [self._violation(ct.c_void_p(ct.addressof(self._work) + r * self._size)) for r in range(R)]
            ),
        }


def object_size(path: Path) -> dict[str, int] | None:
    """The sections a program that links the compiled planner ``path`` (an object file or a static
    library such as ``lib{name}.a``) takes: ``{"text": ..., "data": ..., "bss": ...}`` in bytes, as
    binutils' ``size`` counts them (``text`` holds the code and the read-only constants, ``data``
    the initialised variables, ``bss`` the zeroed ones), summed over an archive's members; ``None``
    where ``size`` is not installed."""
    tool = shutil.which("size")
    if tool is None:
        return None
    run = subprocess.run([tool, "--format=berkeley", str(path)], capture_output=True, text=True)
    if run.returncode != 0:
        raise RuntimeError(f"size {path}: {run.stderr.strip()[-300:]}")
    total = {"text": 0, "data": 0, "bss": 0}
    for line in run.stdout.splitlines()[1:]:  # the header, then one line per object
        fields = line.split()
        if len(fields) >= 3 and all(f.isdigit() for f in fields[:3]):
            for key, value in zip(total, fields[:3], strict=False):
                total[key] += int(value)
    return total
