"""The method of approximate programming (MAP): iterated LP/QP on the linearised dynamics.

``plan(robot, contour, options)`` runs P1, P2 or the given-force margin problem, verifies
the result with the full nonlinear model and returns a :class:`PlanResult`. Nothing here
knows about ROS.

Each iteration linearises Eq. 25 about the iterate (Eq. 32), solves one LP/QP built once
(``formulations.LinearisedProblem``) and then evaluates the candidate exactly:

the true merit (objective minus a penalty on the exact bound violation) is compared with the
LP/QP's prediction; poor steps are rejected and the move limit (trust region) on
``phi_ddot`` shrinks, good ones may grow it. The first step is unlimited, as in the paper's
Algorithms 1-2; the paper's method is kept otherwise as published (Euler, condensed, frozen
speed bounds, the LP's own force), while the default method also projects a candidate's
P1/P2 force onto the largest one its trajectory allows exactly, so accepted iterates are
feasible, prices the LP step (``PlanOptions.step_penalty``: an L1 proximal term, so a
one-number objective does not move every point to the trust-region edge) and backtracks once
along a rejected step before it shrinks the radius.
"""
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..constraints.actuator_forces import (force_bounds, normalised_excess, normalised_margin,
                                           pointwise_max_force)
from ..constraints.phi_bounds import check_workspace, phi_bounds
from ..dynamics import (Linearisation, actuator_forces, cutting_force_coefficient,
                        cutting_wrench, linearise, spindle_motor_power)
from ..errors import PlanningError
from ..verification import dense_check, verify
from ..contours import MotionSamples
from .boundary import DEFAULT_MODES, Boundary
from .cancellation import PlanCancelled
from .discretisation import initial_trajectory, interpolate
from .formulations import POOL, SMOOTHING, collocation_maps, subpoints
from .options import PlanOptions
from .solverwrapper import solve

PENALTY = 1e3      # merit penalty per unit of normalised bound violation
VIOLATION_TOL = 1e-6   # normalised bound violation treated as zero (solver accuracy)
REFINE_AT = 0.5       # refine where the dense violation exceeds this share of the limit
REFINE_ROUNDS = 3
BAND_MARGIN = 0.005   # rad kept from the edges of the phi band
# Converged when the LP/QP predicts less relative gain than FLAT: the objectives are flat in
# phi_ddot (A4 is small), so max |delta phi_ddot| alone may never fall below the tolerance.
FLAT = 1e-4
# the same for P2's force distribution, a secondary objective: going on to 1e-4 cost 7 more
# QPs (Stewart, m = 200) for 0.1 % lower RMS actuator load (measured)
FLAT_QP = 3e-4
# rad/s^2, the first trust radius of the distribution QP after the direct P2-force LP: it
# starts where the critical bound is pinned, and an unlimited first step there was always
# rejected (measured, both robots)
QP_TRUST_START = 0.5
LINE_SEARCH = 0.25  # the fraction of a rejected step tried before the radius shrinks
# collocation points linearised per call: bounds the time between two polls of cancel()
# (bench/cancel_latency.py) and the linearisation's temporaries
LINEARISE_POINTS = 1000


@dataclass
class State:
    phi: np.ndarray
    phi_dot: np.ndarray
    phi_ddot: np.ndarray
    f: np.ndarray


@dataclass
class Iteration:
    """One MAP iteration, as reported to the user."""

    index: int
    stage: str            # p1 | p2_force | p2_distribution | margin | phase1 | bisection
    objective: float      # the stage's objective at the new iterate (exact)
    step: float           # max |delta phi_ddot|, rad/s^2
    max_violation_N: float
    accepted: bool
    trust_radius: float
    seconds: float
    force: float = float('nan')   # the (constant or minimum) cutting force, N

    def as_dict(self):
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in self.__dict__.items()}


@dataclass
class Exact:
    """The exact (nonlinear) evaluation of a trajectory on the grid."""

    tau: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    f_max: np.ndarray       # pointwise maximum cutting force, N (-inf: infeasible at f = 0)
    violation: np.ndarray   # (N, 6) normalised excess over the bounds
    R: np.ndarray
    tau0: np.ndarray        # tau at f = 0; tau = tau0 + a1 f (Eq. 25: affine in f)
    a1: np.ndarray

    def with_force(self, f):
        """The same trajectory evaluated with another cutting force ``f`` (N,)."""
        tau = self.tau0 + self.a1 * np.asarray(f)[:, None]
        viol = normalised_excess(tau, self.lower, self.upper)
        return replace(self, tau=tau, violation=viol)


