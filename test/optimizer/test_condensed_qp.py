"""P2's force-distribution QP condensed onto the trajectory (no ``g`` variables,
condensed_qp.Distribution) against the uncondensed form (``g_variables=True``, what the
cvxpy formulation also solves): the same objective and force rows at any point, the same
exact optimum and predicted objective, in-place re-solves with the new P, the other
back-ends, and whole plans."""
import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

from lap_planner.optimizer import PlanOptions, plan
from lap_planner.optimizer.evaluation import Evaluator
from lap_planner.optimizer.iteration import _load
from lap_planner.optimizer.results import State
from lap_planner.optimizer.settings import Formulation, OptimizerSettings, SolverSettings
from lap_planner.optimizer.solverwrapper import solve
from lap_planner.optimizer.sparse_problems import SparseProblem
from test_sparse_problems import _context, initial

KIND = 'p2_distribution'
RADIUS = 0.3        # the trust region (rad/s^2): the QPs' steps reach it
# (robot, force_rate, sub-points, plan set-up)
SETUPS = [
    ('stewart', None, False, {}),
    ('stewart', 2000.0, False, {'boundary': 'given'}),
    ('stewart', None, True, {'masked': True}),
    ('hexaglide', None, False, {'boundary': 'free'}),
]


def _ids(setup):
    robot, rate, extra, plan_setup = setup
    return '-'.join([robot] + (['force_rate'] if rate else []) + (['extra'] if extra else [])
                    + [f'{k}={v}' for k, v in plan_setup.items()])


def _loaded(robots, circle, setup, wobble=0.0, problems=None):
    """Both forms of the QP (or ``problems``) with the same iteration's data; the state is
    the initial trajectory (moved by ``wobble`` rad)."""
    name, rate, extra, plan_setup = setup
    ctx = _context(robots[name], circle, plan_setup, rate)
    if extra:
        ctx.add_subpoints([(3, 0.25), (8, 0.8), (11, 0.1)])
    bc = ctx.boundary
    phi, phid, phidd = initial(ctx)
    phi = phi + wobble * np.sin(ctx.samples.t)
    state = State(phi, phid, phidd, ctx.on_cutting(np.full(ctx.n, 100.0)))
    ev = Evaluator(ctx)
    options = dict(trust_region=True, force_rate=rate, midpoints=True,
                   closed=ctx.phi_end is not None, extra=ctx.extra)
    if plan_setup.get('boundary'):
        options['boundary'] = tuple(sorted(bc.modes().items()))
    if problems is None:
        problems = [SparseProblem(ctx.n, ctx.h, 'cubic', KIND, g_variables=g_variables,
                                  **options) for g_variables in (True, False)]
    for lp in problems:
        _load(ctx, ev, lp, state, True, RADIUS, 2.0, ctx.phi0)
    return ctx, problems, state


def _exact(lp):
    """Solve the loaded data with Clarabel at 1e-12 (the QP's exact optimum) and load it."""
    P, q, A, b, n_eq = lp.data()
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    settings.tol_ktratio = 1e-10
    out = clarabel.DefaultSolver(P, q, A, b, [clarabel.ZeroConeT(n_eq),
                                              clarabel.NonnegativeConeT(len(b) - n_eq)],
                                 settings).solve()
    assert str(out.status) == 'Solved'
    lp.load_solution(np.array(out.x), 'optimal', lp.sign * out.obj_val, out.solve_time)


