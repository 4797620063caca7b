"""Exact verification of a plan with the full nonlinear model, on its grid and a dense one.

The optimizer works on a linearisation; this module does not. It recomputes ``tau`` by
Eq. 16 for the planned ``phi(t)`` (interpolated C2 between grid points), re-evaluates the
speed-dependent force bounds (Eq. 26) and every kinematic limit, and reports the worst
violation. A plan fails when the dense-grid force violation exceeds ``max_fraction`` of the
force range, or when a kinematic limit fails anywhere on the dense grid.
"""
from dataclasses import dataclass

import numpy as np

from .constraints.actuator_forces import bound_excess, force_bounds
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


def force_violation(config, t, tau, q_dot):
    lower, upper = force_bounds(config, q_dot)
    excess = bound_excess(tau, lower, upper)
    frac = excess / (upper - lower)
    j, k = np.unravel_index(int(np.argmax(frac)), frac.shape)
    return Violation(newtons=float(excess.max()), fraction=float(frac[j, k]), time=float(t[j]),
                     actuator=int(k) + 1)


def dense_times(duration, rate):
    n = max(2, int(np.ceil(duration * rate)) + 1)
    return np.linspace(0.0, duration, n)


def verify(robot, contour, t_dense, phi, phi_dot, phi_ddot, f, grid_t, grid_tau, grid_q_dot,
           rate, max_fraction=0.005):
    """Verify a trajectory given on a dense grid (already interpolated) and on its own grid."""
    samples = contour.sample(t_dense, robot.config.tool_length)
    motion = robot.motion(samples, phi, phi_dot, phi_ddot)
    tau = actuator_forces(robot, samples, phi, phi_dot, phi_ddot, f, motion=motion)
    ok, why = kinematically_feasible(robot, samples, phi)
    message = ''
    if not np.all(ok):
        i = int(np.argmin(ok))
        message = (f'the {why[i]} limit fails at t = {t_dense[i]:.4f} s (phi = {phi[i]:.4f} '
                   f'rad) between grid points')
    return Verification(grid=force_violation(robot.config, grid_t, grid_tau, grid_q_dot),
                        dense=force_violation(robot.config, t_dense, tau, motion.q_dot),
                        dense_rate=rate, kinematics_ok=bool(np.all(ok)),
                        kinematics_error=message, max_fraction=max_fraction), tau, motion