@dataclass
class PlanResult:
    """A plan and everything known about it. ``success`` only if converged and verified."""

    options: PlanOptions
    robot: str
    converged: bool = False
    iterations: list = field(default_factory=list)
    t: np.ndarray = None
    phi: np.ndarray = None
    phi_dot: np.ndarray = None
    phi_ddot: np.ndarray = None
    f: np.ndarray = None
    tau: np.ndarray = None
    q: np.ndarray = None
    q_dot: np.ndarray = None
    tau_lower: np.ndarray = None
    tau_upper: np.ndarray = None
    phi_lower: np.ndarray = None
    phi_upper: np.ndarray = None
    initial: dict = None
    f_const: float = None
    margin: float = None
    verification: object = None
    work: dict = None
    solve_time_s: float = 0.0
    error: str = ''
    explanation: dict = None
    interpolant: object = None
    refined_points: int = 0       # collocation points added by verification-driven refinement
    force_profile: object = None  # the given force f(t) of the margin problem
    cutting: np.ndarray = None    # (n,) bool: the grid points that cut (None: all)
    cutting_mask: object = None   # the contour's cutting_mask(t), None: all cutting
    cancelled: bool = False       # ended by the caller's cancel()

    @property
    def success(self):
        return (self.converged and not self.error and self.verification is not None
                and self.verification.passed)

    def _cutting_f(self):
        """The grid force on the cutting points."""
        return self.f if self.cutting is None else self.f[self.cutting]

    @property
    def f_min(self):
        return None if self.f is None else float(np.min(self._cutting_f()))

    @property
    def f_max(self):
        return None if self.f is None else float(np.max(self._cutting_f()))

    @property
    def objective(self):
        if self.f is None:
            return None
        if self.options.problem == 'p1':
            return float(np.mean(self._cutting_f()))
        if self.options.problem == 'p2':
            return self.f_const
        return self.margin

    @property
    def max_violation_N(self):
        return None if self.verification is None else self.verification.dense.newtons

    def summary(self):
        """The JSON summary (scalars) shared by the CLI and the node."""
        v = self.verification
        return {
            'problem': self.options.problem, 'method': self.options.method,
            'robot': self.robot, 'success': self.success, 'converged': self.converged,
            'iterations': len(self.iterations), 'segments': self.options.segments,
            'f_min': self.f_min, 'f_max': self.f_max, 'f_const': self.f_const,
            'margin': self.margin, 'objective': self.objective,
            'max_violation_N': self.max_violation_N,
            'max_violation_fraction': None if v is None else v.dense.fraction,
            'grid_violation_N': None if v is None else v.grid.newtons,
            'solve_time_s': self.solve_time_s, 'work': self.work, 'error': self.error,
            'refined_points': self.refined_points,
            'explanation': self.explanation,
        }

    def to_json(self):
        """Summary plus the grid time series and the iteration log."""
        out = self.summary()
        out['progress'] = [it.as_dict() for it in self.iterations]
        if self.initial is not None:
            out['initial_phi'] = np.asarray(self.initial['phi']).tolist()
            out['initial_f_max'] = np.where(np.isfinite(self.initial['f_max']),
                                            self.initial['f_max'], -1.0).tolist()
        if self.t is not None:
            for key in ('t', 'phi', 'phi_dot', 'phi_ddot', 'f', 'tau', 'phi_lower', 'phi_upper',
                        'tau_lower', 'tau_upper'):
                out[key] = np.asarray(getattr(self, key)).tolist()
        return out

    def sample(self, t):
        """The planned motion at times ``t`` (any rate): phi and its derivatives, f."""
        phi = self.interpolant(t, 0)
        if self.force_profile is not None:
            f = self.force_profile(t)
        else:
            f = np.interp(t, self.t, self.f)
            if self.cutting_mask is not None:
                f = np.where(np.asarray(self.cutting_mask(t), dtype=bool), f, 0.0)
        return phi, self.interpolant(t, 1), self.interpolant(t, 2), f


