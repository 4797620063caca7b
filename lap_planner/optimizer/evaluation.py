"""Exact (nonlinear) evaluation of iterates and the merit the MAP loop maximises.

The LP/QPs work on the linearisation (Eq. 32); here every candidate is evaluated with the
full model (Eq. 16) at the collocation points, its force-bound excess measured with Eq. 26
(:mod:`..constraints.actuator_forces`) and its stage's objective computed exactly
(:data:`OBJECTIVES`, one function per objective of :mod:`.stages`).
"""
import numpy as np

from ..constraints.actuator_forces import (force_bounds, normalised_excess, normalised_force,
                                           normalised_margin, pointwise_max_force)
from ..dynamics import (Linearisation, cutting_wrench, force_split, linearise,
                        spindle_motor_power)
from ..geometry import dot
from ..verification import dense_check
from .context import mask_force
from .discretisation import interpolate
from .results import Exact, State
from .condensed_qp import SMOOTHING

PENALTY = 1e3      # merit penalty per unit of normalised bound violation
VIOLATION_TOL = 1e-6   # normalised bound violation treated as zero (solver accuracy)
REFINE_AT = 0.5       # refine where the dense violation exceeds this share of the limit
# sub-point fractions of a segment: eighths first; where every flagged eighth is already a
# collocation point (a violation narrower than h / 8, e.g. at a corner blend of a program's
# time law), sixty-fourths
COARSE, FINE = 8, 64
# collocation points linearised per call: bounds the time between two polls of cancel()
# (bench/cancel_latency.py) and the linearisation's temporaries
LINEARISE_POINTS = 1000


def _mean_force(ev, s, ex):
    return float(np.mean(s.f))


def _constant_force(ev, s, ex):
    return ev.ctx.level(s.f)


def _margin(ev, s, ex):
    return float(normalised_margin(ex.tau, ex.lower, ex.upper).min())


def _excess(ev, s, ex):
    g = normalised_force(ev.ctx.robot.config, ex.tau, ex.q_dot)
    return float(np.mean(np.sum(np.maximum(np.abs(g) - 1.0, 0.0), axis=1)))


def _distribution(ev, s, ex):
    """The QP's objective, Eq. 45 plus its jerk tie-breaker, so predictions compare."""
    g = normalised_force(ev.ctx.robot.config, ex.tau, ex.q_dot)
    h = ev.ctx.h
    jerk = np.diff(s.phi_ddot) / h
    return float(np.mean(np.sum(g**2, axis=1)) + SMOOTHING * h * np.sum(jerk**2))


OBJECTIVES = {'mean_force': _mean_force, 'constant_force': _constant_force,
              'margin': _margin, 'excess': _excess, 'distribution': _distribution}


def penalty(ex):
    """Merit penalty of an exact evaluation; violations within solver accuracy are free."""
    return PENALTY * max(float(ex.violation.max()) - VIOLATION_TOL, 0.0)


def newtons(ex):
    """The largest force-bound excess of an exact evaluation, N."""
    return float(np.max(ex.violation * (ex.upper - ex.lower)))