@pytest.mark.parametrize('setup', SETUPS, ids=[_ids(s) for s in SETUPS])
def test_the_condensed_objective_and_force_rows_are_the_uncondensed_ones(robots, circle,
                                                                         setup):
    """At any trajectory: the condensed objective (P, q and the constant, scaled, about the
    origin) equals the uncondensed (1/R) sum g^2 + jerk term with g from its equality rows,
    and the condensed |g| <= 1 rows have the uncondensed bound rows' values."""
    ctx, (full, condensed), _ = _loaded(robots, circle, setup)
    # no g, and no move: the condensed QP bounds phi_ddot - ref directly
    assert condensed.cols.keys() == full.cols.keys() - {'g', 'move'}
    n, g0 = ctx.n, full.cols['g']
    P, q, A, b, n_eq = full.data()
    Pc, qc, Ac, bc, n_eq_c = condensed.data()
    assert Pc.format == 'csc' and sp.tril(Pc, -1).nnz == 0
    assert n_eq_c == n_eq - 6 * full.rows and Ac.shape[1] == full.columns - 6 * full.rows - n
    rows = A.tocsr()
    g_rows = np.unique(rows[:n_eq, g0:].tocoo().row)
    assert len(g_rows) == 6 * full.rows
    rng = np.random.default_rng(3)
    P_sym = (Pc + sp.triu(Pc, 1).T).tocsr()
    for _ in range(3):
        x = np.zeros(full.columns)
        x[:3 * n] = condensed.origin[:3 * n] + 0.3 * rng.standard_normal(3 * n)
        x[3 * n:4 * n] = np.abs(rng.standard_normal(n))             # move
        # g from the equality rows g - (B phi_ddot + ... + K) = 0
        x[g0:] = b[g_rows] - rows[g_rows, :g0] @ x[:g0]
        assert np.allclose(rows[g_rows] @ x, b[g_rows], rtol=0, atol=1e-12)
        uncondensed = 0.5 * x @ (full.structure.P_full @ x)
        xc = np.zeros(condensed.columns)
        for name, start in condensed.cols.items():
            size = condensed.sizes[name]
            xc[start:start + size] = x[full.cols[name]:full.cols[name] + size]
        y = xc - condensed.origin
        solver = (0.5 * y @ (P_sym @ y) + qc @ y) / condensed.scale + condensed.offset
        assert solver == pytest.approx(uncondensed, rel=1e-11)
        full.load_solution(x, 'optimal', np.nan, 0.0)
        condensed.load_solution(y, 'optimal', np.nan, 0.0)
        assert condensed.objective_value() == pytest.approx(full.objective_value(), rel=1e-12)
        # the force rows: g - 1 <= 0 and -g - 1 <= 0 in both (the condensed: in x - origin)
        slack = (b - A @ x)[full.force_rows + n_eq]
        slack_c = (bc - Ac @ y)[condensed.force_rows + n_eq_c]
        assert np.allclose(np.sort(slack_c), np.sort(slack), rtol=0, atol=1e-11)


@pytest.mark.parametrize('setup', SETUPS, ids=[_ids(s) for s in SETUPS])
def test_the_condensed_qp_has_the_uncondensed_optimum(robots, circle, setup):
    """The exact optima (both solved at 1e-12) agree to 1e-7, and so do the predicted
    objectives; at the wrapper's tolerances the value and the prediction agree to 1e-7 and
    the condensed phi_ddot is within 1e-5 of the exact optimum (the QP is flat in it)."""
    _, (full, condensed), state = _loaded(robots, circle, setup)
    exact = []
    for lp in (full, condensed):
        _exact(lp)
        exact.append((lp.solution(), lp.objective_value(), lp.value))
    (sol, predicted, value), (sol_c, predicted_c, value_c) = exact
    assert sol[3] is None and sol_c[3] is None
    # the step reaches the trust region (bounded by move in one, directly in the other)
    assert np.abs(sol_c[2] - state.phi_ddot).max() == pytest.approx(RADIUS, abs=1e-8)
    for a, b in zip(sol[:3], sol_c[:3]):
        assert np.abs(a - b).max() <= 1e-7 * max(1.0, np.abs(a).max())
    assert predicted_c == pytest.approx(predicted, rel=1e-10)
    assert value_c == pytest.approx(value, rel=1e-8)
    assert value_c == pytest.approx(predicted_c, rel=1e-8)
    for lp in (full, condensed):
        res = solve(lp, 'clarabel')
        assert res.status == 'optimal'
    assert condensed.value == pytest.approx(full.value, rel=1e-7)
    assert condensed.objective_value() == pytest.approx(full.objective_value(), rel=1e-7)
    assert condensed.objective_value() == pytest.approx(predicted, rel=1e-7)
    phi_ddot = condensed.solution()[2]
    assert np.abs(phi_ddot - sol[2]).max() <= 1e-5 * max(1.0, np.abs(sol[2]).max())