class _Context:
    def __init__(self, robot, contour, options, progress, cancel, boundary=None):
        self.problems = {}
        self.robot, self.contour, self.options = robot, contour, options
        self.progress, self.cancel = progress or (lambda it: None), cancel or (lambda: False)
        self.cancel_given = cancel is not None      # else no solver callbacks
        self.boundary = Boundary() if boundary is None else boundary
        if not isinstance(self.boundary, Boundary):
            from ..errors import ConfigError
            raise ConfigError('boundary', f'must be a Boundary, got {type(boundary).__name__}')
        cfg = robot.config
        self.samples = contour.grid(options.segments, cfg.tool_length)
        self.n = len(self.samples)
        self.h = contour.duration / options.segments
        self.cutting = _cutting_mask(contour, self.samples.t)
        if self.cutting is not None:
            if not self.cutting.any() and options.problem != 'margin':
                from ..errors import ConfigError
                raise ConfigError('cutting_mask', f'no cutting point on the grid: '
                                  f'{options.problem} has no force to maximise')
            self.first_cut = int(np.argmax(self.cutting)) if self.cutting.any() else 0
        self.midpoints = options.method == 'default'
        self.set_subpoints(None)
        self.phi_end = None
        self.log = []
        self._dense = None
        self.start = time.perf_counter()

    def set_subpoints(self, extra):
        """Collocate at the midpoints and at ``extra = (segment, fraction)`` points too."""
        self.extra = extra
        self.release()
        self.points = self.samples
        if self.midpoints:
            self.sub_seg, self.sub_frac = subpoints(self.n, extra)
            t = self.samples.t[self.sub_seg] + self.sub_frac * self.h
            self.points = MotionSamples.concatenate(
                [self.samples, self.contour.sample(t, self.robot.config.tool_length)])
            self.point_maps = collocation_maps(self.n, self.h, True, False, extra)

    def problem(self, kind):
        if kind not in self.problems:
            paper = self.options.method == 'paper'
            rate = self.options.force_rate if kind in ('margin', 'p2_distribution') else None
            # structure beyond the paper's only where asked for: the pool keys (and so the
            # compiled problems) of plans without a boundary or a cutting mask are unchanged
            more = {}
            modes = self.boundary.modes()
            if modes != DEFAULT_MODES:
                more['boundary'] = tuple(sorted(modes.items()))
            if self.cutting is not None and kind in ('p1', 'p2_force'):
                more['masked'] = True
            self.problems[kind] = POOL.acquire(
                self.n, self.h, self.options.scheme, kind, condensed=paper, trust_region=True,
                step_penalty=not paper and kind != 'p2_distribution',
                force_rate=rate, midpoints=self.midpoints, closed=self.phi_end is not None,
                extra=self.extra, **more)
        return self.problems[kind]

    def release(self):
        """Return the problems to the pool (end of the plan, or new collocation points);
        one whose compilation was abandoned on cancel is dropped (a worker still has it)."""
        for problem in self.problems.values():
            if not getattr(problem.problem, 'abandoned', False):
                POOL.release(problem)
        self.problems = {}

    def collocation(self, s):
        """``phi, phi_dot, phi_ddot, f`` at the collocation points (grid, then midpoints)."""
        if not self.midpoints:
            return s.phi, s.phi_dot, s.phi_ddot, s.f
        z = np.concatenate([s.phi, s.phi_dot, s.phi_ddot])
        Mp, Mv, Ma, Mf = self.point_maps
        return Mp @ z, Mv @ z, Ma @ z, Mf @ s.f

    def exact(self, s):
        """Exact evaluation of ``s`` at every collocation point (rows: grid, then midpoints)."""
        robot, samples = self.robot, self.points
        phi, phid, phidd, f = self.collocation(s)
        motion = robot.motion(samples, phi, phid, phidd)
        tau0 = actuator_forces(robot, samples, None, None, None, 0.0, motion=motion)
        a1 = cutting_force_coefficient(robot, samples, motion.R)
        lower, upper = force_bounds(robot.config, motion.q_dot)
        tau = tau0 + a1 * f[:, None]
        viol = normalised_excess(tau, lower, upper)
        return Exact(tau=tau, q=motion.q, q_dot=motion.q_dot, lower=lower, upper=upper,
                     f_max=pointwise_max_force(tau0, a1, lower, upper), violation=viol,
                     R=motion.R, tau0=tau0, a1=a1)

    def merit(self, kind, s, project=True):
        """Score ``s`` exactly; with ``project``, P1/P2's force is first replaced by the
        largest one the trajectory allows (grid and midpoints)."""
        ex = self.exact(s)
        if kind in ('p1', 'p2_force') and not project:
            value = float(np.mean(s.f)) if kind == 'p1' else self.level(s.f)
            return s, value - _penalty(ex), value, ex
        if kind in ('p1', 'p2_force'):
            fmax = np.clip(ex.f_max, 0.0, None)
            if self.midpoints:
                sub_max = fmax[self.n:]
                fmax = fmax[:self.n].copy()
                np.minimum.at(fmax, self.sub_seg, sub_max)
                np.minimum.at(fmax, self.sub_seg + 1, sub_max)
            if self.cutting is None:
                f = fmax if kind == 'p1' else np.full(self.n, fmax.min())
            else:
                f = self.on_cutting(fmax if kind == 'p1' else fmax[self.cutting].min())
            s = State(s.phi, s.phi_dot, s.phi_ddot, f)
            ex = ex.with_force(self.collocation(s)[3])
            value = float(np.mean(f)) if kind == 'p1' else self.level(f)
            return s, value - _penalty(ex), value, ex
        cfg = self.robot.config
        g = (ex.tau + cfg.speed_coefficient * ex.q_dot) / cfg.force_limit
        if kind == 'margin':
            value = float(normalised_margin(ex.tau, ex.lower, ex.upper).min())
            return s, value, value, ex
        if kind == 'phase1':
            value = float(np.mean(np.sum(np.maximum(np.abs(g) - 1.0, 0.0), axis=1)))
            return s, -value, value, ex
        # the QP's objective, Eq. 45 plus its jerk tie-breaker, so predictions compare
        jerk = np.diff(s.phi_ddot) / self.h
        value = float(np.mean(np.sum(g**2, axis=1)) + SMOOTHING * self.h * np.sum(jerk**2))
        return s, -value - _penalty(ex), value, ex

    def on_cutting(self, f):
        """The force ``f`` (scalar or (n,)) on the cutting grid points, 0 elsewhere."""
        if self.cutting is None:
            return f
        return np.where(self.cutting, f, 0.0)

    def level(self, f):
        """P2's constant force of a grid force ``f``: its value at the first cutting point."""
        return float(f[0] if self.cutting is None else f[self.first_cut])

    def min_force(self, f):
        """The smallest force on the cutting points."""
        return float(np.min(f if self.cutting is None else f[self.cutting]))

    def linearise(self, coll):
        """Eq. 32 at the collocation points, ``LINEARISE_POINTS`` at a time (cancel is
        polled between the pieces)."""
        n = len(self.points)
        if n <= LINEARISE_POINTS:
            return linearise(self.robot, self.points, *coll)
        pieces = []
        for i in range(0, n, LINEARISE_POINTS):
            self.check_cancel()
            idx = np.arange(i, min(n, i + LINEARISE_POINTS))
            pieces.append(linearise(self.robot, self.points.take(idx),
                                    *(np.broadcast_to(x, (n,))[idx] for x in coll)))
        return Linearisation(**{k: np.concatenate([getattr(p, k) for p in pieces])
                                for k in pieces[0].__dict__})

    def check_cancel(self):
        """Raise :class:`PlanCancelled` if the caller's ``cancel()`` says so."""
        if self.cancel():
            raise PlanCancelled('planning cancelled')

    def dense(self, s):
        """The exact evaluation of ``s`` at the verification rate, streamed in chunks:
        ``(DenseCheck, sub-points to refine, dense work)``. The last one is kept: the
        refinement check and the final verification see the same plan."""
        if self._dense is not None and self._dense[0] is s:
            return self._dense[1]
        opts = self.options
        interp = interpolate(self.samples.t, s.phi, s.phi_dot, opts.scheme)
        if opts.problem == 'margin':
            def force(t):
                return _dense_given_force(self, t)
        else:
            def force(t):
                return _dense_mask(self.contour, t, np.interp(t, self.samples.t, s.f))
        limit = REFINE_AT * opts.max_violation_fraction
        flagged = set()
        work = dict.fromkeys(('actuators_J', 'cutting_J', 'spindle_motor_J'), 0.0)

        def gather(ev):
            flagged.update(self.sub_points_at(ev.t[ev.excess_fraction() > limit]))
            w = work_done(self.robot, ev.samples, State(ev.phi, ev.phi_dot, ev.phi_ddot, ev.f),
                          ev.tau, ev.motion.q_dot, ev.motion)
            for key in work:
                work[key] += w[key]

        check = dense_check(self.robot, self.contour, opts.verify_rate, interp, force,
                            on_chunk=gather, cancel=self.check_cancel)
        work['total_J'] = work['actuators_J'] + work['cutting_J']
        value = (check, flagged, work)
        self._dense = (s, value)
        return value

    def sub_points_at(self, t):
        """``(segment, fraction)`` pairs of the times ``t``, fractions rounded to eighths,
        without the grid points and midpoints."""
        seg = np.minimum((t / self.h).astype(int), self.n - 2)
        where = np.round((t / self.h - seg) * 8) / 8
        keep = (where > 0) & (where < 1) & (where != 0.5)
        return set(zip(seg[keep].tolist(), where[keep].tolist()))

    def record(self, **kw):
        it = Iteration(index=len(self.log) + 1, seconds=time.perf_counter() - self.start, **kw)
        self.log.append(it)
        self.progress(it)
        return it


