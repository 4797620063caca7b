"""Stewart platform (6-UPS): six extensible legs from base joints ``B_i`` to ``p_i``."""
import numpy as np

from ..config import GRAVITY
from ..errors import ConfigError
from ..geometry import cross, cross_c, dot, dot_c, norm, skew
from .base import Robot, derived
from .bodies import leg_body
from .pose import LegGeometry


class StewartPlatform(Robot):
    """Leg ``i``: ``L_i = p_i - B_i``, ``q_i = |L_i|``, ``l_i = L_i / q_i`` (docs/method.md §3).

    Link 1 is the cylinder (mass centre ``rho1`` from ``B_i``), link 2 the piston (``rho2``
    from ``p_i`` back along the leg); both turn with the leg, spin about its axis neglected.
    """

    kind = 'stewart'
    axisymmetric_links = True

    @staticmethod
    def config_fields(data, stroke):
        """No fields of its own; its strokes are leg lengths, so positive."""
        if stroke[0] <= 0:
            raise ConfigError('actuators.stroke', 'leg lengths must be positive')
        return {}
    unit_columns = True         # J_p^T = [l; s x l], |l| = 1

    def geometry(self, P, R):
        cfg = self.config
        arms = cfg.platform_joints @ np.swapaxes(R, -1, -2)       # R r_i (4x einsum's speed)
        joints = np.asarray(P)[..., None, :] + arms
        L = joints - cfg.base_joints
        q = norm(L)
        lhat = L / q[..., None]
        jac = np.concatenate([lhat, cross(arms, lhat)], axis=-1)     # Eq. 10
        lower = np.broadcast_to(cfg.base_joints, L.shape)
        return LegGeometry(q=q, joints=joints, lower=lower, direction=lhat, arms=arms,
                           jacobian=jac)

    def geometry_c(self, P, arms):
        """:meth:`geometry` component-first (:meth:`Robot.geometry_c`): ``L = p - B``,
        ``q = |L|``, ``l = L / q``, ``J_p^T = [l; s x l]`` (Eq. 10)."""
        joints = arms + P[:, None]
        L = joints - self._base_c
        q = np.sqrt(dot_c(L, L))
        jac = np.empty((6,) + L.shape[1:], L.dtype)
        lhat = np.divide(L, q, out=jac[:3])
        cross_c(arms, lhat, out=jac[3:])
        return q, joints, np.broadcast_to(self._base_c, L.shape), lhat, jac

    @derived
    def _base_c(self):
        """The base joints component-first, (3, 6, 1)."""
        return np.ascontiguousarray(self.config.base_joints.T)[:, :, None]

    def geometry_dphi_c(self, pose, arms_dphi):
        """``L' = s'``, ``q' = l.s'``, ``l' = (s' - q' l) / q``,
        ``J_p'^T = [l'; s' x l + s x l']`` (Eq. 10 differentiated)."""
        lhat = pose.direction_c
        q_dphi = dot_c(lhat, arms_dphi)
        jac = np.empty((6,) + lhat.shape[1:], lhat.dtype)
        dir_dphi = np.subtract(arms_dphi, q_dphi * lhat, out=jac[:3])
        dir_dphi /= pose.q_c
        moment = cross_c(arms_dphi, lhat, out=jac[3:])
        moment += cross_c(pose.arms_c, dir_dphi)
        return q_dphi, dir_dphi, jac

    def leg_rates(self, pose, p_dot, p_ddot):
        """``q_dot, q_ddot`` and ``y = T_1^T f_1 + T_2^T f_2 + W^T (n_1 + n_2)`` per leg,
        without the links' 3x3 maps: with ``l_dot = (p_dot - q_dot l) / q`` and
        ``a = alpha_k x l`` (both normal to ``l``), ``T_1 = rho1 Pi``, ``T_2 = E - rho2 Pi``,
        ``Pi = (E - l l^T) / q``, ``W = [l]x / q``, and the moments ``n = -I_t alpha_k``:
        the links' angular velocity is normal to their axis (no gyroscopic moment), their
        axial moment sees no angular acceleration.

        Collected per leg into ``y = A p_ddot + B p_dot + C l + D g``: with
        ``a = (p_ddot - (l.p_ddot) l - 2 q_dot l_dot) / q``, ``l_ddot = a - |l_dot|^2 l``,
        ``y = f_2 + Pi u``, ``u = -(m_1 rho1^2 + m_2 rho2^2) l_ddot - I_t a + m_2 rho2 p_ddot
        + (m_1 rho1 - m_2 rho2) g`` (:attr:`_leg_constants`), so the scalars ``A .. D``
        (K, 6, N) carry the work and the (3, K, 6, N) vectors see four products.
        Component-first."""
        c_p, c_g, inertia, m2 = self._leg_constants
        lhat, q = pose.direction_c[:, None], pose.q_c                   # (3, 1, 6, N)
        iq = 1.0 / q
        q_dot = dot_c(lhat, p_dot)                                      # (K, 6, N)
        lp = dot_c(lhat, p_ddot)
        qd_q = q_dot * iq
        ld2 = dot_c(p_dot, p_dot)
        ld2 *= iq * iq
        ld2 -= qd_q * qd_q                                              # |l_dot|^2
        q_ddot = q * ld2
        q_ddot += lp
        a2 = c_p - inertia * iq                                         # (6, N)
        lg = sum(g * lhat[k, 0] for k, g in enumerate(GRAVITY) if g)     # l.g
        a3 = c_p * lp                                                   # (K, 6, N)
        a3 += c_g * lg
        a3 *= iq
        a3 += c_p * ld2
        coef_l = 2.0 * qd_q * qd_q
        coef_l -= lp * iq
        coef_l *= a2
        coef_l -= a3                                                    # C
        coef_v = (-2.0 * a2 * iq) * qd_q                                # B
        y = ((c_p * iq - m2) + a2 * iq) * p_ddot                        # A p_ddot
        y += coef_v * p_dot
        y += coef_l * lhat
        gravity = m2 + c_g * iq                                         # D
        for k, g in enumerate(GRAVITY):
            if g:
                y[k] += g * gravity
        return q_dot, q_ddot, y

    @derived
    def _leg_constants(self):
        """Per leg (6, 1): ``m_2 rho2``, ``m_1 rho1 - m_2 rho2``,
        ``m_1 rho1^2 + m_2 rho2^2 + I_t`` (both links' transverse moments) and ``m_2``."""
        cfg = self.config
        m1, m2 = (np.broadcast_to(np.asarray(x, float), (6,))[:, None]
                  for x in (cfg.link1.mass, cfg.link2.mass))
        rho1, rho2 = cfg.link1.offset[:, None], cfg.link2.offset[:, None]
        transverse = (cfg.link1.inertia[:, 0, 0] + cfg.link2.inertia[:, 0, 0])[:, None]
        return (m2 * rho2, m1 * rho1 - m2 * rho2,
                m1 * rho1**2 + m2 * rho2**2 + transverse, m2)

    def leg_motion(self, geo, p_dot, p_ddot):
        cfg = self.config
        q, lhat = geo.q[..., None], geo.direction
        q_dot = dot(lhat, p_dot)
        omega = np.cross(lhat, p_dot) / q
        alpha = (np.cross(lhat, p_ddot) - 2.0 * q_dot[..., None] * omega) / q
        q_ddot = dot(lhat, p_ddot) + (dot(p_dot, p_dot) - q_dot**2) / geo.q
        l_dot = np.cross(omega, lhat)
        l_ddot = np.cross(alpha, lhat) + np.cross(omega, l_dot)
        rho1, rho2 = cfg.link1.offset[:, None], cfg.link2.offset[:, None]
        proj = (np.eye(3) - lhat[..., :, None] * lhat[..., None, :]) / q[..., None]
        rot = skew(lhat) / q[..., None]
        eye = np.broadcast_to(np.eye(3), proj.shape)
        cyl = leg_body('cylinder', cfg.link1.mass, geo.lower + rho1 * lhat, rho1 * l_dot,
                       rho1 * l_ddot, omega, alpha, rho1[..., None] * proj, rot, geo.arms,
                       cfg.link1.inertia, lhat)
        piston = leg_body('piston', cfg.link2.mass, geo.joints - rho2 * lhat,
                          p_dot - rho2 * l_dot, p_ddot - rho2 * l_ddot, omega, alpha,
                          eye - rho2[..., None] * proj, rot, geo.arms, cfg.link2.inertia, lhat)
        return q_dot, q_ddot, [cyl, piston]
