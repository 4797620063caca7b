"""P3's grid in the path parameter ``sigma`` and its collocation rows.

Points: every piece of the time law's path (a corner blend or a move's straight rest) is
cut into segments of at most ``length / segments``, blends into at least
``BLEND_SEGMENTS`` (the cutting direction and the curvature turn fast there); the vertices
where cutting starts or stops are points too. Rows: the points and the segment midpoints;
at a cut/rapid switch the point carries two rows, one with the force and one without.

Every row's value of the five grid variables ``x = [phi, p, r, b, a]`` (``p = dphi/dsigma``,
``r = d2phi/dsigma2``, ``b = sigma_dot^2``, ``a = sigma_ddot``) is linear in ``x``:
:meth:`PathGrid.row_maps` gives those maps (the piecewise-cubic ``phi`` of
:mod:`..discretisation`'s cubic scheme in ``sigma``, the piecewise-quadratic ``b`` of
:mod:`.speed_law`).
"""
import copy

import numpy as np
import scipy.sparse as sp

from ...contours.base import MotionSamples
from ..context import BAND_MARGIN
from ..setup_cache import workspace_band
from .speed_law import UnitSpeed

BLEND_SEGMENTS = 3
END_SPLITS = 3
VARIABLES = ('phi', 'p', 'r', 'b', 'a')


class PathGrid:
    """The points, rows and fixed data (unit-speed samples, band, feed caps) of P3."""

    def __init__(self, robot, contour, segments, force, span=None, rest=None):
        law = contour.time_law
        self.robot, self.contour, self.force = robot, contour, float(force)
        s = _points(law, segments, span)
        # the program's own ends; at rest there, or where ``rest`` says (a dwell), not
        # elsewhere (a window of the program may end in motion)
        self.ends_program = (s[0] <= law.path.start[0], s[-1] >= law.path.end)
        self.rest = tuple(rest) if rest is not None else self.ends_program
        self.s = _split_ends(s, self.rest)
        self.n = n = len(self.s)
        self.ds = np.diff(self.s)
        self.unit = unit = unit_contour(contour)
        lt = robot.config.tool_length
        mids = 0.5 * (self.s[:-1] + self.s[1:])
        move = law.move_at(self.s)
        left = law.move_at(np.maximum(self.s - 1e-12, 0.0))
        cut = law.cutting[move]
        switch = np.flatnonzero(law.cutting[left] != cut)
        # rows: points, midpoints, the switch points again with the other side's force
        self.row_point = np.r_[np.arange(n), -1 - np.arange(n - 1), switch]
        self.row_s = np.r_[self.s, mids, self.s[switch]]
        self.row_cut = np.r_[cut, law.cutting[law.move_at(mids)], law.cutting[left[switch]]]
        self.row_f = self.force * self.row_cut
        self.samples = unit.sample(self.row_s, lt)
        ref, dref, ddref = unit.reference_phi(self.s, robot.home_rotation())
        grid_samples = self.samples.take(np.arange(n))
        self.reference, self.bounds = workspace_band(robot, grid_samples, ref)
        self.reference_p, self.reference_r = dref, ddref
        self.feed_cap = _feed_cap(law, self.row_s, self.samples)
        self.band = self._band()
        self.maps = self.row_maps()

    def _band(self):
        """The phi band at the points and midpoints, shrunk by ``BAND_MARGIN`` like the
        MAP loop's (the dense verification checks the exact limits)."""
        lo, hi = self.bounds.lower, self.bounds.upper
        lo, hi = np.r_[lo, 0.5 * (lo[:-1] + lo[1:])], np.r_[hi, 0.5 * (hi[:-1] + hi[1:])]
        margin = np.minimum(BAND_MARGIN, 0.25 * (hi - lo))
        return lo + margin, hi - margin

    def row_maps(self):
        """``{variable: (R, 5 n) sparse}``: each row's value of a variable from the grid
        vector ``x``: identity at the points, the segment laws at the midpoints (phi cubic
        in sigma, b quadratic and a linear, the end segments at rest at constant jerk)."""
        n, ds = self.n, self.ds
        m = n - 1
        k = np.arange(m)
        c2 = 0.5 ** (4.0 / 3.0)
        c1 = 0.5 ** (1.0 / 3.0)
        # midpoint weights (of point k, of point k + 1) per (row variable, grid variable)
        w_b = (np.ones(m), np.zeros(m))
        w_ba = (0.75 * ds, 0.25 * ds)
        w_aa = (np.full(m, 0.5), np.full(m, 0.5))
        if self.rest[0]:
            w_b[0][0], w_b[1][0], w_ba[0][0], w_ba[1][0] = 0.0, c2, 0.0, 0.0
            w_aa[0][0], w_aa[1][0] = 0.0, c1
        if self.rest[1]:
            w_b[0][-1], w_b[1][-1], w_ba[0][-1], w_ba[1][-1] = c2, 0.0, 0.0, 0.0
            w_aa[0][-1], w_aa[1][-1] = c1, 0.0
        mid = {('phi', 'phi'): (np.ones(m), np.zeros(m)),
               ('phi', 'p'): (ds / 2, np.zeros(m)),
               ('phi', 'r'): (ds ** 2 * (1 / 8 - 1 / 48), ds ** 2 / 48),
               ('p', 'p'): (np.ones(m), np.zeros(m)),
               ('p', 'r'): (ds * (1 / 2 - 1 / 8), ds / 8),
               ('r', 'r'): (np.full(m, 0.5), np.full(m, 0.5)),
               ('b', 'b'): w_b, ('b', 'a'): w_ba, ('a', 'a'): w_aa}
        switch = self.row_point[2 * n - 1:]
        w = len(switch)
        maps = {}
        for name in VARIABLES:
            blocks = []
            for var in VARIABLES:
                own = var == name
                top = sp.identity(n, format='csr') if own else sp.csr_matrix((n, n))
                lo, hi = mid.get((name, var), (None, None))
                middle = (sp.csr_matrix((np.r_[lo, hi], (np.r_[k, k], np.r_[k, k + 1])),
                                        shape=(m, n)) if lo is not None
                          else sp.csr_matrix((m, n)))
                bottom = (sp.csr_matrix((np.ones(w), (np.arange(w), switch)), shape=(w, n))
                          if own else sp.csr_matrix((w, n)))
                blocks.append(sp.vstack([top, middle, bottom]))
            maps[name] = sp.hstack(blocks, format='csr')
        return maps

    def rows(self, x):
        """``{variable: (R,)}`` row values of the grid vector ``x`` (5 n)."""
        return {k: M @ x for k, M in self.maps.items()}

    def motion_samples(self, v, b, a):
        """The rows' MotionSamples at path speed ``v``, ``b`` and ``a`` (each (R,))."""
        return scaled_samples(self.samples, v, b, a)


