"""The generated C planner: built with a C compiler and libm only, it solves like the Python sqp
solver (same status, iterations, plan and cost on states recorded in the closed loop), refuses bad
input with a status and finite outputs, and its header carries Python's parameter layout."""

import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from pydantic import TypeAdapter, ValidationError

from nmpc import codegen
from nmpc.problem import PlannerConfig, Problem, Snapshot, shift_plan
from nmpc.solution import WarmStart
from nmpc.solvers import CodegenOptions, PlannerSettings, make_solver
from nmpc.solvers import codegen as codegen_solver
from nmpc.solvers.codegen import build
from scenarios.experiments import tracking
from scenarios.scenario import load

#: the tests' compiler flags: -O0 compiles the N_p = 4 planner in 3 s instead of 12 s at -O1; the
#: C is the same, and the sanitizer build (make test-all) checks it for undefined behaviour
CFLAGS = "-O0"

pytestmark = [
    pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler"),
    pytest.mark.xdist_group("codegen"),  # one worker builds the module's planner, not each (make test)
]


def _config(**kw):
    cfg = load("tracking-6.2a").config.planner
    base = PlannerConfig.model_validate(cfg.model_dump(include=set(PlannerConfig.model_fields)))
    return base.replace(horizon=4, **kw)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The generated planner of tracking-6.2a's planner at N_p = 4, built (``CFLAGS``) as the codegen solver
    builds it, in a cache the closed-loop test shares."""
    cfg = _config()
    cache = tmp_path_factory.mktemp("codegen_cache")
    folder = build(cfg, CodegenOptions(cflags=CFLAGS, build_dir=str(cache)))
    return cfg, folder


@pytest.fixture(scope="module")
def built_lifted(tmp_path_factory):
    """The information-form lifted planner of the same configuration, with a rate term and a
    stand-off row (``CFLAGS``)."""
    cfg = _config(transcription="lifted-information", rate_weight=1e-3, standoff=1000.0)
    cache = tmp_path_factory.mktemp("codegen_cache_lifted")
    return cfg, build(cfg, CodegenOptions(cflags=CFLAGS, build_dir=str(cache)))


def test_a_cached_build_is_found_from_its_recipe_without_generating(built, monkeypatch):
    cfg, folder = built
    options = CodegenOptions(cflags=CFLAGS, build_dir=str(folder.parent))

    def no_generation(*args, **kw):
        raise AssertionError("a cached planner was generated again")

    monkeypatch.setattr(codegen_solver.codegen, "generate", no_generation)
    assert build(cfg, options) == folder
    flags = f"{CFLAGS} -DCASADI_MAX_NUM_THREADS={codegen_solver.MAX_WORKSPACES}"

    def digest(c, o):
        return codegen_solver.recipe_digest(c, o, "ctp", flags)

    assert digest(cfg, options) != digest(cfg.replace(horizon=5), options)
    assert digest(cfg, options) != digest(cfg, options.replace(max_iter=20))
    assert digest(cfg, options) == digest(cfg, options.replace(build_dir="elsewhere"))
    assert digest(cfg, options) == digest(cfg, options.replace(max_time=0.01, trace=True))  # run time


def test_the_readme_of_a_build_holds_its_planner_as_a_scenario_files_tables(built):
    import tomllib

    cfg, folder = built
    text = (folder / "README.md").read_text()
    block = text.split("## Configuration")[1].split("```toml\n")[1].split("```")[0]
    planner = TypeAdapter(PlannerSettings).validate_python(tomllib.loads(block)["planner"])
    assert planner.solver == "sqp" and planner.horizon == cfg.horizon and planner.uav == cfg.uav


@pytest.fixture(scope="module")
def recorded():
    """Every third planner input of the first 30 s of the tracking-6.2a closed loop."""
    cfg = load("tracking-6.2a", ["time.duration=30", "metrics.transient_s=0"]).config
    snaps = []
    tracking.run_once(cfg, 0, observer=lambda step: snaps.append(step.snapshot()))
    return snaps[::3]


def test_the_library_needs_only_libc_and_libm(built):
    _, out = built
    assert (out / "libctp.a").exists()
    if shutil.which("size"):  # what a program linking the planner takes, at most the archive itself
        sections = codegen.object_size(out / "libctp.a")
        assert 0 < sections["text"] + sections["data"] <= (out / "libctp.a").stat().st_size
    if sys.platform.startswith("linux") and shutil.which("ldd"):
        libs = subprocess.run(["ldd", str(out / "libctp.so")], capture_output=True, text=True).stdout
        names = {line.split()[0] for line in libs.splitlines() if line.strip()}
        assert not {n for n in names if not re.match(r"(linux-vdso|libm\.|libc\.|/lib.*ld-linux)", n)}, names


def test_the_generated_planner_solves_like_the_python_sqp_solver(built, recorded):
    cfg, out = built
    py = make_solver(cfg, "sqp")
    gen = codegen.GeneratedPlanner(out / "libctp.so", cfg)
    prev, plan, statuses = None, None, []
    for snap in recorded:
        a = py.solve(snap, WarmStart.from_solution(prev) if prev is not None and prev.success else None)
        b = gen.solve(
            snap.uav_states, snap.target_mean, snap.target_cov, None if plan is None else shift_plan(plan)
        )
        assert b["status"] == a.status and b["iterations"] == a.iterations
        np.testing.assert_allclose(b["plan"], a.plan, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(b["u0"], b["plan"][:, 0])
        assert b["cost"] == pytest.approx(a.cost, rel=1e-12)
        if b["status"] == "failed":  # no iterate to measure (the Python solvers then give 0)
            assert np.isnan(b["violation"])
        else:
            assert b["violation"] == pytest.approx(a.violation, rel=0, abs=1e-9)
        statuses.append(b["status"])
        prev, plan = a, (b["plan"] if b["status"] == "converged" else None)
    assert statuses.count("converged") >= len(statuses) - 3  # the first steps turn apart at the bounds
    gen.close()


@pytest.mark.parametrize("which", ["built", "built_lifted"])
def test_bad_input_gives_a_status_and_finite_outputs(which, recorded, request):
    cfg, out = request.getfixturevalue(which)
    gen = codegen.GeneratedPlanner(out / "libctp.so", cfg)
    s = recorded[-1]
    nan_state = s.uav_states.copy()
    nan_state[0, 1] = np.nan
    singular = np.zeros((6, 6))
    for args in [(nan_state, s.target_mean, s.target_cov), (s.uav_states, s.target_mean, singular)]:
        r = gen.solve(*args)
        assert r["status"] == "bad_input" and r["iterations"] == 0 and r["cost"] == 0.0
        np.testing.assert_array_equal(r["plan"], np.tile(cfg.uav.u_nominal, (2, 4, 1)))
    # a UAV over the target: the information is bounded there (estimation.fim), the solve finite
    over = s.uav_states.copy()
    over[0, :2] = s.target_mean[[0, 3]]
    r = gen.solve(over, s.target_mean, s.target_cov)
    assert np.all(np.isfinite(r["plan"])) and np.isfinite(r["cost"]) and r["status"] in codegen.STATUSES
    lo, hi = cfg.uav.u_lower, cfg.uav.u_upper
    assert np.all(r["plan"] >= lo - 1e-12) and np.all(r["plan"] <= hi + 1e-12)
    gen.close()


def test_one_batch_call_solves_each_problem_as_its_own_workspace_does(built, recorded):
    """Three warm-started chains of solves: one batch of three workspaces gives, problem by problem,
    what three planners of one workspace each give (status, iterations, plan, cost); a problem with
    bad input gets its status and straight flight without touching the others."""
    cfg, out = built
    R = 3
    chains = [recorded[r::R] for r in range(R)]
    steps = min(len(c) for c in chains)
    alone = [codegen.GeneratedPlanner(out / "libctp.so", cfg) for _ in range(R)]
    batch = codegen.GeneratedPlanner(out / "libctp.so", cfg).batch(R)
    plans = None
    for k in range(steps):
        snaps = [c[k] for c in chains]
        states = np.stack([s.uav_states for s in snaps])
        cov = np.stack([s.target_cov for s in snaps])
        if k == steps - 1:
            cov[1, 0, 0] = np.nan  # bad input for the middle problem only
        warm = None if plans is None else shift_plan(plans)
        got = batch.solve(states, np.stack([s.target_mean for s in snaps]), cov, warm)
        for r, gen in enumerate(alone):
            want = gen.solve(states[r], snaps[r].target_mean, cov[r], None if warm is None else warm[r])
            assert got["status"][r] == want["status"] and got["iterations"][r] == want["iterations"]
            np.testing.assert_array_equal(got["plan"][r], want["plan"])
            assert got["cost"][r] == want["cost"]
            np.testing.assert_array_equal(got["violation"][r], want["violation"])  # NaN on bad input
        plans = got["plan"]
    assert got["status"][1] == "bad_input" and got["status"][0] == "converged"
    assert np.isnan(got["violation"][1]) and got["violation"][0] < 1e-6
    assert np.all(got["seconds"] > 0)
    batch.close()
    for gen in alone:
        gen.close()


def test_a_batch_controller_on_the_generated_planner_falls_back_for_the_bad_run_only(built, recorded):
    """Three chains of recorded states in one C call a step, twice: the second time run 1's covariance
    is bad at the last step. Run 1 then flies its previous plan shifted (the fallback) and runs 0 and
    2 fly exactly what they fly without it; malformed arrays are an error, not a fallback; a solver
    used only through its batch holds no single-problem workspace."""
    from nmpc.controller import BatchController, fallback_plan

    cfg, folder = built
    solver = codegen_solver.CodegenSolver(
        Problem(cfg), CodegenOptions(cflags=CFLAGS, build_dir=str(folder.parent))
    )
    good, bad = BatchController(solver, 3), BatchController(solver, 3)
    assert solver._planner is None
    chains = [recorded[r::3] for r in range(3)]
    steps = min(len(c) for c in chains)
    for k in range(steps):
        snaps = [c[k] for c in chains]
        X = np.stack([s.uav_states for s in snaps])
        x, P = np.stack([s.target_mean for s in snaps]), np.stack([s.target_cov for s in snaps])
        previous = None if bad.plans is None else shift_plan(bad.plans)
        want = good.step(X, x, P)
        if k == steps - 1:
            P[1, 0, 0] = np.nan
        got = bad.step(X, x, P)
        np.testing.assert_array_equal(got.plans[[0, 2]], want.plans[[0, 2]])
        np.testing.assert_array_equal(got.fallback[[0, 2]], want.fallback[[0, 2]])
    assert got.fallback[1] == 1.0 and np.isfinite(got.plans).all()
    np.testing.assert_array_equal(got.plans[1], fallback_plan(bad.problem, previous[1]))
    assert not want.fallback.all()  # the good chains converge by then
    with pytest.raises(ValueError, match="target_cov must have shape"):
        bad.step(X, x, P[:, :4, :4])
    good.close()
    bad.close()


def test_a_batch_of_closed_loops_with_the_generated_planner_gives_each_run_what_it_gives_alone(built):
    cache = built[1].parent
    options = [f'planner.options.cflags="{CFLAGS}"', f'planner.options.build_dir="{cache}"']
    cfg = load(
        "tracking-6.2a",
        [
            "time.duration=8",
            "metrics.transient_s=0",
            "planner.horizon=4",
            'planner.solver="codegen"',
            *options,
        ],
    ).config
    seeds = [3, 4, 5]
    together = tracking.run_batch(cfg, seeds)
    for seed, got in zip(seeds, together, strict=True):
        want = tracking.run_once(cfg, seed)
        for key in want:
            if key != "solve_ms":
                np.testing.assert_allclose(got[key], want[key], rtol=1e-9, atol=1e-12, err_msg=key)


def test_the_covariance_from_an_information_matrix_is_its_inverse(built, recorded):
    import ctypes

    _, out = built
    lib = ctypes.CDLL(str(out / "libctp.so"))
    fn = lib.ctp_covariance_from_information
    Y = np.linalg.inv(recorded[-1].target_cov)
    P = np.zeros((6, 6))
    as_ptr = [a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) for a in (Y, P)]
    assert fn(*as_ptr) == 0
    np.testing.assert_allclose(P, recorded[-1].target_cov, rtol=1e-9, atol=1e-9 * np.abs(P).max())
    singular = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.0])
    assert fn(singular.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), as_ptr[1]) == 3
    np.testing.assert_array_equal(P, 0.0)


def test_the_header_carries_the_python_parameter_layout(built):
    cfg, out = built
    text = (out / "ctp_data.h").read_text()
    defines = dict(re.findall(r"#define (CTP_\w+) (\S+)", text))
    layout = Problem(cfg.replace(transcription="condensed")).layout
    assert int(defines["CTP_NP"]) == layout.size
    for b in layout.blocks:
        assert int(defines[f"CTP_P_{b.name.upper()}_OFFSET"]) == b.offset
        assert int(defines[f"CTP_P_{b.name.upper()}_SIZE"]) == b.size
    assert int(defines["CTP_N_UAV"]) == 2 and int(defines["CTP_HORIZON"]) == 4
    assert "x_init (5x2, column-major): the UAVs' states [x, y, psi, v, omega] (m, m, rad, m/s" in text


def test_the_generator_refuses_what_it_cannot_generate(tmp_path):
    with pytest.raises(ValueError, match="planner.mode must be 'joint'"):
        codegen.generate(_config(mode="distributed"), tmp_path)
    with pytest.raises(ValueError, match="name must match"):
        codegen.generate(_config(), tmp_path, name="Bad-Name")
    with pytest.raises(ValueError, match="gauss-newton"):
        codegen.generate(_config(), tmp_path, options=codegen.SqpOptions(hessian="exact"))


def test_the_example_program_solves_an_instance_file_like_the_library(built, recorded, tmp_path):
    cfg, out = built
    snaps = recorded[-4:]
    gen = codegen.GeneratedPlanner(out / "libctp.so", cfg)  # one workspace at a time (see ctp.h)
    warm = [None] + [
        shift_plan(gen.solve(s.uav_states, s.target_mean, s.target_cov)["plan"]) for s in snaps[:-1]
    ]
    gen.close()
    gen = codegen.GeneratedPlanner(out / "libctp.so", cfg)  # a fresh workspace, as the example's
    expected = [
        gen.solve(s.uav_states, s.target_mean, s.target_cov, w) for s, w in zip(snaps, warm, strict=True)
    ]
    gen.close()
    codegen.write_instances(tmp_path / "instances.txt", cfg, snaps, warm)
    cmd = [str(out / "example"), str(tmp_path / "instances.txt"), "--plan"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    results = codegen.parse_results(run.stdout)
    assert len(results) == len(snaps)
    for r, e in zip(results, expected, strict=True):
        assert r["status"] == e["status"] and r["iterations"] == e["iterations"]
        np.testing.assert_allclose(r["plan"], e["plan"].ravel(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(r["u0"], e["u0"], rtol=0, atol=1e-12)
        assert r["cost"] == pytest.approx(e["cost"], rel=1e-14) and r["time_us"] > 0


@pytest.mark.slow  # a sanitizer build of the generated C: 30 s
def test_the_example_runs_clean_under_address_and_undefined_behaviour_sanitizers(built, recorded, tmp_path):
    _runs_clean_under_sanitizers(*built, recorded, tmp_path)


@pytest.mark.slow  # a sanitizer build of the generated C: 30 s
def test_the_information_form_planner_runs_clean_under_the_sanitizers(built_lifted, recorded, tmp_path):
    _runs_clean_under_sanitizers(*built_lifted, recorded, tmp_path)


def _runs_clean_under_sanitizers(cfg, out, recorded, tmp_path):
    """The example program built with address and undefined-behaviour sanitizers solves recorded
    instances and two bad ones (a non-finite state, a covariance that is not positive definite)
    without a report, the bad ones with status bad_input."""
    flags = "-O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=all"
    asan = tmp_path / "asan"
    shutil.copytree(out, asan, ignore=shutil.ignore_patterns("*.o", "*.so", "*.a", "example"))
    build = subprocess.run(
        ["make", "-s", "-C", str(asan), "example", f"CFLAGS={flags}"], capture_output=True, text=True
    )
    if build.returncode != 0 and any(w in build.stderr for w in ("sanitize", "asan", "ubsan")):
        pytest.skip("the compiler has no address/undefined sanitizers")
    assert build.returncode == 0, build.stderr[-2000:]
    s = recorded[-1]
    bad_state = s.uav_states.copy()
    bad_state[1, 2] = np.inf
    bad = [
        Snapshot(bad_state, s.target_mean, s.target_cov),
        Snapshot(s.uav_states, s.target_mean, -s.target_cov),
    ]
    codegen.write_instances(tmp_path / "i.txt", cfg, [*recorded[-3:], *bad], [None, None, None, None, None])
    run = subprocess.run([str(asan / "example"), str(tmp_path / "i.txt")], capture_output=True, text=True)
    assert run.returncode == 0 and "runtime error" not in run.stderr and "Sanitizer" not in run.stderr, (
        run.stderr
    )
    statuses = [r["status"] for r in codegen.parse_results(run.stdout)]
    assert statuses[-2:] == ["bad_input", "bad_input"]


def test_the_codegen_solver_refuses_what_it_cannot_plan():
    with pytest.raises(ValueError, match="planner.transcription = 'lifted' cannot be solved by codegen"):
        make_solver(_config(transcription="lifted"), "codegen")
    with pytest.raises(ValidationError, match="planner.transcription"):
        TypeAdapter(PlannerSettings).validate_python({"solver": "codegen", "transcription": "lifted"})
    with pytest.raises(ValueError, match="planner.mode must be 'joint'"):
        make_solver(_config(mode="distributed"), "codegen")


def test_the_closed_loop_flies_the_same_controls_with_the_generated_planner_as_with_sqp(built, monkeypatch):
    """planner.solver = "codegen" builds the planner once (C, ctypes) and solves as sqp does."""
    cache = built[1].parent  # the fixture's build: found in the cache, not compiled again

    def compile_again(*args):
        raise AssertionError("the scenario's planner settings missed the build of the same planner")

    monkeypatch.setattr(codegen_solver, "_compile", compile_again)
    _the_same_loop_in_c_and_python(cache, [])


def test_the_closed_loop_on_the_information_form_flies_the_same_controls_in_c_as_in_python(built_lifted):
    """The same with planner.transcription = "lifted-information" (and its rate term and stand-off)."""
    extra = [
        'planner.transcription="lifted-information"',
        "planner.rate_weight=1e-3",
        "planner.standoff=1000.0",
    ]
    _the_same_loop_in_c_and_python(built_lifted[1].parent, extra)


def _the_same_loop_in_c_and_python(cache, extra):
    """30 s of the tracking-6.2a loop at N_p = 4 (and ``extra``) steered by sqp and by codegen (built
    in ``cache``): the same controls, iterations and estimates."""
    base = ["time.duration=30", "metrics.transient_s=0", "planner.horizon=4", *extra]
    codegen_options = [f'planner.options.cflags="{CFLAGS}"', f'planner.options.build_dir="{cache}"']
    runs = {}
    for solver, options in (("sqp", []), ("codegen", codegen_options)):
        cfg = load("tracking-6.2a", [*base, f'planner.solver="{solver}"', *options]).config
        runs[solver] = tracking.run_once(cfg, 0)
    a, b = runs["sqp"], runs["codegen"]
    np.testing.assert_allclose(b["controls"], a["controls"], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b["iterations"], a["iterations"])
    np.testing.assert_allclose(b["est_xy"], a["est_xy"], rtol=0, atol=1e-6)


def test_a_budget_set_at_run_time_stops_the_generated_solve_as_the_python_sqp_stops(built, recorded):
    """``ctp_set_budget``: an iteration budget gives the Python sqp solver's iterate at that budget; a
    spent time budget stops before the next iteration with status max_time; a saved workspace
    restored gives the next solve exactly as if nothing had run in between; bad budgets are refused."""
    cfg, out = built
    gen = codegen.GeneratedPlanner(out / "libctp.so", cfg)
    snap = recorded[0]  # cold: the start turns apart at the bounds, several iterations
    assert np.isnan(gen.solve(snap.uav_states, snap.target_mean, np.full((6, 6), np.nan))["violation"])
    full = gen.solve(snap.uav_states, snap.target_mean, snap.target_cov)
    assert full["iterations"] >= 3
    violations = []
    for k in (0, 1, 2):
        gen.set_budget(k)
        got = gen.solve(snap.uav_states, snap.target_mean, snap.target_cov)
        want = make_solver(cfg, "sqp", {"max_iter": k}).solve(snap)
        assert got["status"] == want.status == "max_iter" and got["iterations"] == want.iterations == k
        np.testing.assert_allclose(got["plan"], want.plan, rtol=0, atol=1e-9)
        # the last iterate's violation, as the Python transcription measures it (not 0 mid-solve)
        assert got["violation"] == pytest.approx(want.violation, rel=1e-9, abs=1e-12)
        violations.append(got["violation"])
    assert max(violations) > 1e-6
    gen.set_budget(50, 1e-9)
    timed = gen.solve(snap.uav_states, snap.target_mean, snap.target_cov)
    assert timed["status"] == "max_time" and timed["iterations"] == 0
    gen.set_budget(50)
    # the warm state: solve a chain, save, solve something else, restore, and the chain goes on alike
    first = gen.solve(snap.uav_states, snap.target_mean, snap.target_cov)
    saved = gen.state()
    nxt = recorded[1]
    warm = shift_plan(first["plan"])
    a = gen.solve(nxt.uav_states, nxt.target_mean, nxt.target_cov, warm)
    gen.set_budget(1)
    gen.solve(recorded[5].uav_states, recorded[5].target_mean, recorded[5].target_cov)  # a detour
    gen.restore(saved)
    b = gen.solve(nxt.uav_states, nxt.target_mean, nxt.target_cov, warm)
    assert a["status"] == b["status"] and a["iterations"] == b["iterations"]
    np.testing.assert_array_equal(a["plan"], b["plan"])
    for bad in [(-1, 0.0), (5, -1.0), (5, float("inf"))]:
        with pytest.raises(ValueError, match="budget"):
            gen.set_budget(*bad)
    gen.close()


def test_the_codegen_solvers_time_budget_reaches_the_c_solve_and_not_the_build(built, recorded):
    cfg, out = built
    cache = out.parent
    quick = make_solver(cfg, "codegen", {"cflags": CFLAGS, "build_dir": str(cache), "max_time": 1e-9})
    assert quick.folder == out  # the same build: the budget is set at run time
    sol = quick.solve(recorded[0])
    assert sol.status == "max_time" and sol.iterations == 0 and sol.success  # its start, to be flown
    batch = quick.batch(2)
    snaps = recorded[:2]
    r = batch.solve(
        np.stack([s.uav_states for s in snaps]),
        np.stack([s.target_mean for s in snaps]),
        np.stack([s.target_cov for s in snaps]),
    )
    assert r.status == ("max_time", "max_time") and np.all(r.iterations == 0)


def test_a_codegen_trace_holds_the_iterate_of_every_smaller_budget_and_ends_at_the_solve(built, recorded):
    cfg, out = built
    opts = {"cflags": CFLAGS, "build_dir": str(out.parent)}
    traced = make_solver(cfg, "codegen", {**opts, "trace": True})
    plain = make_solver(cfg, "codegen", opts)
    prev = None
    for snap in recorded[:4]:
        warm = None if prev is None else WarmStart.from_solution(prev)
        a, b = traced.solve(snap, warm), plain.solve(snap, warm)
        assert a.status == b.status and a.iterations == b.iterations  # tracing leaves the chain alone
        np.testing.assert_array_equal(a.plan, b.plan)
        tr = a.trace
        assert list(tr.iterations) == list(range(a.iterations + 1)) and np.all(tr.seconds > 0)
        np.testing.assert_array_equal(tr.plans[-1], a.plan)
        if prev is None:  # cold: iterate k is the Python sqp solver's at max_iter = k
            for k in range(a.iterations):
                want = make_solver(cfg, "sqp", {"max_iter": k}).solve(snap)
                np.testing.assert_allclose(tr.plans[k], want.plan, rtol=0, atol=1e-9)
        prev = a


@pytest.mark.skipif(shutil.which("size") is None or shutil.which("ar") is None, reason="no binutils")
def test_the_object_size_counts_code_and_constants_as_text_and_initialised_variables_as_data(tmp_path):
    """``codegen.object_size`` on archives that differ by a constant table of ``4 n`` doubles and a
    variable table of ``2 n`` doubles: text grows by the first's bytes, data by the second's, summed
    over the archive's two members."""
    cc = shutil.which("cc") or shutil.which("gcc")

    def archive(n):
        folder = tmp_path / f"n{n}"
        folder.mkdir()
        (folder / "a.c").write_text(
            f"const double table[{4 * n}] = {{1.0}};\ndouble state[{2 * n}] = {{1.0}};\n"
            "double first(void) { return table[0] + state[0]; }\n"
        )
        (folder / "b.c").write_text("int other(int x) { return 3 * x; }\n")
        for src in ("a", "b"):
            subprocess.run([cc, "-O1", "-c", f"{src}.c", "-o", f"{src}.o"], cwd=folder, check=True)
        subprocess.run(["ar", "rcs", "lib.a", "a.o", "b.o"], cwd=folder, check=True)
        return codegen.object_size(folder / "lib.a")

    small, large = archive(64), archive(128)
    assert large["text"] - small["text"] == 4 * 64 * 8
    assert large["data"] - small["data"] == 2 * 64 * 8
    assert large["bss"] == small["bss"]
    assert small["text"] > 4 * 64 * 8 and small["data"] >= 2 * 64 * 8