@pytest.mark.slow
def test_re_solves_update_p_in_place_and_match_a_new_problem(robots, circle):
    """P's values change with the data: the kept Clarabel solver, updated in place, gives the
    optimum a newly built problem gives."""
    _, (_, kept), _ = _loaded(robots, circle, SETUPS[0])
    assert solve(kept, 'clarabel').ok
    first, pattern = kept.solvers()['clarabel'], kept.data()[0]
    values = []
    for wobble in (0.02, 0.04):
        _, (_, fresh), _ = _loaded(robots, circle, SETUPS[0], wobble)
        _loaded(robots, circle, SETUPS[0], wobble, problems=[kept])
        P = kept.data()[0]
        assert np.array_equal(P.indices, pattern.indices)
        assert np.array_equal(P.indptr, pattern.indptr)
        assert not np.allclose(P.data, pattern.data, rtol=1e-3, atol=0)    # new values
        a, b = solve(kept, 'clarabel'), solve(fresh, 'clarabel')
        assert kept.solvers()['clarabel'] is first      # updated, not rebuilt
        # the wrapper keeps the answer in the solver's variables (its screening guess)
        assert np.allclose(kept.solver_variables(kept.x), kept.solvers()['screen'], rtol=0,
                           atol=1e-12)
        assert a.ok and b.ok
        assert a.value == pytest.approx(b.value, rel=1e-8)
        assert np.abs(kept.solution()[2] - fresh.solution()[2]).max() <= 1e-4
        values.append(a.value)
    assert values[0] != pytest.approx(values[1], rel=1e-4)


@pytest.mark.parametrize('backend', ['highs', 'osqp'])
def test_highs_and_osqp_solve_the_condensed_qp(robots, circle, backend):
    _, (_, condensed), _ = _loaded(robots, circle, SETUPS[2])
    values = []
    for name in ('clarabel', backend):
        res = solve(condensed, name)
        assert res.ok, res.status
        values.append((res.value, condensed.objective_value()))
    assert values[1][0] == pytest.approx(values[0][0], rel=1e-6)
    assert values[1][1] == pytest.approx(values[0][1], rel=1e-6)


def _plan(robot, circle, options, g_variables):
    return plan(robot, circle, options, settings=OptimizerSettings(
        formulation=Formulation(g_variables=g_variables)))


@pytest.mark.slow
@pytest.mark.parametrize('robot_name', ['stewart', 'hexaglide'])
def test_whole_plans_with_the_condensed_qp_give_the_uncondensed_forces(
        robots, circle, robot_name):
    """m = 100: the distribution QP is screened (its force rows exceed SCREEN_MIN_ROWS). The
    force stage is untouched (the same force); the distribution stage's objectives agree to
    1e-7 and its forces to 1e-5 of the largest: the QPs' phi_ddot is known to the solver's
    tolerance only (measured: 3e-6 here, 1e-7 at m = 40, 200, 400; the uncondensed plan is
    itself 1.8e-6 from the plan with exactly solved QPs at m = 40)."""
    options = PlanOptions(problem='p2', segments=100)
    full, condensed = (_plan(robots[robot_name], circle, options, g)
                       for g in (True, False))
    assert full.success and condensed.success, (full.error, condensed.error)
    assert condensed.verification.passed
    assert condensed.f_const == pytest.approx(full.f_const, rel=1e-12)
    assert len(condensed.iterations) == len(full.iterations)
    for a, b in zip(full.iterations, condensed.iterations):
        assert a.stage == b.stage and a.accepted == b.accepted
        assert b.objective == pytest.approx(a.objective, rel=1e-7)
    assert np.allclose(condensed.tau, full.tau, rtol=0, atol=1e-5 * np.abs(full.tau).max())


@pytest.mark.slow
def test_a_plan_with_highs_for_the_condensed_qp(robots, circle):
    """HiGHS's QP solver on the condensed QPs of a whole plan (m = 20, with sub-points added
    by the verification): with the whole first iterate as the origin it cycled on one of them
    (11 million QP iterations, 90 s); each now takes at most a few hundred."""
    events = []
    heard = OptimizerSettings(solver=SolverSettings(listener=events.append))
    options = dict(problem='p2', segments=20)
    highs = plan(robots['stewart'], circle, PlanOptions(qp_solver='highs', **options),
                 settings=heard)
    counts = [e.iterations for e in events if e.backend == 'highs' and e.kind == KIND]
    reference = plan(robots['stewart'], circle, PlanOptions(**options))
    assert highs.success and highs.verification.passed, highs.error
    assert len(counts) >= 3 and max(counts) < 2000, counts
    assert highs.f_const == pytest.approx(reference.f_const, rel=1e-6)
    assert len(highs.iterations) == len(reference.iterations)
    assert highs.iterations[-1].objective == pytest.approx(reference.iterations[-1].objective,
                                                           rel=1e-6)
