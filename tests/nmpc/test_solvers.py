import re

import numpy as np
import pytest
from pydantic import TypeAdapter, ValidationError

from nmpc import uav
from nmpc.problem import PlannerConfig, Problem, Snapshot
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Solution, Solver, WarmStart
from nmpc.solvers import (
    CLASSES,
    SOLVERS,
    GradientOptions,
    GradientSolver,
    IpoptOptions,
    IpoptSolver,
    PlannerSettings,
    ScaledGradientSolver,
    SqpOptions,
    SqpSolver,
    check_transcription,
    make_solver,
)
from nmpc.solvers._common import TRANSCRIPTIONS

# one worker computes the module's fixtures, not each (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("solvers")

NAMES = tuple(n for n in SOLVERS if n != "codegen")  # the generated C planner: test_codegen.py


@pytest.fixture(scope="module")
def solvers(problem2):
    """Every solver built once for the paper's problem (2 UAVs, N_p = 9)."""
    return {
        "ipopt": IpoptSolver(problem2),
        "gradient": GradientSolver(problem2),
        "gradient-scaled": ScaledGradientSolver(problem2),
        "sqp": SqpSolver(problem2),
        "fatrop": make_solver(problem2.config, "fatrop"),  # on the lifted transcription
    }


@pytest.fixture(scope="module")
def single2(problem2):
    return SingleShooting(problem2)


