r"""Task-space inverse dynamics (generalised D'Alembert, docs/method.md §4).

.. math::

    \tau = -J_p^{-T}\Big(F_p + J_s^T F_s + \sum_k J_k^T F_k + F_f\Big)          \quad (16)

    \tau = A_4(\varphi)\ddot\varphi + A_3(\varphi)\dot\varphi^2 + A_2(\varphi)\dot\varphi
           + A_1(\varphi) f + A_0(\varphi)                                     \quad (25)

All functions are vectorised over the time grid: ``samples`` has ``N`` points, the trajectory
arrays have shape ``(N,)`` and forces come back as ``(N, 6)``.
"""
from dataclasses import dataclass

import numpy as np

from .config import GRAVITY
from .contours.base import spin_of
from .geometry import cross_c, dot
from .robots.motion import BLOCK, blocks


def effective_wrench(body):
    """``F_b = -[m (a - g); I alpha + omega x I omega]`` (Eq. 7), shape ``(..., 6)``."""
    m = np.asarray(body.mass)
    m = m[..., None] if m.ndim else m
    force = -m * (body.acceleration - GRAVITY)
    moment = -(body.inertia_times(body.alpha)
               + np.cross(body.omega, body.inertia_times(body.omega)))
    return np.concatenate([force, moment], axis=-1)


def cutting_wrench(config, samples, f, R=None):
    """Wrench of the cutting force on the platform about ``P`` (Eq. 12, 14, 14a), ``(N, 6)``.

    ``f_vec = f (u_t + k_r u_n)``, ``u_n = w x u_t``, applied at the tool tip ``P + l_t w``;
    the tool radius ``r_t`` adds the cutting torque ``-f r_t w`` about the spindle axis: the
    chip resists the M3 spin, right-handed about ``w`` (docs/method.md, "The sign of the
    cutting torque"). For a feed with an axial share, or a counter-clockwise spindle,
    :func:`cutting_weights`.
    """
    w, u_t = samples.w, samples.u_t
    u_n = np.cross(w, u_t)
    k, lt, rt = config.k_r, config.tool_length, config.tool_radius
    f = np.asarray(f)[..., None]
    weights = cutting_weights(config, samples)
    if weights is None:
        return f * np.concatenate([u_t + k * u_n, lt * (u_n - k * u_t) - rt * w], axis=-1)
    g, h, turn = (x[:, None] for x in weights)
    force = g * (u_t + turn * k * u_n) - h * config.k_a * w
    return f * np.concatenate([force, g * lt * (u_n - turn * k * u_t) - turn * rt * w],
                              axis=-1)


def cutting_weights(config, samples):
    r"""Eq. 14a: ``(g, h, s)`` (N,) of the cutting wrench
    ``f [g (u_t + s k_r u_n) - h k_a w ; g l_t (u_n - s k_r u_t) - s r_t w]``, or None
    where it is Eq. 14 (``g = s = 1``, ``h = 0`` everywhere).

    ``g = min(1, sqrt(1 - a^2) / cos(plunge_angle))`` with ``a = d . w`` the feed's axial
    share (``samples.feed_axial``): the sideways cut of Eq. 12 for feeds within
    ``plunge_angle`` of the plane normal to ``w``, fading linearly in the sideways share to a
    plunge; ``h = (1 - g) sign(a)``: the thrust ``k_a f`` along the axis against an axial
    feed. The force is continuous in the feed direction, and a sideways share below
    ``cos(plunge_angle)`` scales ``u_t`` down instead of aiming the full force.
    ``s = -1`` for a spindle turning negatively about ``w`` (M4): the mirror image, radial
    part and torque reversed.
    """
    a, spin = samples.feed_axial, samples.spin
    n = len(samples)
    turn = np.ones(n) if spin is None else np.where(spin < 0, -1.0, 1.0)
    if a is None:
        if spin is None or not np.any(spin < 0):
            return None
        return np.ones(n), np.zeros(n), turn
    g = np.minimum(1.0, np.sqrt(np.maximum(1.0 - a * a, 0.0)) / np.cos(config.plunge_angle))
    if np.all(g == 1.0) and np.all(turn == 1.0):
        return None
    return g, (1.0 - g) * np.sign(a), turn


