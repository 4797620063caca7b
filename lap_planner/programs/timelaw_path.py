"""The blended path of the time law: ``X(sigma)`` (tool tip, tool axis) as C2 quintic pieces.

The program's polyline is parameterised by ``sigma`` (tool-tip length plus a small share of
the axis turn); every interior vertex is blended by a quintic Bezier within
``path_tolerance`` (docs/timelaw.md). Also the rotation-minimising frame's angle
``psi(sigma)``. Used by :class:`~.timelaw.TimeLaw` (a mixin: state lives on the time law).
"""
import math

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from ..errors import ConfigError
from ..geometry import dot
from .timelaw_axis import blend_axis_deviation, unit_axes
from .toolpath import MAX_PROGRAM_DURATION, RAPID

AXIS_LENGTH_SCALE = 0.01   # m per rad of tool-axis turn in the path parameter sigma
MIN_MOVE = 1e-9            # m: moves shorter than this (tip and axis) are dropped
SMOOTH_TURN = 0.35         # rad: tip turns below this at both ends make a move a smooth run's


def _bezier_to_monomial():
    """``M`` with monomial coefficients ``c = M @ b`` of a quintic Bezier with points ``b``."""
    M = np.zeros((6, 6))
    for i in range(6):
        for m in range(6 - i):
            M[i + m, i] += math.comb(5, i) * math.comb(5 - i, m) * (-1) ** m
    return M


_BEZIER = _bezier_to_monomial()


def _axis_derivatives(a, a1, a2, a3=None):
    """Unit axis ``w = a/|a|`` and its derivatives (same parameter as those of ``a``)."""
    n = np.linalg.norm(a, axis=-1)[..., None]
    w = a / n
    nd = dot(w, a1)[..., None]
    w1 = (a1 - nd * w) / n
    ndd = dot(w1, a1)[..., None] + dot(w, a2)[..., None]
    w2 = (a2 - ndd * w - 2.0 * nd * w1) / n
    if a3 is None:
        return w, w1, w2
    nddd = dot(w2, a1)[..., None] + 2.0 * dot(w1, a2)[..., None] + dot(w, a3)[..., None]
    w3 = (a3 - nddd * w - 3.0 * ndd * w1 - 3.0 * nd * w2) / n
    return w, w1, w2, w3


class PiecewiseQuintic:
    """``X(sigma)`` (6-vector: tool tip, unnormalised axis) as quintic pieces in ``sigma``."""

    def __init__(self, start, length, coef):
        self.start = start          # (n,) sigma at each piece's start
        self.length = length        # (n,)
        self.coef = coef            # (n, 6, 6): [piece, power, component]
        self.end = float(start[-1] + length[-1])

    def piece(self, sigma):
        return np.clip(np.searchsorted(self.start, sigma, side='right') - 1,
                       0, len(self.start) - 1)

    def evaluate(self, sigma, order=3, piece=None):
        """``[X, X', X'', ...]`` up to ``order`` derivatives in sigma, each (N, 6)."""
        k = self.piece(sigma) if piece is None else piece
        if not hasattr(self, '_by_power'):
            self._by_power = [np.ascontiguousarray(self.coef[:, p, :]) for p in range(6)]
        # np.take of contiguous (n, 6) tables: several times faster than fancy indexing
        h = np.take(self.length, k)
        u = ((sigma - np.take(self.start, k)) / h)[:, None]
        c = [np.take(cp, k, axis=0) for cp in self._by_power]
        out = []
        for d in range(order + 1):
            acc = math.perm(5, d) * c[5]                  # Horner on the d-th derivative
            for p in range(4, d - 1, -1):
                acc *= u
                acc += math.perm(p, d) * c[p] if d else c[p]
            if d:
                acc /= (h ** d)[:, None]
            out.append(acc)
        return out

    def at_fractions(self, u, order, pieces):
        """``[X, X', ...]`` at the same local fractions ``u`` (m,) of every piece in
        ``pieces`` (a slice): each (n, m, 6); one matrix product per derivative, no gather."""
        u = np.asarray(u, dtype=float)
        c = self.coef[pieces]
        h = self.length[pieces][:, None, None]
        out = []
        for d in range(order + 1):
            basis = np.zeros((6, len(u)))
            for p in range(d, 6):
                basis[p] = math.perm(p, d) * u ** (p - d)
            out.append(np.einsum('npc,pm->nmc', c, basis) / h ** d)
        return out


