"""The direct sparse LP/QPs (optimizer.sparse_problems) against the cvxpy formulation
(optimizer.formulations), the independent reference: the same linearisation loaded into both
gives the same optimum, stage by stage and option by option, and whole plans give the same
forces."""

import numpy as np
import pytest

from lap_planner.optimizer import Boundary, PlanOptions, plan
from lap_planner.optimizer.context import PlanContext
from lap_planner.optimizer.discretisation import initial_trajectory
from lap_planner.optimizer.evaluation import Evaluator
from lap_planner.optimizer.formulations import LinearisedProblem
from lap_planner.optimizer.iteration import _load
from lap_planner.optimizer.pool import ProblemPool, problem_nbytes
from lap_planner.optimizer.results import State
from lap_planner.optimizer.settings import (Formulation, OptimizerSettings, Screening,
                                             SolverSettings)
from lap_planner.optimizer.solverwrapper import solve
from lap_planner.optimizer.sparse_problems import SparseProblem
from lap_planner.optimizer.stages import STAGES
from lap_planner.programs.contour import ProgramContour
from test_plan_hooks import IdleMiddle, Window
from support.programs import two_arcs

SEGMENTS = 14


# (stage, force N for fixed-force stages, option overrides, plan set-up)
CASES = [
    ('p1', None, {}, {}),
    ('p1', None, {'extra': True}, {}),
    ('p1', None, {}, {'masked': True}),
    ('p1', None, {'step_penalty': False}, {'boundary': 'given'}),
    ('p2_force', None, {}, {}),
    ('p2_force', None, {}, {'masked': True}),
    ('p2_force', None, {'extra': True}, {'boundary': 'free'}),
    ('p2_force', None, {'trust_region': False}, {}),
    ('p2_distribution', 100.0, {}, {}),
    ('p2_distribution', 100.0, {'force_rate': 2000.0}, {'boundary': 'given'}),
    ('p2_distribution', 100.0, {'extra': True}, {'masked': True}),
    ('margin', 100.0, {}, {}),
    ('margin', 100.0, {'force_rate': 2000.0, 'extra': True}, {}),
    ('margin', 100.0, {}, {'boundary': 'free', 'open': True}),
    ('phase1', 400.0, {}, {}),
    ('phase1', 400.0, {'trust_region': False}, {'boundary': 'given'}),
]


def _ids(case):
    stage, _, over, setup = case
    return '-'.join([stage] + [f'{k}={v}' for k, v in {**over, **setup}.items()])


def _context(robot, circle, setup, force_rate):
    contour = circle
    if setup.get('masked'):
        contour = IdleMiddle(circle)
    if setup.get('open'):
        contour = Window(circle, 1.0, 6.0)
    boundary = None
    if setup.get('boundary') == 'given':
        boundary = Boundary(phi_dot0=0.05, phi_ddot0=-0.02, phi_dot_end=0.03,
                            phi_ddot_end=0.01)
    elif setup.get('boundary') == 'free':
        boundary = Boundary(phi_dot0=None, phi_dot_end=None, phi_ddot_end=None)
    return PlanContext(robot, contour, PlanOptions(segments=SEGMENTS, force_rate=force_rate),
                       boundary=boundary)


def initial(ctx):
    """The initial trajectory of the plan ``ctx`` (as ``map.plan`` makes it: the context's
    reference, band and boundary conditions)."""
    bc = ctx.boundary
    return initial_trajectory(
        ctx.reference, ctx.bounds.lower, ctx.bounds.upper, ctx.h, 'cubic', ctx.phi0,
        phi_end=ctx.phi_end, phi_dot0=bc.phi_dot0, phi_ddot0=bc.phi_ddot0,
        phi_dot_end=bc.phi_dot_end, phi_ddot_end=bc.phi_ddot_end)