def generalised_force(motion, wrench):
    """``F_p + J_s^T F_s + sum_k J_k^T F_k + F_f``: all effective forces on ``dX``, ``(N, 6)``."""
    total = wrench.astype(np.result_type(wrench, motion.R))
    for body in motion.bodies:
        contrib = body.generalised(effective_wrench(body))
        total = total + (contrib.sum(axis=1) if contrib.ndim == 3 else contrib)
    return total


def cutting_wrench_c(config, samples, f):
    """:func:`cutting_wrench` component-first, (6, N), for ``f`` (N,) or a scalar."""
    given = np.empty((2, 3, len(samples)))              # contiguous w, u_t
    given[0] = samples.R0[:, :, 2].T
    given[1] = samples.u_t.T
    w, u_t = given
    k, lt, rt = config.k_r, config.tool_length, config.tool_radius
    out = np.empty((6, len(samples)))
    weights = cutting_weights(config, samples)
    if weights is not None:
        g, h, turn = weights
        k = turn * k
    u_n = cross_c(w, u_t, out=out[3:])
    np.multiply(u_n, k, out=out[:3])
    out[:3] += u_t                                      # u_t + k u_n
    u_n -= k * u_t
    u_n *= lt
    if weights is None:
        u_n -= rt * w                                   # l_t (u_n - k u_t) - r_t w
    else:
        out *= g
        out[:3] -= (h * config.k_a) * w
        out[3:] -= (turn * rt) * w
    out *= f
    return out


def actuator_forces(robot, samples, phi, phi_dot, phi_ddot, f, motion=None):
    """Full nonlinear inverse dynamics, Eq. 16: actuator forces ``tau`` (N, 6), N."""
    if motion is None:
        motion = robot.motion(samples, phi, phi_dot, phi_ddot)
    n = len(samples)
    rhs = motion.inertial_c + cutting_wrench_c(robot.config, samples, np.broadcast_to(f, (n,)))
    return np.negative(motion.pose.solver().solve(rhs).T)


@dataclass
class ForceSplit:
    """``tau = tau0 + a1 f`` at the points (Eq. 25's ``A1``, and ``tau0`` at ``f = 0``), with
    the pose's ``q``, ``R`` and the speeds ``q_dot``; each (N, 6) (``R`` (N, 3, 3))."""

    tau0: np.ndarray
    a1: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    R: np.ndarray


def force_split(robot, samples, phi, phi_dot, phi_ddot, block=BLOCK):
    """``tau0`` and ``A1 = d tau / d f`` of Eq. 16 from one pose, one rate level and one
    ``J_p^T`` factorisation for both right-hand sides (:class:`ForceSplit`), in cache-sized
    pieces of ``block`` points (:data:`~lap_planner.robots.motion.BLOCK`). The arrays are
    views of the component-first results (no copies)."""
    n = len(samples)
    args = [np.broadcast_to(x, (n,)) for x in (phi, phi_dot, phi_ddot)]
    pieces = blocks(n, block)
    parts = []
    for b in pieces:
        sub = samples.take(b) if len(pieces) > 1 else samples
        pose = robot.pose(sub, args[0][b])
        rates = robot.rate_level(pose, sub, args[1][b], args[2][b])
        rhs = np.empty((6, 2, b.stop - b.start))
        rhs[:, 0] = rates.inertial_c[:, 0]
        rhs[:, 1] = cutting_wrench_c(robot.config, sub, 1.0)
        x = pose.solver().solve(rhs)
        np.negative(x, out=x)
        parts.append((x[:, 0].T, x[:, 1].T, pose.q_c.T, rates.q_dot_c[0].T, pose.R))
    if len(parts) == 1:
        return ForceSplit(*parts[0])
    return ForceSplit(*(np.concatenate(x) for x in zip(*parts)))


@dataclass
class Parametric:
    """Coefficients of Eq. 25, each ``(N, 6)``."""

    A0: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    A3: np.ndarray
    A4: np.ndarray

    def forces(self, phi_dot, phi_ddot, f):
        """``tau`` from Eq. 25."""
        col = (lambda x: np.asarray(x)[..., None] if np.ndim(x) else x)
        return (self.A4 * col(phi_ddot) + self.A3 * col(phi_dot) ** 2 + self.A2 * col(phi_dot)
                + self.A1 * col(f) + self.A0)


