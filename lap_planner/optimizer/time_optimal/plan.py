"""P3: the shortest cycle of a part program at a given cutting force, the path speed and
phi planned together (docs/method.md, "P3"), verified and published like a P2 plan.

``plan_p3(robot, contour, options)``: first the path speed with phi held at the reference
(what a time-optimal parameterisation of a fixed joint path gives), then the path speed and
phi together from there (:mod:`.problem`); the result executes the program under its own
time law (:func:`.speed_law.with_speed`) and is checked at ``verify_rate`` with the full
model (:func:`lap_planner.verification.dense_check`).
"""
import time
from types import SimpleNamespace

import numpy as np

from ...constraints.actuator_forces import force_bounds, normalised_margin
from ...errors import ConfigError, PlanningError
from ...verification import dense_check, evaluate_dense, verify
from ..cancellation import PlanCancelled
from ..results import Iteration, PlanResult
from .grid import PathGrid
from .problem import optimise, split
from .dwells import ChainedTrajectory, HeldSpeed, dwell_spans
from .speed_law import PathSpeed, with_speed

MAX_DURATION = 120.0      # s under the program's own time law: P3 plans it in one piece


def check_request(contour, options):
    """Refuse what P3 cannot plan, by field."""
    if options.force is None or not options.force > 0:
        raise ConfigError('force', 'problem p3 needs a cutting force > 0 N (--force)')
    if getattr(contour, 'time_law', None) is None:
        raise ConfigError('contour', 'problem p3 plans part programs (G-code, APT or a job '
                          'file): this contour has a fixed timing')
    if options.method != 'default':
        raise ConfigError('method', 'problem p3 is planned by the default method only')


def plan_p3(robot, contour, options, progress=None, cancel=None, fixed_phi=False):
    """The P3 plan in one piece (:class:`PlanResult`, with ``contour`` the program as timed
    by it and ``cycle_time_s``). ``fixed_phi``: phi stays the reference (the bench's peer
    (b)). A program longer than ``MAX_DURATION`` is planned in windows instead
    (:mod:`.windowed`, dispatched by :func:`..planning.plan_job`)."""
    check_request(contour, options)
    start = time.perf_counter()
    log = []
    result = PlanResult(options=options, robot=robot.config.name, iterations=log)

    def record(**kw):
        it = Iteration(index=len(log) + 1, stage='p3', objective=kw['objective'], step=0.0,
                       max_violation_N=kw['excess'], accepted=kw['accepted'],
                       trust_radius=kw['trust_radius'],
                       seconds=time.perf_counter() - start, force=options.force)
        log.append(it)
        if progress is not None:
            progress(it)
        if cancel is not None and cancel():
            raise PlanCancelled('planning cancelled')
    try:
        spans = dwell_spans(contour.time_law)
        if spans is not None:
            return _plan_pieces(robot, contour, result, fixed_phi, spans, start, cancel, record)
        grid = PathGrid(robot, contour, options.segments, options.force)
        it, converged, fixed_phi = solve_on_grid(grid, contour, options, fixed_phi, cancel, record)
    except PlanCancelled as exc:
        result.error, result.cancelled = str(exc), True
        result.solve_time_s = time.perf_counter() - start
        return result
    except PlanningError as exc:
        result.error = str(exc)
        result.solve_time_s = time.perf_counter() - start
        return result
    result.converged = converged
    if not converged:
        result.error = f'p3 did not converge in {options.max_iterations} iterations'
    return finish(robot, grid, it, result, fixed_phi, start, cancel)


