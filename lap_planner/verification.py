"""Exact verification of a plan with the full nonlinear model, on its grid and a dense one.

The optimizer works on a linearisation; this module does not. It recomputes ``tau`` by
Eq. 16 for the planned ``phi(t)`` (interpolated C2 between grid points), re-evaluates the
speed-dependent force bounds (Eq. 26) and every kinematic limit, and reports the worst
violation. A plan fails when the dense-grid force violation exceeds ``max_fraction`` of the
force range, or when a kinematic limit fails anywhere on the dense grid.
"""
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .constraints.actuator_forces import bound_excess, force_bounds
from .constraints.kinematic_limits import DENSE_STEP, kinematically_feasible
from .dynamics import actuator_forces
from .geometry import row_max


@dataclass
class Violation:
    """The worst force violation on one grid."""

    newtons: float         # max(tau - upper, lower - tau, 0) over all points and actuators
    fraction: float        # the same over that actuator's range (upper - lower)
    time: float            # s, where it happens
    actuator: int          # 1..6

    def as_dict(self):
        return {'max_violation_N': self.newtons, 'fraction': self.fraction, 't': self.time,
                'actuator': self.actuator}


@dataclass
class Verification:
    grid: Violation
    dense: Violation
    dense_rate: float
    kinematics_ok: bool
    kinematics_error: str     # '' when ok
    max_fraction: float

    @property
    def passed(self):
        return self.kinematics_ok and self.dense.fraction <= self.max_fraction

    def failure(self):
        """One sentence: why the plan fails verification (``''`` if it passes)."""
        if not self.kinematics_ok:
            return self.kinematics_error
        if self.dense.fraction > self.max_fraction:
            d = self.dense
            return (f'actuator {d.actuator} exceeds its force bound by {d.newtons:.3g} N '
                    f'({100 * d.fraction:.3g} % of its range, limit '
                    f'{100 * self.max_fraction:.3g} %) at t = {d.time:.4f} s')
        return ''


def force_violation(t, tau, lower, upper):
    """The worst excess of ``tau`` over its bounds (all ``(N, 6)``) at times ``t``."""
    excess = bound_excess(tau, lower, upper)
    return _violation(t, excess, excess / (upper - lower))


def _violation(t, excess, frac):
    """:func:`force_violation` from the excess (N, 6) and its fraction of the range."""
    j, k = np.unravel_index(int(np.argmax(frac)), frac.shape)
    return Violation(newtons=float(excess.max()), fraction=float(frac[j, k]), time=float(t[j]),
                     actuator=int(k) + 1)


# dense instants evaluated at a time: memory does not grow with the duration, and cancel() is
# polled between chunks (bench/cancel_latency.py)
CHUNK = 4000


def dense_count(duration, rate):
    """Instants of the dense grid of a contour of ``duration`` s at ``rate`` Hz."""
    return max(2, int(np.ceil(duration * rate)) + 1)


def dense_times(duration, rate):
    return np.linspace(0.0, duration, dense_count(duration, rate))


def dense_chunks(duration, rate, chunk=CHUNK):
    """The dense grid in pieces of at most ``chunk + 1`` instants, each starting at the last
    instant of the one before (so sums by the trapezoidal rule add up); the values are those
    of :func:`dense_times`, bit for bit."""
    n = dense_count(duration, rate)
    step = duration / (n - 1)
    for i0 in range(0, n - 1, chunk):
        i1 = min(n - 1, i0 + chunk)
        t = np.arange(i0, i1 + 1, dtype=float) * step + 0.0   # as np.linspace computes it
        if i1 == n - 1:
            t[-1] = duration
        yield t