def parametric_coefficients(robot, samples, phi):
    """``A0..A4`` of Eq. 25 at ``phi`` (N,), exact.

    ``tau`` is affine in ``phi_ddot`` and ``f`` and quadratic in ``phi_dot`` at fixed ``phi``
    (every velocity is linear in ``omega0 + phi_dot w``), so the rate levels
    ``(phi_dot, phi_ddot) = (0, 0), (1, 0), (-1, 0), (0, 1)`` of one pose and the unit
    cutting wrench determine it.
    """
    n = len(samples)
    one, zero = np.ones(n), np.zeros(n)
    pose = robot.pose(samples, phi)
    g = robot.rate_level(pose, samples, np.stack([zero, one, -one, zero]),
                         np.stack([zero, zero, zero, one])).inertial_c
    g0, gp, gm, ga = (g[:, k] for k in range(4))
    unit = cutting_wrench_c(robot.config, samples, 1.0)
    x = -pose.solver().solve(
        np.stack([g0, unit, (gp - gm) / 2.0, (gp + gm) / 2.0 - g0, ga - g0], axis=1))
    return Parametric(*(x[:, k].T for k in range(5)))


COMPLEX_STEP = 1e-30


def dtau_dphi(robot, samples, phi, phi_dot, phi_ddot, f):
    """``d tau / d phi`` at fixed ``(phi_dot, phi_ddot, f)`` by complex step (exact), (N, 6)."""
    tau = actuator_forces(robot, samples, np.asarray(phi) + 1j * COMPLEX_STEP,
                          np.asarray(phi_dot, dtype=complex), np.asarray(phi_ddot, dtype=complex),
                          f)
    return tau.imag / COMPLEX_STEP


@dataclass
class Linearisation:
    """Eq. 32: ``tau ~ B phi_ddot + C phi_dot + D phi + E f + K`` about an iterate, (N, 6) each.

    Also carries the iterate's ``q``, ``q_dot`` (for the frozen force bounds, Eq. 37) and the
    exact ``tau``.
    """

    tau: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    K: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    q_dot_dphi: np.ndarray       # d q_dot / d phi      (N, 6)
    q_dot_dphi_dot: np.ndarray   # d q_dot / d phi_dot  (N, 6), exact: q_dot is linear in it

    def take(self, index):
        """The linearisation at a subset (or repetition) of its points."""
        return Linearisation(**{k: v[index] for k, v in self.__dict__.items()})


