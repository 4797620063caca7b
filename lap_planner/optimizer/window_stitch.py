"""The plan of a whole program from its cores (:mod:`.windows`): the program's grid series
(a joint point once, with the agreed joint state), the stitched C2 ``phi(t)``, the force law
the cores planned with, and the combined verification."""
import numpy as np

from ..verification import Verification
from .context import StepForce, mask_force
from .discretisation import interpolate


def stitch(result, joints, force, h, result_contour):
    """The program's grid series from the cores (joint points once, with the joint state),
    the stitched C2 ``phi(t)``, the combined verification."""
    wins = result.windows
    if any(w.phi is None for w in wins):
        return
    mismatch = 0.0
    for k, w in enumerate(wins):
        if k in joints:
            j = np.array(joints[k])
            mismatch = max(mismatch, float(np.max(np.abs(
                np.array([w.phi[0], w.phi_dot[0], w.phi_ddot[0]]) - j))))
            mismatch = max(mismatch, float(np.max(np.abs(np.array(
                [wins[k - 1].phi[-1], wins[k - 1].phi_dot[-1], wins[k - 1].phi_ddot[-1]]) - j))))
    result.joint_mismatch = mismatch

    def cat(key):
        parts = [getattr(w, key) for w in wins]
        return np.concatenate([parts[0]] + [p[1:] for p in parts[1:]])

    for key in ('t', 'phi', 'phi_dot', 'phi_ddot', 'f', 'tau', 'q', 'q_dot', 'tau_lower',
                'tau_upper', 'phi_lower', 'phi_upper'):
        setattr(result, key, cat(key))
    for k in joints:                     # the joint's state, exactly, on both sides
        i = int(np.searchsorted(result.t, wins[k].t0 - 0.5 * h))
        result.phi[i], result.phi_dot[i], result.phi_ddot[i] = joints[k]
    result.initial = {'phi': np.concatenate([wins[0].initial_phi] + [w.initial_phi[1:]
                                                                     for w in wins[1:]]),
                      'f_max': np.concatenate([wins[0].initial_f_max]
                                              + [w.initial_f_max[1:] for w in wins[1:]])}
    result.interpolant = interpolate(result.t, result.phi, result.phi_dot, 'cubic')
    result.cutting_mask = getattr(result_contour, 'cutting_mask', None)
    if result.cutting_mask is not None:
        result.cutting = np.asarray(result.cutting_mask(result.t), dtype=bool)
    result.force_profile = _published_force(result, force, result_contour)
    result.iterations = [it for w in result.first_pass + wins for it in w.iterations]
    result.refined_points = sum(w.refined_points for w in wins)
    result.converged = all(w.converged for w in wins)
    result.f_const = force if result.options.problem == 'p2' else None
    margins = [w.margin for w in wins if w.margin is not None]
    if result.options.problem == 'margin' and margins:
        result.margin = min(margins)
    result.verification = _combined(w.verification for w in wins)
    result.work = {k: sum(w.work[k] for w in wins) for k in wins[0].work}


class _GivenForce:
    """A given force law on the cutting instants, 0 elsewhere: ``level`` (N) or the
    contour's own ``force_profile`` (picklable)."""

    def __init__(self, contour, level=None):
        self.contour, self.level = contour, level

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        f = (np.full(t.shape, float(self.level)) if self.level is not None
             else np.asarray(self.contour.force_profile(t), dtype=float))
        return mask_force(self.contour, t, f)


def _published_force(result, force, contour):
    """The whole program's ``f(t)`` as the cores planned it, a step at every cut / rapid
    switch: P2's ``f*`` or the margin's given force where the program cuts; P1's grid
    force as :class:`.context.StepForce`; None (linear) on a program without a mask."""
    opts = result.options
    if force is not None:
        return _GivenForce(contour, force)
    if opts.problem == 'margin':
        if opts.force is not None:
            return _GivenForce(contour, opts.force)
        return _GivenForce(contour) if contour.force_profile is not None else None
    if result.cutting is not None and not result.cutting.all():
        return StepForce(result.t, result.f, result.cutting, contour)
    return None


def _combined(verifications):
    vs = list(verifications)
    if any(v is None for v in vs):
        return None
    grid = max((v.grid for v in vs), key=lambda x: x.fraction)
    dense = max((v.dense for v in vs), key=lambda x: x.fraction)
    bad = [v for v in vs if not v.kinematics_ok]
    return Verification(grid=grid, dense=dense, dense_rate=min(v.dense_rate for v in vs),
                        kinematics_ok=not bad,
                        kinematics_error=bad[0].kinematics_error if bad else '',
                        max_fraction=vs[0].max_fraction)