def _penalty(ex):
    """Merit penalty of an exact evaluation; violations within solver accuracy are free."""
    return PENALTY * max(float(ex.violation.max()) - VIOLATION_TOL, 0.0)


def _predicted(kind, lp_value):
    return -lp_value if kind in ('p2_distribution', 'phase1') else lp_value


def iterate(ctx, kind, state, f_fixed=None, trust_start=None):
    """One MAP loop of ``kind`` from ``state``; returns ``(state, converged, status)``.

    Per iteration: linearise at the iterate, solve the LP/QP inside the trust region, score
    the candidate exactly and compare the actual with the predicted gain (ratio test).
    The default method backtracks once along a rejected step (``LINE_SEARCH``: one exact
    evaluation, cheaper than another solve) before it shrinks the radius.
    """
    opts = ctx.options
    paper = opts.method == 'paper'
    lp = ctx.problem(kind)
    backend = opts.qp_solver if kind == 'p2_distribution' else opts.lp_backend
    lower, upper = ctx.band
    rho = opts.trust_region if trust_start is None else min(opts.trust_region, trust_start)
    if f_fixed is not None:
        state = State(state.phi, state.phi_dot, state.phi_ddot, np.asarray(f_fixed, float))
    state, merit, value, ex = ctx.merit(kind, state, project=not paper)
    flat_tol = FLAT_QP if kind == 'p2_distribution' else FLAT
    for _ in range(opts.max_iterations):
        if ctx.cancel():
            raise PlanCancelled('planning cancelled')
        coll = ctx.collocation(state)
        rows = lp.row_points
        lin = ctx.linearise(coll).take(rows)
        cfg = ctx.robot.config
        lp.set(lin, cfg.force_limit, cfg.speed_coefficient, lower, upper, ctx.phi0,
               coll[0][rows], coll[1][rows], f_fixed=None if f_fixed is None else coll[3][rows],
               phi_ddot_ref=state.phi_ddot, rho=min(rho, 1e6), frozen_speed=paper,
               phi_end=ctx.phi_end, boundary_values=ctx.boundary.values(),
               cutting=ctx.cutting)
        if 'step_weight' in lp.params:
            scale = max(1.0, abs(value)) if kind in ('p1', 'p2_force') else 1.0
            lp.params['step_weight'].value = opts.step_penalty * scale
        res = solve(lp.problem, backend, cancel=ctx.cancel if ctx.cancel_given else None)
        if not res.ok:
            ctx.record(stage=kind, objective=value, step=0.0, accepted=False,
                       max_violation_N=_newtons(ex), trust_radius=rho)
            return state, False, res.status
        phi, phid, phidd, f = lp.solution()
        step = float(np.max(np.abs(phidd - state.phi_ddot)))
        gain = _predicted(kind, lp.objective_value()) - merit
        direction = State(phi, phid, phidd, f if f is not None else state.f)
        for alpha in (1.0,) if paper else (1.0, LINE_SEARCH):
            cand = _towards(state, direction, alpha)
            cand, cand_merit, cand_value, cand_ex = ctx.merit(kind, cand, project=not paper)
            actual = cand_merit - merit
            if gain > 1e-12 * (1 + abs(merit)):
                ratio = actual / (alpha * gain)
            else:
                ratio = 1.0 if actual >= 0 else -1.0
            accepted = ratio >= 0.1 or (actual >= 0 and step <= opts.tolerance)
            if accepted:
                break
        taken = alpha * step
        if accepted:
            state, merit, value, ex = cand, cand_merit, cand_value, cand_ex
            if alpha < 1.0:
                rho = taken
            elif ratio > 0.75 and np.isfinite(rho):
                # the model held over the whole step: grow fast while it keeps holding
                rho = max(rho, (4.0 if ratio > 0.9 and step >= 0.9 * rho else 2.0) * step)
        else:
            rho = 0.25 * taken
        ctx.record(stage=kind, objective=value, step=taken, accepted=accepted,
                   max_violation_N=_newtons(ex), trust_radius=rho, force=ctx.min_force(state.f))
        flat = gain <= flat_tol * (1 + abs(merit))
        if (accepted and taken <= opts.tolerance) or flat or rho <= opts.tolerance:
            return state, True, res.status
    return state, False, 'max_iterations'