def _plan_pieces(robot, contour, result, fixed_phi, spans, start, cancel, record):
    """A program with dwells: every piece between dwelling vertices planned from rest to
    rest in turn (phi from where the piece before stopped), the tool held at each for its
    dwell (:mod:`.dwells`)."""
    options, (cuts, holds) = result.options, spans
    speeds, trajs, times, lower, upper, converged, phi0 = [], [], [], [], [], True, None
    for s0, s1 in zip(cuts[:-1], cuts[1:]):
        grid = PathGrid(robot, contour, options.segments, options.force, (s0, s1),
                        rest=(True, True))
        it, conv, fixed = solve_on_grid(grid, contour, options, fixed_phi, cancel, record,
                                        phi0=phi0)
        v = split(it.x, grid.n)
        speeds.append(PathSpeed(grid.s, v['b'], v['a']))
        trajs.append(PathTrajectory(grid, it.x, speeds[-1], fixed))
        phi0 = float(trajs[-1].of_sigma(grid.s[-1:])[0][0])
        t = speeds[-1].time_at(grid.s)
        t[0], t[-1] = 0.0, speeds[-1].duration
        times.append(t)
        lower.append(grid.bounds.lower)
        upper.append(grid.bounds.upper)
        converged &= conv
    speed = HeldSpeed(speeds, holds)
    t = np.concatenate([ti + t0 for ti, t0 in zip(times, speed.start)])
    lo, hi = np.concatenate(lower), np.concatenate(upper)
    if holds[0] > 0:
        t, lo, hi = np.r_[0.0, t], np.r_[lo[0], lo], np.r_[hi[0], hi]
    if holds[-1] > 0:
        t, lo, hi = np.r_[t, speed.duration], np.r_[lo, lo[-1]], np.r_[hi, hi[-1]]
    result.converged = converged
    if not converged:
        result.error = f'p3 did not converge in {options.max_iterations} iterations'
    return publish(robot, contour, speed, ChainedTrajectory(speed, trajs), t,
                   SimpleNamespace(lower=lo, upper=hi), result, start, cancel)


def solve_on_grid(grid, contour, options, fixed_phi, cancel, record, window=False,
                  phi0=None):
    """The reference-phi path speed, then (free phi) both together from it. Returns
    ``(iterate, converged, phi_fixed)``: the together plan, or the reference-phi one where
    that runs shorter (it is a point of the same problem, phi = the reference exactly,
    which the piecewise cubic phi only approximates; not for a ``window``, whose phi
    values its neighbours join). phi is held at the grid's start where it is at rest
    (``phi0``, else ``options.phi0`` or the reference) and, closed, at the program's end."""
    law, n = contour.time_law, grid.n
    t = law.time_at(grid.s)
    _, sd, sdd = law.sigma(t, order=2)
    jerk = contour.settings.max_jerk
    kw = dict(max_iterations=options.max_iterations, cancel=cancel, record=record)
    x0 = np.r_[np.zeros(3 * n), sd ** 2, sdd]
    ref, conv_ref = optimise(grid, x0, jerk, fixed=reference_rows(grid), **kw)
    if fixed_phi:
        return ref, conv_ref, True
    b = split(ref.x, n)
    if phi0 is None:
        phi0 = grid.reference[0] if options.phi0 is None else float(options.phi0)
    x1 = np.r_[grid.reference, grid.reference_p, grid.reference_r, b['b'], b['a']]
    closed = all(grid.ends_program) and contour.is_closed(grid.robot.config.tool_length)
    phi_end = phi0 + grid.reference[-1] - grid.reference[0] if closed else None
    phi0 = phi0 if grid.rest[0] else None
    both, conv = optimise(grid, x1, jerk, phi0=phi0, phi_end=phi_end, rho=1.0, **kw)
    if window:
        return both, conv, False
    if options.phi0 is None and _duration(grid, ref) < _duration(grid, both):
        return ref, conv_ref, True
    return both, conv, False


def _duration(grid, it):
    v = split(it.x, grid.n)
    return PathSpeed(grid.s, v['b'], v['a']).duration


def reference_rows(grid):
    """The reference phi and its sigma-derivatives at the rows (exact, not the cubic)."""
    phi, p, r = grid.unit.reference_phi(grid.row_s, grid.robot.home_rotation())
    shift = grid.reference[0] - phi[0]      # the branch of the grid's reference
    return {'phi': phi + shift, 'p': p, 'r': r}


