"""A part program's path under a path-speed law chosen by the planner (P3).

P3 plans ``b(sigma) = sigma_dot^2`` on a grid in the path parameter ``sigma`` of the time
law (:mod:`lap_planner.programs.timelaw`): the blended, C2 path ``X(sigma)`` and its frame
stay the time law's, only ``sigma(t)`` changes. :class:`PathSpeed` is that ``sigma(t)``,
:class:`UnitSpeed` the law ``sigma = t`` (the path's own derivatives, the grid of P3's
rows), and :func:`with_speed` a copy of a :class:`~lap_planner.programs.contour.
ProgramContour` that executes another law (its samples, cutting mask, switches and report
follow it).

On a segment ``[s_k, s_k+1]`` of P3's grid the path acceleration ``a = sigma_ddot`` is
linear in ``sigma``, so ``b`` is quadratic: ``b(s_k + u) = b_k + 2 a_k u + (a_k+1 - a_k)
u^2 / ds``. The first and last segments, which start and end at rest, run at constant jerk
(``sigma = J t^3 / 6``), so that the acceleration starts and ends at 0: there ``b = b_1
(u / ds)^(4/3)``, ``a = a_1 (u / ds)^(1/3)`` with ``b_1 = 1.5 ds a_1``.
"""
import copy

import numpy as np

from ...errors import ConfigError

KNOTS_PER_SEGMENT = 4          # time knots per grid segment of the quintic sigma(t)
_GAUSS = np.polynomial.legendre.leggauss(6)
# the quintic's top three monomials from the end conditions (position, rate, acceleration)
_END = np.linalg.inv(np.array([[1.0, 1.0, 1.0], [3.0, 4.0, 5.0], [6.0, 12.0, 20.0]]))


def segment_profile(s, b, a, u, rest=(True, True)):
    """``(b, a)`` at fractions ``u`` (M,) of every grid segment: ``(N, M)`` arrays, the
    first and last segments by the constant-jerk law where they start / end at rest
    (``rest``; module docstring)."""
    ds = np.diff(s)[:, None]
    x = u[None, :] * ds
    bb = b[:-1, None] + 2.0 * a[:-1, None] * x + (a[1:] - a[:-1])[:, None] * x * x / ds
    aa = a[:-1, None] + (a[1:] - a[:-1])[:, None] * u[None, :]
    if rest[0]:
        bb[0], aa[0] = b[1] * u ** (4.0 / 3.0), a[1] * np.cbrt(u)
    if rest[1]:
        w = 1.0 - u
        bb[-1], aa[-1] = b[-2] * w ** (4.0 / 3.0), a[-2] * np.cbrt(w)
    return np.maximum(bb, 0.0), aa


def segment_times(s, b, a, rest=(True, True)):
    """Time to run each grid segment: Gauss-Legendre on ``1/sqrt(b)`` in the interior
    segments (``b`` quadratic), ``3 ds / sqrt(b)`` in the constant-jerk end segments."""
    x, w = _GAUSS
    u = 0.5 * (x + 1.0)
    bb, _ = segment_profile(s, b, a, u, rest)
    ds = np.diff(s)
    with np.errstate(divide='ignore'):
        dt = 0.5 * ds * (w[None, :] / np.sqrt(bb)).sum(axis=1)
    if rest[0]:
        dt[0] = 3.0 * ds[0] / np.sqrt(b[1])
    if rest[1]:
        dt[-1] = 3.0 * ds[-1] / np.sqrt(b[-2])
    return dt


