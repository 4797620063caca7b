"""The method of approximate programming (MAP): iterated LP/QP on the linearised dynamics.

``plan(robot, contour, options)`` runs P1, P2 or the given-force margin problem, verifies
the result with the full nonlinear model and returns a :class:`PlanResult`. Nothing here
knows about ROS. The data flow (docs/architecture.md):

contour -> grid samples -> phi band (:mod:`.context`) -> initial trajectory
(:mod:`.discretisation`) -> the problem's stages (:mod:`.drivers`, each a MAP loop of
:mod:`.iteration` on an LP/QP of :mod:`.formulations`, scored by :mod:`.evaluation`) ->
refinement -> dense verification (:mod:`..verification`) -> :class:`PlanResult`.
"""
import time
from dataclasses import replace

import numpy as np

from ..constraints.actuator_forces import normalised_margin
from ..errors import PlanningError
from ..verification import verify
from .cancellation import PlanCancelled
from .context import PlanContext
from .discretisation import initial_trajectory, interpolate
from .drivers import refine, solve_problem
from .evaluation import Evaluator, work_done
from .options import PlanOptions
from .results import PlanResult, State


def plan(robot, contour, options=None, progress=None, cancel=None, boundary=None,
         settings=None, seed=None):
    """Plan ``phi(t)`` and the feed-forward forces for ``contour`` on ``robot``.

    ``progress(iteration)`` is called after every iteration; ``cancel()`` is polled (at
    least every 0.5 s) and a true answer ends the plan with ``error = 'planning
    cancelled'`` and ``cancelled = True``. ``boundary`` (:class:`Boundary`) sets the start
    and end state of ``phi``; the default is the paper's (and a closed contour's).
    ``settings`` (:class:`.settings.OptimizerSettings`): how the optimizer works (screening,
    solver settings, rules, experiments; default :data:`.settings.DEFAULT`). The result's
    ``solves`` and ``screens`` say what its LP/QP solves did. ``seed``
    (:class:`.context.Seed`): set-up made elsewhere (a windowed plan's band).

    Invalid input raises :class:`ConfigError`; a plan that cannot be made (infeasible, not
    converged, failed verification) comes back with ``success = False`` and ``error`` (and
    ``explanation`` for infeasibility) set.
    """
    options = options or PlanOptions()
    if options.problem == 'p3':
        from .time_optimal.plan import plan_p3
        return plan_p3(robot, contour, options, progress, cancel)
    start = time.perf_counter()
    ctx = None
    try:
        ctx = PlanContext(robot, contour, options, progress, cancel, boundary, settings, seed)
        return _plan(ctx)
    except PlanCancelled as exc:      # before the iterations or in the verification
        return PlanResult(options=options, robot=robot.config.name,
                          iterations=[] if ctx is None else ctx.log, error=str(exc),
                          cancelled=True, solve_time_s=time.perf_counter() - start,
                          solves=[] if ctx is None else ctx.solves,
                          screens=[] if ctx is None else ctx.screens,
                          evaluations={} if ctx is None else ctx.evaluations)
    finally:
        if ctx is not None:
            ctx.release()