def _towards(state, target, alpha):
    """The point ``alpha`` of the way from ``state`` to ``target`` (all constraints of the
    LP/QP but the force bounds are linear, so it satisfies them too)."""
    if alpha == 1.0:
        return target
    mix = (lambda a, b: a + alpha * (b - a))
    return State(mix(state.phi, target.phi), mix(state.phi_dot, target.phi_dot),
                 mix(state.phi_ddot, target.phi_ddot), mix(state.f, target.f))


def _newtons(ex):
    return float(np.max(ex.violation * (ex.upper - ex.lower)))


def plan(robot, contour, options=None, progress=None, cancel=None, boundary=None):
    """Plan ``phi(t)`` and the feed-forward forces for ``contour`` on ``robot``.

    ``progress(iteration)`` is called after every iteration; ``cancel()`` is polled (at
    least every 0.5 s) and a true answer ends the plan with ``error = 'planning
    cancelled'`` and ``cancelled = True``. ``boundary`` (:class:`Boundary`) sets the start
    and end state of ``phi``; the default is the paper's (and a closed contour's).

    Invalid input raises :class:`ConfigError`; a plan that cannot be made (infeasible, not
    converged, failed verification) comes back with ``success = False`` and ``error`` (and
    ``explanation`` for infeasibility) set.
    """
    options = options or PlanOptions()
    ctx = _Context(robot, contour, options, progress, cancel, boundary)
    try:
        ctx.check_cancel()
        return _plan(ctx)
    except PlanCancelled as exc:      # before the iterations or in the verification
        result = PlanResult(options=options, robot=robot.config.name, iterations=ctx.log,
                            error=str(exc), cancelled=True)
        result.solve_time_s = time.perf_counter() - ctx.start
        return result
    finally:
        ctx.release()