class PathSpeed:
    """``sigma(t)`` through P3's grid values ``(s, b, a)``: quintic Hermite in time between
    knots where ``sigma, sigma_dot = sqrt(b), sigma_ddot = a`` are the grid law's (C2).
    ``rest``: whether it starts / ends at rest (a window of a program may not); time 0 at
    ``s[0]``."""

    def __init__(self, s, b, a, knots=KNOTS_PER_SEGMENT, rest=(True, True)):
        s, b, a = (np.asarray(x, dtype=float) for x in (s, b, a))
        self.rest = rest
        moving = b[int(rest[0]):len(b) - int(rest[1])]
        if len(s) < 4 or np.any(np.diff(s) <= 0) or np.any(moving <= 0):
            raise ConfigError('p3', 'a path-speed law needs >= 4 increasing points and a '
                              'positive speed inside')
        u = np.arange(knots) / knots
        # knots: in every segment at u, times by quadrature of each sub-interval
        sub = np.concatenate([s[:-1, None] + u[None, :] * np.diff(s)[:, None]], axis=1)
        sk = np.r_[sub.ravel(), s[-1]]
        bk, ak = segment_profile(s, b, a, u, rest)
        last = (0.0, 0.0) if rest[1] else (max(b[-1], 0.0), a[-1])
        bk, ak = np.r_[bk.ravel(), last[0]], np.r_[ak.ravel(), last[1]]
        dt = self._sub_times(s, b, a, knots, rest)
        tk = np.r_[0.0, np.cumsum(dt)]
        self.t, self.p, self.v, self.acc = tk, sk, np.sqrt(bk), ak
        self.duration = float(tk[-1])
        h = np.diff(tk)
        d = sk[1:] - sk[:-1] - self.v[:-1] * h - 0.5 * ak[:-1] * h * h
        e = (self.v[1:] - self.v[:-1] - ak[:-1] * h) * h
        f = (ak[1:] - ak[:-1]) * h * h
        self.top = (_END @ np.stack([d, e, f])).T           # (K, 3): c3 h^3, c4 h^4, c5 h^5
        self.h = h

    @staticmethod
    def _sub_times(s, b, a, knots, rest):
        """Times of the ``knots`` sub-intervals of every segment (end segments exact)."""
        edges = np.arange(knots + 1) / knots
        x, w = _GAUSS
        ds = np.diff(s)
        out = np.empty((len(ds), knots))
        for j in range(knots):
            u = edges[j] + (edges[j + 1] - edges[j]) * 0.5 * (x + 1.0)
            bb, _ = segment_profile(s, b, a, u, rest)
            out[:, j] = 0.5 * (edges[j + 1] - edges[j]) * ds * (w / np.sqrt(bb)).sum(axis=1)
        # constant jerk from rest: t(u) = t_1 u^(1/3), t_1 = 3 ds / sqrt(b_1)
        cube = np.cbrt(edges)
        if rest[0]:
            out[0] = 3.0 * ds[0] / np.sqrt(b[1]) * np.diff(cube)
        if rest[1]:
            out[-1] = 3.0 * ds[-1] / np.sqrt(b[-2]) * np.diff(cube)[::-1]
        return out.ravel()

    def sigma(self, t, order=3):
        """``[sigma, sigma_dot, sigma_ddot, sigma_dddot][:order + 1]`` at times ``t``."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.t, t, side='right') - 1, 0, len(self.h) - 1)
        h = self.h[k]
        u = (t - self.t[k]) / h
        c3, c4, c5 = self.top[k].T
        p0, v0, a0 = self.p[k], self.v[k], self.acc[k]
        out = [p0 + h * u * (v0 + 0.5 * a0 * h * u) + u ** 3 * (c3 + u * (c4 + u * c5)),
               v0 + a0 * h * u + u * u * (3 * c3 + u * (4 * c4 + 5 * u * c5)) / h,
               a0 + u * (6 * c3 + u * (12 * c4 + 20 * u * c5)) / (h * h),
               (6 * c3 + u * (24 * c4 + 60 * u * c5)) / h ** 3]
        out[0] = np.minimum(out[0], self.p[-1])
        return out[:order + 1]

    def time_at(self, sigma):
        """The times at which ``sigma`` is passed (bisection in the knot interval)."""
        sigma = np.asarray(sigma, dtype=float)
        k = np.clip(np.searchsorted(self.p, sigma, side='right') - 1, 0, len(self.h) - 1)
        lo, hi = self.t[k].copy(), self.t[k] + self.h[k]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            below = self.sigma(mid, order=0)[0] < sigma
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        return 0.5 * (lo + hi)


class UnitSpeed:
    """``sigma = t`` over the path: samples then carry the path's own derivatives."""

    def __init__(self, length):
        self.duration = float(length)

    def sigma(self, t, order=3):
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        one = np.ones_like(t)
        return [t, one, 0.0 * one, 0.0 * one][:order + 1]

    def time_at(self, sigma):
        return np.asarray(sigma, dtype=float)


def with_speed(contour, speed):
    """A copy of the program contour ``contour`` that executes ``speed`` (``sigma(t)``):
    same path, frame, cutting flags and report, new timing. The program's dwells are the
    holds of ``speed`` (a :class:`.dwells.HeldSpeed`: ``hold_times``); a speed without them
    is refused for a program with dwells."""
    law = contour.time_law
    new_law = copy.copy(law)
    new_law.sigma, new_law.time_at = speed.sigma, speed.time_at
    new_law.duration = speed.duration
    if len(law.hold_vertex):
        if not hasattr(speed, 'hold_times'):
            raise ConfigError('problem', 'a path-speed law without holds cannot execute a '
                              'program with dwells (G4)')
        new_law.hold_start, new_law.hold_end = speed.hold_times(law.S[law.hold_vertex])
    P = law.path
    new_law.piece_time = speed.time_at(np.r_[P.start, P.end])
    new_law.piece_time[0], new_law.piece_time[-1] = 0.0, speed.duration
    out = copy.copy(contour)
    out.time_law, out.duration = new_law, speed.duration
    out.__dict__.pop('_reference_branch', None)
    if getattr(contour, 'force_profile', None) is not None:
        out.force_profile = copy.copy(contour.force_profile)
        out.force_profile.contour = out
    return out
