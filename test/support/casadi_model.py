"""The project's inverse dynamics (Eq. 16) written again in CasADi symbolic form, for the peer.

A general NLP solver needs the model as a graph it can differentiate: this module rebuilds
``lap_planner.dynamics.actuator_forces`` for both robots from the same equations (the
kinematics of ``lap_planner/robots``, the 14 bodies' effective wrenches of Eq. 7, the
cutting wrench of Eq. 12-14 and ``tau = -J_p^-T (sum J_b^T F_b + F_f)``) as one CasADi
``SX`` function of a single collocation point, so IPOPT gets exact sparse first and second
derivatives by automatic differentiation. ``test/robots/test_peer_model.py`` checks it against the
numpy model.

A point's given motion is a vector of ``DATA`` numbers (``P, P_dot, P_ddot``, ``R0`` row by
row, ``omega0, alpha0, u_t``); :func:`point_data` packs a ``MotionSamples`` that way.
"""
import tempfile

import casadi as ca
import numpy as np

from lap_planner.config import GRAVITY

DATA = 27


def point_data(samples):
    """``(DATA, N)`` numeric columns of the given motion, one per sample."""
    n = len(samples)
    return np.concatenate([samples.P, samples.P_dot, samples.P_ddot,
                           samples.R0.reshape(n, 9), samples.omega0, samples.alpha0,
                           samples.u_t], axis=1).T


def _skew(v):
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]),
                      ca.horzcat(-v[1], v[0], 0))


def _outer(a, b):
    return ca.mtimes(a, b.T)


class _Point:
    """The given motion at one point and the platform's motion for ``phi`` (Eq. 17-19)."""

    def __init__(self, data, phi, phi_dot, phi_ddot):
        self.P, self.P_dot, self.P_ddot = data[0:3], data[3:6], data[6:9]
        self.R0 = ca.reshape(data[9:18], 3, 3).T          # stored row by row
        self.omega0, self.alpha0, self.u_t = data[18:21], data[21:24], data[24:27]
        self.w = self.R0[:, 2]
        c, s = ca.cos(phi), ca.sin(phi)
        rot = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
        self.R = ca.mtimes(self.R0, rot)                                   # Eq. 17
        self.omega = self.omega0 + phi_dot * self.w                        # Eq. 18
        self.alpha = (self.alpha0 + phi_dot * ca.cross(self.omega0, self.w)
                      + phi_ddot * self.w)                                 # Eq. 19


def _wrench(mass, acc, inertia_times, omega, alpha):
    """Eq. 7: ``-[m (a - g); I alpha + omega x I omega]`` as (force, moment)."""
    force = -mass * (acc - ca.DM(GRAVITY))
    moment = -(inertia_times(alpha) + ca.cross(omega, inertia_times(omega)))
    return force, moment


def _axial(transverse, axial, axis):
    """``I v`` of an axisymmetric link: ``I_t v + (I_a - I_t)(l . v) l``."""
    return lambda v: transverse * v + (axial - transverse) * ca.dot(axis, v) * axis


def _link(force, moment, T, W, arm):
    """``J_b^T F_b`` of a link, ``J_b = [T; W] G(s)``: ``[y; s x y]``, ``y = T^T f + W^T n``."""
    y = ca.mtimes(T.T, force) + ca.mtimes(W.T, moment)
    return ca.vertcat(y, ca.cross(arm, y))


def _platform_and_spindle(cfg, pt):
    """Generalised forces of the platform and the spindle rotor (Eq. 20-23), (6,)."""
    R = pt.R
    Ip = ca.mtimes([R, ca.DM(cfg.platform.inertia), R.T])
    f, n = _wrench(float(cfg.platform.mass), pt.P_ddot, lambda v: ca.mtimes(Ip, v),
                   pt.omega, pt.alpha)
    total = ca.vertcat(f, n)
    rho = float(cfg.spindle.offset) * pt.w
    spin = cfg.spindle_speed
    Is = ca.mtimes([R, ca.DM(cfg.spindle.inertia), R.T])
    acc = pt.P_ddot + ca.cross(pt.alpha, rho) + ca.cross(pt.omega, ca.cross(pt.omega, rho))
    f, n = _wrench(float(cfg.spindle.mass), acc, lambda v: ca.mtimes(Is, v),
                   pt.omega + spin * pt.w, pt.alpha + spin * ca.cross(pt.omega, pt.w))
    # J_s = [[E, -[rho]x], [0, E]]: J_s^T F = [f; rho x f + n]
    return total + ca.vertcat(f, ca.cross(rho, f) + n)


