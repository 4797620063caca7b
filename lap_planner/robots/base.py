"""The robot protocol: what a robot type (the Stewart platform, the Hexaglide) implements,
and what every type shares on top of it: the pose along a grid, its rate level, the motion
in pieces, the bodies, the kinematic limits and the home pose.

Conventions (docs/method.md §2-3): ``X = [P; Psi]`` is the platform's pose (mass centre and a
virtual rotation), ``R = R0 Rot(e_z, phi)`` (Eq. 17), ``omega = omega0 + phi_dot w`` (Eq. 18),
``alpha = alpha0 + phi_dot (omega0 x w) + phi_ddot w`` (Eq. 19). Each body's Jacobian ``J_b``
(6x6) maps ``dX`` to the displacement of its mass centre and its rotation.
"""
import abc
from functools import wraps

import numpy as np

from ..config import GRAVITY
from ..contours.base import spin_of
from ..errors import ConfigError, KinematicsError
from ..geometry import axis_angle, cross_c, dot, is_axisymmetric, rot_z, rotated_inertia_c
from .bodies import platform_and_spindle
from .jacobian import best_pivot
from .motion import BLOCK, RobotMotion, blocks
from .pose import Pose, stepped_pose
from .rates import (Rates, add_platform_and_spindle, add_rotor, joint_rates, platform_rates,
                    rotor_constants)


def derived(build):
    """A property of the robot computed from its config once (constants of the model's
    closed forms): recomputed when ``robot.config`` is replaced, never pickled or copied
    (:meth:`Robot.__getstate__`), so the setup cache's digest of a robot sees only its
    config."""
    name = build.__name__

    @wraps(build)
    def get(self):
        cache = self.__dict__.setdefault('_derived', {})
        hit = cache.get(name)
        if hit is None or hit[0] is not self.config:
            hit = cache[name] = (self.config, build(self))
        return hit[1]
    return property(get)


def platform_orientation(R0, phi):
    """``R(phi) = R0 Rot(e_z, phi)`` (Eq. 17)."""
    return R0 @ rot_z(phi)


