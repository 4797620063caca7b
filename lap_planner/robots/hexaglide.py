"""Hexaglide (6-PUS): sliders on straight rails, fixed-length rods to the platform."""
import numpy as np

from ..config import GRAVITY, MAX_LENGTH, _array, _get, _per_leg, unit_vectors
from ..errors import ConfigError
from ..geometry import cross, cross_c, dot, dot_c, skew
from .base import Robot, derived
from .bodies import leg_body
from .pose import LegGeometry


class Hexaglide(Robot):
    """Slider ``i`` at ``S_i = B0_i + q_i e_i``; ``|p_i - S_i| = l_i`` (docs/method.md §3).

    ``q_i = d.e + mode sqrt((d.e)^2 - |d|^2 + l_i^2)``, ``d = p_i - B0_i``; the assembly mode
    (+1: the slider beyond the joint's foot along ``e_i``) picks the root. Link 1 is the
    translating slider, link 2 the rod (mass centre ``rho2`` from ``p_i`` back along it).
    """

    kind = 'hexaglide'

    @staticmethod
    def config_fields(data, stroke):
        """The rails' directions, the rods' lengths and the assembly mode."""
        rails = unit_vectors(_get(data, 'rail_directions', ''), 'rail_directions', (6, 3))
        rods = _per_leg(_get(data, 'rod_lengths', ''), 'rod_lengths', bounds=(0.0, MAX_LENGTH),
                        unit='m')
        mode = _array(data.get('assembly_mode', [1] * 6), 'assembly_mode', (6,))
        if not np.all(np.isin(mode, (-1.0, 1.0))):
            raise ConfigError('assembly_mode', 'must be six values of +1 or -1')
        return {'rail_directions': rails, 'rod_lengths': rods, 'assembly_mode': mode}

    def _discriminant(self, P, R):
        cfg = self.config
        arms = cfg.platform_joints @ np.swapaxes(R, -1, -2)       # R r_i (4x einsum's speed)
        d = np.asarray(P)[..., None, :] + arms - cfg.base_joints
        de = dot(d, cfg.rail_directions)
        return arms, d, de, de**2 - dot(d, d) + cfg.rod_lengths**2

    def reachable(self, P, R):
        disc = self._discriminant(P, R)[3]
        return np.all(np.real(disc) > 0.0, axis=-1)

    def geometry(self, P, R):
        cfg = self.config
        arms, d, de, disc = self._discriminant(P, R)
        q = de + cfg.assembly_mode * np.sqrt(disc)
        e = cfg.rail_directions
        sliders = cfg.base_joints + q[..., None] * e
        joints = np.asarray(P)[..., None, :] + arms
        lhat = (joints - sliders) / cfg.rod_lengths[:, None]
        le = dot(lhat, e)[..., None]
        jac = np.concatenate([lhat, cross(arms, lhat)], axis=-1) / le     # Eq. 10
        return LegGeometry(q=q, joints=joints, lower=sliders, direction=lhat, arms=arms,
                           jacobian=jac)

    def geometry_c(self, P, arms):
        """:meth:`geometry` component-first (:meth:`Robot.geometry_c`)."""
        e, rod = self._rails_c, self._rods_c
        joints = arms + P[:, None]
        d = joints - self._base_c
        de = dot_c(d, e)
        disc = de**2 - dot_c(d, d) + rod**2
        q = de + self._mode_c * np.sqrt(disc)
        sliders = q * e
        sliders += self._base_c
        lhat = (joints - sliders) / rod
        le = dot_c(lhat, e)
        jac = np.empty((6,) + lhat.shape[1:], lhat.dtype)
        np.divide(lhat, le, out=jac[:3])
        cross_c(arms, lhat, out=jac[3:])
        jac[3:] /= le                                                    # Eq. 10
        return q, joints, sliders, lhat, jac

    def geometry_dphi_c(self, pose, arms_dphi):
        """With ``d = p - B0``: ``q' = d'.e + mode (d.e d'.e - d.d') / sqrt(disc)``,
        ``l' = (s' - q' e) / l_rod``,
        ``J_p'^T = ([l'; s' x l + s x l'] - J_p^T l'.e) / (l.e)`` (Eq. 10 differentiated)."""
        e, rod, mode = self._rails_c, self._rods_c, self._mode_c
        d = pose.joints_c - self._base_c
        de, de_dphi = dot_c(d, e), dot_c(arms_dphi, e)
        root = mode * (pose.q_c - de)                                  # sqrt(disc)
        q_dphi = de_dphi + mode * (de * de_dphi - dot_c(d, arms_dphi)) / root
        lhat = pose.direction_c
        dir_dphi = (arms_dphi - q_dphi * e) / rod
        le = dot_c(lhat, e)
        le_dphi = dot_c(dir_dphi, e)
        jac = np.empty((6,) + lhat.shape[1:], lhat.dtype)
        jac[:3] = dir_dphi
        cross_c(arms_dphi, lhat, out=jac[3:])
        jac[3:] += cross_c(pose.arms_c, dir_dphi)
        jac -= pose.jacobian_c * le_dphi
        jac /= le
        return q_dphi, dir_dphi, jac

    @derived
    def _base_c(self):
        """The rails' origins ``B0_i`` component-first, (3, 6, 1)."""
        return np.ascontiguousarray(self.config.base_joints.T)[:, :, None]

    @derived
    def _rods_c(self):
        """The rod lengths per leg, (6, 1)."""
        return np.asarray(self.config.rod_lengths, float)[:, None]

    @derived
    def _mode_c(self):
        """The assembly mode per leg, (6, 1)."""
        return np.broadcast_to(np.asarray(self.config.assembly_mode, float), (6,))[:, None]

    def leg_rates(self, pose, p_dot, p_ddot):
        """``q_dot, q_ddot`` and ``y = S^T f_1 + T^T f_2 + W^T n_2`` per leg without the links'
        3x3 maps: the slider's ``S = e l^T / (l.e)``, the rod's ``T = E - rho2 M``,
        ``W = [l]x M``, ``M = (E - e l^T / (l.e)) / l_rod``, its moment ``n = -I_t alpha_k``
        (its angular velocity is normal to its axis: no gyroscopic moment).

        Collected per leg into ``y = A p_ddot + B q_ddot e + C l + D g`` with constants
        ``A, B, D`` (:attr:`_leg_constants`) and ``C = (k_1 q_ddot + k_2 e.p_ddot + k_3) / (l.e)``
        (the rod's ``l.a`` terms cancel), so only the scalars see the batch.
        Component-first (3, K, 6, N)."""
        A, B, D, k1, k2, k3, ee = self._leg_constants
        e = self._rails_c[:, None]                                   # (3, 1, 6, 1)
        rod = self._rods_c                                           # per leg
        lhat = pose.direction_c[:, None]
        le = dot_c(lhat, e)
        q_dot = dot_c(lhat, p_dot)
        q_dot /= le
        vv = q_dot * ee - 2.0 * dot_c(e, p_dot)
        vv *= q_dot
        vv += dot_c(p_dot, p_dot)                                    # |p_dot - q_dot e|^2
        vv /= rod
        q_ddot = dot_c(lhat, p_ddot)
        q_ddot += vv
        q_ddot /= le
        coef_l = k1 * q_ddot
        coef_l += k2 * dot_c(e, p_ddot)
        coef_l += k3
        coef_l /= le
        y = A * p_ddot
        y += (B * q_ddot) * e
        y += coef_l * lhat
        for k, g in enumerate(GRAVITY):
            if g:
                y[k] += g * D
        return q_dot, q_ddot, y

    @derived
    def _leg_constants(self):
        """Per leg (6, 1), for :meth:`leg_rates`: with ``c = m_2 rho2 / l_rod``,
        ``a_p = -I_t / l_rod - rho2 (c - m_2)``, ``a_e = I_t / l_rod + rho2 c``:
        ``A = c - m_2 + a_p / l_rod``, ``B = a_e / l_rod - c``, ``D = m_2 (1 - rho2 / l_rod)``,
        ``k_1 = -(e.e) (m_1 + a_e / l_rod)``, ``k_2 = -a_p / l_rod``,
        ``k_3 = (e.g) (m_1 + m_2 rho2 / l_rod)``, and ``e.e``."""
        cfg = self.config
        m1, m2 = (np.broadcast_to(np.asarray(x, float), (6,))[:, None]
                  for x in (cfg.link1.mass, cfg.link2.mass))
        rod, rho2 = self._rods_c, cfg.link2.offset[:, None]
        inertia = cfg.link2.inertia[:, 0, 0][:, None]
        e = cfg.rail_directions
        ee, eg = np.sum(e * e, axis=1)[:, None], (e @ GRAVITY)[:, None]
        c = m2 * rho2 / rod
        a_p = -inertia / rod - rho2 * (c - m2)
        a_e = inertia / rod + rho2 * c
        return (c - m2 + a_p / rod, a_e / rod - c, m2 * (1.0 - rho2 / rod),
                -ee * (m1 + a_e / rod), -a_p / rod, eg * (m1 + m2 * rho2 / rod), ee)

    @derived
    def _rails_c(self):
        """The rail directions component-first, (3, 6, 1)."""
        return np.ascontiguousarray(self.config.rail_directions.T)[:, :, None]

    def leg_motion(self, geo, p_dot, p_ddot):
        cfg = self.config
        e = cfg.rail_directions
        rod = cfg.rod_lengths[:, None]
        lhat = geo.direction
        le = dot(lhat, e)
        q_dot = dot(lhat, p_dot) / le
        v = p_dot - q_dot[..., None] * e
        q_ddot = (dot(lhat, p_ddot) + dot(v, v) / cfg.rod_lengths) / le
        a = p_ddot - q_ddot[..., None] * e
        omega = np.cross(lhat, v) / rod
        alpha = np.cross(lhat, a) / rod
        rho2 = cfg.link2.offset[:, None]
        slide = e[:, :, None] * lhat[..., None, :] / le[..., None, None]     # dS = slide dp
        zero3 = np.zeros_like(slide)
        dl = (np.eye(3) - slide) / rod[..., None]
        slider = leg_body('slider', cfg.link1.mass, geo.lower, q_dot[..., None] * e,
                          q_ddot[..., None] * e, np.zeros_like(omega), np.zeros_like(alpha),
                          slide, zero3, geo.arms)
        rod_body = leg_body('rod', cfg.link2.mass, geo.joints - rho2 * lhat,
                            p_dot - rho2 * v / rod, p_ddot - rho2 * a / rod, omega, alpha,
                            np.eye(3) - rho2[..., None] * dl, skew(lhat) @ dl, geo.arms,
                            cfg.link2.inertia, lhat)
        return q_dot, q_ddot, [slider, rod_body]