def _plan(ctx):
    options, bc = ctx.options, ctx.boundary
    result = PlanResult(options=options, robot=ctx.robot.config.name, iterations=ctx.log,
                        solves=ctx.solves, screens=ctx.screens, evaluations=ctx.evaluations)
    result.t, result.phi_lower, result.phi_upper = (ctx.samples.t, ctx.bounds.lower,
                                                    ctx.bounds.upper)
    result.cutting, result.cutting_mask = ctx.cutting, getattr(ctx.contour, 'cutting_mask',
                                                               None)
    ev = Evaluator(ctx)
    try:
        phi, phid, phidd = initial_trajectory(
            ctx.reference, ctx.bounds.lower, ctx.bounds.upper, ctx.h, options.scheme,
            ctx.phi0, phi_end=ctx.phi_end, phi_dot0=bc.phi_dot0, phi_ddot0=bc.phi_ddot0,
            phi_dot_end=bc.phi_dot_end, phi_ddot_end=bc.phi_ddot_end, cancel=ctx.cancel)
    except PlanningError as exc:
        result.error = f'initial trajectory: {exc}'
        return _finish(ctx, ev, result, None)
    state = State(phi, phid, phidd, ctx.given_force() if options.problem == 'margin'
                  else np.zeros(ctx.n))
    result.initial = {'phi': phi, 'f_max': ev.exact(state).f_max[:ctx.n].copy()}
    try:
        state, converged, status = solve_problem(ctx, ev, result, state)
        if converged and ctx.midpoints and not (options.problem == 'p2'
                                                and options.search == 'bisection'):
            state, converged = refine(ctx, ev, result, state)
            result.refined_points = (0 if ctx.extra is None
                                     else len(ctx.extra[0]) - ctx.switch_points)
    except PlanCancelled as exc:
        result.error, result.cancelled = str(exc), True
        return _finish(ctx, ev, result, None)
    except PlanningError as exc:
        result.error = str(exc)
        return _finish(ctx, ev, result, None)
    if converged and not any(it.accepted and it.step > options.tolerance
                             for it in result.iterations):
        # a loop that ends at the initial trajectory converged on nothing (a trust radius or
        # a tolerance that stopped it before it moved): never reported as converged
        converged = False
        result.error = ('no accepted step left the initial trajectory: not converged (a '
                        'trust radius or tolerance that stops the loop before it moves?)')
    result.converged = converged
    if not converged and not result.error:
        result.error = f'did not converge ({status}) in {options.max_iterations} iterations'
    return _finish(ctx, ev, result, state)


def _finish(ctx, ev, result, state):
    """The result's series, verification and work from the final ``state`` (None: none)."""
    opts = ctx.options
    result.solve_time_s = time.perf_counter() - ctx.start
    if state is None:
        return result
    robot, samples, n = ctx.robot, ctx.samples, ctx.n
    ex = ev.exact(state)
    result.phi, result.phi_dot, result.phi_ddot, result.f = (state.phi, state.phi_dot,
                                                             state.phi_ddot, state.f)
    result.tau, result.q, result.q_dot = ex.tau[:n], ex.q[:n], ex.q_dot[:n]
    result.tau_lower, result.tau_upper = ex.lower[:n], ex.upper[:n]
    if opts.problem == 'margin' and result.margin is None:
        result.margin = float(normalised_margin(ex.tau, ex.lower, ex.upper).min())
    result.interpolant = interpolate(samples.t, state.phi, state.phi_dot, opts.scheme)
    if opts.problem == 'margin':
        result.force_profile = ctx.given_force
    elif ctx.cutting is not None:
        result.force_profile = ctx.step_force(state.f)    # the published force is the step
    check, _, dense_work = ev.dense(state)
    result.verification = verify(robot, check, samples.t, result.tau, result.q_dot,
                                 opts.max_violation_fraction)
    result.work = work_done(robot, samples, state, result.tau, result.q_dot)
    result.work['dense_total_J'] = dense_work['total_J']
    if not result.error and not result.verification.passed:
        result.error = 'verification failed: ' + result.verification.failure()
    result.solve_time_s = time.perf_counter() - ctx.start
    return result


def energy_closure(robot, contour, options, segments=(25, 50, 100, 200), progress=None,
                   on_plan=None):
    """Total work of actuators and cutting force (J) of the same plan at several grid sizes:
    on a closed contour it should vanish, and the residual shows the discretisation error
    (the paper's Fig. 15). Returns ``[(m, grid_total_J, dense_total_J), ...]``: the first
    from the grid values (the paper's measure), the second from the interpolated trajectory
    at the verification rate (what the controllers execute). ``on_plan(i, count, m)`` is
    called before each plan, ``progress`` is each plan's iteration callback."""
    out = []
    for i, m in enumerate(segments, 1):
        if on_plan is not None:
            on_plan(i, len(segments), m)
        res = plan(robot, contour, replace(options, segments=int(m)), progress=progress)
        if res.work is not None:
            out.append((int(m), res.work['total_J'], res.work['dense_total_J']))
    return out