def test_the_generated_planner_on_the_information_form_solves_like_its_python_sqp(built_lifted, recorded):
    """``transcription = "lifted-information"`` (with the rate term's previous controls and a
    stand-off row): the C planner equals the Python sqp solver on that transcription state by
    state, warm-chained, in status, iterations, plan (1e-9), cost and final violation; a one-SQP-
    iteration budget stops both at the same iterate."""
    cfg, folder = built_lifted
    assert "#define CTP_LIFTED 1" in (folder / "ctp_data.h").read_text()
    gen = codegen.GeneratedPlanner(folder / "libctp.so", cfg)
    py = make_solver(cfg, "sqp")
    prev, plan, statuses = None, None, []
    for snap in recorded:
        a = py.solve(snap, WarmStart.from_solution(prev) if prev is not None and prev.success else None)
        b = gen.solve(
            snap.uav_states, snap.target_mean, snap.target_cov, None if plan is None else shift_plan(plan)
        )
        assert b["status"] == a.status and b["iterations"] == a.iterations
        np.testing.assert_allclose(b["plan"], a.plan, rtol=0, atol=1e-9)
        assert b["cost"] == pytest.approx(a.cost, rel=1e-12)
        if b["status"] == "failed":  # no iterate to measure (the Python solvers then give 0)
            assert np.isnan(b["violation"])
        else:
            assert b["violation"] == pytest.approx(a.violation, rel=1e-6, abs=1e-12)
        statuses.append(b["status"])
        prev, plan = a, (b["plan"] if b["status"] == "converged" else None)
    assert statuses.count("converged") >= len(statuses) - 3, statuses  # the first steps turn apart
    gen.set_budget(1)
    got = gen.solve(recorded[0].uav_states, recorded[0].target_mean, recorded[0].target_cov)
    want = make_solver(cfg, "sqp", {"max_iter": 1}).solve(recorded[0])
    assert got["status"] == want.status == "max_iter"
    np.testing.assert_allclose(got["plan"], want.plan, rtol=0, atol=1e-9)
    assert got["violation"] == pytest.approx(want.violation, rel=1e-9)
    gen.close()
