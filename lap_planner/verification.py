"""Exact verification of a plan with the full nonlinear model, on its grid and a dense one.

The optimizer works on a linearisation; this module does not. It recomputes ``tau`` by
Eq. 16 for the planned ``phi(t)`` (interpolated C2 between grid points), re-evaluates the
speed-dependent force bounds (Eq. 26) and every kinematic limit, and reports the worst
violation. A plan fails when the dense-grid force violation exceeds ``max_fraction`` of the
force range, or when a kinematic limit fails anywhere on the dense grid.
"""
from dataclasses import dataclass

import numpy as np

from .constraints.actuator_forces import bound_excess, force_bounds, normalised_excess
from .constraints.phi_bounds import kinematically_feasible
from .dynamics import actuator_forces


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
    frac = excess / (upper - lower)
    j, k = np.unravel_index(int(np.argmax(frac)), frac.shape)
    return Violation(newtons=float(excess.max()), fraction=float(frac[j, k]), time=float(t[j]),
                     actuator=int(k) + 1)


def dense_times(duration, rate):
    n = max(2, int(np.ceil(duration * rate)) + 1)
    return np.linspace(0.0, duration, n)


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

    def excess_fraction(self):
        """(N,) worst force-bound excess over the actuator's range, per instant."""
        return normalised_excess(self.tau, self.lower, self.upper).max(axis=1)


def evaluate_dense(robot, contour, t, phi, phi_dot, phi_ddot, f):
    """Evaluate ``phi(t)`` (already interpolated to ``t``) and ``f(t)`` with Eq. 16."""
    samples = contour.sample(t, robot.config.tool_length)
    motion = robot.motion(samples, phi, phi_dot, phi_ddot)
    tau = actuator_forces(robot, samples, phi, phi_dot, phi_ddot, f, motion=motion)
    lower, upper = force_bounds(robot.config, motion.q_dot)
    return DenseEvaluation(t=t, samples=samples, phi=phi, phi_dot=phi_dot, phi_ddot=phi_ddot,
                           f=f, motion=motion, tau=tau, lower=lower, upper=upper)


def verify(robot, dense, grid_t, grid_tau, grid_q_dot, max_fraction=0.005):
    """Verify a trajectory on its dense evaluation (:func:`evaluate_dense`) and on its own
    grid: the force bounds on both, every kinematic limit on the dense grid."""
    ok, why = kinematically_feasible(robot, dense.samples, dense.phi)
    message = ''
    if not np.all(ok):
        i = int(np.argmin(ok))
        message = (f'the {why[i]} limit fails at t = {dense.t[i]:.4f} s (phi = '
                   f'{dense.phi[i]:.4f} rad) between grid points')
    rate = (len(dense.t) - 1) / (dense.t[-1] - dense.t[0])
    return Verification(grid=force_violation(grid_t, grid_tau,
                                             *force_bounds(robot.config, grid_q_dot)),
                        dense=force_violation(dense.t, dense.tau, dense.lower, dense.upper),
                        dense_rate=float(rate), kinematics_ok=bool(np.all(ok)),
                        kinematics_error=message, max_fraction=max_fraction)
