"""The optimizer: plans satisfy every constraint when checked independently, P2 is maximal,
P1 improves on its start, the given-force margin behaves, both methods converge."""
import numpy as np
import pytest

from lap_planner.constraints.actuator_forces import force_bounds
from lap_planner.constraints.kinematic_limits import kinematically_feasible
from lap_planner.dynamics import actuator_forces
from lap_planner.optimizer import PlanOptions, plan
from lap_planner.optimizer.map import energy_closure

M = 100


@pytest.fixture(scope='module')
def plans(robots, circle):
    cache = {}

    def get(robot, problem, method='default', segments=M, **kw):
        key = (robot, problem, method, segments, tuple(sorted(kw.items())))
        if key not in cache:
            cache[key] = plan(robots[robot], circle,
                              PlanOptions(problem=problem, method=method, segments=segments,
                                          **kw))
        return cache[key]
    return get


def _independent_check(robot, contour, result, rate=2000.0):
    """Recompute everything from phi(t) and f(t) alone with the nonlinear model."""
    t = np.linspace(0.0, contour.duration, int(contour.duration * rate) + 1)
    phi, phi_dot, phi_ddot, f = result.sample(t)
    if result.options.problem == 'margin':
        f = np.full_like(t, result.options.force)
    s = contour.sample(t, robot.config.tool_length)
    motion = robot.motion(s, phi, phi_dot, phi_ddot)
    tau = actuator_forces(robot, s, phi, phi_dot, phi_ddot, f, motion=motion)
    lower, upper = force_bounds(robot.config, motion.q_dot)
    excess = np.maximum(np.maximum(tau - upper, lower - tau), 0.0) / (upper - lower)
    ok, why = kinematically_feasible(robot, s, phi)
    return float(excess.max()), bool(ok.all()), f


@pytest.mark.slow
@pytest.mark.parametrize('robot_name,problem,extra', [
    ('stewart', 'p1', {}), ('stewart', 'p2', {}), ('stewart', 'margin', {'force': 150.0}),
    ('hexaglide', 'p1', {}), ('hexaglide', 'p2', {})])
def test_every_plan_meets_all_constraints_when_checked_independently(
        plans, robots, circle, robot_name, problem, extra):
    result = plans(robot_name, problem, **extra)
    assert result.success, result.error
    excess, kinematics_ok, f = _independent_check(robots[robot_name], circle, result)
    assert kinematics_ok
    assert excess <= 0.005
    assert np.all(f >= 0)
    # boundary conditions of the paper: phi(0) given, at rest at both ends
    assert result.phi_dot[0] == pytest.approx(0.0, abs=1e-9)
    assert result.phi_dot[-1] == pytest.approx(0.0, abs=1e-9)
    assert result.phi_ddot[-1] == pytest.approx(0.0, abs=1e-9)


def test_p1_does_not_fall_below_its_initial_trajectory(plans):
    for name in ('stewart', 'hexaglide'):
        result = plans(name, 'p1')
        initial = np.clip(result.initial['f_max'], 0.0, None)
        assert result.f_min >= initial.min() - 1e-6
        assert np.mean(result.f) >= np.mean(np.minimum(initial, result.f.max())) - 1.0


@pytest.mark.slow
def test_p2_force_is_maximal_and_direct_equals_bisection(plans, robots, circle):
    direct = plans('stewart', 'p2')
    bisection = plans('stewart', 'p2', p2_search='bisection')
    assert direct.success and bisection.success
    assert bisection.f_const == pytest.approx(direct.f_const, abs=0.5)
    over = plan(robots['stewart'], circle, PlanOptions(problem='margin', segments=M,
                                                       force=direct.f_const * 1.01))
    assert over.margin < 0 and not over.success
    # the contour is feasible without cutting, so the explanation says a smaller force helps
    assert over.explanation['feasible_at_zero_force'] is True
    assert 'a smaller force would help' in over.explanation['message']