class PathTrajectory:
    """``phi(t)`` of a P3 plan: ``Phi(sigma(t))`` by the chain rule, ``Phi`` the grid's
    piecewise cubic in sigma (or the exact reference); picklable."""

    def __init__(self, grid, x, speed, fixed):
        self.s, self.speed, self.fixed = grid.s, speed, fixed
        self.unit, self.home = grid.unit, grid.robot.home_rotation()
        self.shift = grid.reference[0] - grid.unit.reference_phi(
            grid.s[:1], self.home)[0][0]
        v = split(x, grid.n)
        self.phi, self.p, self.r = v['phi'], v['p'], v['r']

    def of_sigma(self, sigma):
        """``Phi, Phi', Phi''`` at ``sigma``."""
        if self.fixed:
            phi, p, r = self.unit.reference_phi(sigma, self.home)
            return phi + self.shift, p, r
        k = np.clip(np.searchsorted(self.s, sigma, side='right') - 1, 0, len(self.s) - 2)
        ds = self.s[k + 1] - self.s[k]
        u = sigma - self.s[k]
        r0, dr = self.r[k], (self.r[k + 1] - self.r[k]) / ds
        phi = self.phi[k] + self.p[k] * u + r0 * u * u / 2 + dr * u ** 3 / 6
        return phi, self.p[k] + r0 * u + dr * u * u / 2, r0 + dr * u

    def __call__(self, t, nu=0):
        sig, sd, sdd = self.speed.sigma(t, order=2)
        phi, p, r = self.of_sigma(sig)
        return (phi, p * sd, r * sd * sd + p * sdd)[nu]


class GivenForce:
    """``f(t)``: the plan's force on cutting moves, 0 elsewhere (picklable)."""

    def __init__(self, contour, force):
        self.contour, self.force = contour, force

    def __call__(self, t):
        return self.force * np.asarray(self.contour.cutting_mask(t), dtype=float)


def finish(robot, grid, it, result, fixed_phi, start, cancel):
    """The timed contour, the grid series and the dense verification of the plan."""
    v = split(it.x, grid.n)
    speed = PathSpeed(grid.s, v['b'], v['a'])
    traj = PathTrajectory(grid, it.x, speed, fixed_phi)
    t = speed.time_at(grid.s)
    t[0], t[-1] = 0.0, speed.duration
    return publish(robot, grid.contour, speed, traj, t, grid.bounds, result, start, cancel)


def publish(robot, contour, speed, traj, t, bounds, result, start, cancel):
    """``result`` filled from the plan's ``sigma(t)`` (``speed``) and ``phi(t)`` (``traj``):
    the timed contour, the grid series at times ``t``, the band ``bounds`` at them, and the
    dense verification."""
    opts = result.options
    timed = with_speed(contour, speed)
    force = GivenForce(timed, opts.force)
    ev = evaluate_dense(robot, timed, t, traj(t, 0), traj(t, 1), traj(t, 2), force(t))
    result.t, result.phi, result.phi_dot, result.phi_ddot = t, ev.phi, ev.phi_dot, ev.phi_ddot
    result.f, result.tau, result.q_dot = ev.f, ev.tau, ev.motion.q_dot
    result.q = ev.motion.pose.q if hasattr(ev.motion.pose, 'q') else None
    result.tau_lower, result.tau_upper = force_bounds(robot.config, ev.motion.q_dot)
    result.phi_lower, result.phi_upper = bounds.lower, bounds.upper
    result.margin = float(normalised_margin(ev.tau, ev.lower, ev.upper).min())
    result.interpolant, result.force_profile = traj, force
    result.cutting = np.asarray(timed.cutting_mask(t), dtype=bool)
    result.cutting_mask = timed.cutting_mask
    result.contour, result.cycle_time_s = timed, speed.duration
    check = dense_check(robot, timed, opts.verify_rate, traj, force,
                        cancel=None if cancel is None else _raiser(cancel))
    result.verification = verify(robot, check, t, ev.tau, ev.motion.q_dot,
                                 opts.max_violation_fraction)
    if not result.error and not result.verification.passed:
        result.error = 'verification failed: ' + result.verification.failure()
    result.solve_time_s = time.perf_counter() - start
    return result


def _raiser(cancel):
    def check():
        if cancel():
            raise PlanCancelled('planning cancelled')
    return check