def _cutting(cfg, pt, f):
    """Eq. 12, 14: the cutting force at the tool tip and the cutting torque, about ``P``."""
    u_n = ca.cross(pt.w, pt.u_t)
    k, lt, rt = cfg.k_r, cfg.tool_length, cfg.tool_radius
    return f * ca.vertcat(pt.u_t + k * u_n, lt * (u_n - k * pt.u_t) - rt * pt.w)


def _stewart_legs(cfg, pt, arms, joints, p_dot, p_ddot):
    """Leg geometry and both links of every Stewart leg: ``(q, q_dot, J_p, generalised)``."""
    eye = ca.DM.eye(3)
    qs, qds, rows, gen = [], [], [], 0
    for i in range(6):
        s, p, pd, pdd = arms[i], joints[i], p_dot[i], p_ddot[i]
        L = p - ca.DM(cfg.base_joints[i])
        q = ca.sqrt(ca.dot(L, L))
        lhat = L / q
        rows.append(ca.horzcat(lhat.T, ca.cross(s, lhat).T))            # Eq. 10
        q_dot = ca.dot(lhat, pd)
        omega = ca.cross(lhat, pd) / q
        alpha = (ca.cross(lhat, pdd) - 2.0 * q_dot * omega) / q
        l_dot = ca.cross(omega, lhat)
        l_ddot = ca.cross(alpha, lhat) + ca.cross(omega, l_dot)
        proj = (eye - _outer(lhat, lhat)) / q
        rot = _skew(lhat) / q
        for body, T, acc in (
                (cfg.link1, float(cfg.link1.offset[i]) * proj,
                 float(cfg.link1.offset[i]) * l_ddot),
                (cfg.link2, eye - float(cfg.link2.offset[i]) * proj,
                 pdd - float(cfg.link2.offset[i]) * l_ddot)):
            moments = np.asarray(body.inertia)[i]
            f, n = _wrench(float(body.mass), acc,
                           _axial(float(moments[0, 0]), float(moments[2, 2]), lhat),
                           omega, alpha)
            gen = gen + _link(f, n, T, rot, s)
        qs.append(q)
        qds.append(q_dot)
    return ca.vertcat(*qs), ca.vertcat(*qds), ca.vertcat(*rows), gen


def _hexaglide_legs(cfg, pt, arms, joints, p_dot, p_ddot):
    """Slider and rod of every Hexaglide leg: ``(q, q_dot, J_p, generalised)``."""
    eye = ca.DM.eye(3)
    qs, qds, rows, gen = [], [], [], 0
    for i in range(6):
        s, p, pd, pdd = arms[i], joints[i], p_dot[i], p_ddot[i]
        e = ca.DM(cfg.rail_directions[i])
        rod = float(cfg.rod_lengths[i])
        d = p - ca.DM(cfg.base_joints[i])
        de = ca.dot(d, e)
        q = de + float(cfg.assembly_mode[i]) * ca.sqrt(de**2 - ca.dot(d, d) + rod**2)
        slider_pos = ca.DM(cfg.base_joints[i]) + q * e
        lhat = (p - slider_pos) / rod
        le = ca.dot(lhat, e)
        rows.append(ca.horzcat(lhat.T, ca.cross(s, lhat).T) / le)        # Eq. 10
        q_dot = ca.dot(lhat, pd) / le
        v = pd - q_dot * e
        q_ddot = (ca.dot(lhat, pdd) + ca.dot(v, v) / rod) / le
        a = pdd - q_ddot * e
        omega = ca.cross(lhat, v) / rod
        alpha = ca.cross(lhat, a) / rod
        slide = _outer(e, lhat) / le                                     # dS = slide dp
        zero = ca.DM.zeros(3, 3)
        # the slider translates: no moment, its Jacobian [slide; 0] G(s)
        f, n = _wrench(float(cfg.link1.mass), q_ddot * e, lambda x: 0 * x, zero[:, 0],
                       zero[:, 0])
        gen = gen + _link(f, n, slide, zero, s)
        rho2 = float(cfg.link2.offset[i])
        dl = (eye - slide) / rod
        moments = np.asarray(cfg.link2.inertia)[i]
        f, n = _wrench(float(cfg.link2.mass), pdd - rho2 * a / rod,
                       _axial(float(moments[0, 0]), float(moments[2, 2]), lhat), omega, alpha)
        gen = gen + _link(f, n, eye - rho2 * dl, ca.mtimes(_skew(lhat), dl), s)
        qs.append(q)
        qds.append(q_dot)
    return ca.vertcat(*qs), ca.vertcat(*qds), ca.vertcat(*rows), gen