def unit_contour(contour):
    """A copy of the program contour that runs its path at ``sigma = t``: its samples carry
    the path's own derivatives (P3's rows scale them by the path speed)."""
    law = contour.time_law
    unit = copy.copy(contour)
    unit.time_law = copy.copy(law)
    speed = UnitSpeed(law.path.end)
    unit.time_law.sigma, unit.time_law.duration = speed.sigma, speed.duration
    unit.duration = speed.duration
    unit.__dict__.pop('_reference_branch', None)
    return unit


def scaled_samples(u, v, b, a):
    """MotionSamples at path speed ``v``, ``b`` (the square's stand-in) and path
    acceleration ``a`` (each (N,)) from the unit-speed samples ``u``: the chain rule."""
    col = lambda x: np.broadcast_to(np.asarray(x), (len(u),))[:, None]
    return MotionSamples(t=u.t, P=u.P, P_dot=u.P_dot * col(v),
                         P_ddot=u.P_ddot * col(b) + u.P_dot * col(a), R0=u.R0,
                         omega0=u.omega0 * col(v),
                         alpha0=u.alpha0 * col(b) + u.omega0 * col(a), u_t=u.u_t)


def _points(law, segments, span=None):
    """Grid points in sigma: every piece cut into equal segments (module docstring), the
    cut/rapid switch and dwell vertices added; ``span`` ``(lo, hi)``: those in it (a window: its ends
    are the program's points nearest ``lo`` and ``hi``, so windows share their joints)."""
    P = law.path
    step = P.end / segments
    count = np.maximum(np.ceil(P.length / step).astype(int), 1)
    count = np.where(law.piece_is_blend, np.maximum(count, BLEND_SEGMENTS), count)
    starts = np.repeat(P.start, count)
    frac = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    pts = starts + frac / np.repeat(count, count) * np.repeat(P.length, count)
    change = np.flatnonzero(law.cutting[1:] != law.cutting[:-1]) + 1
    dwell = np.flatnonzero(law.vertex_dwell > 0)
    pts = np.union1d(np.r_[pts, law.S[change], law.S[dwell], P.end], [])
    keep = np.r_[True, np.diff(pts) > 1e-9 * max(P.end, 1e-3)]
    pts = pts[keep]
    if span is not None:
        lo, hi = (int(np.argmin(np.abs(pts - x))) for x in span)
        pts = pts[lo:hi + 1]
    return pts


def _split_ends(s, rest):
    """The grid's first / last segment halved ``END_SPLITS`` times where it starts / ends at
    rest: that segment runs at constant jerk (``3 ds / sqrt(b)``, where a segment at speed
    takes ``ds / sqrt(b)``), so the start and the stop take a short piece of the path only."""
    halves = 0.5 ** np.arange(1, END_SPLITS + 1)
    extra = [s[0] + (s[1] - s[0]) * halves] if rest[0] else []
    extra += [s[-1] - (s[-1] - s[-2]) * halves] if rest[1] else []
    return np.union1d(s, np.concatenate(extra)) if extra else s


def _feed_cap(law, s, samples):
    """Largest ``sigma_dot`` at each row from the programme, as the time law reads it: the
    tool-tip feed (in a blend the smaller of both moves'; rapids at the settings'
    ``rapid_feed``) over ``|d tip / d sigma|``, an inverse-time (G93) block's own sigma
    rate, and where the tool axis turns, the axis rate limit over ``|d w / d sigma|``."""
    k = law.path.piece(s)
    first, last = law.piece_first_move[k], law.piece_last_move[k]
    inv, inf = law.inverse_time, np.inf
    tip_feed = np.where(inv, inf, law.programmed_feed)
    feed = np.minimum(tip_feed[first], tip_feed[last])
    g93 = np.minimum(np.where(inv[first], law.feed_cap_sigma[first], inf),
                     np.where(inv[last], law.feed_cap_sigma[last], inf))
    X = law.path.evaluate(s, 1, k)[1]
    tip_rate = np.linalg.norm(X[:, :3], axis=1)
    axis_rate = np.linalg.norm(samples.omega0, axis=1)
    with np.errstate(divide='ignore', invalid='ignore'):
        cap = np.where(tip_rate > 1e-9, feed / tip_rate, inf)
        cap = np.minimum(np.minimum(cap, g93), np.where(
            axis_rate > 1e-9, law.settings.max_axis_rate / axis_rate, inf))
    return cap