class Robot(abc.ABC):
    """A linearly actuated platform manipulator (LAP) built from a :class:`RobotConfig`.

    The protocol of a robot type (:class:`.stewart.StewartPlatform`,
    :class:`.hexaglide.Hexaglide`): a subclass sets ``kind`` (its configuration's ``type``;
    registered in :data:`lap_planner.robots.KINDS`) and implements the leg kinematics twice,
    for the user's arrays (leading axes ``...``) and for the model's component-first ones
    (the component axis first, the N poses last):

    - :meth:`geometry` ``(P (..., 3), R (..., 3, 3))`` -> :class:`~.pose.LegGeometry`;
    - :meth:`leg_motion` ``(geo, p_dot, p_ddot (..., 6, 3))`` -> ``q_dot, q_ddot (..., 6)``
      and the two links' :class:`~.bodies.BodyMotion`;
    - :meth:`geometry_c` ``(P (3, N), arms (3, 6, N))`` -> ``q (6, N)``, ``joints``,
      ``lower``, ``direction (3, 6, N)``, ``J_p^T (6, 6, N)``;
    - :meth:`geometry_dphi_c` ``(pose, arms_dphi (3, 6, N))`` -> their derivatives in phi;
    - :meth:`leg_rates` ``(pose, p_dot, p_ddot (3, K, 6, N))`` -> ``q_dot, q_ddot
      (K, 6, N)`` and the links' summed wrenches ``y (3, K, 6, N)``.

    Optional: :meth:`reachable` (default: every pose), :meth:`config_fields` and
    ``axisymmetric_links`` (its configuration), ``unit_columns``. Everything else is
    shared: the pose (:mod:`.pose`), the rate level (:mod:`.rates`), the motion in pieces
    (:mod:`.motion`), the bodies (:mod:`.bodies`), ``J_p^T`` factored (:mod:`.jacobian`) and
    the dynamics of :mod:`lap_planner.dynamics` (docs/architecture.md, "The robot models").
    """

    kind = ''
    axisymmetric_links = False      # link inertias given as axisymmetric (config parsing)
    unit_columns = False        # J_p^T's direction rows are unit vectors (Pose.unit_columns)

    @staticmethod
    def config_fields(data, stroke):
        """The type's own configuration fields, validated (``data`` the file's mapping,
        ``stroke`` the validated actuator stroke): a dict of :class:`RobotConfig` fields."""
        return {}

    def __init__(self, config):
        self.config = config

    def __getstate__(self):
        """The robot without its :func:`derived` constants (pickles, copies)."""
        state = dict(self.__dict__)
        state.pop('_derived', None)
        return state

    # -- position level ------------------------------------------------------------------
    @abc.abstractmethod
    def geometry(self, P, R):
        """Leg geometry for poses ``P`` (..., 3), ``R`` (..., 3, 3)."""
        raise NotImplementedError

    def reachable(self, P, R):
        """Boolean (...) mask: the inverse kinematics has a real solution."""
        return np.ones(np.shape(P)[:-1], dtype=bool)

    def inverse_kinematics(self, P, R):
        """Actuator coordinates ``q`` (..., 6); raises :class:`KinematicsError` if unreachable."""
        if not np.all(self.reachable(P, R)):
            raise KinematicsError('pose not reachable: a link cannot span the distance')
        return self.geometry(P, R).q

    def forward_kinematics(self, q, P_guess, R_guess, tol=1e-12, max_iter=50):
        """Pose ``(P, R)`` with ``inverse_kinematics = q``, by Newton's method on ``J_p``."""
        P, R = np.array(P_guess, dtype=float), np.array(R_guess, dtype=float)
        for _ in range(max_iter):
            geo = self.geometry(P, R)
            err = q - geo.q
            if np.max(np.abs(err)) < tol:
                return P, R
            step = np.linalg.solve(geo.jacobian, err)
            P = P + step[:3]
            ang = np.linalg.norm(step[3:])
            if ang > 0:
                R = axis_angle(step[3:] / ang, ang) @ R
        raise KinematicsError('forward kinematics did not converge')

    # -- motion level --------------------------------------------------------------------
    @abc.abstractmethod
    def leg_motion(self, geo, p_dot, p_ddot):
        """``q_dot, q_ddot`` (..., 6) and the two link bodies, from the platform joints'
        ``p_dot``, ``p_ddot`` (..., 6, 3)."""
        raise NotImplementedError

    def pose(self, samples, phi):
        """The position level (:class:`Pose`) for ``phi`` (N,) along the grid; complex
        ``phi`` for complex-step differentiation. ``R = R0 Rot(e_z, phi)`` (Eq. 17) as its
        columns ``c u + s v``, ``c v - s u``, ``w``; the inertias by
        :func:`~lap_planner.geometry.rotated_inertia_c`."""
        cfg = self.config
        n = len(samples)
        phi = np.broadcast_to(phi, (n,))
        c, s = np.cos(phi), np.sin(phi)
        R0 = samples.R0.transpose(1, 2, 0)                    # (3, 3, N) view
        Rc = np.empty((3, 3, n), dtype=np.result_type(phi, float))
        np.multiply(R0[:, 0], c, out=Rc[:, 0])
        Rc[:, 0] += R0[:, 1] * s
        np.multiply(R0[:, 1], c, out=Rc[:, 1])
        Rc[:, 1] -= R0[:, 0] * s
        Rc[:, 2] = R0[:, 2]
        given = np.empty((8, 3, n))
        for k, x in enumerate((samples.omega0, samples.alpha0, samples.P_dot, samples.P_ddot)):
            given[k + 1] = x.T
        given[0] = R0[:, 2]
        cross_c(given[1], given[0], out=given[5])             # omega0 x w (Eq. 19)
        np.subtract(given[4], GRAVITY[:, None], out=given[6])   # P_ddot - g
        cross_c(given[0], given[6], out=given[7])             # w x (P_ddot - g)
        arms = np.matmul(cfg.platform_joints, Rc)             # (3, 6, N) R r_i
        q, joints, lower, direction, jac = self.geometry_c(samples.P.T, arms)
        return Pose(Rc=Rc, arms_c=arms, direction_c=direction, q_c=q, jacobian_c=jac,
                    joints_c=joints, lower_c=lower,
                    platform_inertia_c=rotated_inertia_c(cfg.platform.inertia, Rc, given[0],
                                                         self._axisymmetric_bodies[0]),
                    spindle_inertia_c=rotated_inertia_c(cfg.spindle.inertia, Rc, given[0],
                                                        self._axisymmetric_bodies[1]),
                    given_c=given, pivot=self.pivot_legs, unit_columns=self.unit_columns)

    @derived
    def _axisymmetric_bodies(self):
        """Whether the platform's and the spindle's inertias are ``diag(a, a, c)``."""
        return tuple(is_axisymmetric(b.inertia)
                     for b in (self.config.platform, self.config.spindle))

    @abc.abstractmethod
    def geometry_c(self, P, arms):
        """Component-first leg geometry from ``P`` (3, N) and ``arms`` (3, 6, N):
        ``q`` (6, N), ``joints``, ``lower``, ``direction`` (3, 6, N) and ``J_p^T`` (6, 6, N)
        (:attr:`Pose.jacobian_c`)."""
        raise NotImplementedError

    @derived
    def pivot_legs(self):
        """The three legs whose directions make the best-conditioned pivot block of
        ``J_p^T`` (:class:`~.jacobian.TransposedJacobian`): of the triples that are slices
        (no gathers), the largest smallest Hadamard ratio at the home pose turned about its
        axis through a full turn (:func:`~.jacobian.best_pivot`)."""
        cfg = self.config
        turns = np.linspace(-np.pi, np.pi, 37)
        R = self.home_rotation() @ rot_z(turns)
        P = np.broadcast_to(cfg.home_position, (len(turns), 3))
        if not np.all(self.reachable(P, R)):
            return (0, 1, 2)
        return best_pivot(np.swapaxes(self.geometry(P, R).jacobian, -1, -2)[:, :3])

    @abc.abstractmethod
    def geometry_dphi_c(self, pose, arms_dphi):
        """``d q / d phi`` (6, N), ``d l / d phi`` (3, 6, N), ``d J_p^T / d phi`` (6, 6, N) of
        :meth:`geometry_c` given ``d s / d phi = w x s``."""
        raise NotImplementedError

    def pose_step(self, samples, pose, h):
        """The pose at ``phi + i h`` to first order (what the rate level needs of it:
        ``q``, ``l``, ``s`` and the inertias), from the analytic ``d/dphi``:
        ``R' = [w]x R``, so ``s' = w x s`` and ``I' = [w]x I - I [w]x`` (Eq. 17). Complex
        step through the rate level only, with no complex geometry; returns
        ``(complex pose, d J_p^T / d phi)`` (6, 6, N)."""
        arms_dphi = cross_c(pose.given_c[0][:, None], pose.arms_c)
        q_dphi, dir_dphi, jac_dphi = self.geometry_dphi_c(pose, arms_dphi)
        return (stepped_pose(pose, h, arms_dphi, q_dphi, dir_dphi, self._axisymmetric_bodies),
                jac_dphi)

    @derived
    def _rotor(self):
        """The platform and spindle as one rotor about ``w`` (both inertias axisymmetric
        about the body's z axis): :func:`~.rates.rotor_constants`, or None."""
        if not all(self._axisymmetric_bodies):
            return None
        return rotor_constants(self.config)

    @abc.abstractmethod
    def leg_rates(self, pose, p_dot, p_ddot):
        """``q_dot, q_ddot`` (K, 6, N) and ``y`` (3, K, 6, N): the two links' wrenches on
        ``dp_i``, ``J_k^T F_k = [y; s x y]`` summed over the links, from the joints'
        component-first ``p_dot``, ``p_ddot`` (3, K, 6, N)."""
        raise NotImplementedError

    def rate_level(self, pose, samples, phi_dot, phi_ddot):
        """:class:`~.rates.Rates` at ``pose`` for ``phi_dot``, ``phi_ddot`` of shape ``(N,)``
        or ``(K, N)`` (a batch of rate sets shares the pose), with the generalised inertial
        force ``sum_b J_b^T F_b`` (Eq. 7, 16) of all 14 bodies, each summed in closed form:
        the legs' by the type (:meth:`leg_rates`), the platform's and the spindle's as one
        rotor where both are axisymmetric about ``w`` (:func:`~.rates.add_rotor`).

        Computed component-first (``(3, K, N)``, legs ``(3, K, 6, N)``)."""
        n = pose.q_c.shape[-1]
        pd, pdd = np.broadcast_arrays(np.asarray(phi_dot), np.asarray(phi_ddot))
        batch = pd.shape[:-1]
        pd, pdd = pd.reshape(-1, n), pdd.reshape(-1, n)                 # (K, N)
        w, om0, al0, P_dot, P_ddot, om0_w, P_ddot_g, w_P_ddot_g = pose.given_c[:, :, None]
        omega, alpha = platform_rates(w, om0, al0, om0_w, pd, pdd)      # (3, K, N)
        p_dot, p_ddot = joint_rates(pose.arms_c, P_dot, P_ddot, omega, alpha)
        q_dot, q_ddot, y = self.leg_rates(pose, p_dot, p_ddot)
        inertial = np.empty((6,) + omega.shape[1:], np.result_type(omega, y))
        force, moment = inertial[:3], inertial[3:]
        y.sum(axis=-2, out=force)
        cross_c(pose.arms_c[:, None], y).sum(axis=-2, out=moment)
        given, spin = (w, P_ddot_g, w_P_ddot_g), spin_of(samples, self.config)
        if self._rotor is not None:
            add_rotor(self._rotor, omega, alpha, given, force, moment, spin)
        else:
            add_platform_and_spindle(self.config, pose, omega, alpha, given, force, moment,
                                     spin)
        return Rates(omega_c=omega, alpha_c=alpha, p_dot_c=p_dot, p_ddot_c=p_ddot,
                     q_dot_c=q_dot, q_ddot_c=q_ddot, inertial_c=inertial, batch=batch)

    def motion(self, samples, phi, phi_dot=0.0, phi_ddot=0.0, block=BLOCK):
        """Full motion of all 14 bodies along the grid, for the redundant angle ``phi(t)``.

        Parameters
        ----------
        samples : MotionSamples
            The given motion, ``N`` points.
        phi, phi_dot, phi_ddot : array_like, shape (N,)
            The redundant rotation and its derivatives (may be complex for complex-step
            differentiation).
        block : int
            Points per piece of the grid the motion is computed in (for the cache;
            :data:`~.motion.BLOCK`).
        """
        n = len(samples)
        phi, phi_dot, phi_ddot = (np.broadcast_to(np.asarray(x), (n,)) for x in
                                  (phi, phi_dot, phi_ddot))
        parts, pieces = [], blocks(n, block)
        for part in pieces:         # cache-sized pieces
            sub = samples.take(part) if len(pieces) > 1 else samples
            pose = self.pose(sub, phi[part])
            parts.append((part, pose, self.rate_level(pose, sub, phi_dot[part], phi_ddot[part])))
        return RobotMotion(self, samples, parts)

    def bodies(self, samples, pose, rates):
        """The 14 bodies' own motion (:class:`~.bodies.BodyMotion`: platform, spindle, link1,
        link2) at one rate set (leading axis ``N``): positions, velocities, Jacobians,
        inertias."""
        links = self.leg_motion(pose.geometry, rates.p_dot, rates.p_ddot)[2]
        return platform_and_spindle(self.config, samples, pose, rates) + links

    # -- kinematic limits ----------------------------------------------------------------
    def joint_angles(self, geo, R):
        """Passive-joint deflections (..., 6) at the base and at the platform, radians.

        Each joint has a neutral axis (``joint_limits.base_joint_axes`` in the fixed frame,
        default ``+Z``; ``joint_limits.platform_joint_axes`` in the platform frame, default
        ``+W``); the deflection is the angle between the link and that axis.
        """
        base, plat = self.joint_cosines(geo, R)
        return np.arccos(np.clip(base, -1.0, 1.0)), np.arccos(np.clip(plat, -1.0, 1.0))

    def joint_cosines(self, geo, R):
        """Cosines (..., 6) of :meth:`joint_angles` (not clipped to [-1, 1]): the limit checks
        compare them with the cosine of the limit, without an arccos per joint. The platform
        axes ``a_k`` are turned into the fixed frame as ``R a_k`` by one matrix product over
        all poses (``(.., 3) x (3, 6)``)."""
        cfg = self.config
        lhat = np.real(geo.direction)
        R = np.real(R)
        base = dot(lhat, cfg.base_joint_axes)
        axes = (R.reshape(-1, 3) @ cfg.platform_joint_axes.T).reshape(R.shape[:-1] + (6,))
        plat = np.einsum('...ki,...ik->...k', lhat, axes)
        return base, plat

    def home_rotation(self):
        """The platform's home orientation (3, 3): the smallest rotation taking the fixed
        ``+Z`` to ``home.axis``; contours' reference ``phi`` keeps the platform near it."""
        w = self.config.home_axis
        z = np.array([0.0, 0.0, 1.0])
        k = np.cross(z, w)
        sin = np.linalg.norm(k)
        if sin < 1e-12:
            return np.eye(3) if w[2] > 0 else np.diag([1.0, -1.0, -1.0])
        return axis_angle(k / sin, np.arctan2(sin, w[2]))

    def check_home(self):
        """Raise :class:`ConfigError` unless the home pose is reachable and not singular."""
        cfg = self.config
        R = self.home_rotation()
        if not self.reachable(cfg.home_position, R):
            raise ConfigError('home', 'home pose is not reachable: a link cannot span the '
                              'distance to its platform joint')
        geo = self.geometry(cfg.home_position, R)
        cond = np.linalg.cond(geo.jacobian)
        if not np.isfinite(cond) or cond > cfg.max_condition:
            raise ConfigError('home', f'home pose is singular or too close to a singularity '
                              f'(cond(J_p) = {cond:.3g} > {cfg.max_condition:g})')
        lo, hi = cfg.stroke
        if np.any(geo.q < lo - 1e-9) or np.any(geo.q > hi + 1e-9):
            raise ConfigError('actuators.stroke', f'home pose needs q = '
                              f'{np.round(geo.q, 4).tolist()} m, outside [{lo}, {hi}]')
        return geo