@pytest.mark.slow
@pytest.mark.parametrize('case', CASES, ids=[_ids(c) for c in CASES])
def test_the_same_linearisation_gives_the_cvxpy_optimum(robots, circle, case):
    name, force, over, setup = case
    stage = STAGES[name]
    over = dict(over)
    ctx = _context(robots['stewart'], circle, setup, over.pop('force_rate', None))
    if over.pop('extra', False):
        ctx.add_subpoints([(3, 0.25), (8, 0.8), (11, 0.1)])
    phi, phid, phidd = initial(ctx)
    f = np.zeros(ctx.n) if force is None else ctx.on_cutting(np.full(ctx.n, force))
    state = State(phi, phid, phidd, f)
    ev = Evaluator(ctx)
    options = dict(trust_region=True, step_penalty=stage.step_penalty,
                   force_rate=ctx.options.force_rate if stage.force_rate else None,
                   midpoints=True, closed=ctx.phi_end is not None, extra=ctx.extra)
    bc = ctx.boundary
    modes = bc.modes()
    if setup.get('boundary'):
        options['boundary'] = tuple(sorted(modes.items()))
    if setup.get('masked') and stage.chooses_force:
        options['masked'] = True
        options['cutting'] = ctx.point_cutting       # the row force as a step in time
        assert options['cutting'] is not None and not options['cutting'].all()
    options.update(over)
    answers = []
    for cls in (LinearisedProblem, SparseProblem):
        lp = cls(ctx.n, ctx.h, 'cubic', name, **options)
        _load(ctx, ev, lp, state, force is not None, 0.3 if options['trust_region'] else 1e6,
              250.0, ctx.phi0)
        res = solve(lp.problem, 'clarabel')
        assert res.status == 'optimal', (cls.__name__, res.status)
        answers.append((res.value, lp.objective_value(), lp.solution()))
    (value, objective, sol), (value2, objective2, sol2) = answers
    assert value2 == pytest.approx(value, rel=1e-7, abs=1e-9)
    assert objective2 == pytest.approx(objective, rel=1e-7, abs=1e-9)
    assert (sol[3] is None) == (sol2[3] is None)
    # the QP's optimum is unique (strictly convex in g and the jerk); the LPs' vertices are,
    # with the step penalty. The QP is nearly flat in phi_ddot (SMOOTHING): at the solvers'
    # tolerances its phi_ddot is known to ~1e-5 (cvxpy's is 7.5e-6 rad/s^2 from the exact
    # optimum in the first QP case), and the direct QP is condensed (no g variables), so it
    # stops elsewhere within that; test_condensed_qp checks the exact optima to 1e-7
    if stage.quadratic or options.get('step_penalty'):
        tol = 1e-5 if stage.quadratic else 1e-6
        assert np.abs(sol2[2] - sol[2]).max() <= tol * max(1.0, np.abs(sol[2]).max())
    # the solution satisfies the difference equations and the boundary conditions
    assert sol2[0][0] == pytest.approx(ctx.phi0, abs=1e-9)
    if ctx.phi_end is not None:
        assert sol2[0][-1] == pytest.approx(ctx.phi_end, abs=1e-9)
    for name_, value_ in bc.values().items():
        index = 0 if name_.endswith('0') else -1
        series = sol2[1] if name_.startswith('phi_dot') else sol2[2]
        assert series[index] == pytest.approx(value_, abs=1e-9)


def test_re_solves_update_the_solver_in_place_and_match_a_new_problem(robots, circle):
    """Values change between iterations, the pattern does not: the kept Clarabel solver gives
    the optimum a freshly built problem gives (and keeps its first analysis)."""
    ctx = _context(robots['hexaglide'], circle, {}, None)
    ev = Evaluator(ctx)
    phi, phid, phidd = initial(ctx)
    kept = SparseProblem(ctx.n, ctx.h, 'cubic', 'p2_force', midpoints=True, closed=True,
                         step_penalty=True)
    first = None
    for k in range(3):
        state = State(phi + 0.02 * k * np.sin(ctx.samples.t), phid, phidd, np.zeros(ctx.n))
        for lp in (kept, SparseProblem(ctx.n, ctx.h, 'cubic', 'p2_force', midpoints=True,
                                       closed=True, step_penalty=True)):
            _load(ctx, ev, lp, state, False, 0.5, 100.0, ctx.phi0)
        a, b = solve(kept, 'clarabel'), solve(lp, 'clarabel')
        first = first or kept.solvers()['clarabel']
        assert kept.solvers()['clarabel'] is first
        assert a.ok and a.value == pytest.approx(b.value, rel=1e-9)


@pytest.mark.parametrize('backend', ['highs', 'osqp'])
def test_the_other_backends_find_the_same_optimum(robots, circle, backend):
    ctx = _context(robots['stewart'], circle, {}, None)
    ev = Evaluator(ctx)
    phi, phid, phidd = initial(ctx)
    state = State(phi, phid, phidd, np.full(ctx.n, 100.0))
    kind = 'p2_force' if backend == 'highs' else 'p2_distribution'
    values = []
    for solver in ('clarabel', backend):
        lp = SparseProblem(ctx.n, ctx.h, 'cubic', kind, midpoints=True, closed=True,
                           step_penalty=kind == 'p2_force')
        for _ in range(2):       # HiGHS: the second solve starts from the first's basis
            _load(ctx, ev, lp, state, kind != 'p2_force', 0.4, 100.0, ctx.phi0)
            res = solve(lp, solver)
            assert res.ok, res.status
        values.append(lp.objective_value())
    assert values[1] == pytest.approx(values[0], rel=1e-6)


def test_an_infeasible_problem_is_a_status(robots, circle):
    ctx = _context(robots['stewart'], circle, {}, None)
    ev = Evaluator(ctx)
    phi, phid, phidd = initial(ctx)
    lp = SparseProblem(ctx.n, ctx.h, 'cubic', 'p2_distribution', midpoints=True, closed=True)
    _load(ctx, ev, lp, State(phi, phid, phidd, np.full(ctx.n, 5e4)), True, 0.01, 0.0,
          ctx.phi0)
    for backend in ('clarabel', 'highs'):
        res = solve(lp, backend)
        assert not res.ok and 'infeasible' in res.status and np.isnan(res.value)