def _plan(ctx):
    robot, contour, options = ctx.robot, ctx.contour, ctx.options
    result = PlanResult(options=options, robot=robot.config.name, iterations=ctx.log)
    samples = ctx.samples
    reference = check_workspace(robot, samples,
                                contour.reference_phi(samples.t, robot.home_rotation())[0],
                                check=ctx.check_cancel)
    ctx.bounds = phi_bounds(robot, samples, reference, check=ctx.check_cancel)
    bc = ctx.boundary
    if bc.phi0 is not None:
        ctx.phi0 = bc.phi0
    else:
        ctx.phi0 = reference[0] if options.phi0 is None else float(options.phi0)
    if bc.phi_end is not None:
        ctx.phi_end = bc.phi_end
    else:
        # a closed contour returns the platform to its start pose: phi winds like the
        # reference
        ctx.phi_end = (ctx.phi0 + reference[-1] - reference[0]
                       if contour.is_closed(robot.config.tool_length) else None)
    result.t, result.phi_lower, result.phi_upper = samples.t, ctx.bounds.lower, ctx.bounds.upper
    result.cutting, result.cutting_mask = ctx.cutting, getattr(contour, 'cutting_mask', None)
    _check_in_band(ctx, 'boundary.phi0' if bc.phi0 is not None else 'phi0', ctx.phi0, 0)
    if bc.phi_end is not None:
        _check_in_band(ctx, 'boundary.phi_end', bc.phi_end, -1)
    ctx.band = _band(ctx)
    try:
        phi, phid, phidd = initial_trajectory(reference, ctx.bounds.lower, ctx.bounds.upper,
                                              ctx.h, options.scheme, ctx.phi0,
                                              phi_end=ctx.phi_end, phi_dot0=bc.phi_dot0,
                                              phi_ddot0=bc.phi_ddot0,
                                              phi_dot_end=bc.phi_dot_end,
                                              phi_ddot_end=bc.phi_ddot_end,
                                              cancel=ctx.cancel)
    except ValueError as exc:
        result.error = f'initial trajectory: {exc}'
        return _finish(ctx, result, None)
    state = State(phi, phid, phidd, _given_force(ctx) if options.problem == 'margin'
                  else np.zeros(ctx.n))
    init_ex = ctx.exact(state)
    result.initial = {'phi': phi, 'f_max': init_ex.f_max[:ctx.n].copy()}
    try:
        state, converged, status = _solve_problem(ctx, result, state)
    except PlanCancelled as exc:
        result.error, result.cancelled = str(exc), True
        return _finish(ctx, result, None)
    except PlanningError as exc:
        result.error = str(exc)
        return _finish(ctx, result, None)
    if converged and ctx.midpoints and not (options.problem == 'p2'
                                            and options.search == 'bisection'):
        try:
            state, converged = _refine(ctx, result, state)
            result.refined_points = 0 if ctx.extra is None else len(ctx.extra[0])
        except PlanCancelled as exc:
            result.error, result.cancelled = str(exc), True
            return _finish(ctx, result, None)
    result.converged = converged
    if not converged and not result.error:
        result.error = f'did not converge ({status}) in {options.max_iterations} iterations'
    return _finish(ctx, result, state)


def _band(ctx):
    """The phi band the LP/QP sees at its collocation points: the grid's, linearly
    interpolated to the midpoints, shrunk by ``BAND_MARGIN`` (the limits bend between
    points; the dense verification checks the exact ones)."""
    lo, hi = ctx.bounds.lower, ctx.bounds.upper
    if ctx.midpoints:
        j, a = ctx.sub_seg, ctx.sub_frac
        lo = np.concatenate([lo, (1 - a) * lo[j] + a * lo[j + 1]])
        hi = np.concatenate([hi, (1 - a) * hi[j] + a * hi[j + 1]])
    margin = np.minimum(BAND_MARGIN, 0.25 * (hi - lo))
    lo, hi = lo + margin, hi - margin
    # a fixed phi(0) / phi(T) inside the band but within the margin stays feasible
    lo[0], hi[0] = min(lo[0], ctx.phi0), max(hi[0], ctx.phi0)
    if ctx.phi_end is not None:
        lo[ctx.n - 1] = min(lo[ctx.n - 1], ctx.phi_end)
        hi[ctx.n - 1] = max(hi[ctx.n - 1], ctx.phi_end)
    return lo, hi


def _check_in_band(ctx, field, value, index):
    lo, hi = ctx.bounds.lower[index], ctx.bounds.upper[index]
    if not lo < value < hi:
        from ..errors import ConfigError
        raise ConfigError(field, f'{value:.4f} rad is outside the feasible band '
                          f'[{lo:.4f}, {hi:.4f}] at t = {ctx.samples.t[index]:.4g} s')


def _given_force(ctx):
    if ctx.options.force is not None:
        return ctx.on_cutting(np.full(ctx.n, float(ctx.options.force)))
    if ctx.contour.force_profile is not None:
        return ctx.on_cutting(np.asarray(ctx.contour.force_profile(ctx.samples.t),
                                         dtype=float))
    from ..errors import ConfigError
    raise ConfigError('force', 'the margin problem needs a force (option or contour file)')


