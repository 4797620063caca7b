"""The position level of the model along a grid (docs/method.md §2-3): the legs' geometry,
the :class:`Pose` every rate level at that grid shares, the pose stepped in ``phi`` for the
complex step of :func:`~lap_planner.dynamics.linearise`, and a pose joined from pieces of the
grid."""
from dataclasses import dataclass

import numpy as np

from ..geometry import cross_c
from .jacobian import TransposedJacobian

# fields of a Pose or Rates that are not arrays along the grid
NOT_ALONG_THE_GRID = ('batch', 'pivot', 'unit_columns')


def join_along_grid(values):
    """One array from pieces along the grid (the last axis)."""
    if values[0] is None or len(values) == 1:
        return values[0]
    return np.concatenate(values, axis=-1)


@dataclass
class LegGeometry:
    """Position-level leg data for a batch of poses (leading axes ``...``)."""

    q: np.ndarray             # (..., 6) actuator coordinates, m
    joints: np.ndarray        # (..., 6, 3) platform joint positions p_i
    lower: np.ndarray         # (..., 6, 3) lower end of each link: B_i or slider S_i
    direction: np.ndarray     # (..., 6, 3) unit link direction l_i (lower -> platform)
    arms: np.ndarray          # (..., 6, 3) R r_i
    jacobian: np.ndarray      # (..., 6, 6) J_p, dq = J_p dX (Eq. 10)


@dataclass
class Pose:
    """The position level along a grid for one ``phi(t)``: what every rate level shares.

    Computed once per point by :meth:`~.base.Robot.pose` and kept component-first with the grid
    last (vectors ``(3, N)``, leg vectors ``(3, 6, N)``, matrices ``(3, 3, N)``): numpy's
    inner loops then run over the grid, not over 3 components or 6 legs, and a component
    or a leg is a contiguous row. The rate level (:meth:`~.base.Robot.rate_level`) may then be
    evaluated for a batch of ``(phi_dot, phi_ddot)``. The usual layouts (``R`` (N, 3, 3),
    :attr:`geometry`, the inertias) are views made on use.
    """

    Rc: np.ndarray                  # (3, 3, N) R, Eq. 17
    arms_c: np.ndarray              # (3, 6, N) R r_i
    direction_c: np.ndarray         # (3, 6, N) l_i
    q_c: np.ndarray                 # (6, N) actuator coordinates
    jacobian_c: np.ndarray          # (6, 6, N) J_p^T: [k, i] = J_p[i, k] (Eq. 10)
    joints_c: np.ndarray            # (3, 6, N) p_i
    lower_c: np.ndarray             # (3, 6, N) B_i or the slider S_i
    platform_inertia_c: np.ndarray  # (3, 3, N) about the mass centre, fixed frame
    spindle_inertia_c: np.ndarray   # (3, 3, N)
    given_c: np.ndarray             # (8, 3, N) the samples' w, omega0, alpha0, P_dot, P_ddot,
    #                                 omega0 x w, P_ddot - g, w x (P_ddot - g)

    @property
    def R(self):
        return self.Rc.transpose(2, 0, 1)

    @property
    def geometry(self):
        """The legs' :class:`LegGeometry` in the usual layout (views)."""
        legs = (lambda x: None if x is None else x.transpose(2, 1, 0))
        jac = self.jacobian_c
        return LegGeometry(q=self.q_c.T, joints=legs(self.joints_c), lower=legs(self.lower_c),
                           direction=legs(self.direction_c), arms=legs(self.arms_c),
                           jacobian=None if jac is None else jac.transpose(2, 1, 0))

    @property
    def platform_inertia(self):
        return self.platform_inertia_c.transpose(2, 0, 1)

    @property
    def spindle_inertia(self):
        return self.spindle_inertia_c.transpose(2, 0, 1)

    pivot: tuple = (0, 1, 2)        # legs of the solver's pivot block (Robot.pivot_legs)
    unit_columns: bool = False      # J_p^T's direction rows are unit vectors (no scaling)

    def solver(self):
        """:class:`TransposedJacobian` of this pose's ``J_p`` (factored once, on first use)."""
        if getattr(self, '_solver', None) is None:
            self._solver = TransposedJacobian(self.jacobian_c, self.pivot, self.unit_columns)
        return self._solver


class JoinedPose:
    """The :class:`Pose` of a grid computed in pieces: each field joined from the pieces on
    first use (the 1 kHz verification reads ``R``, the legs' geometry and ``J_p^T``; the
    rate level's copies stay in the pieces)."""

    def __init__(self, poses):
        self._poses = poses

    def __getattr__(self, key):         # only for attributes not yet set
        if key not in Pose.__dataclass_fields__:
            raise AttributeError(key)
        values = [getattr(p, key) for p in self._poses]
        value = values[0] if key in NOT_ALONG_THE_GRID else join_along_grid(values)
        setattr(self, key, value)
        return value

    R = Pose.R
    geometry = Pose.geometry
    platform_inertia = Pose.platform_inertia
    spindle_inertia = Pose.spindle_inertia
    solver = Pose.solver


def stepped_pose(pose, h, arms_dphi, q_dphi, dir_dphi, axisymmetric):
    """``pose`` at ``phi + i h`` to first order, as complex arrays: what the rate level needs
    of it (``q``, ``l``, ``s`` and the inertias) from their analytic ``d/dphi`` (``arms_dphi
    = w x s``, ``q_dphi``, ``dir_dphi``: :meth:`~.base.Robot.geometry_dphi_c`); with
    ``R' = [w]x R`` the inertias' is ``I' = [w]x I - I [w]x`` (Eq. 17), none for the bodies
    ``axisymmetric`` (platform, spindle) about ``w``."""
    w = pose.given_c[0]

    def step(x, dx):
        out = np.empty(x.shape, complex)
        out.real, out.imag = x, h * dx
        return out

    def inertia_step(axisymmetric, inertia):
        # [w]x I - I [w]x = [w]x I + ([w]x I)^T for symmetric I; none for I axisymmetric
        # about w (geometry.rotated_inertia_c's closed form is independent of phi)
        if axisymmetric:
            return inertia
        wi = cross_c(w[:, None], inertia)
        return step(inertia, wi + wi.transpose(1, 0, 2))

    return Pose(Rc=None, arms_c=step(pose.arms_c, arms_dphi),
                direction_c=step(pose.direction_c, dir_dphi),
                q_c=step(pose.q_c, q_dphi), jacobian_c=None, joints_c=None, lower_c=None,
                platform_inertia_c=inertia_step(axisymmetric[0], pose.platform_inertia_c),
                spindle_inertia_c=inertia_step(axisymmetric[1], pose.spindle_inertia_c),
                given_c=pose.given_c, pivot=pose.pivot, unit_columns=pose.unit_columns)
