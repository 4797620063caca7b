"""What the Stewart platform and the Hexaglide share: the platform, the spindle, the legs' API.

Conventions (docs/method.md §2-3): ``X = [P; Psi]`` is the platform's pose (mass centre and a
virtual rotation), ``R = R0 Rot(e_z, phi)`` (Eq. 17), ``omega = omega0 + phi_dot w`` (Eq. 18),
``alpha = alpha0 + phi_dot (omega0 x w) + phi_ddot w`` (Eq. 19). Each body's Jacobian ``J_b``
(6x6) maps ``dX`` to the displacement of its mass centre and its rotation.
"""
from dataclasses import dataclass

import numpy as np

from ..config import GRAVITY
from ..errors import KinematicsError
from ..geometry import axis_angle, dot, rot_z, skew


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

    Computed once per point by :meth:`Robot.pose` (the orientation, the legs' geometry with
    ``J_p``, the platform's and the spindle's inertias in the fixed frame); the rate level
    (:meth:`Robot.rate_level`) may then be evaluated for a batch of ``(phi_dot, phi_ddot)``.
    The ``*_c`` copies are component-first, legs before the grid (``(3, 1, 6, N)``,
    ``(3, 3, 1, N)``), the layout the rate level computes in: numpy's inner loops then run
    over ``N``, not over the 3 components or the 6 legs.
    """

    R: np.ndarray                 # (N, 3, 3), Eq. 17
    geometry: LegGeometry
    platform_inertia: np.ndarray  # (N, 3, 3) about the mass centre, fixed frame
    spindle_inertia: np.ndarray   # (N, 3, 3)
    arms_c: np.ndarray            # (3, 1, 6, N) R r_i
    direction_c: np.ndarray       # (3, 1, 6, N) l_i
    q_c: np.ndarray               # (6, N) actuator coordinates
    platform_inertia_c: np.ndarray  # (3, 3, 1, N)
    spindle_inertia_c: np.ndarray   # (3, 3, 1, N)


@dataclass
class Rates:
    """The rate level for a batch of ``(phi_dot, phi_ddot)`` at one :class:`Pose`: leading
    axes ``(..., N)`` (the batch's, then the grid's)."""

    omega: np.ndarray        # (..., N, 3) platform, Eq. 18
    alpha: np.ndarray        # (..., N, 3) Eq. 19
    p_dot: np.ndarray        # (..., N, 6, 3) platform joints
    p_ddot: np.ndarray       # (..., N, 6, 3)
    q_dot: np.ndarray        # (..., N, 6)
    q_ddot: np.ndarray       # (..., N, 6)
    inertial: np.ndarray     # (..., N, 6) sum_b J_b^T F_b over the 14 bodies (Eq. 16)


BLOCK = 1024     # points per piece of the model's evaluations (bench/bench_model.py)


def blocks(n, size=None):
    """Slices cutting ``range(n)`` into equal pieces of at most ``size`` (:data:`BLOCK`)
    points."""
    k = max(1, -(-n // (size or BLOCK)))
    edges = [n * i // k for i in range(k + 1)]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


_GRID_AXIS = {'arms_c': 3, 'direction_c': 3, 'q_c': 1, 'platform_inertia_c': 3,
              'spindle_inertia_c': 3}


def concatenate(parts):
    """One :class:`Pose`, :class:`Rates` or :class:`LegGeometry` from pieces along the grid
    (unbatched: the grid is the leading axis but for the component-first copies)."""
    first = parts[0]
    out = {}
    for key in first.__dataclass_fields__:
        values = [getattr(p, key) for p in parts]
        if isinstance(values[0], LegGeometry):
            out[key] = concatenate(values)
        else:
            out[key] = np.concatenate(values, axis=_GRID_AXIS.get(key, 0))
    return type(first)(**out)


def leg_components(v):
    """Component-first, legs-before-grid copy ``(3, 1, 6, N)`` of leg vectors (N, 6, 3)."""
    return np.ascontiguousarray(np.transpose(v, (2, 1, 0)))[:, None]


def components(v):
    """Component-first copy ``(3, 1, ...)`` of vectors ``v`` (..., 3)."""
    return np.ascontiguousarray(np.moveaxis(v, -1, 0))[:, None]


def cross_c(a, b):
    """Cross product of component-first vectors (3, ...)."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def dot_c(a, b):
    """Dot product of component-first vectors (3, ...) -> (...)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def matvec_c(M, v):
    """``M v`` for component-first matrices (3, 3, ...) and vectors (3, ...)."""
    return np.stack([M[i, 0] * v[0] + M[i, 1] * v[1] + M[i, 2] * v[2] for i in range(3)])


GRAVITY_C = GRAVITY.reshape(3, 1, 1)        # component-first, for (3, K, N) arrays


class RobotMotion:
    """Everything the dynamics needs along a grid: a :class:`Pose` and its :class:`Rates`,
    possibly as pieces of the grid (``parts``: ``(slice, Pose, Rates)``, see :data:`BLOCK`).

    Each field is joined from the pieces on first use (the 1 kHz verification reads a few
    of them); ``bodies`` (the 14 bodies' own motion, :class:`BodyMotion`: energy, kinematic
    tests) is built on first use too. Eq. 16 needs only ``inertial`` and ``jacobian``.
    """

    def __init__(self, robot, samples, parts):
        self._robot, self._samples, self.parts = robot, samples, parts
        self._joined = {}

    def _join(self, key, field):
        if key not in self._joined:
            values = [field(pose, rates) for _, pose, rates in self.parts]
            self._joined[key] = (values[0] if len(values) == 1 else
                                 concatenate(values) if hasattr(values[0], '__dataclass_fields__')
                                 else np.concatenate(values))
        return self._joined[key]

    pose = property(lambda self: self._join('pose', lambda p, r: p))
    rates = property(lambda self: self._join('rates', lambda p, r: r))
    R = property(lambda self: self._join('R', lambda p, r: p.R))
    geometry = property(lambda self: self._join('geometry', lambda p, r: p.geometry))
    omega = property(lambda self: self._join('omega', lambda p, r: r.omega))
    alpha = property(lambda self: self._join('alpha', lambda p, r: r.alpha))
    q_dot = property(lambda self: self._join('q_dot', lambda p, r: r.q_dot))
    q_ddot = property(lambda self: self._join('q_ddot', lambda p, r: r.q_ddot))
    inertial = property(lambda self: self._join('inertial', lambda p, r: r.inertial))

    @property
    def q(self):
        return self.geometry.q

    @property
    def jacobian(self):
        return self.geometry.jacobian

    @property
    def bodies(self):
        """BodyMotion: platform, spindle, link1, link2 (built once, on first use)."""
        if 'bodies' not in self._joined:
            self._joined['bodies'] = self._robot.bodies(self._samples, self.pose, self.rates)
        return self._joined['bodies']


def platform_orientation(R0, phi):
    """``R(phi) = R0 Rot(e_z, phi)`` (Eq. 17)."""
    return R0 @ rot_z(phi)


def lift(arms):
    """``G_i = [I, -[s_i]x]`` (..., 3, 6): joint displacement from ``dX``."""
    eye = np.broadcast_to(np.eye(3), arms.shape[:-1] + (3, 3))
    return np.concatenate([eye, -skew(arms)], axis=-1)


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


class Robot:
    """A linearly actuated platform manipulator (LAP) built from a :class:`RobotConfig`."""

    kind = ''

    def __init__(self, config):
        self.config = config

    # -- position level ------------------------------------------------------------------
    def geometry(self, P, R):
        """Leg geometry for poses ``P`` (..., 3), ``R`` (..., 3, 3). Subclasses implement."""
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
    def leg_motion(self, geo, p_dot, p_ddot):
        """``q_dot, q_ddot`` and the two link bodies. Subclasses implement."""
        raise NotImplementedError

    def pose(self, samples, phi):
        """The position level (:class:`Pose`) for ``phi`` (N,) along the grid; complex
        ``phi`` for complex-step differentiation."""
        cfg = self.config
        R = platform_orientation(samples.R0, np.broadcast_to(phi, (len(samples),)))
        Rt = np.swapaxes(R, -1, -2)
        geo = self.geometry(samples.P, R)
        Ip, Is = R @ cfg.platform.inertia @ Rt, R @ cfg.spindle.inertia @ Rt
        return Pose(R=R, geometry=geo, platform_inertia=Ip, spindle_inertia=Is,
                    arms_c=leg_components(geo.arms),
                    direction_c=leg_components(geo.direction),
                    q_c=np.ascontiguousarray(geo.q.T),
                    platform_inertia_c=np.moveaxis(Ip, 0, -1)[:, :, None],
                    spindle_inertia_c=np.moveaxis(Is, 0, -1)[:, :, None])

    def geometry_dphi(self, geo, arms_dphi):
        """``d q / d phi``, ``d l / d phi``, ``d J_p / d phi`` of :meth:`geometry` given
        ``d s / d phi = w x s``. Subclasses implement."""
        raise NotImplementedError

    def pose_step(self, samples, pose, h):
        """The pose at ``phi + i h`` to first order (what the rate level needs of it:
        ``q``, ``l``, ``s``, ``J_p`` and the inertias), from the analytic ``d/dphi``:
        ``R' = [w]x R``, so ``s' = w x s`` and ``I' = [w]x I - I [w]x`` (Eq. 17). Complex
        step through the rate level only, with no complex geometry; returns
        ``(complex pose, d J_p / d phi)``."""
        geo = pose.geometry
        w = samples.w
        arms_dphi = np.cross(w[:, None, :], geo.arms)
        q_dphi, dir_dphi, jac_dphi = self.geometry_dphi(geo, arms_dphi)
        W = skew(w)
        Ip, Is = pose.platform_inertia, pose.spindle_inertia
        ih = 1j * h
        cgeo = LegGeometry(q=geo.q + ih * q_dphi, joints=None, lower=None,
                           direction=geo.direction + ih * dir_dphi,
                           arms=geo.arms + ih * arms_dphi, jacobian=None)
        Ip_c = Ip + ih * (W @ Ip - Ip @ W)
        Is_c = Is + ih * (W @ Is - Is @ W)
        cpose = Pose(R=None, geometry=cgeo, platform_inertia=None, spindle_inertia=None,
                     arms_c=leg_components(cgeo.arms),
                     direction_c=leg_components(cgeo.direction),
                     q_c=np.ascontiguousarray(cgeo.q.T),
                     platform_inertia_c=np.moveaxis(Ip_c, 0, -1)[:, :, None],
                     spindle_inertia_c=np.moveaxis(Is_c, 0, -1)[:, :, None])
        return cpose, jac_dphi

    def leg_rates(self, pose, p_dot, p_ddot):
        """``q_dot, q_ddot`` (K, 6, N) and ``y`` (3, K, 6, N): the two links' wrenches on
        ``dp_i``, ``J_k^T F_k = [y; s x y]`` summed over the links, from the joints'
        component-first ``p_dot``, ``p_ddot`` (3, K, 6, N). Subclasses implement."""
        raise NotImplementedError

    def rate_level(self, pose, samples, phi_dot, phi_ddot):
        """:class:`Rates` at ``pose`` for ``phi_dot``, ``phi_ddot`` of shape ``(N,)`` or
        ``(K, N)`` (a batch of rate sets shares the pose), with the generalised inertial force
        ``sum_b J_b^T F_b`` (Eq. 7, 16) of all 14 bodies, each summed in closed form.

        Computed component-first (``(3, K, N)``, legs ``(3, K, 6, N)``); the results are
        views in the usual layout."""
        cfg = self.config
        n = len(samples)
        pd, pdd = np.broadcast_arrays(np.asarray(phi_dot), np.asarray(phi_ddot))
        batch = pd.shape[:-1]
        pd, pdd = pd.reshape(-1, n), pdd.reshape(-1, n)                 # (K, N)
        w, om0, al0, P_dot, P_ddot = (components(x) for x in (
            samples.w, samples.omega0, samples.alpha0, samples.P_dot, samples.P_ddot))
        omega = om0 + pd * w                                             # Eq. 18, (3, K, N)
        alpha = al0 + pd * cross_c(om0, w) + pdd * w                      # Eq. 19
        s = pose.arms_c
        om, al = omega[:, :, None], alpha[:, :, None]                   # (3, K, 1, N)
        om_s = cross_c(om, s)
        p_dot = P_dot[:, :, None] + om_s                                 # (3, K, 6, N)
        p_ddot = P_ddot[:, :, None] + cross_c(al, s) + cross_c(om, om_s)
        q_dot, q_ddot, y = self.leg_rates(pose, p_dot, p_ddot)
        # platform (J = I) and spindle (J_s^T F = [f; rho_w x f + n]), Eq. 7, 20-23
        Ip, Is = pose.platform_inertia_c, pose.spindle_inertia_c
        rho_w = float(cfg.spindle.offset) * w
        spin = cfg.spindle_speed
        om_rho = cross_c(omega, rho_w)
        acc_s = P_ddot + cross_c(alpha, rho_w) + cross_c(omega, om_rho)
        f_s = -cfg.spindle.mass * (acc_s - GRAVITY_C)
        omega_s = omega + spin * w
        alpha_s = alpha + spin * cross_c(omega, w)
        moment = -(matvec_c(Ip, alpha) + cross_c(omega, matvec_c(Ip, omega))
                   + matvec_c(Is, alpha_s) + cross_c(omega_s, matvec_c(Is, omega_s)))
        force = -cfg.platform.mass * (P_ddot - GRAVITY_C) + f_s + y.sum(axis=-2)
        moment = moment + cross_c(rho_w, f_s) + cross_c(s, y).sum(axis=-2)
        inertial = np.concatenate([force, moment])

        def out(x):             # (c, K, N) -> (*batch, N, c)
            x = np.moveaxis(x, 0, -1)
            return x.reshape(batch + x.shape[1:])

        def out_legs(x):        # (3, K, 6, N) -> (*batch, N, 6, 3); (K, 6, N) -> (*batch, N, 6)
            x = np.transpose(x, (1, 3, 2, 0)) if x.ndim == 4 else np.swapaxes(x, -1, -2)
            return x.reshape(batch + x.shape[1:])

        return Rates(omega=out(omega), alpha=out(alpha), p_dot=out_legs(p_dot),
                     p_ddot=out_legs(p_ddot), q_dot=out_legs(q_dot), q_ddot=out_legs(q_ddot),
                     inertial=out(inertial))

    def motion(self, samples, phi, phi_dot=0.0, phi_ddot=0.0):
        """Full motion of all 14 bodies along the grid, for the redundant angle ``phi(t)``.

        Parameters
        ----------
        samples : MotionSamples
            The given motion, ``N`` points.
        phi, phi_dot, phi_ddot : array_like, shape (N,)
            The redundant rotation and its derivatives (may be complex for complex-step
            differentiation).
        """
        n = len(samples)
        phi, phi_dot, phi_ddot = (np.broadcast_to(np.asarray(x), (n,)) for x in
                                  (phi, phi_dot, phi_ddot))
        parts, pieces = [], blocks(n)
        for part in pieces:         # cache-sized pieces
            sub = samples.take(part) if len(pieces) > 1 else samples
            pose = self.pose(sub, phi[part])
            parts.append((part, pose, self.rate_level(pose, sub, phi_dot[part], phi_ddot[part])))
        return RobotMotion(self, samples, parts)

    def bodies(self, samples, pose, rates):
        """The 14 bodies' own motion (:class:`BodyMotion`: platform, spindle, link1, link2)
        at one rate set (leading axis ``N``): positions, velocities, Jacobians, inertias."""
        cfg = self.config
        n = len(samples)
        geo, omega, alpha = pose.geometry, rates.omega, rates.alpha
        links = self.leg_motion(geo, rates.p_dot, rates.p_ddot)[2]
        eye6 = np.broadcast_to(np.eye(6), (n, 6, 6))
        platform = BodyMotion('platform', np.asarray(cfg.platform.mass), samples.P,
                              samples.P_dot, samples.P_ddot, omega, alpha,
                              inertia_matrix=pose.platform_inertia, jacobian_matrix=eye6)
        w = samples.w
        rho_w = float(cfg.spindle.offset) * w
        spin = cfg.spindle_speed
        js = np.zeros((n, 6, 6), dtype=rho_w.dtype)
        js[:, :3, :3] = np.eye(3)
        js[:, 3:, 3:] = np.eye(3)
        js[:, :3, 3:] = -skew(rho_w)
        spindle = BodyMotion(
            'spindle', np.asarray(cfg.spindle.mass), samples.P + rho_w,
            samples.P_dot + np.cross(omega, rho_w),
            samples.P_ddot + np.cross(alpha, rho_w) + np.cross(omega, np.cross(omega, rho_w)),
            omega + spin * w, alpha + spin * np.cross(omega, w),     # Eq. 20-23
            inertia_matrix=pose.spindle_inertia, jacobian_matrix=js)
        return [platform, spindle] + links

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
        from ..errors import ConfigError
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