def linearise(robot, samples, phi, phi_dot, phi_ddot, f, block=BLOCK):
    """Linearise Eq. 25 about ``(phi, phi_dot, phi_ddot, f)`` on the grid (Eq. 32).

    One pose (:meth:`Robot.pose`) carries four rate levels ``(phi_dot, phi_ddot)``,
    ``(phi_dot +- 1, phi_ddot)``, ``(phi_dot, phi_ddot + 1)``: ``tau`` is affine in
    ``phi_ddot`` and quadratic in ``phi_dot``, so ``B``, ``C = (tau+ - tau-) / 2`` are exact;
    ``E = A1`` is the unit cutting wrench's response. ``J_p^-T`` is formed once per point
    for all of them. ``D`` from ``J_p^T tau = -F`` differentiated,
    ``D = -J_p^-T (F' + J_p'^T tau)``: ``J_p'`` and the pose's ``d/dphi`` analytic
    (:meth:`Robot.pose_step`), ``F'`` by complex step through the rate level alone, so no
    complex geometry and no complex solve; ``K`` makes the model exact at the iterate.
    Evaluated in pieces of ``block / 4`` points (4 rate sets of ``block`` rate-level
    evaluations, :data:`~lap_planner.robots.motion.BLOCK`: the rate level's arrays then stay
    in the cache).
    """
    n = len(samples)
    args = [np.broadcast_to(np.asarray(x, dtype=float), (n,))
            for x in (phi, phi_dot, phi_ddot, f)]
    pieces = blocks(n, max(1, block // 4))
    parts = [_linearise(robot, samples.take(b) if len(pieces) > 1 else samples,
                        *(x[b] for x in args)) for b in pieces]
    return parts[0] if len(parts) == 1 else Linearisation(
        **{k: np.concatenate([getattr(p, k) for p in parts]) for k in parts[0].__dict__})


def _linearise(robot, samples, phi, phi_dot, phi_ddot, f):
    """:func:`linearise` on one cache-sized piece of the grid, component-first (6, N)."""
    pose = robot.pose(samples, phi)
    rates = robot.rate_level(pose, samples,
                             np.stack([phi_dot, phi_dot + 1, phi_dot - 1, phi_dot]),
                             np.stack([phi_ddot, phi_ddot, phi_ddot, phi_ddot + 1]))
    unit = cutting_wrench_c(robot.config, samples, 1.0)
    g = rates.inertial_c
    rhs = np.empty((6, 4, len(samples)))
    np.multiply(unit, f, out=rhs[:, 0])
    rhs[:, 0] += g[:, 0]
    np.subtract(g[:, 1], g[:, 2], out=rhs[:, 1])
    rhs[:, 1] *= 0.5
    np.subtract(g[:, 3], g[:, 0], out=rhs[:, 2])
    rhs[:, 3] = unit
    solver = pose.solver()
    x = solver.solve(rhs)
    out = np.empty((10,) + unit.shape)
    tau, C, B, E, D, K, q, q_dot, qd_phi, qd_phi_dot = out
    for k, y in enumerate((tau, C, B, E)):
        np.negative(x[:, k], out=y)
    h = COMPLEX_STEP
    cs_pose, jac_dphi = robot.pose_step(samples, pose, h)      # analytic d/dphi of the pose
    cs = robot.rate_level(cs_pose, samples, phi_dot, phi_ddot)
    rhs = cs.inertial_c[:, 0].imag / h
    rhs += np.einsum('kin,in->kn', jac_dphi, tau)              # J_p'^T tau
    np.negative(solver.solve(rhs), out=D)
    np.multiply(B, phi_ddot, out=K)
    K += C * phi_dot
    K += D * phi
    K += E * f
    np.subtract(tau, K, out=K)
    qd = rates.q_dot_c
    q[:] = pose.q_c
    q_dot[:] = qd[0]
    np.divide(cs.q_dot_c[0].imag, h, out=qd_phi)
    np.subtract(qd[1], qd[2], out=qd_phi_dot)
    qd_phi_dot *= 0.5
    tau, C, B, E, D, K, q, q_dot, qd_phi, qd_phi_dot = out.transpose(0, 2, 1)     # views
    return Linearisation(tau=tau, B=B, C=C, D=D, E=E, K=K, q=q, q_dot=q_dot,
                         q_dot_dphi=qd_phi, q_dot_dphi_dot=qd_phi_dot)


def energy(robot, motion):
    """Kinetic plus potential energy of all 14 bodies (N,), J, from each body's own motion.

    The spindle rotor's spin is included (its angular velocity is ``omega + spin w``).
    """
    total = 0.0
    for body in motion.bodies:
        m = np.asarray(body.mass)
        I_omega = body.inertia_times(body.omega)
        e = 0.5 * m * dot(body.velocity, body.velocity) + 0.5 * dot(body.omega, I_omega)
        e = e - m * dot(GRAVITY, body.position)
        total = total + (e.sum(axis=1) if e.ndim == 2 else e)
    return total


def spindle_motor_power(robot, motion, samples=None):
    """Power of the spindle motor, ``c spin (alpha . w + spin_dot)`` (N,): it holds the
    rotor's spin relative to the platform to the programmed profile (``samples``' spin,
    else the robot file's constant speed). ``c`` is the rotor's axial moment of inertia
    (docs/method.md §9)."""
    cfg = robot.config
    spin, spin_dot = (cfg.spindle_speed, None) if samples is None else spin_of(samples, cfg)
    axial = dot(motion.alpha, motion.R[..., :, 2])
    if spin_dot is not None:
        axial = axial + spin_dot
    return cfg.spindle.inertia[2, 2] * spin * axial


def cutting_force_coefficient(robot, samples, R, jacobian=None):
    """``A1 = d tau / d f = -J_p^{-T} F_f(f=1)`` (N, 6): depends on the pose alone (pass
    its ``jacobian`` ``J_p`` if known)."""
    if jacobian is None:
        jacobian = robot.geometry(samples.P, R).jacobian
    wrench = cutting_wrench(robot.config, samples, np.ones(len(samples)))
    return -np.linalg.solve(np.swapaxes(jacobian, -1, -2), wrench[..., None])[..., 0]
