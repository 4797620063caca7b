"""The rate level of the model (docs/method.md §2-4) for a batch of ``(phi_dot, phi_ddot)`` at
one :class:`~.pose.Pose`: the platform's rates (Eq. 18-19), its joints' velocities and
accelerations, and the platform's and the spindle's share of the generalised inertial force
(Eq. 7, 16, 20-23) in closed form. The legs' share is the robot type's
(:meth:`~.base.Robot.leg_rates`); :meth:`~.base.Robot.rate_level` puts them together."""
from dataclasses import dataclass

import numpy as np

from ..geometry import acceleration_map_c, cross_c, dot_c, matvec_c, skew_c


@dataclass
class Rates:
    """The rate level for a batch of ``(phi_dot, phi_ddot)`` at one :class:`Pose`,
    component-first with the batch flattened to ``K`` and the grid last: vectors
    ``(3, K, N)``, leg vectors ``(3, K, 6, N)``, leg scalars ``(K, 6, N)``. The usual
    layouts, leading axes ``(*batch, N)``, are views made on use."""

    omega_c: np.ndarray       # (3, K, N) platform, Eq. 18
    alpha_c: np.ndarray       # (3, K, N) Eq. 19
    p_dot_c: np.ndarray       # (3, K, 6, N) platform joints
    p_ddot_c: np.ndarray      # (3, K, 6, N)
    q_dot_c: np.ndarray       # (K, 6, N)
    q_ddot_c: np.ndarray      # (K, 6, N)
    inertial_c: np.ndarray    # (6, K, N) sum_b J_b^T F_b over the 14 bodies (Eq. 16)
    batch: tuple = ()

    def _out(self, x):
        """(c, K, N) -> (*batch, N, c); (3, K, 6, N) -> (*batch, N, 6, 3)."""
        x = x.transpose((1, 3, 2, 0) if x.ndim == 4 else (1, 2, 0))
        return x.reshape(self.batch + x.shape[1:])

    def _out_legs(self, x):
        """(K, 6, N) -> (*batch, N, 6)."""
        x = x.transpose(0, 2, 1)
        return x.reshape(self.batch + x.shape[1:])

    omega = property(lambda self: self._out(self.omega_c))
    alpha = property(lambda self: self._out(self.alpha_c))
    p_dot = property(lambda self: self._out(self.p_dot_c))
    p_ddot = property(lambda self: self._out(self.p_ddot_c))
    inertial = property(lambda self: self._out(self.inertial_c))
    q_dot = property(lambda self: self._out_legs(self.q_dot_c))
    q_ddot = property(lambda self: self._out_legs(self.q_ddot_c))


def platform_rates(w, omega0, alpha0, omega0_w, phi_dot, phi_ddot):
    """``omega = omega0 + phi_dot w`` (Eq. 18), ``alpha = alpha0 + phi_dot (omega0 x w) +
    phi_ddot w`` (Eq. 19), (3, K, N) for ``phi_dot``, ``phi_ddot`` (K, N) and the given
    motion's (3, 1, N)."""
    omega = omega0 + phi_dot * w
    alpha = phi_dot * omega0_w
    alpha += phi_ddot * w
    alpha += alpha0
    return omega, alpha


def joint_rates(arms, P_dot, P_ddot, omega, alpha):
    """The platform joints' ``p_dot = P_dot + [omega]x s``, ``p_ddot = P_ddot + ([alpha]x +
    [omega]x^2) s`` (3, K, 6, N) for the arms ``s`` (3, 6, N), the 3x3 maps formed once per
    point."""
    turn = skew_c(omega)                                            # (3, 3, K, N)
    p_dot = np.einsum('abkn,bin->akin', turn, arms)
    p_dot += P_dot[:, :, None]
    acceleration_map_c(omega, alpha, out=turn)
    p_ddot = np.einsum('abkn,bin->akin', turn, arms)
    p_ddot += P_ddot[:, :, None]
    return p_dot, p_ddot


