"""The model's 14 bodies one by one (platform, spindle, two links per leg): each body's own
motion, inertia and Jacobian ``J_b`` (6x6, ``d[c; theta] = J_b dX``) along the grid, for the
energy balance and the kinematic tests; the inverse dynamics sums them in closed form instead
(:mod:`.rates`)."""
from dataclasses import dataclass

import numpy as np

from ..contours.base import spin_of
from ..geometry import dot, lift, skew


@dataclass
class BodyMotion:
    """One rigid body (or one per leg) along the grid: leading axes ``(N,)`` or ``(N, 6)``.

    The body's Jacobian ``J_b`` (``d[c; theta] = J_b dX``) is kept either whole
    (``jacobian_matrix``, platform and spindle) or, for the links, as its factors
    ``link_maps = (T, W, s)`` with ``J_b = [T; W] G(s)``, ``G(s) = [I, -[s]x]`` (the joint's
    displacement): :meth:`generalised` then needs no 6x6 product per link and point. Likewise
    an axisymmetric link's inertia is kept as ``axial = (I_t, I_a, l)``, not as a matrix
    (:meth:`inertia_times`: ``I_t (E - l l^T) + I_a l l^T`` applied to a vector).
    """

    name: str
    mass: np.ndarray          # broadcastable to the leading axes
    position: np.ndarray      # (..., 3) mass centre, fixed frame
    velocity: np.ndarray      # (..., 3)
    acceleration: np.ndarray  # (..., 3)
    omega: np.ndarray         # (..., 3) angular velocity
    alpha: np.ndarray         # (..., 3) angular acceleration
    inertia_matrix: np.ndarray = None    # (..., 3, 3) about the mass centre, fixed frame
    jacobian_matrix: np.ndarray = None   # (..., 6, 6)
    link_maps: tuple = None              # (T (..., 3, 3), W (..., 3, 3), s (..., 3))
    axial: tuple = None                  # (I_t (6, 1), I_a (6, 1), axis l (..., 6, 3))

    def inertia_times(self, v):
        """``I v`` (..., 3); for an axisymmetric link ``I_t v + (I_a - I_t)(l . v) l``."""
        if self.axial is None:
            return np.einsum('...ij,...j->...i', self.inertia_matrix, v)
        transverse, axial, axis = self.axial
        return transverse * v + (axial - transverse) * dot(axis, v)[..., None] * axis

    @property
    def jacobian(self):
        """``J_b`` (..., 6, 6)."""
        if self.link_maps is None:
            return self.jacobian_matrix
        T, W, s = self.link_maps
        return np.concatenate([T, W], axis=-2) @ lift(s)

    def generalised(self, wrench):
        """``J_b^T F_b`` (..., 6): a wrench on the body as a generalised force on ``dX``.

        For a link ``J_b^T F = [y; s x y]`` with ``y = T^T f + W^T n``.
        """
        if self.link_maps is None:
            return np.einsum('...ji,...j->...i', self.jacobian_matrix, wrench)
        T, W, s = self.link_maps
        y = (np.einsum('...ji,...j->...i', T, wrench[..., :3])
             + np.einsum('...ji,...j->...i', W, wrench[..., 3:]))
        return np.concatenate([y, np.cross(s, y)], axis=-1)


def leg_body(name, mass, pos, vel, acc, omega, alpha, translation, rotation, arms,
             moments=None, direction=None):
    """A per-leg body whose Jacobian is ``[T; W] G_i`` with ``T, W`` acting on ``dp_i``;
    axisymmetric about ``direction`` with principal ``moments`` (6, 3, 3), or, without them,
    a point mass (the Hexaglide's slider translates)."""
    T, W = (np.broadcast_to(x, np.shape(arms) + (3,)) for x in (translation, rotation))
    if moments is None:
        # zero moments about any axis: I v = 0 without a (N, 6, 3, 3) matrix of zeros
        moments, direction = np.zeros((6, 3, 3)), arms
    axial = (moments[:, 0, 0][:, None], moments[:, 2, 2][:, None], direction)
    return BodyMotion(name, mass, pos, vel, acc, omega, alpha, link_maps=(T, W, arms),
                      axial=axial)


def platform_and_spindle(config, samples, pose, rates):
    """The platform's and the spindle's :class:`BodyMotion` at one rate set (leading axis
    ``N``): positions, velocities, accelerations (Eq. 20-23), inertias, Jacobians."""
    n = len(samples)
    omega, alpha = rates.omega, rates.alpha
    eye6 = np.broadcast_to(np.eye(6), (n, 6, 6))
    platform = BodyMotion('platform', np.asarray(config.platform.mass), samples.P,
                          samples.P_dot, samples.P_ddot, omega, alpha,
                          inertia_matrix=pose.platform_inertia, jacobian_matrix=eye6)
    w = samples.w
    rho_w = float(config.spindle.offset) * w
    spin, spin_dot = spin_of(samples, config)
    spin = np.asarray(spin)[..., None]
    run_up = 0.0 if spin_dot is None else spin_dot[:, None] * w
    js = np.zeros((n, 6, 6), dtype=rho_w.dtype)
    js[:, :3, :3] = np.eye(3)
    js[:, 3:, 3:] = np.eye(3)
    js[:, :3, 3:] = -skew(rho_w)
    spindle = BodyMotion(
        'spindle', np.asarray(config.spindle.mass), samples.P + rho_w,
        samples.P_dot + np.cross(omega, rho_w),
        samples.P_ddot + np.cross(alpha, rho_w) + np.cross(omega, np.cross(omega, rho_w)),
        omega + spin * w, alpha + spin * np.cross(omega, w) + run_up,   # Eq. 20-23
        inertia_matrix=pose.spindle_inertia, jacobian_matrix=js)
    return [platform, spindle]