def _plans(robot, contour, options, boundary=None, whole=False):
    """The plan through the direct problems, then through cvxpy's
    (``OptimizerSettings.formulation``); ``whole``: unscreened."""
    solver = SolverSettings(screening=Screening(enabled=False)) if whole else SolverSettings()
    return [plan(robot, contour, options, boundary=boundary,
                 settings=OptimizerSettings(solver=solver, formulation=Formulation(direct=d)))
            for d in (True, False)]


@pytest.mark.slow
@pytest.mark.parametrize('robot_name,problem', [
    ('stewart', 'p2'), ('hexaglide', 'p2'), ('stewart', 'p1'), ('stewart', 'margin')])
def test_whole_plans_give_the_forces_of_the_cvxpy_path(robots, circle, robot_name, problem):
    options = PlanOptions(problem=problem, segments=40,
                          force=150.0 if problem == 'margin' else None)
    # whole problems (screened plans: test_screening)
    direct, reference = _plans(robots[robot_name], circle, options, whole=True)
    assert direct.success and reference.success, (direct.error, reference.error)
    assert direct.verification.passed
    assert np.allclose(direct.f, reference.f, rtol=1e-6, atol=1e-6 * np.abs(reference.f).max())
    assert direct.iterations[-1].objective == pytest.approx(reference.iterations[-1].objective,
                                                            rel=1e-6)
    # the margin LP maximises the smallest margin: away from the binding instants its optimum
    # is not unique, and the two formulations may stop at different points of the optimal set
    # (Stewart at 150 N: the same margin to 2e-10, actuator forces 1.3e-5 of the range apart)
    atol = (1e-4 if problem == 'margin' else 1e-6) * np.abs(reference.tau).max()
    assert np.allclose(direct.tau, reference.tau, rtol=0, atol=atol)
    assert len(direct.iterations) == len(reference.iterations)


@pytest.mark.slow
def test_a_masked_program_contour_and_a_window_give_the_cvxpy_forces(robots, circle):
    robot = robots['stewart']
    direct, reference = _plans(robot, ProgramContour(two_arcs()),
                               PlanOptions(problem='p2', segments=60))
    assert direct.success and reference.success, (direct.error, reference.error)
    assert not direct.cutting.all() and np.all(direct.f[~direct.cutting] == 0.0)
    assert np.allclose(direct.f, reference.f, rtol=1e-6)
    # a window of a long program: it starts in the given (moving) state and ends free
    whole = plan(robot, circle, PlanOptions(problem='p1', segments=50))
    start = [float(v[0]) for v in whole.sample(np.array([3.0]))]
    boundary = Boundary(phi0=start[0], phi_dot0=start[1], phi_ddot0=start[2],
                        phi_dot_end=None, phi_ddot_end=None)
    direct, reference = _plans(robot, Window(circle, 3.0, 4.0),
                               PlanOptions(problem='p1', segments=40), boundary=boundary)
    assert direct.success and reference.success, (direct.error, reference.error)
    assert direct.phi[0] == pytest.approx(boundary.phi0, abs=1e-9)
    assert direct.phi_dot[0] == pytest.approx(boundary.phi_dot0, abs=1e-9)
    assert np.allclose(direct.f, reference.f, rtol=1e-6, atol=1e-6 * np.abs(reference.f).max())


def test_the_pool_counts_a_direct_problem_by_its_arrays():
    """problem_nbytes sees the pattern, the value maps and the loaded values (grows with m)
    and a pool of direct problems keeps to its byte budget."""
    sizes = []
    for n in (21, 81):
        lp = SparseProblem(n, 10.0 / (n - 1), 'cubic', 'p1', midpoints=True, closed=True,
                           step_penalty=True)
        low = (lp.affine.data0.nbytes + lp.affine.indices.nbytes
               + sum(W.data.nbytes for W in lp.affine.maps.values()))
        sizes.append(problem_nbytes(lp))
        assert sizes[-1] >= low
    assert 3.0 < sizes[1] / sizes[0] < 5.0       # about linear in the grid
    pool = ProblemPool(budget=int(2.5 * sizes[1]))
    held = [pool.acquire(81, 0.125, 'cubic', 'p1', direct=True, midpoints=True, closed=True,
                         step_penalty=True) for _ in range(4)]
    assert all(isinstance(p, SparseProblem) for p in held)
    for problem in held:
        pool.release(problem)
    assert pool.nbytes() <= pool.budget and len(pool) == 2
    again = pool.acquire(81, 0.125, 'cubic', 'p1', direct=True, midpoints=True, closed=True,
                         step_penalty=True)
    assert any(again is p for p in held[2:])       # a kept one, not a new one