@pytest.fixture(scope="module")
def solutions(solvers, snapshot2, turned_snapshot2):
    return {
        key: {name: s.solve(snap) for name, s in solvers.items()}
        for key, snap in (("initial", snapshot2), ("turned", turned_snapshot2))
    }


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("key", ["initial", "turned"])
def test_every_solvers_plan_satisfies_the_bounds_and_the_dynamics(
    solutions, problem2, single2, snapshot2, turned_snapshot2, key, name
):
    snap = snapshot2 if key == "initial" else turned_snapshot2
    sol = solutions[key][name]
    cfg = problem2.uav
    assert isinstance(sol.plan, np.ndarray) and sol.plan.shape == (2, 9, 2)
    assert np.all(sol.plan >= cfg.u_lower - 1e-9) and np.all(sol.plan <= cfg.u_upper + 1e-9)
    np.testing.assert_allclose(sol.states, uav.rollout(snap.uav_states, sol.plan, cfg), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(sol.u0, sol.plan[:, 0])
    assert sol.cost == pytest.approx(single2.cost(sol.plan, problem2.pack(snap)), rel=1e-14)
    if name in ("ipopt", "sqp", "fatrop"):  # the solver's own multiple-shooting trajectory met the dynamics
        assert sol.status == "converged" and sol.violation < 1e-6
    assert sol.success and sol.wall_time > 0 and sol.iterations >= 1


@pytest.mark.parametrize("key", ["initial", "turned"])
def test_ipopt_cost_is_no_worse_than_any_other_solvers_cost(
    solutions, problem2, single2, snapshot2, turned_snapshot2, key
):
    snap = snapshot2 if key == "initial" else turned_snapshot2
    sols = solutions[key]
    J_straight = single2.cost(problem2.straight_plan(), problem2.pack(snap))
    gain = J_straight - sols["ipopt"].cost
    assert gain > 0  # IPOPT improves on straight flight
    for name, sol in sols.items():
        assert sols["ipopt"].cost <= sol.cost + 1e-5 * gain, name
    # the sound methods reach the same optimum
    for name in ("sqp", "gradient-scaled"):
        assert sols[name].cost == pytest.approx(sols["ipopt"].cost, abs=1e-4 * gain)


def test_paper_gradient_stops_by_its_own_rule_within_its_cap_from_the_initial_geometry(solutions):
    """From the start geometry the iterates of both per-UAV descents reach the turn-rate bound, where
    the penalty makes J stop beating J_min and Delta shrinks below epsilon."""
    sol = solutions["initial"]["gradient"]
    cap = GradientOptions().max_iter
    assert sol.status == "converged" and sol.iterations < 2 * cap
    steps = [float(s) for s in sol.message.removeprefix("step ").split(", ")]
    assert len(steps) == 2 and max(steps) <= GradientOptions().eps
    np.testing.assert_array_equal(np.abs(sol.plan[:, 0, 1]), 0.35)


def test_paper_gradient_runs_to_its_cap_when_every_small_step_still_decreases_j(solutions):
    """In the turned (steady) geometry the steps 0.05 dH/du are tiny and every one beats J_min, so
    Algorithm 1's rule never fires: both descents stop at the cap, barely moved from U0 = [100, 0]."""
    sol = solutions["turned"]["gradient"]
    assert sol.status == "max_iter" and sol.iterations == 2 * GradientOptions().max_iter
    assert np.abs(sol.plan[..., 0] - 100.0).max() < 0.1  # the speed command moves < 1 % towards 110 m/s


def test_a_solution_rejects_an_unknown_status():
    plan = np.zeros((1, 2, 2))
    allowed = r"\('converged', 'max_iter', 'max_time', 'safety_limit', 'failed'\)"
    with pytest.raises(ValueError, match=rf"status must be one of {allowed}, got 'done'"):
        Solution(plan[:, 0], plan, np.zeros((1, 3, 5)), 0.0, 0, 0.0, "done", False, "test")


def test_a_zero_iteration_cap_returns_the_start(problem2, snapshot2):
    g = GradientSolver(problem2, GradientOptions(max_iter=0)).solve(snapshot2)
    assert g.iterations == 0 and g.status == "max_iter"
    np.testing.assert_array_equal(g.plan, problem2.straight_plan())


def test_warm_started_ipopt_needs_few_iterations_after_a_shift(problem2, snapshot2, solvers):
    ip = solvers["ipopt"]
    first = ip.solve(snapshot2)
    x = uav.step(snapshot2.uav_states, first.u0, problem2.uav)
    F = problem2.model.F
    nxt = Snapshot(x, F @ snapshot2.target_mean, F @ snapshot2.target_cov @ F.T + problem2.model.Q)
    warm = ip.solve(nxt, WarmStart.from_solution(first))
    cold = ip.solve(nxt)
    assert warm.status == "converged" and warm.iterations < cold.iterations
    assert warm.cost == pytest.approx(cold.cost, abs=1e-5 * abs(cold.cost))


def test_distributed_mode_improves_on_straight_flight_but_not_on_the_joint_optimum(snapshot2):
    cfg = PlannerConfig(horizon=6, mode="distributed")
    dist = make_solver(cfg, "ipopt")
    joint = make_solver(PlannerConfig(horizon=6), "ipopt")
    assert isinstance(dist, Solver) and dist.name == "distributed-ipopt"
    pb = joint.problem
    J_straight = SingleShooting(pb).cost(pb.straight_plan(), pb.pack(snapshot2))
    d, j = dist.solve(snapshot2), joint.solve(snapshot2)
    assert d.success and d.plan.shape == (2, 6, 2)
    assert j.cost - 1e-9 <= d.cost < J_straight
    # a second pass from the first one's plans moves towards the joint optimum
    d2 = dist.solve(snapshot2, WarmStart(d.plan, d.duals, 0))
    assert d2.cost <= d.cost + 1e-6 * (J_straight - j.cost)


@pytest.mark.parametrize("mode", ["joint", "distributed"])
@pytest.mark.parametrize("name", NAMES)
def test_make_solver_builds_every_solver_in_both_modes(name, mode, snapshot2):
    s = make_solver(
        PlannerConfig(horizon=4, mode=mode), name, {"max_iter": 3} if name != "gradient" else None
    )
    sol = s.solve(snapshot2)
    assert sol.plan.shape == (2, 4, 2) and np.isfinite(sol.cost)


def test_bad_solver_name_and_options_are_rejected():
    with pytest.raises(ValueError, match="solver must be one of"):
        make_solver(PlannerConfig(), "newton")
    with pytest.raises(ValidationError, match="tolerance"):
        make_solver(PlannerConfig(), "ipopt", {"tolerance": 1})
    with pytest.raises(ValidationError, match="tol"):
        IpoptOptions(tol=0.0)
    with pytest.raises(ValidationError, match="alpha"):
        GradientOptions(alpha=1.5)
    with pytest.raises(ValidationError, match="hessian"):
        IpoptOptions(hessian="bfgs")


def test_planner_settings_validate_the_options_of_the_chosen_solver():
    ta = TypeAdapter(PlannerSettings)
    s = ta.validate_python({"solver": "sqp", "horizon": 5, "options": {"hessian": "exact"}})
    assert s.solver == "sqp" and s.options == SqpOptions(hessian="exact") and s.horizon == 5
    assert ta.validate_python({}).options == IpoptOptions()  # ipopt by default
    with pytest.raises(ValidationError) as e:
        ta.validate_python({"solver": "gradient", "options": {"hessian": "exact"}})
    assert e.value.errors()[0]["loc"] == ("gradient", "options", "hessian")
    solver = make_solver(ta.validate_python({"solver": "gradient-scaled", "horizon": 4}))
    assert solver.name == "gradient-scaled" and solver.problem.N == 4


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_the_registry_and_the_settings_union_are_built_from_each_solver_classs_declaration(cls):
    import pickle

    assert SOLVERS[cls.name] == (cls, cls.Options) and set(cls.transcriptions) <= set(TRANSCRIPTIONS)
    settings = TypeAdapter(PlannerSettings).validate_python({"solver": cls.name})
    assert isinstance(settings.options, cls.Options) and settings.solver == cls.name
    assert pickle.loads(pickle.dumps(settings)) == settings  # process pools pickle settings
    refused = set(TRANSCRIPTIONS) - set(cls.transcriptions)
    for t in refused:  # a refusal says why, from the class
        with pytest.raises(ValueError, match=f"cannot be solved by {cls.name}: {re.escape(cls.why_not)}"):
            check_transcription(cls.name, t)
    assert list(SOLVERS) == [c.name for c in CLASSES]


def test_warm_start_of_the_wrong_shape_is_rejected(solvers, snapshot2):
    with pytest.raises(ValueError, match=r"warm_start.plan must have shape \(2, 9, 2\)"):
        solvers["gradient-scaled"].solve(snapshot2, WarmStart(np.zeros((1, 9, 2))))


@pytest.mark.parametrize("key", ["initial", "turned"])
def test_the_reduced_cv4_planning_model_makes_the_same_decisions(solutions, snapshot2, turned_snapshot2, key):
    snap = snapshot2 if key == "initial" else turned_snapshot2
    pb4 = Problem(PlannerConfig(planning_model="cv4"))
    sol4 = IpoptSolver(pb4).solve(snap)
    sol6 = solutions[key]["ipopt"]
    z = (sol4.plan - sol6.plan) / pb4.uav.u_halfwidth
    assert np.abs(z).max() < 1e-3  # in units of the bounds


@pytest.mark.parametrize("name", ["ipopt", "sqp"])
def test_a_uav_whose_observations_are_worthless_leaves_the_other_to_plan_alone(turned_snapshot2, name):
    """With measurement_noise = "localisation", a UAV whose R is 10^8 times the other's adds no
    information: the other UAV's optimal plan is the one it would fly alone."""
    s = turned_snapshot2
    R = PlannerConfig().R
    loc = make_solver(PlannerConfig(measurement_noise="localisation"), name)
    snap = Snapshot(s.uav_states, s.target_mean, s.target_cov, None, np.stack([R, 1e8 * R]))
    both = loc.solve(snap)
    alone = make_solver(PlannerConfig(n_uav=1), name).solve(
        Snapshot(s.uav_states[:1], s.target_mean, s.target_cov)
    )
    assert both.success and alone.success
    scale = np.abs(alone.plan[0]).max(axis=0)  # per control: speed (m/s), turn rate (rad/s)
    np.testing.assert_array_less(np.abs(both.plan[0] - alone.plan[0]).max(axis=0), 1e-3 * scale)
    # with the fixed, equal noise the second UAV matters and UAV 1 turns differently
    fixed = make_solver(PlannerConfig(), name).solve(s)
    assert np.abs(fixed.plan[0, :, 1] - alone.plan[0, :, 1]).max() > 0.3 * scale[1]