@pytest.mark.slow
def test_margin_is_positive_below_p2_force_falls_with_force_and_vanishes_at_it(plans):
    f2 = plans('stewart', 'p2').f_const
    margins = [plans('stewart', 'margin', force=round(frac * f2, 6)).margin
               for frac in (0.3, 0.7, 1.0)]
    assert margins[0] > margins[1] > margins[2] > -2e-3
    assert margins[2] < 0.01


@pytest.mark.slow
def test_both_methods_converge_and_the_default_needs_fewer_iterations(plans):
    for name in ('stewart', 'hexaglide'):
        paper = plans(name, 'p1', method='paper', segments=50)
        default = plans(name, 'p1', method='default', segments=50)
        assert paper.converged and default.converged
        assert len(default.iterations) <= len(paper.iterations)
        assert default.f_min >= paper.f_min - 1.0


@pytest.mark.slow
def test_energy_closure_shrinks_with_the_number_of_segments(robots, circle):
    closure = energy_closure(robots['stewart'], circle, PlanOptions(problem='p1'),
                             segments=(25, 50, 100))
    grid = [abs(w) for _, w, _ in closure]
    assert grid[0] > grid[1] > grid[2]
    dense = [abs(d) for _, _, d in closure]
    assert max(dense) < 1e-4       # the executed trajectory balances energy exactly


@pytest.mark.slow
def test_drives_too_weak_for_gravity_yield_an_explanation(robots, circle):
    import copy

    from lap_planner.robots import make_robot
    weak = copy.deepcopy(robots['stewart'].config)
    object.__setattr__(weak, 'force_limit', np.full(6, 5.0))
    result = plan(make_robot(weak), circle, PlanOptions(problem='p2', segments=40))
    assert not result.success
    facts = result.explanation
    assert facts['constraint'] == 'actuator_force' and 1 <= facts['actuator'] <= 6
    assert facts['feasible_at_zero_force'] is False
    assert 'a smaller force will not help' in facts['message'] or \
        'even without cutting' in facts['message']


@pytest.mark.slow
def test_force_rate_limit_bounds_every_actuator_force_change(plans):
    free = plans('stewart', 'margin', force=120.0)
    # 0.85 of the free plan's steepest force change (near the contour's end, where the
    # platform decelerates); 0.8 is infeasible from the initial trajectory (measured)
    rate = 0.85 * float(np.max(np.abs(np.diff(free.tau, axis=0)))) / (free.t[1] - free.t[0])
    limited = plans('stewart', 'margin', force=120.0, force_rate=rate)
    assert limited.success, limited.error
    slope = np.abs(np.diff(limited.tau, axis=0)) / np.diff(limited.t)[:, None]
    assert slope.max() <= rate * 1.02
    assert limited.margin <= free.margin + 1e-6


@pytest.mark.slow
def test_violations_between_collocation_points_are_refined_away(robots, circle):
    """On a coarse grid the Stewart P1 plan first violates a bound between collocation points
    by about the 0.5 % limit (0.504 % of the range when written, 0.494 % now, measured);
    refinement adds points there, to 0.10 %."""
    result = plan(robots['stewart'], circle, PlanOptions(problem='p1', segments=50))
    assert result.refined_points > 0
    assert result.success and result.verification.dense.fraction < 0.0025


@pytest.mark.slow
def test_the_same_request_gives_the_same_plan_whatever_was_planned_before(robots, circle):
    """Compiled problems are reused across plans (pool.POOL); their solver state is
    not, so a plan does not depend on the plans before it."""
    opts = PlanOptions(problem='p2', segments=40)
    first = plan(robots['stewart'], circle, opts)
    plan(robots['stewart'], circle, PlanOptions(problem='margin', segments=40, force=100.0))
    again = plan(robots['stewart'], circle, opts)
    assert first.success and again.success
    assert np.array_equal(first.phi, again.phi) and first.f_const == again.f_const