_LEGS = {'stewart': _stewart_legs, 'hexaglide': _hexaglide_legs}


def point_function(robot, implicit=False, jit=False):
    """CasADi function of one collocation point: ``(x, data) -> (tau, q_dot)``, each (6,),
    with ``x = [phi, phi_dot, phi_ddot, f]`` and ``data`` (``DATA``,) its given motion.

    ``tau`` solves ``J_p^T tau = -(F_p + J_s^T F_s + sum_k J_k^T F_k + F_f)`` (Eq. 16) by a
    symbolic 6x6 solve. With ``jit`` the function and the derivatives CasADi derives from it
    (first and second order) are compiled to C (CasADi's code generation, gcc -O1) instead of
    run in CasADi's virtual machine. With ``implicit`` the function takes ``tau`` as a third
    input and returns the residual ``J_p^T tau + generalised force`` instead of ``tau`` (for
    an NLP with ``tau`` as variables and Eq. 16 as equality constraints).
    """
    cfg = robot.config
    x = ca.SX.sym('x', 4)
    data = ca.SX.sym('data', DATA)
    phi, phi_dot, phi_ddot, f = x[0], x[1], x[2], x[3]
    pt = _Point(data, phi, phi_dot, phi_ddot)
    arms = [ca.mtimes(pt.R, ca.DM(cfg.platform_joints[i])) for i in range(6)]
    joints = [pt.P + a for a in arms]
    p_dot = [pt.P_dot + ca.cross(pt.omega, a) for a in arms]
    p_ddot = [pt.P_ddot + ca.cross(pt.alpha, a) + ca.cross(pt.omega, ca.cross(pt.omega, a))
              for a in arms]
    _, q_dot, jac, legs = _LEGS[robot.kind](cfg, pt, arms, joints, p_dot, p_ddot)
    gen = _cutting(cfg, pt, f) + _platform_and_spindle(cfg, pt) + legs
    opts = _jit_options(3) if jit else {}
    if implicit:
        tau = ca.SX.sym('tau', 6)
        return ca.Function('residual', [x, data, tau], [ca.mtimes(jac.T, tau) + gen, q_dot],
                           ['x', 'data', 'tau'], ['residual', 'q_dot'], opts)
    tau = -ca.solve(jac.T, gen)
    return ca.Function('point', [x, data], [tau, q_dot], ['x', 'data'], ['tau', 'q_dot'], opts)


def _jit_options(depth):
    """Function options: compile to C, and so the derivatives ``depth`` levels down."""
    opts = {'jit': True, 'compiler': 'shell', 'jit_cleanup': True,
            'jit_options': {'flags': ['-O1'], 'verbose': False,
                            'directory': tempfile.gettempdir() + '/'}}
    if depth > 1:
        inner = _jit_options(depth - 1)
        opts.update(der_options=inner, forward_options=inner, reverse_options=inner,
                    jacobian_options=inner)
    return opts


def evaluate(robot, samples, phi, phi_dot, phi_ddot, f, function=None):
    """Numeric ``tau, q_dot`` (N, 6) of the CasADi model on ``samples`` (for the test)."""
    fn = function or point_function(robot)
    n = len(samples)
    x = np.vstack([np.broadcast_to(np.asarray(v, float), (n,))
                   for v in (phi, phi_dot, phi_ddot, f)])
    tau, q_dot = fn.map(n)(x, point_data(samples))
    return np.asarray(tau).T, np.asarray(q_dot).T