@dataclass
class DenseEvaluation:
    """A trajectory evaluated exactly on a dense time grid (all arrays over ``t``)."""

    t: np.ndarray
    samples: object          # contour MotionSamples at t
    phi: np.ndarray
    phi_dot: np.ndarray
    phi_ddot: np.ndarray
    f: np.ndarray
    motion: object           # robot Motion at t
    tau: np.ndarray          # (N, 6), Eq. 16
    lower: np.ndarray        # (N, 6) speed-dependent force bounds, Eq. 26
    upper: np.ndarray

    @cached_property
    def excess(self):
        """(N, 6) force-bound excess, N (computed once: the check and its callers share it)."""
        return bound_excess(self.tau, self.lower, self.upper)

    @cached_property
    def _exceeding(self):
        """The instants with an excess (or NaN forces), and their excess over the actuator's
        range (Eq. 26's normalised excess, elsewhere 0): most instants of a plan have none."""
        rows = np.flatnonzero(~(row_max(self.excess) <= 0.0))
        return rows, self.excess[rows] / (self.upper[rows] - self.lower[rows])

    def excess_fraction(self):
        """(N,) worst force-bound excess over the actuator's range, per instant."""
        rows, frac = self._exceeding
        out = np.zeros(len(self.t))
        if len(rows):
            out[rows] = row_max(frac)
        return out

    def violation(self):
        """The worst force violation of these instants: :func:`force_violation`'s, from the
        instants with an excess alone (the first largest fraction is among them)."""
        rows, frac = self._exceeding
        if not len(rows):
            return Violation(newtons=0.0, fraction=0.0, time=float(self.t[0]), actuator=1)
        v = _violation(self.t[rows], self.excess[rows], frac)
        v.newtons = float(self.excess.max())
        return v


def evaluate_dense(robot, contour, t, phi, phi_dot, phi_ddot, f):
    """Evaluate ``phi(t)`` (already interpolated to ``t``) and ``f(t)`` with Eq. 16."""
    samples = contour.sample(t, robot.config.tool_length)
    motion = robot.motion(samples, phi, phi_dot, phi_ddot)
    tau = actuator_forces(robot, samples, phi, phi_dot, phi_ddot, f, motion=motion)
    lower, upper = force_bounds(robot.config, motion.q_dot)
    return DenseEvaluation(t=t, samples=samples, phi=phi, phi_dot=phi_dot, phi_ddot=phi_ddot,
                           f=f, motion=motion, tau=tau, lower=lower, upper=upper)


@dataclass
class DenseCheck:
    """What the dense evaluation of a plan found, gathered chunk by chunk."""

    force: Violation            # the worst force violation
    rate: float                 # Hz
    kinematics_ok: bool
    kinematics_error: str       # '' when ok


def dense_check(robot, contour, rate, trajectory, force, on_chunk=None, cancel=None,
                chunk=CHUNK):
    """Evaluate ``trajectory(t, nu)`` (``d^nu phi``) and ``force(t)`` exactly at ``rate`` Hz
    over the contour, ``chunk`` instants at a time: memory stays bounded whatever the
    duration. ``on_chunk(evaluation)`` sees every :class:`DenseEvaluation`; ``cancel()`` is
    polled between chunks (it raises to stop). Returns a :class:`DenseCheck`."""
    worst = None
    message = ''
    for t in dense_chunks(contour.duration, rate, chunk):
        if cancel is not None:
            cancel()
        ev = evaluate_dense(robot, contour, t, trajectory(t, 0), trajectory(t, 1),
                            trajectory(t, 2), force(t))
        v = ev.violation()
        if worst is None:
            worst = v
        else:
            # the first instant of the largest fraction, the largest excess in newtons
            first = worst if worst.fraction >= v.fraction else v
            worst = Violation(newtons=max(worst.newtons, v.newtons), fraction=first.fraction,
                              time=first.time, actuator=first.actuator)
        if not message:
            # the motion's leg geometry is the poses' (Eq. 17 at ev.phi): not recomputed
            ok, why = kinematically_feasible(robot, ev.samples, ev.phi, R=ev.motion.R,
                                             geo=ev.motion.geometry, step=DENSE_STEP)
            if not np.all(ok):
                i = int(np.argmin(ok))
                message = (f'the {why[i]} limit fails at t = {t[i]:.4f} s (phi = '
                           f'{ev.phi[i]:.4f} rad) between grid points')
        if on_chunk is not None:
            on_chunk(ev)
    n = dense_count(contour.duration, rate)
    return DenseCheck(force=worst, rate=float((n - 1) / contour.duration),
                      kinematics_ok=not message, kinematics_error=message)


def verify(robot, dense, grid_t, grid_tau, grid_q_dot, max_fraction=0.005):
    """Verify a trajectory on its dense check (:func:`dense_check`) and on its own grid: the
    force bounds on both, every kinematic limit on the dense grid."""
    return Verification(grid=force_violation(grid_t, grid_tau,
                                             *force_bounds(robot.config, grid_q_dot)),
                        dense=dense.force, dense_rate=dense.rate,
                        kinematics_ok=dense.kinematics_ok,
                        kinematics_error=dense.kinematics_error, max_fraction=max_fraction)