class Evaluator:
    """Exact evaluation on a :class:`~.context.PlanContext`'s collocation points (read, not
    changed); keeps the last dense evaluation and the last ``KEPT_SPLITS`` trajectories'
    force splits (a stage starts where the one before it ended, a result is scored where
    the loop accepted it: the same trajectory, evaluated once)."""

    KEPT_SPLITS = 2

    def __init__(self, ctx):
        self.ctx = ctx
        self._dense = None
        self._splits = []       # [(points, (phi, phi_dot, phi_ddot), ForceSplit)], newest last

    def collocation(self, s):
        """``phi, phi_dot, phi_ddot, f`` at the collocation points (grid, then sub-points)."""
        ctx = self.ctx
        if not ctx.midpoints:
            return s.phi, s.phi_dot, s.phi_ddot, s.f
        z = np.concatenate([s.phi, s.phi_dot, s.phi_ddot])
        Mp, Mv, Ma, Mf = ctx.point_maps
        return Mp @ z, Mv @ z, Ma @ z, self.row_force(s.f)

    def row_force(self, f):
        """The grid force ``f`` at the collocation points: ``Mf @ f`` (a step in time on a
        masked contour, :func:`.formulations.collocation_maps`); the margin problem's given
        force is its law at each point's own time."""
        ctx = self.ctx
        if (ctx.cutting is not None and ctx.options.problem == 'margin'
                and np.array_equal(f, ctx.given_force())):
            return ctx.given_rows()
        return ctx.point_maps[3] @ f

    def exact(self, s):
        """Exact evaluation of ``s`` at every collocation point (rows: grid, then midpoints)."""
        robot = self.ctx.robot
        phi, phid, phidd, f = self.collocation(s)
        split = self._split(phi, phid, phidd)
        tau0, a1 = split.tau0, split.a1
        lower, upper = force_bounds(robot.config, split.q_dot)
        tau = tau0 + a1 * f[:, None]
        viol = normalised_excess(tau, lower, upper)
        return Exact(tau=tau, q=split.q, q_dot=split.q_dot, lower=lower, upper=upper,
                     f_max=pointwise_max_force(tau0, a1, lower, upper), violation=viol,
                     R=split.R, tau0=tau0, a1=a1)

    def _split(self, phi, phi_dot, phi_ddot):
        """:func:`.dynamics.force_split` (one pose, one solve) at these collocation values,
        or the kept one of the same values at the same points (bit for bit the same)."""
        samples, values = self.ctx.points, (phi, phi_dot, phi_ddot)
        for points, kept, split in self._splits:
            if points is samples and all(np.array_equal(a, b) for a, b in zip(kept, values)):
                return split
        self.ctx.evaluations['exact'] += 1
        split = force_split(self.ctx.robot, samples, phi, phi_dot, phi_ddot)
        self._splits = self._splits[1 - self.KEPT_SPLITS:] + [(samples, values, split)]
        return split

    def merit(self, stage, s, project=True):
        """Score ``s`` exactly: ``(s, merit, objective, exact)``. With ``project``, a stage
        that chooses the force first replaces it by the largest one the trajectory allows
        (grid and sub-points)."""
        ex = self.exact(s)
        if stage.chooses_force and project:
            s = self._projected(stage, s, ex)
            ex = ex.with_force(self.collocation(s)[3])
        value = OBJECTIVES[stage.objective](self, s, ex)
        merit = value if stage.maximise else -value
        if stage.penalised:
            merit = merit - penalty(ex)
        return s, merit, value, ex

    def _projected(self, stage, s, ex):
        ctx = self.ctx
        fmax = np.clip(ex.f_max, 0.0, None)
        if ctx.midpoints and ctx.point_cutting is not None:
            # a sub-point limits the grid points its (step) force is made of; one that
            # does not cut limits nothing (Mf's rows: grid rows are the identity)
            sub = ctx.point_maps[3][ctx.n:].tocoo()
            limit = fmax[:ctx.n].copy()
            np.minimum.at(limit, sub.col, fmax[ctx.n:][sub.row])
            fmax = limit
        elif ctx.midpoints:
            sub_max = fmax[ctx.n:]
            fmax = fmax[:ctx.n].copy()
            np.minimum.at(fmax, ctx.sub_seg, sub_max)
            np.minimum.at(fmax, ctx.sub_seg + 1, sub_max)
        per_point = stage.objective == 'mean_force'
        if ctx.cutting is None:
            f = fmax if per_point else np.full(ctx.n, fmax.min())
        else:
            f = ctx.on_cutting(fmax if per_point else fmax[ctx.cutting].min())
        return State(s.phi, s.phi_dot, s.phi_ddot, f)

    def linearise(self, coll):
        """Eq. 32 at the collocation points, ``LINEARISE_POINTS`` at a time (cancel is
        polled between the pieces)."""
        ctx = self.ctx
        ctx.evaluations['linearise'] += 1
        n = len(ctx.points)
        if n <= LINEARISE_POINTS:
            return linearise(ctx.robot, ctx.points, *coll)
        pieces = []
        for i in range(0, n, LINEARISE_POINTS):
            ctx.check_cancel()
            idx = np.arange(i, min(n, i + LINEARISE_POINTS))
            pieces.append(linearise(ctx.robot, ctx.points.take(idx),
                                    *(np.broadcast_to(x, (n,))[idx] for x in coll)))
        return Linearisation(**{k: np.concatenate([getattr(p, k) for p in pieces])
                                for k in pieces[0].__dict__})

    def dense(self, s):
        """The exact evaluation of ``s`` at the verification rate, streamed in chunks:
        ``(DenseCheck, sub-points to refine, dense work)``. The last one is kept: the
        refinement check and the final verification see the same plan."""
        if self._dense is not None and self._dense[0] is s:
            return self._dense[1]
        self._dense = None
        ctx = self.ctx
        opts = ctx.options
        interp = interpolate(ctx.samples.t, s.phi, s.phi_dot, opts.scheme)
        if opts.problem == 'margin':
            force = ctx.given_force
        elif ctx.cutting is not None:
            force = ctx.step_force(s.f)       # the step the LP/QP's rows saw
        else:
            def force(t):
                return mask_force(ctx.contour, t, np.interp(t, ctx.samples.t, s.f))
        limit = REFINE_AT * opts.max_violation_fraction
        flagged, fine = set(), set()
        work = dict.fromkeys(('actuators_J', 'cutting_J', 'spindle_motor_J'), 0.0)

        def gather(ev):
            t_flagged = ev.t[ev.excess_fraction() > limit]
            flagged.update(self.sub_points_at(t_flagged))
            fine.update(self.sub_points_at(t_flagged, FINE))
            w = work_done(ctx.robot, ev.samples, State(ev.phi, ev.phi_dot, ev.phi_ddot, ev.f),
                          ev.tau, ev.motion.q_dot, ev.motion)
            for key in work:
                work[key] += w[key]

        check = dense_check(ctx.robot, ctx.contour, opts.verify_rate, interp, force,
                            on_chunk=gather, cancel=ctx.check_cancel)
        work['total_J'] = work['actuators_J'] + work['cutting_J']
        value = (check, flagged, work)
        self._dense = (s, value, fine)
        return value

    def finer_sub_points(self, s):
        """The sub-points of :meth:`dense`'s flagged instants of ``s`` at ``FINE``
        resolution (``dense(s)`` first)."""
        self.dense(s)
        return self._dense[2]

    def sub_points_at(self, t, resolution=COARSE):
        """``(segment, fraction)`` pairs of the times ``t``, fractions rounded to
        ``1 / resolution``, without the grid points and midpoints."""
        h, n = self.ctx.h, self.ctx.n
        seg = np.minimum((t / h).astype(int), n - 2)
        where = np.round((t / h - seg) * resolution) / resolution
        keep = (where > 0) & (where < 1) & (where != 0.5)
        return set(zip(seg[keep].tolist(), where[keep].tolist()))


def work_done(robot, samples, state, tau, q_dot, motion=None):
    """Work of the actuators, the cutting force and the spindle motor over the contour, J
    (trapezoidal rule on the samples' grid). On a closed contour the first two add up to ~0
    (Fig. 15): the residual is the discretisation error."""
    if motion is None:
        motion = robot.motion(samples, state.phi, state.phi_dot, state.phi_ddot)
    wrench = cutting_wrench(robot.config, samples, state.f)
    # the wrench times the platform's twist (P_dot, omega), row by row (einsum: no temporary,
    # no reduction over a short axis)
    cut = dot(wrench[:, :3], samples.P_dot) + dot(wrench[:, 3:], motion.omega)
    act = dot(tau, q_dot)
    motor = spindle_motor_power(robot, motion, samples)
    w = {k: float(np.trapezoid(v, samples.t)) for k, v in
         (('actuators_J', act), ('cutting_J', cut), ('spindle_motor_J', motor))}
    w['total_J'] = w['actuators_J'] + w['cutting_J']
    return w