@pytest.mark.slow
def test_a_plan_leaves_its_compiled_problems_for_the_next_plan_of_that_size(robots, circle):
    from lap_planner.optimizer.pool import POOL
    plan(robots['hexaglide'], circle, PlanOptions(problem='p2', segments=30))
    kinds = {key[3] for key, _ in POOL._idle if key[0] == 31}
    assert {'p2_force', 'p2_distribution'} <= kinds
    idle = [p for _, p in POOL._idle]
    problem = POOL.acquire(31, circle.duration / 30, 'cubic', 'p2_force', direct=True,
                           condensed=False, trust_region=True, step_penalty=True,
                           force_rate=None, midpoints=True, closed=True, extra=None)
    assert any(problem is p for p in idle)        # the built problem, not a new one
    POOL.release(problem)


@pytest.mark.parametrize('field,value', [
    ('step_penalty', -1e-3), ('step_penalty', float('nan')), ('lp_solver', 'gurobi'),
    ('qp_solver', None), ('segments', 3), ('trust_region', 0.0)])
def test_bad_options_are_refused_naming_the_field(field, value):
    from lap_planner.errors import ConfigError
    with pytest.raises(ConfigError) as err:
        PlanOptions(**{field: value})
    assert field in str(err.value)


def test_p2_force_distribution_stage_improves_the_distribution(plans):
    """The QP stage moves the plan (its merit is the QP's own objective, jerk term included;
    without it every step had looked worse than predicted and the stage did nothing)."""
    for name in ('stewart', 'hexaglide'):
        stage = [it for it in plans(name, 'p2').iterations if it.stage == 'p2_distribution']
        accepted = [it.objective for it in stage if it.accepted]
        assert accepted, name
        assert accepted[-1] < accepted[0] or len(accepted) == 1
        assert all(b <= a + 1e-12 for a, b in zip(accepted, accepted[1:]))


@pytest.mark.slow
def test_step_penalty_leaves_p2_force_where_the_unpenalised_iteration_ends(plans):
    """The L1 step penalty speeds the LPs up without moving the optimum: P2's force with and
    without it agree within 0.1 N (both backed off 1e-4 before the QP stage). On the coarse
    grid m = 50 the penalised iteration can take more LPs (7 against 5): not a claim there."""
    penalised = plans('stewart', 'p2')
    plain = plans('stewart', 'p2', step_penalty=0.0)
    assert penalised.success and plain.success
    assert penalised.f_const == pytest.approx(plain.f_const, abs=0.1)
    lp_its = [len([it for it in r.iterations if it.stage == 'p2_force'])
              for r in (penalised, plain)]
    assert lp_its[0] <= lp_its[1]


@pytest.mark.slow
def test_a_cutter_location_copy_of_the_paper_circle_plans_like_the_circle(plans, robots,
                                                                          circle):
    """CL data (what a CAM system or a ROS Path gives) carry no preferred rotation about the
    axis; the reference keeps the platform nearest its home orientation, which for the circle
    is the paper's -theta, so the same machining task gives the same plan."""
    from lap_planner.contours.loading import parse_contour
    robot = robots['stewart']
    t = np.linspace(0.0, circle.duration, 201)
    s = circle.sample(t, robot.config.tool_length)
    copy = parse_contour({'type': 'cutter_location', 'reference': 'platform',
                          't': t.tolist(), 'positions': s.P.tolist(), 'axes': s.w.tolist()})
    assert copy.is_closed(robot.config.tool_length)
    result = plan(robot, copy, PlanOptions(problem='p2', segments=M))
    assert result.success
    assert result.f_const == pytest.approx(plans('stewart', 'p2').f_const, abs=0.05)
    ends = result.sample(np.array([0.0, copy.duration]))[0]
    R = copy.sample(np.array([0.0, copy.duration]), robot.config.tool_length).R0
    from lap_planner.geometry import rot_z
    np.testing.assert_allclose(R[0] @ rot_z(ends[0]), R[1] @ rot_z(ends[1]), atol=1e-6)