def _feasible_start(ctx, result, state, f_fixed):
    """If ``state`` violates the force bounds at ``f_fixed``, minimise the violation first."""
    ex = ctx.exact(State(state.phi, state.phi_dot, state.phi_ddot, f_fixed))
    if ex.violation.max() <= 1e-9:
        return state
    state, _, _ = iterate(ctx, 'phase1', state, f_fixed=f_fixed)
    ex = ctx.exact(State(state.phi, state.phi_dot, state.phi_ddot, f_fixed))
    if ex.violation.max() > 1e-9:
        from .explain import explain
        result.explanation = explain(ctx, state, f_fixed, ex)
        raise PlanningError(result.explanation['message'])
    return state


def _solve_problem(ctx, result, state):
    opts = ctx.options
    zero = np.zeros(ctx.n)
    if opts.problem == 'p1':
        state = _feasible_start(ctx, result, state, zero)
        state, conv, status = iterate(ctx, 'p1', state)
        _check_lp(ctx, result, state, status, zero)
        return state, conv, status
    if opts.problem == 'margin':
        f = _given_force(ctx)
        state, conv, status = iterate(ctx, 'margin', state, f_fixed=f)
        _check_lp(ctx, result, state, status, f)
        _, _, result.margin, ex = ctx.merit('margin', state)
        if result.margin < 0:
            from .explain import explain
            result.explanation = explain(ctx, state, f, ex)
            raise PlanningError(result.explanation['message'])
        return state, conv, status
    state = _feasible_start(ctx, result, state, zero)
    if opts.search == 'direct':
        state, conv1, status = iterate(ctx, 'p2_force', state)
        _check_lp(ctx, result, state, status, zero)
        f_const = ctx.level(state.f) * (1.0 - 1e-4)
        state, conv2, status = iterate(ctx, 'p2_distribution', state,
                                       f_fixed=ctx.on_cutting(np.full(ctx.n, f_const)),
                                       trust_start=QP_TRUST_START)
        conv = conv1 and conv2
    else:
        state, f_const, conv, status = _bisection(ctx, state)
    result.f_const = f_const
    return state, conv, status


def _dense_violations(ctx, state):
    """Sub-points ``(segment, fraction)`` where the plan, interpolated and evaluated exactly
    at the verification rate, exceeds a force bound by more than REFINE_AT of its range."""
    have = set(zip(*ctx.extra)) if ctx.extra is not None else set()
    return sorted(ctx.dense(state)[1] - have)


def _refine(ctx, result, state):
    """Verification-driven refinement: where the dense check finds force violations between
    collocation points, add those points to the LP/QP and re-run the last stage from the
    current plan (up to REFINE_ROUNDS times). Returns ``(state, converged)``."""
    opts = ctx.options
    for _ in range(REFINE_ROUNDS):
        new = _dense_violations(ctx, state)
        if not new:
            break
        old = list(zip(*ctx.extra)) if ctx.extra is not None else []
        seg, frac = zip(*(old + new))
        ctx.set_subpoints((np.array(seg), np.array(frac)))
        ctx.band = _band(ctx)
        if opts.problem == 'p1':
            trial, conv, status = iterate(ctx, 'p1', state)
        elif opts.problem == 'margin':
            trial, conv, status = iterate(ctx, 'margin', state, f_fixed=state.f)
        else:
            trial, conv, status = iterate(ctx, 'p2_force', state)
            if status in ('optimal', 'optimal_inaccurate', 'max_iterations'):
                f_const = ctx.level(trial.f) * (1.0 - 1e-4)
                trial, conv2, status = iterate(ctx, 'p2_distribution', trial,
                                               f_fixed=ctx.on_cutting(np.full(ctx.n, f_const)),
                                               trust_start=QP_TRUST_START)
                conv = conv and conv2
                result.f_const = f_const
        if status not in ('optimal', 'optimal_inaccurate'):
            break
        state = trial
        if not conv:
            return state, False
    return state, True


def _check_lp(ctx, result, state, status, f):
    if status not in ('optimal', 'optimal_inaccurate', 'max_iterations'):
        from .explain import explain
        result.explanation = explain(ctx, state, f, ctx.exact(state))
        if ctx.options.force_rate is not None:
            rate = np.abs(np.diff(ctx.exact(state).tau[:ctx.n], axis=0)).max() / ctx.h
            result.explanation['force_rate_N_per_s'] = [ctx.options.force_rate, float(rate)]
            result.explanation['message'] = (
                f'the force-rate limit of {ctx.options.force_rate:g} N/s cannot be met from '
                f'the current trajectory (it needs {rate:.1f} N/s); a looser limit would '
                f'help. Force bounds: ' + result.explanation['message'])
        raise PlanningError(f'LP/QP {status}: ' + result.explanation['message'])