CHUNK = 16384       # pieces per batch of the per-piece checks (bounded memory)


def _chunks(n):
    return [slice(a, min(a + CHUNK, n)) for a in range(0, n, CHUNK)]


def _segment_distance(x, a, b):
    """Distance of points ``x`` (n, m, 3) from the segments ``a -> b`` (n, 3)."""
    ab = (b - a)[:, None, :]
    ax = x - a[:, None, :]
    den = np.maximum(dot(ab, ab), 1e-300)
    s = np.clip(dot(ax, ab) / den, 0.0, 1.0)
    return np.linalg.norm(ax - s[..., None] * ab, axis=-1)


class BlendedPath:
    """The geometry of :class:`~.timelaw.TimeLaw`: kept moves, blends, pieces, frame."""

    def _moves(self, tp):
        """Per-move data; moves without tip or axis motion are dropped (counted)."""
        idx, turn = self._kept_moves(tp)
        self.kind, self.cutting, self.line = tp.kind[idx], tp.cutting[idx], tp.line[idx]
        self._programmed_feed(tp, idx, turn)

    def _kept_moves(self, tp):
        """The moves kept (indices into the toolpath's, returned with their axis turns,
        rad), their polyline in ``sigma`` (points, axes, lengths, ``S``) and the dwells at
        its vertices; refuses a program whose tool does not move or whose axis turns by 90
        degrees or more in one move."""
        tip_len = tp.lengths()
        turn = np.arccos(np.clip(dot(tp.axes[1:], tp.axes[:-1]), -1.0, 1.0))
        sig = np.hypot(tip_len, AXIS_LENGTH_SCALE * turn)
        keep = sig > MIN_MOVE
        if not np.any(keep):
            raise ConfigError('program', f'{tp.source}: the tool does not move')
        self.dropped = int(np.sum(~keep))
        idx = np.flatnonzero(keep)
        pts = np.concatenate([tp.points[idx], tp.points[idx[-1] + 1][None]])
        ax = np.concatenate([tp.axes[idx], tp.axes[idx[-1] + 1][None]])
        # a dropped move between kept ones: its end is the next kept move's start
        pts[1:-1] = tp.points[idx[1:]]
        ax[1:-1] = tp.axes[idx[1:]]
        if np.any(dot(ax[1:], ax[:-1]) <= 0.0):
            k = int(np.argmax(dot(ax[1:], ax[:-1]) <= 0.0))
            raise ConfigError('program', f'{tp.source} line {tp.line[idx[k]]}: the tool axis '
                              'turns by 90 degrees or more in one move')
        self.move_index = idx                    # kept move -> toolpath move
        # dwells at the kept vertices (a point between dropped moves is where it was)
        at = np.searchsorted(idx, np.arange(len(tp.points)), side='left')
        self.vertex_dwell = np.zeros(len(idx) + 1)
        self.vertex_dwell_cutting = np.zeros(len(idx) + 1, dtype=bool)
        np.add.at(self.vertex_dwell, at, tp.dwell)
        np.logical_or.at(self.vertex_dwell_cutting, at, tp.dwell_cutting & (tp.dwell > 0))
        self.points, self.axes = pts, ax
        self.tip_length = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        turn = np.arccos(np.clip(dot(ax[1:], ax[:-1]), -1.0, 1.0))
        self.sigma_length = np.hypot(self.tip_length, AXIS_LENGTH_SCALE * turn)
        self.S = np.concatenate([[0.0], np.cumsum(self.sigma_length)])
        return idx, turn

    def _programmed_feed(self, tp, idx, turn):
        """The kept moves' (``idx``, axis turns ``turn``) programmed tool-tip feed (G94,
        rapids; G93: length over block time), nominal durations and cap on
        ``d sigma / dt``; refuses a move without a feed and a program longer than
        ``MAX_PROGRAM_DURATION``."""
        s = self.settings
        feed = np.where(self.kind == RAPID, s.rapid_feed, tp.feed[idx])
        block = tp.block_time[idx]
        inverse_time = np.isfinite(block) & (self.kind != RAPID)
        if np.any(~inverse_time & ~(feed > 0)):
            k = int(np.argmax(~inverse_time & ~(feed > 0)))
            raise ConfigError('program', f'{tp.source} line {self.line[k]}: no feed for this '
                              'move (a feed > 0 or an inverse-time block time is needed)')
        if np.any(inverse_time & ~(block > 0)):
            k = int(np.argmax(inverse_time & ~(block > 0)))
            raise ConfigError('program', f'{tp.source} line {self.line[k]}: inverse-time block '
                              'time must be positive')
        self.inverse_time = inverse_time
        # programmed tool-tip feed (m/s); G93: length / block time
        self.programmed_feed = np.where(inverse_time, self.tip_length / np.where(
            inverse_time, block, 1.0), feed)
        # nominal block durations: G94 / rapid length over feed, G93 the block time; a pure
        # reorientation in G94 at the axis rate limit
        turn_time = turn / s.max_axis_rate
        self.nominal_time = np.where(inverse_time, np.nan_to_num(block), np.where(
            self.tip_length > 0, self.tip_length / np.where(feed > 0, feed, 1.0), turn_time))
        total = np.cumsum(self.nominal_time + self.vertex_dwell[:-1]) + self.vertex_dwell[1:]
        if not total[-1] <= MAX_PROGRAM_DURATION:
            k = int(np.argmax(~(total <= MAX_PROGRAM_DURATION)))
            raise ConfigError('program', f'{tp.source} line {self.line[k]}: the programmed '
                              f'time (rapids at {s.rapid_feed:g} m/s) reaches {total[k]:.6g} s '
                              f'here, more than {MAX_PROGRAM_DURATION:g} s: split the program')
        # cap on d sigma / dt from the programme
        self.D_tip = np.diff(self.points, axis=0) / self.sigma_length[:, None]
        self.D_axis = np.diff(self.axes, axis=0) / self.sigma_length[:, None]
        rate = np.linalg.norm(self.D_tip, axis=1)
        with np.errstate(divide='ignore', invalid='ignore'):
            tip_cap = np.where(rate > 1e-12, self.programmed_feed / rate, np.inf)
            g93_cap = np.where(inverse_time, self.sigma_length / np.where(
                inverse_time, block, 1.0), np.inf)
        self.feed_cap_sigma = np.where(inverse_time, g93_cap, tip_cap)

    def _geometry(self):
        """Blend lengths and the quintic pieces; shrinks blends that deviate too far.

        The blend at vertex ``k`` runs ``La[k]`` back along the move before and ``Lb[k]``
        on along the move after (at most half of each, so blends never overlap); the tool
        tip stays within ``path_tolerance`` of the programmed moves and the tool axis
        within ``axis_tolerance`` of the programmed axis arcs."""
        tol, axis_tol = self.settings.path_tolerance, self.settings.axis_tolerance
        D = np.concatenate([self.D_tip, self.D_axis], axis=1)         # (n, 6) dX/dsigma
        X = np.concatenate([self.points, self.axes], axis=1)         # (n+1, 6)
        n = len(self.sigma_length)
        La, Lb = np.zeros(n + 1), np.zeros(n + 1)
        half_a, half_b = np.zeros(n + 1), np.zeros(n + 1)
        if n > 1:
            jump = np.linalg.norm(self.D_tip[1:] - self.D_tip[:-1], axis=1)
            turn = np.linalg.norm(self.D_axis[1:] - self.D_axis[:-1], axis=1)
            half_a[1:-1], half_b[1:-1] = 0.5 * self.sigma_length[:-1], 0.5 * self.sigma_length[1:]
            # |X(mid) - corner| = 0.1875 L |d_out - d_in| for a symmetric blend with
            # straight ends: a bound on the deviation (tip and axis)
            with np.errstate(divide='ignore'):
                by_tol = np.minimum(np.where(jump > 1e-12, tol / (0.1875 * jump), np.inf),
                                    np.where(turn > 1e-12, axis_tol / (0.1875 * turn), np.inf))
            La[1:-1], Lb[1:-1] = np.minimum(by_tol, half_a[1:-1]), np.minimum(by_tol, half_b[1:-1])
        # a dwell stops the tool on the programmed point: no blend there (an exact stop;
        # at rest the corner costs no continuity in time)
        stop = self.vertex_dwell > 0
        La[stop], Lb[stop] = 0.0, 0.0
        half_a[stop], half_b[stop] = 0.0, 0.0
        for attempt in range(12):
            self._build(X, D, La, Lb)
            dev, where, points, axis_dev, axes = self._blend_deviation()
            ratio = np.maximum(dev / tol, axis_dev / axis_tol)
            if attempt == 0:
                # the bound is conservative (1/cos(theta/2)); the deviation ~ linear in L
                grow = (ratio > 0) & ((La[where] < half_a[where]) | (Lb[where] < half_b[where]))
                k, g = where[grow], 0.995 / ratio[grow]
                La[k], Lb[k] = np.minimum(La[k] * g, half_a[k]), np.minimum(Lb[k] * g, half_b[k])
                continue
            too_far = ratio > 1.0
            if not np.any(too_far):
                break
            k = where[too_far]
            g = np.minimum(0.995 / ratio[too_far], 0.9 if attempt < 6 else 0.5)
            La[k] *= g
            Lb[k] *= g
        else:
            raise ConfigError('time_law', 'corner blends do not meet the path and axis '
                              'tolerances')
        self.blend_lengths = (La, Lb)
        self._deviation = (dev, where, points)
        self._axis_deviation = (axis_dev, where, axes)

    def _build(self, X, D, La, Lb):
        """Pieces from the blend lengths. Where two blends meet (no straight rest of the
        move between them) on a smooth run (the tip turns less than ``SMOOTH_TURN`` at both
        vertices), they share the second derivative of the underlying curve estimated from
        the turn of the moves, instead of 0: finely chorded arcs and free-form passes keep
        a curvature close to the true one instead of peaking at every vertex."""
        n = len(self.sigma_length)
        s0 = self.S[:-1] + Lb[:-1]
        length = self.S[1:] - La[1:] - s0
        straight = np.flatnonzero(length > 1e-12)
        vb = np.flatnonzero(La > 0)                                   # blended vertices
        # the second derivative at each move's middle where blends meet
        C = np.zeros((n, 6))
        if n > 2:
            turn = np.linalg.norm(self.D_tip[1:] - self.D_tip[:-1], axis=1)      # vertex 1..
            K = (D[1:] - D[:-1]) / (0.5 * (self.sigma_length[1:] + self.sigma_length[:-1]))[
                :, None]                                              # vertex k at K[k-1]
            seg = np.arange(1, n - 1)                                 # both ends interior
            meet = (length[seg] <= 1e-12) & (turn[seg - 1] < SMOOTH_TURN) & (
                turn[seg] < SMOOTH_TURN)
            seg = seg[meet]
            C[seg] = 0.5 * (K[seg - 1] + K[seg])
        Din, Dout = D[vb - 1], D[vb]
        la, lb = La[vb][:, None], Lb[vb][:, None]
        h = la + lb
        # control points relative to the blend's start XA: a component that does not move
        # (the tip of a pure reorientation) gets exact zero derivatives, not rounding noise
        XA = X[vb] - la * Din
        d1, dB = h * Din / 5.0, la * Din + lb * Dout
        d2 = 2.0 * d1 + h * h * C[vb - 1] / 20.0
        d4 = dB - h * Dout / 5.0
        d3 = 2.0 * d4 - dB + h * h * C[vb] / 20.0
        blend_coef = np.einsum('pi,nic->npc', _BEZIER,
                               np.stack([np.zeros_like(XA), d1, d2, d3, d4, dB], 1))
        blend_coef[:, 0] += XA
        line_coef = np.zeros((len(straight), 6, 6))
        line_coef[:, 0] = X[straight] + Lb[straight][:, None] * D[straight]
        line_coef[:, 1] = length[straight][:, None] * D[straight]
        start = np.concatenate([self.S[vb] - La[vb], s0[straight]])
        lens = np.concatenate([h[:, 0], length[straight]])
        coef = np.concatenate([blend_coef, line_coef])
        is_blend = np.concatenate([np.ones(len(vb), bool), np.zeros(len(straight), bool)])
        shared = np.concatenate([np.any(C[vb - 1] != 0, axis=1) | np.any(C[vb] != 0, axis=1),
                                 np.zeros(len(straight), bool)])
        # the move of a straight piece; a blend at vertex k belongs to moves k-1 and k
        owner = np.concatenate([vb, straight])
        order = np.argsort(start, kind='stable')
        self.path = PiecewiseQuintic(start[order], lens[order], coef[order])
        self.piece_is_blend = is_blend[order]
        self.piece_shares_curvature = shared[order]
        self.piece_owner = owner[order]
        self.piece_first_move = np.where(self.piece_is_blend, self.piece_owner - 1,
                                         self.piece_owner)
        self.piece_last_move = self.piece_owner

    def _blend_deviation(self, samples=17):
        """Per blend: the largest tool-tip distance from the two programmed moves it joins
        and the tip there, the largest axis angle from their axis arcs and the axis there."""
        blends = np.flatnonzero(self.piece_is_blend)
        if len(blends) == 0:
            return np.zeros(0), np.zeros(0, int), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3))
        u = np.linspace(0.0, 1.0, samples)
        vk = self.piece_owner[blends]
        dev, worst_tip = np.empty(len(blends)), np.empty((len(blends), 3))
        axis_dev, worst_axis = np.empty(len(blends)), np.empty((len(blends), 3))
        for part in _chunks(len(blends)):
            b = blends[part]
            # blends are not contiguous pieces: their coefficients are gathered once
            sub = PiecewiseQuintic(self.path.start[b], self.path.length[b], self.path.coef[b])
            X = sub.at_fractions(u, 0, slice(None))[0]
            tip = X[..., :3]
            k = vk[part]
            dist = np.minimum(_segment_distance(tip, self.points[k - 1], self.points[k]),
                              _segment_distance(tip, self.points[k], self.points[k + 1]))
            worst = np.argmax(dist, axis=1)
            rows = np.arange(len(b))
            dev[part], worst_tip[part] = dist[rows, worst], tip[rows, worst]
            axis_dev[part], worst_axis[part] = blend_axis_deviation(self.axes, k, unit_axes(X))
        return dev, vk, worst_tip, axis_dev, worst_axis

    def _frame(self, sub=2):
        """The rotation-minimising frame's angle ``psi(sigma)`` from a fixed-vector frame.

        ``F_u = unit(e - (e.w) w)``, ``F_v = w x F_u``; the rotation-minimising ``u`` is
        ``cos(psi) F_u + sin(psi) F_v`` with ``psi' = -F_u'.F_v = (e.w)(w'.F_v)/|e - (e.w)w|``
        (``u'`` has no component normal to ``w`` but along ``w``): integrated by 5-point
        Gauss on ``sub`` parts of every piece, interpolated by cubic Hermite with the exact
        rate at the knots.
        """
        mean = self.axes.mean(axis=0)
        mean /= np.linalg.norm(mean)
        e = np.eye(3)[np.argmin(np.abs(mean))]
        e = e - (e @ mean) * mean
        self._e = e / np.linalg.norm(e)
        if np.max(np.abs(self.axes @ self._e)) > 0.995:
            raise ConfigError('program', 'the tool axis sweeps too far (within 6 degrees of '
                              'the frame reference) for one reference frame')
        P = self.path
        n = len(P.start)
        frac = np.linspace(0.0, 1.0, sub + 1)
        gx, gw = np.polynomial.legendre.leggauss(5)
        # Gauss points of the sub-intervals and the knots, as fractions of each piece
        gauss = (frac[:-1, None] + (gx + 1.0) / (2.0 * sub)).ravel()
        increments = np.empty((n, sub))
        knot_rate = np.empty((n, sub + 1))
        for part in _chunks(n):
            rate = self._psi_rate_at(np.r_[gauss, frac], part)
            g = rate[:, :len(gauss)].reshape(-1, sub, 5)
            increments[part] = (g * gw).sum(axis=2) * (P.length[part, None] / (2.0 * sub))
            knot_rate[part] = rate[:, len(gauss):]
        knots = np.concatenate([(P.start[:, None] + frac[:-1] * P.length[:, None]).ravel(),
                                [P.end]])
        psi = np.concatenate([[0.0], np.cumsum(increments.ravel())])
        rates = np.concatenate([knot_rate[:, :-1].ravel(), knot_rate[-1:, -1]])
        self._psi = CubicHermiteSpline(knots, psi, rates)

    def _psi_rate_at(self, u, pieces):
        """``psi'`` (see :meth:`_frame`) at fractions ``u`` of the pieces: (n, m)."""
        X, X1 = self.path.at_fractions(u, 1, pieces)
        w, w1, _ = _axis_derivatives(X[..., 3:], X1[..., 3:], np.zeros_like(X1[..., 3:]))
        ew = dot(w, self._e)
        g = self._e - ew[..., None] * w
        gn = np.linalg.norm(g, axis=-1)
        Fv = np.cross(w, g / gn[..., None])
        return ew * dot(w1, Fv) / gn
