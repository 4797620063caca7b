"""The paper's example contour (docs/method.md §7): the platform on a tilted circle."""
import numpy as np

from .contour_base import Contour, MotionSamples, cutting_direction


def _quintic_blend(s):
    """``pi (1.2 s^3 - 1.6 s^4 + 0.6 s^5)`` and its first two derivatives."""
    return (np.pi * (1.2 * s**3 - 1.6 * s**4 + 0.6 * s**5),
            np.pi * (3.6 * s**2 - 6.4 * s**3 + 3.0 * s**4),
            np.pi * (7.2 * s - 19.2 * s**2 + 12.0 * s**3))


class PaperCircle(Contour):
    """The paper's example (docs/method.md §7): ``P`` on a circle, ``R0 = Rot(k, theta) R_tilt``.

    The paper's tilt matrix ``[[0.832, 0, 0.555], [0, 1, 0], [-0.555, 0, 0.832]]`` is not
    quite orthogonal; the exact rotation about Y by ``atan2(0.555, 0.832)`` is used.
    """

    reference = 'platform'

    def __init__(self, radius=0.10, centre=(0.0, 0.0, 0.15), duration=10.0,
                 tilt_angle=float(np.arctan2(0.555, 0.832)), force=None):
        self.radius = float(radius)
        self.centre = np.asarray(centre, dtype=float)
        self.duration = float(duration)
        self.tilt_angle = float(tilt_angle)
        c, s = np.cos(self.tilt_angle), np.sin(self.tilt_angle)
        self.tilt = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        self.force_profile = force

    def theta(self, t):
        """``theta, theta_dot, theta_ddot`` at ``t`` (time scaled to ``duration``/10 s)."""
        scale = 10.0 / self.duration
        tau = np.clip(np.asarray(t, dtype=float) * scale, 0.0, 10.0)
        head = _quintic_blend(np.clip(tau, 0.0, 1.0))
        tail = _quintic_blend(np.clip(10.0 - tau, 0.0, 1.0))
        mid = tau < 9.0
        th = np.where(tau < 1.0, head[0], np.where(mid, 0.2 * np.pi * tau, 2 * np.pi - tail[0]))
        thd = np.where(tau < 1.0, head[1], np.where(mid, 0.2 * np.pi, tail[1]))
        thdd = np.where(tau < 1.0, head[2], np.where(mid, 0.0, -tail[2]))
        return th, thd * scale, thdd * scale**2

    def reference_phi(self, t, home=None):
        """``phi = -theta(t)``: the platform wobbles instead of winding up its legs (§7; the
        paper's choice, kept whatever ``home``)."""
        th, thd, thdd = self.theta(t)
        return -th, -thd, -thdd

    def sample(self, t, tool_length):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        th, thd, thdd = self.theta(t)
        c, s = np.cos(th), np.sin(th)
        zero = np.zeros_like(th)
        radial = np.stack([c, s, zero], axis=-1)
        tangent = np.stack([-s, c, zero], axis=-1)
        k = np.array([0.0, 0.0, 1.0])
        rz = np.zeros(th.shape + (3, 3))
        rz[..., 0, 0], rz[..., 0, 1], rz[..., 1, 0], rz[..., 1, 1] = c, -s, s, c
        rz[..., 2, 2] = 1.0
        R0 = rz @ self.tilt
        w = R0[..., :, 2]
        tip_tangent = self.radius * tangent + tool_length * np.cross(k, w)
        return MotionSamples(
            t=t, P=self.centre + self.radius * radial,
            P_dot=self.radius * thd[:, None] * tangent,
            P_ddot=self.radius * (thdd[:, None] * tangent - thd[:, None] ** 2 * radial),
            R0=R0, omega0=thd[:, None] * k, alpha0=thdd[:, None] * k,
            u_t=cutting_direction(tip_tangent, w))