def _bisection(ctx, state):
    """P2's outer loop (Algorithm 2): step the constant force up by ``force_step`` while the
    inner QP loop stays feasible, then halve the bracket until it is ``force_tolerance``."""
    opts = ctx.options
    lo, hi, f = 0.0, None, 0.0
    best, conv_best, status_best = state, False, ''
    for _ in range(200):
        if hi is not None and hi - lo <= opts.force_tolerance:
            break
        trial, conv, status = iterate(ctx, 'p2_distribution', best,
                                      f_fixed=ctx.on_cutting(np.full(ctx.n, f)))
        ex = ctx.exact(trial)
        ok = status in ('optimal', 'optimal_inaccurate') and conv and \
            ex.violation.max() <= 1e-3 * opts.max_violation_fraction
        ctx.record(stage='bisection', objective=f, step=0.0, accepted=ok,
                   max_violation_N=_newtons(ex), trust_radius=np.inf, force=f)
        if not ok and f == 0.0:
            raise PlanningError(f'the force-distribution QP fails even at f = 0 ({status})')
        if ok:
            lo, best, conv_best, status_best = f, trial, conv, status
            f = f + opts.force_step if hi is None else 0.5 * (lo + hi)
        else:
            hi = f
            f = 0.5 * (lo + hi)
    return best, lo, conv_best, status_best


def _finish(ctx, result, state):
    opts = ctx.options
    result.solve_time_s = time.perf_counter() - ctx.start
    if state is None:
        return result
    robot, samples = ctx.robot, ctx.samples
    ex = ctx.exact(state)
    n = ctx.n
    result.phi, result.phi_dot, result.phi_ddot, result.f = (state.phi, state.phi_dot,
                                                             state.phi_ddot, state.f)
    result.tau, result.q, result.q_dot = ex.tau[:n], ex.q[:n], ex.q_dot[:n]
    result.tau_lower, result.tau_upper = ex.lower[:n], ex.upper[:n]
    if opts.problem == 'margin' and result.margin is None:
        result.margin = float(normalised_margin(ex.tau, ex.lower, ex.upper).min())
    result.interpolant = interpolate(samples.t, state.phi, state.phi_dot, opts.scheme)
    if opts.problem == 'margin':
        result.force_profile = lambda t: _dense_given_force(ctx, t)
    check, _, dense_work = ctx.dense(state)
    result.verification = verify(robot, check, samples.t, result.tau, result.q_dot,
                                 opts.max_violation_fraction)
    result.work = work_done(robot, samples, state, result.tau, result.q_dot)
    result.work['dense_total_J'] = dense_work['total_J']
    if not result.error and not result.verification.passed:
        result.error = 'verification failed: ' + result.verification.failure()
    result.solve_time_s = time.perf_counter() - ctx.start
    return result


def _dense_given_force(ctx, t):
    if ctx.options.force is not None:
        return _dense_mask(ctx.contour, t, np.full(len(t), float(ctx.options.force)))
    return _dense_mask(ctx.contour, t, np.asarray(ctx.contour.force_profile(t), dtype=float))


def _cutting_mask(contour, t):
    """The contour's ``cutting_mask(t)`` (bool, (N,)), or ``None`` where it has none or it
    is all true (then the plan is the one of a contour without a mask)."""
    fn = getattr(contour, 'cutting_mask', None)
    if fn is None:
        return None
    mask = np.asarray(fn(t))
    if mask.shape != np.shape(t) or mask.dtype != bool:
        from ..errors import ConfigError
        raise ConfigError('cutting_mask', f'must give one bool per instant, got '
                          f'{mask.dtype} of shape {mask.shape} for {np.size(t)} instants')
    return None if mask.all() else mask


def _dense_mask(contour, t, f):
    """``f`` at times ``t`` with 0 where the contour does not cut."""
    fn = getattr(contour, 'cutting_mask', None)
    return f if fn is None else np.where(np.asarray(fn(t), dtype=bool), f, 0.0)


def energy_closure(robot, contour, options, segments=(25, 50, 100, 200)):
    """Total work of actuators and cutting force (J) of the same plan at several grid sizes:
    on a closed contour it should vanish, and the residual shows the discretisation error
    (the paper's Fig. 15). Returns ``[(m, grid_total_J, dense_total_J), ...]``: the first
    from the grid values (the paper's measure), the second from the interpolated trajectory
    at the verification rate (what the controllers execute)."""
    out = []
    for m in segments:
        res = plan(robot, contour, replace(options, segments=int(m)))
        if res.work is not None:
            out.append((int(m), res.work['total_J'], res.work['dense_total_J']))
    return out


def work_done(robot, samples, state, tau, q_dot, motion=None):
    """Work of the actuators, the cutting force and the spindle motor over the contour, J
    (trapezoidal rule on the samples' grid). On a closed contour the first two add up to ~0
    (Fig. 15): the residual is the discretisation error."""
    if motion is None:
        motion = robot.motion(samples, state.phi, state.phi_dot, state.phi_ddot)
    twist = np.concatenate([samples.P_dot, motion.omega], axis=1)
    cut = np.sum(cutting_wrench(robot.config, samples, state.f) * twist, axis=1)
    act = np.sum(tau * q_dot, axis=1)
    motor = spindle_motor_power(robot, motion)
    w = {k: float(np.trapezoid(v, samples.t)) for k, v in
         (('actuators_J', act), ('cutting_J', cut), ('spindle_motor_J', motor))}
    w['total_J'] = w['actuators_J'] + w['cutting_J']
    return w