def rotor_constants(config):
    """The platform and the spindle as one rotor about ``w`` (both inertias axisymmetric
    about the body's z axis): ``(m_s rho, m_s + m_p, A, c_s, C)`` for :func:`add_rotor`."""
    (a_p, c_p), (a_s, c_s) = ((b.inertia[0, 0], b.inertia[2, 2])
                              for b in (config.platform, config.spindle))
    m_s, rho = float(config.spindle.mass), float(config.spindle.offset)
    return (m_s * rho, m_s + float(config.platform.mass), a_p + a_s + m_s * rho**2,
            c_s, c_p - a_p + c_s - a_s - m_s * rho**2)


def add_rotor(rotor, omega, alpha, given, force, moment, spin):
    """Add the platform's and the spindle's ``F_p + J_s^T F_s`` (Eq. 7, 20-23) to
    ``force``, ``moment`` (3, K, N) in closed form for inertias ``a E + (c - a) w w^T``:
    with ``o = omega x w``, the spindle's mass centre accelerates by
    ``P_ddot + rho (alpha x w + (w.omega) omega - |omega|^2 w)`` and the moments about
    ``P`` sum to ``A alpha + (c_s spin + C (w.omega)) o + C (w.alpha) w
    + c_s spin_dot w + m_s rho w x (P_ddot - g)`` (parallel axes:
    ``A = a_p + a_s + m_s rho^2``, ``C = c_p - a_p + c_s - a_s - m_s rho^2``); no
    ``spin^2`` terms left to cancel. ``rotor`` is :func:`rotor_constants`, ``given`` the
    pose's ``(w, P_ddot - g, w x (P_ddot - g))`` (3, 1, N) each, ``spin = (spin,
    spin_dot)``: a scalar and None, or (N,) each (:func:`~lap_planner.contours.base.spin_of`)."""
    m_rho, mass, A, c_s, C = rotor
    w, P_ddot_g, w_P_ddot_g = given
    spin, spin_dot = spin
    gyro = c_s * spin
    w_omega = dot_c(w, omega)
    turn = cross_c(alpha, w)                                    # alpha x w
    turn += w_omega * omega
    turn -= dot_c(omega, omega) * w
    turn *= m_rho
    force -= turn
    force -= mass * P_ddot_g
    o = cross_c(omega, w)
    o *= gyro + C * w_omega
    moment -= o
    moment -= A * alpha
    moment -= (C * dot_c(w, alpha)) * w
    moment -= m_rho * w_P_ddot_g
    if spin_dot is not None:
        moment -= (c_s * spin_dot) * w                          # the run-up torque


def add_platform_and_spindle(config, pose, omega, alpha, given, force, moment, spin):
    """Add the platform's (``J = I``) and the spindle's (``J_s^T F = [f; rho_w x f + n]``)
    ``F_p + J_s^T F_s`` (Eq. 7, 20-23) to ``force``, ``moment`` (3, K, N) for any inertias
    (``pose``'s, fixed frame); ``given`` and ``spin`` as for :func:`add_rotor`."""
    w, P_ddot_g, _ = given
    spin, spin_dot = spin
    Ip, Is = pose.platform_inertia_c, pose.spindle_inertia_c
    rho_w = float(config.spindle.offset) * w
    acc_s = cross_c(alpha, rho_w)
    acc_s += cross_c(omega, cross_c(omega, rho_w))
    acc_s += P_ddot_g
    f_s = -config.spindle.mass * acc_s
    omega_s = omega + spin * w
    alpha_s = alpha + spin * cross_c(omega, w)
    if spin_dot is not None:
        alpha_s += spin_dot * w                                     # Eq. 21, run-up
    force += f_s
    force -= config.platform.mass * P_ddot_g
    moment += cross_c(rho_w, f_s)
    moment -= matvec_c(Ip, alpha)
    moment -= cross_c(omega, matvec_c(Ip, omega))
    moment -= matvec_c(Is, alpha_s)
    moment -= cross_c(omega_s, matvec_c(Is, omega_s))
