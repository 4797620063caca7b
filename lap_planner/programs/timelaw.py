"""The time law: what a good CNC executes for a machine-frame :class:`~.toolpath.Toolpath`.

Geometry (docs/timelaw.md). The program's polyline (tool tip and tool-axis vector, a 6-vector
``X``) is parameterised by ``sigma``, its length along the moves (tool-tip length, plus a
small share of the axis turn so that pure reorientations advance too). Every interior vertex
is blended by a quintic Bezier of half-length ``L`` along both moves whose control points lie
on the two moves (equally spaced, 0.4 L apart), so ``X``, ``dX/dsigma`` and ``d2X/dsigma2``
are continuous at the joins: the path is C2. ``L`` is the largest that keeps the tool tip
within ``path_tolerance`` of the programmed polyline (like LinuxCNC's ``G64 P``) and at most
half of either move; the deviation is then measured on every blend and reported.

Feed (``sigma(t)``). Each piece (a blend or the straight rest of a move) gets a speed cap from
the programmed feed (never exceeded: G94 feed, G93 block time, rapid feed), the normal
acceleration and jerk limits (curvature) and the axis rate and acceleration limits; the
speeds at the piece joins come from a backward and a forward look-ahead pass with the
jerk-limited distance a speed change needs; inside each piece the time-optimal jerk-limited
profile between those join speeds is Ruckig's (third order: acceleration continuous, so the
executed motion is C2 in time and the feed-forward forces are continuous).
"""
import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from ..errors import ConfigError
from ..geometry import dot
from .toolpath import ARC, LINEAR, RAPID

AXIS_LENGTH_SCALE = 0.01   # m per rad of tool-axis turn in the path parameter sigma
MIN_MOVE = 1e-9            # m: moves shorter than this (tip and axis) are dropped
KIND_NAMES = {LINEAR: 'linear', ARC: 'arc', RAPID: 'rapid'}
REASONS = ('none', 'ramp', 'normal_acceleration', 'jerk', 'axis_rate', 'axis_acceleration')
_PASS_MARGIN = 0.995       # look-ahead passes use this share of the limits Ruckig is given
FEED_RUN_SPREAD = 0.05     # pieces whose speed caps differ less share one feed segment
ACC_FLOOR = 0.05           # share of the tangential limit a corner blend's sigma_ddot keeps
ACC_FLOOR_RUN = 0.3        # the same on smooth runs (shared curvature)
SMOOTH_TURN = 0.35         # rad: tip turns below this at both ends make a move a smooth run's


@dataclass(frozen=True)
class TimeLawSettings:
    """Limits of the executed motion (SI units). Defaults suit the paper's Stewart platform
    (a few kg moved by 200 N actuators): 0.05 mm path tolerance, 6 m/min rapids, 1 m/s^2,
    50 m/s^3, 1 rad/s and 5 rad/s^2 on the tool axis."""

    path_tolerance: float = 5e-5            # m, largest tool-tip deviation at a blended corner
    rapid_feed: float = 0.1                 # m/s, tool-tip feed of rapids (G0, APT RAPID)
    max_tangential_acceleration: float = 1.0   # m/s^2, along the tool-tip path
    max_normal_acceleration: float = 1.0       # m/s^2, across it (curvature)
    max_jerk: float = 50.0                  # m/s^3, |d^3 tip / dt^3|
    max_axis_rate: float = 1.0              # rad/s, |d w / dt|
    max_axis_acceleration: float = 5.0      # rad/s^2, |d^2 w / dt^2|

    BOUNDS = {'path_tolerance': (1e-7, 1e-2), 'rapid_feed': (1e-4, 10.0),
              'max_tangential_acceleration': (1e-3, 1e3),
              'max_normal_acceleration': (1e-3, 1e3), 'max_jerk': (1e-2, 1e6),
              'max_axis_rate': (1e-3, 100.0), 'max_axis_acceleration': (1e-3, 1e4)}

    @classmethod
    def from_mapping(cls, data, field='time_law'):
        """Settings from a mapping (a job file's ``time_law:``); missing keys keep their
        defaults, unknown keys and values outside :attr:`BOUNDS` are refused by name."""
        if data is None:
            return cls()
        if isinstance(data, TimeLawSettings):
            return data
        if not isinstance(data, dict):
            raise ConfigError(field, 'must be a mapping')
        names = [f.name for f in fields(cls)]
        kw = {}
        for key, value in data.items():
            if key not in names:
                raise ConfigError(f'{field}.{key}', f'unknown setting (known: {", ".join(names)})')
            lo, hi = cls.BOUNDS[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f'{field}.{key}', f'must be a number, got {value!r}')
            value = float(value)
            if not (np.isfinite(value) and lo <= value <= hi):
                raise ConfigError(f'{field}.{key}', f'must lie in [{lo:g}, {hi:g}] (SI units), '
                                  f'got {value:g}')
            kw[key] = value
        return cls(**kw)

    def as_dict(self):
        return {f.name: getattr(self, f.name) for f in fields(self)}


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


def _feed_runs(cap, spread):
    """Start indices of runs of consecutive pieces whose caps lie within ``spread`` of each
    other (relative to the run's largest)."""
    starts = [0]
    lo = hi = cap[0]
    for i in range(1, len(cap)):
        c = cap[i]
        nlo, nhi = min(lo, c), max(hi, c)
        if nlo < (1.0 - spread) * nhi:
            starts.append(i)
            lo = hi = c
        else:
            lo, hi = nlo, nhi
    return np.array(starts)


def _cap_reach(v1, dist, acc, jerk):
    """Largest speed ``v >= v1`` from which a jerk-limited change to ``v1`` (zero
    acceleration at both ends) fits in ``dist``: the S-curve needs ``(v + v1)/2 * T`` with
    ``T = 2 sqrt(dv/j)`` (no constant-acceleration phase) or ``dv/a + a/j``."""
    sj = math.sqrt(jerk)
    q = dist * sj
    p = 2.0 * v1
    disc = math.sqrt(q * q / 4.0 + p ** 3 / 27.0)
    y = np.cbrt(q / 2.0 + disc) + np.cbrt(q / 2.0 - disc)     # y^3 + p y - q = 0
    x = y * y
    if x > acc * acc / jerk:
        A, B, C = 1.0 / acc, acc / jerk + 2.0 * v1 / acc, 2.0 * v1 * acc / jerk - 2.0 * dist
        x = (-B + math.sqrt(B * B - 4.0 * A * C)) / (2.0 * A)
    return v1 + max(float(x), 0.0)


class TimeLaw:
    """The executed motion of a machine-frame toolpath under :class:`TimeLawSettings`.

    ``tip(t)`` / ``axis(t)`` with derivatives via :meth:`evaluate`; the report of what was
    changed against the program via :meth:`report`.
    """

    def __init__(self, toolpath, settings=None):
        from ruckig import InputParameter, Result, Ruckig, Trajectory
        self._ruckig = (InputParameter, Result, Ruckig, Trajectory)
        if toolpath.frame != 'machine':
            raise ConfigError('program.frame', 'the time law needs a machine-frame toolpath '
                              '(place the program first)')
        self.settings = TimeLawSettings.from_mapping(settings)
        self.toolpath = toolpath
        self._moves(toolpath)
        self._geometry()
        self._limits()
        self._feed()
        self._frame()

    # -- geometry ----------------------------------------------------------------------
    def _moves(self, tp):
        """Per-move data; moves without tip or axis motion are dropped (counted)."""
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
        self.points, self.axes = pts, ax
        self.tip_length = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        turn = np.arccos(np.clip(dot(ax[1:], ax[:-1]), -1.0, 1.0))
        self.sigma_length = np.hypot(self.tip_length, AXIS_LENGTH_SCALE * turn)
        self.S = np.concatenate([[0.0], np.cumsum(self.sigma_length)])
        self.kind, self.cutting, self.line = tp.kind[idx], tp.cutting[idx], tp.line[idx]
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
        # cap on d sigma / dt from the programme
        self.D_tip = np.diff(pts, axis=0) / self.sigma_length[:, None]
        self.D_axis = np.diff(ax, axis=0) / self.sigma_length[:, None]
        rate = np.linalg.norm(self.D_tip, axis=1)
        with np.errstate(divide='ignore', invalid='ignore'):
            tip_cap = np.where(rate > 1e-12, self.programmed_feed / rate, np.inf)
            g93_cap = np.where(inverse_time, self.sigma_length / np.where(
                inverse_time, block, 1.0), np.inf)
        self.feed_cap_sigma = np.where(inverse_time, g93_cap, tip_cap)

    def _geometry(self):
        """Blend lengths and the quintic pieces; shrinks blends that deviate too far.

        The blend at vertex ``k`` runs ``La[k]`` back along the move before and ``Lb[k]``
        on along the move after (at most half of each, so blends never overlap)."""
        tol = self.settings.path_tolerance
        D = np.concatenate([self.D_tip, self.D_axis], axis=1)         # (n, 6) dX/dsigma
        X = np.concatenate([self.points, self.axes], axis=1)         # (n+1, 6)
        n = len(self.sigma_length)
        La, Lb = np.zeros(n + 1), np.zeros(n + 1)
        half_a, half_b = np.zeros(n + 1), np.zeros(n + 1)
        if n > 1:
            jump = np.linalg.norm(self.D_tip[1:] - self.D_tip[:-1], axis=1)
            half_a[1:-1], half_b[1:-1] = 0.5 * self.sigma_length[:-1], 0.5 * self.sigma_length[1:]
            # |X(mid) - corner| = 0.1875 L |d_out - d_in| for a symmetric blend with
            # straight ends: a bound on the deviation
            with np.errstate(divide='ignore'):
                by_tol = np.where(jump > 1e-12, tol / (0.1875 * jump), np.inf)
            La[1:-1], Lb[1:-1] = np.minimum(by_tol, half_a[1:-1]), np.minimum(by_tol, half_b[1:-1])
        for attempt in range(12):
            self._build(X, D, La, Lb)
            dev, where, points = self._blend_deviation()
            if attempt == 0:
                # the bound is conservative (1/cos(theta/2)); the deviation ~ linear in L
                grow = (dev > 0) & ((La[where] < half_a[where]) | (Lb[where] < half_b[where]))
                k, g = where[grow], 0.995 * tol / dev[grow]
                La[k], Lb[k] = np.minimum(La[k] * g, half_a[k]), np.minimum(Lb[k] * g, half_b[k])
                continue
            too_far = dev > tol
            if not np.any(too_far):
                break
            k = where[too_far]
            g = np.minimum(0.995 * tol / dev[too_far], 0.9 if attempt < 6 else 0.5)
            La[k] *= g
            Lb[k] *= g
        else:
            raise ConfigError('time_law', 'corner blends do not meet the path tolerance')
        self.blend_lengths = (La, Lb)
        self._deviation = (dev, where, points)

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
        XA, XB = X[vb] - la * Din, X[vb] + lb * Dout
        P1, P4 = XA + h * Din / 5.0, XB - h * Dout / 5.0
        P2 = 2.0 * P1 - XA + h * h * C[vb - 1] / 20.0
        P3 = 2.0 * P4 - XB + h * h * C[vb] / 20.0
        blend_coef = np.einsum('pi,nic->npc', _BEZIER, np.stack([XA, P1, P2, P3, P4, XB], 1))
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
        """Largest tool-tip distance of each blend from the two programmed moves it joins."""
        blends = np.flatnonzero(self.piece_is_blend)
        if len(blends) == 0:
            return np.zeros(0), np.zeros(0, int), np.zeros((0, 3))
        u = np.linspace(0.0, 1.0, samples)
        vk = self.piece_owner[blends]
        dev, worst_tip = np.empty(len(blends)), np.empty((len(blends), 3))
        for part in _chunks(len(blends)):
            b = blends[part]
            # blends are not contiguous pieces: their coefficients are gathered once
            sub = PiecewiseQuintic(self.path.start[b], self.path.length[b], self.path.coef[b])
            tip = sub.at_fractions(u, 0, slice(None))[0][..., :3]
            k = vk[part]
            dist = np.minimum(_segment_distance(tip, self.points[k - 1], self.points[k]),
                              _segment_distance(tip, self.points[k], self.points[k + 1]))
            worst = np.argmax(dist, axis=1)
            rows = np.arange(len(b))
            dev[part], worst_tip[part] = dist[rows, worst], tip[rows, worst]
        return dev, vk, worst_tip

    # -- limits ------------------------------------------------------------------------
    def _limits(self, samples=9):
        """Per-piece cap on d sigma/dt, acceleration and jerk of sigma, and the reason."""
        s = self.settings
        P = self.path
        n = len(P.start)
        u = np.linspace(0.0, 1.0, samples)
        q1, q2, q3, w1, w2 = (np.empty(n) for _ in range(5))
        for part in _chunks(n):
            X, X1, X2, X3 = P.at_fractions(u, 3, part)
            q1[part] = np.linalg.norm(X1[..., :3], axis=2).max(axis=1)
            q2[part] = np.linalg.norm(X2[..., :3], axis=2).max(axis=1)
            q3[part] = np.linalg.norm(X3[..., :3], axis=2).max(axis=1)
            _, d1, d2 = _axis_derivatives(X[..., 3:], X1[..., 3:], X2[..., 3:])
            w1[part] = np.linalg.norm(d1, axis=2).max(axis=1)
            w2[part] = np.linalg.norm(d2, axis=2).max(axis=1)
        # the largest of 9 samples of a low-degree polynomial's norm, with 2 % to spare
        q2, q3, w1, w2 = 1.02 * q2, 1.02 * q3, 1.02 * w1, 1.02 * w2
        curved = q2 > 1e-9
        first, last = self.piece_first_move, self.piece_last_move
        # programmed feed: in a blend the smaller of both moves'; the tip rate |dtip/dsigma|
        # of a straight piece is its move's, of a blend with straight ends in the convex hull
        # of both moves' (its derivative's Bezier points are), else the sampled maximum
        rate = np.linalg.norm(self.D_tip, axis=1)
        tip_feed = np.where(self.inverse_time, np.inf, self.programmed_feed)   # G93: below
        feed = np.minimum(tip_feed[first], tip_feed[last])
        hull = np.maximum(rate[first], rate[last])
        hull = np.where(self.piece_shares_curvature, np.maximum(hull, 1.02 * q1), hull)
        self.piece_tip_rate = hull
        g93 = np.minimum(np.where(self.inverse_time[first], self.feed_cap_sigma[first], np.inf),
                         np.where(self.inverse_time[last], self.feed_cap_sigma[last], np.inf))
        At, An, J = s.max_tangential_acceleration, s.max_normal_acceleration, s.max_jerk
        Aw = s.max_axis_acceleration
        q1 = np.maximum(hull, 1e-12)           # bound on |q'|
        inf = np.full(len(q2), np.inf)
        with np.errstate(divide='ignore', invalid='ignore'):
            feed_cap = np.minimum(np.where(hull > 1e-12, feed / hull, np.inf), g93)
            axis_rate = np.where(w1 > 1e-12, s.max_axis_rate / w1, inf)
            axis_acc = np.where(w2 > 1e-12, np.sqrt(0.5 * Aw / w2), inf)    # |w''| v^2 <= Aw/2
            acc_axis = np.where(w1 > 1e-12, 0.5 * Aw / w1, inf)            # |w'| a <= Aw/2
            normal = np.where(curved, np.sqrt(An / q2), inf)
            jerk3 = np.where(q3 > 1e-9, np.cbrt(J / (3.0 * q3)), inf)       # |q3| v^3 <= J/3
            v = np.minimum.reduce([feed_cap, normal, jerk3, axis_rate, axis_acc])
            # curved pieces: the path acceleration gets what the curvature leaves of the
            # tangential limit (|q'| a + |q''| v^2 <= At) and of a third of the jerk
            # (3 |q''| v a <= J/3), at least ACC_FLOOR * At; below it the speed gives way
            tangential = np.where(curved, (At - q2 * v * v) / q1, At / q1)
            jerk_acc = np.where(curved, J / (9.0 * q2 * v), inf)
            # sharp corners are short (the speed hardly changes in them): a small floor
            # there; smooth runs (arcs, free-form passes) must speed up and slow down in them
            share = np.where(self.piece_shares_curvature, ACC_FLOOR_RUN, ACC_FLOOR)
            floor = share * At / q1
            acc = np.minimum.reduce([tangential, jerk_acc, acc_axis, At / q1])
            low = curved & (acc < floor)
            normal = np.where(low, np.minimum(normal, np.sqrt((1.0 - share) * At / q2)), normal)
            jerk2 = np.where(low, J / (9.0 * q2 * floor), inf)
            acc = np.where(low, np.minimum(floor, acc_axis), acc)
            jerk = np.where(curved, J / 3.0, J) / q1
            caps = np.stack([feed_cap, normal, np.minimum(jerk3, jerk2), axis_rate, axis_acc])
        # REASONS[2:] in the order of caps[1:]; caps[0] is the programme itself
        self.piece_cap = np.min(caps, axis=0)
        if not np.all(np.isfinite(self.piece_cap)):
            bad = int(np.argmax(~np.isfinite(self.piece_cap)))
            raise ConfigError('program', f'line {self.line[first[bad]]}: no speed limit '
                              'applies to this move')
        binding = np.argmin(caps, axis=0)
        self.piece_reason = np.where(binding == 0, 0, binding + 1)   # index into REASONS
        self.piece_acc, self.piece_jerk = acc, jerk
        self._piece_norms = (q2, q3, w1, w2)

    # -- feed --------------------------------------------------------------------------
    def _feed(self):
        """Feed segments (runs of pieces with caps within ``FEED_RUN_SPREAD``), their join
        speeds by look-ahead, then Ruckig's jerk-limited profile in every segment.

        The profile of a segment starts and ends at zero path acceleration, so a run of short
        pieces is one segment: otherwise their slightly different caps would make the feed
        ripple with an S-curve per piece."""
        InputParameter, Result, Ruckig, Trajectory = self._ruckig
        P = self.path
        starts = _feed_runs(self.piece_cap.tolist(), FEED_RUN_SPREAD)
        cap = np.minimum.reduceat(self.piece_cap, starts)
        acc = np.minimum.reduceat(self.piece_acc, starts)
        jerk = np.minimum.reduceat(self.piece_jerk, starts)
        seg_start = P.start[starts]
        lengths = np.diff(np.r_[seg_start, P.end])
        n = len(starts)
        self.segment_piece = starts
        V = np.zeros(n + 1)
        V[1:-1] = np.minimum(cap[1:], cap[:-1])
        a_pass, j_pass = (_PASS_MARGIN * acc).tolist(), (_PASS_MARGIN * jerk).tolist()
        lens = lengths.tolist()
        Vl = V.tolist()
        for i in range(n - 1, -1, -1):           # backward: able to slow down in time
            Vl[i] = min(Vl[i], _cap_reach(Vl[i + 1], lens[i], a_pass[i], j_pass[i]))
        for i in range(n):                       # forward: able to speed up in time
            Vl[i + 1] = min(Vl[i + 1], _cap_reach(Vl[i], lens[i], a_pass[i], j_pass[i]))
        self.join_speed = np.array(Vl)
        otg, traj, inp = Ruckig(1), Trajectory(1), InputParameter(1)
        phase_t = np.empty((n, 7))
        phase_j = np.empty((n, 7))
        phase_a = np.empty((n, 8))
        phase_v = np.empty((n, 8))
        phase_p = np.empty((n, 8))
        capl, accl, jerkl = cap.tolist(), acc.tolist(), jerk.tolist()
        inp.current_acceleration, inp.target_acceleration = [0.0], [0.0]
        inp.current_position = [0.0]
        for i in range(n):
            inp.current_velocity = [Vl[i]]
            inp.target_position, inp.target_velocity = [lens[i]], [Vl[i + 1]]
            inp.max_velocity = [max(capl[i], Vl[i], Vl[i + 1])]
            inp.max_acceleration, inp.max_jerk = [accl[i]], [jerkl[i]]
            res = otg.calculate(inp, traj)
            if res not in (Result.Working, Result.Finished):
                raise ConfigError('time_law', f'no jerk-limited feed profile for the move of '
                                  f'line {self.line[self.piece_owner[starts[i]]]} ({res})')
            prof = traj.profiles[0][0]
            phase_t[i], phase_j[i] = prof.t, prof.j
            phase_a[i], phase_v[i], phase_p[i] = prof.a, prof.v, prof.p
        dur = phase_t.sum(axis=1)
        self.segment_time = np.concatenate([[0.0], np.cumsum(dur)])
        start = self.segment_time[:-1, None] + np.concatenate(
            [np.zeros((n, 1)), np.cumsum(phase_t, axis=1)[:, :-1]], axis=1)
        self._ph_t0 = start.ravel()
        self._ph_p0 = (phase_p[:, :7] + seg_start[:, None]).ravel()
        self._ph_v0 = phase_v[:, :7].ravel()
        self._ph_a0 = phase_a[:, :7].ravel()
        self._ph_j = phase_j.ravel()
        self._ph_dur = phase_t.ravel()
        self.duration = float(self.segment_time[-1])
        self.piece_time = self.time_at(np.r_[P.start, P.end])
        self.piece_time[0], self.piece_time[-1] = 0.0, self.duration

    def sigma(self, t, order=3):
        """``[sigma, sigma_dot, sigma_ddot, sigma_dddot][:order + 1]`` at times ``t``."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self._ph_t0, t, side='right') - 1, 0, len(self._ph_t0) - 1)
        tau = np.clip(t - self._ph_t0[k], 0.0, self._ph_dur[k])
        p0, v0, a0, j = self._ph_p0[k], self._ph_v0[k], self._ph_a0[k], self._ph_j[k]
        out = [np.minimum(p0 + tau * (v0 + tau * (a0 / 2.0 + tau * j / 6.0)), self.path.end),
               v0 + tau * (a0 + tau * j / 2.0), a0 + tau * j, j]
        return out[:order + 1]

    def time_at(self, sigma):
        """The times at which the path parameter passes ``sigma`` (bisection, vectorised)."""
        sigma = np.asarray(sigma, dtype=float)
        k = np.clip(np.searchsorted(self._ph_p0, sigma, side='right') - 1, 0,
                    len(self._ph_p0) - 1)
        # skip zero-speed phases of zero length at the same position
        lo, hi = np.zeros(sigma.shape), self._ph_dur[k].copy()
        p0, v0, a0, j = self._ph_p0[k], self._ph_v0[k], self._ph_a0[k], self._ph_j[k]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            p = p0 + mid * (v0 + mid * (a0 / 2.0 + mid * j / 6.0))
            below = p < sigma
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        return self._ph_t0[k] + 0.5 * (lo + hi)

    def move_at(self, sigma):
        """Index of the (kept) move whose programmed span contains ``sigma``."""
        return np.clip(np.searchsorted(self.S, sigma, side='right') - 1, 0, len(self.kind) - 1)

    # -- frame ---------------------------------------------------------------------------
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

    # -- evaluation ----------------------------------------------------------------------
    def evaluate(self, t, jerk=False):
        """Executed motion at ``t``: a dict with ``sigma`` (its derivatives), ``tip`` and its
        three time derivatives, the axis ``w`` and two derivatives, ``u`` of the
        rotation-minimising frame, the geometric tangent ``tangent`` and the ``move``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s, sd, sdd, sddd = self.sigma(t)
        k = self.path.piece(s)
        X = self.path.evaluate(s, 3 if jerk else 2, k)
        X, X1, X2 = X[:3]
        sd_, sdd_ = sd[:, None], sdd[:, None]
        q1, q2 = X1[:, :3], X2[:, :3]
        w, w1, w2 = _axis_derivatives(X[:, 3:], X1[:, 3:], X2[:, 3:])
        Fu = self._e - (w @ self._e)[:, None] * w
        Fu /= np.linalg.norm(Fu, axis=1)[:, None]
        psi = self._psi(s)
        u = np.cos(psi)[:, None] * Fu + np.sin(psi)[:, None] * np.cross(w, Fu)
        out = {'t': t, 'sigma': s, 'sigma_dot': sd, 'sigma_ddot': sdd,
               'tip': X[:, :3], 'tip_dot': q1 * sd_, 'tip_ddot': q2 * sd_**2 + q1 * sdd_,
               'w': w, 'w_dot': w1 * sd_, 'w_ddot': w2 * sd_**2 + w1 * sdd_, 'u': u,
               'tangent': q1, 'move': self.move_at(s)}
        if jerk:
            q3, sddd_ = self.path.evaluate(s, 3, k)[3][:, :3], sddd[:, None]
            out['tip_dddot'] = q3 * sd_**3 + 3.0 * q2 * sd_ * sdd_ + q1 * sddd_
        return out

    # -- report --------------------------------------------------------------------------
    def sampled_max_feed(self, rate=1000.0, max_samples=4_000_000):
        """Largest executed tool-tip feed per move, sampled at ``rate`` (and at least 8 per
        move and every move boundary), in chunks."""
        n = len(self.kind)
        count = int(min(max_samples, max(rate * self.duration, 8 * n)))
        t = np.r_[np.linspace(0.0, self.duration, count), self.time_at(self.S[1:-1])]
        out = np.zeros(n)
        for a in range(0, len(t), 200_000):
            s, sd = self.sigma(t[a:a + 200_000], order=1)
            k = self.path.piece(s)
            speed = np.linalg.norm(self.path.evaluate(s, 1, k)[1][:, :3], axis=1) * sd
            np.maximum.at(out, self.move_at(s), speed)
            # a boundary instant belongs to both moves
            before = np.clip(self.move_at(s) - 1, 0, n - 1)
            at_start = np.isclose(s, self.S[self.move_at(s)], rtol=0, atol=1e-12)
            np.maximum.at(out, before[at_start], speed[at_start])
        return out

    def move_table(self):
        """Per (kept) move: times, feeds and why the feed was reduced (arrays)."""
        n = len(self.kind)
        t_at = self.time_at(self.S)
        t_at[0], t_at[-1] = 0.0, self.duration
        hull = self.piece_tip_rate
        max_feed = self.sampled_max_feed()
        # the binding limit: the most restrictive cap among the move's pieces below its feed
        cap_tip = self.piece_cap * hull
        lowest = np.full(n, np.inf)
        np.minimum.at(lowest, self.piece_first_move, cap_tip)
        np.minimum.at(lowest, self.piece_last_move, cap_tip)
        reason = np.zeros(n, int)
        for moves in (self.piece_first_move, self.piece_last_move):
            hit = cap_tip <= lowest[moves] * (1 + 1e-12)
            reason[moves[hit]] = self.piece_reason[hit]
        reduced = max_feed < 0.99 * self.programmed_feed
        cap_reduced = lowest < 0.99 * self.programmed_feed
        reason = np.where(reduced, np.where(cap_reduced & (reason > 0), reason, 1), 0)
        return {'line': self.line, 'kind': self.kind, 'cutting': self.cutting,
                'length_m': self.tip_length, 'programmed_feed_m_s': self.programmed_feed,
                'nominal_s': self.nominal_time, 'start_s': t_at[:-1],
                'executed_s': np.diff(t_at), 'max_feed_m_s': max_feed,
                'mean_feed_m_s': self.tip_length / np.maximum(np.diff(t_at), 1e-300),
                'reduced': reduced, 'reason': reason}

    def report(self, moves=True):
        """JSON-ready summary: cycle time vs nominal, the path deviation (max and where), the
        feed reductions by reason and block line, and (``moves``) the per-move table."""
        table = self.move_table()
        dev, where, points = self._deviation
        nominal = float(np.sum(self.nominal_time))
        out = {'settings': self.settings.as_dict(), 'moves': int(len(self.kind)),
               'dropped_moves': self.dropped,
               'cycle_time_s': self.duration, 'nominal_time_s': nominal,
               'cycle_time_ratio': self.duration / nominal if nominal > 0 else None,
               'path_length_m': float(np.sum(self.tip_length))}
        if len(dev):
            i = int(np.argmax(dev))
            out['path_deviation'] = {'max_m': float(dev[i]), 'line': int(self.line[where[i]]),
                                     'at_m': points[i].tolist(), 'corners': int(len(dev))}
        else:
            out['path_deviation'] = {'max_m': 0.0, 'line': None, 'at_m': None, 'corners': 0}
        reasons = {}
        for r in range(1, len(REASONS)):
            hit = table['reason'] == r
            if np.any(hit):
                lines = np.unique(table['line'][hit])
                reasons[REASONS[r]] = {'moves': int(hit.sum()),
                                       'lines': lines[:50].tolist(),
                                       'time_s': float(table['executed_s'][hit].sum())}
        out['feed_reductions'] = reasons
        if moves:
            out['per_move'] = {k: (np.asarray(v).tolist() if k not in ('kind', 'reason')
                                   else [KIND_NAMES[int(x)] if k == 'kind' else REASONS[int(x)]
                                         for x in v])
                               for k, v in table.items()}
        return out


def _segment_distance(x, a, b):
    """Distance of points ``x`` (n, m, 3) from the segments ``a -> b`` (n, 3)."""
    ab = (b - a)[:, None, :]
    ax = x - a[:, None, :]
    den = np.maximum(dot(ab, ab), 1e-300)
    s = np.clip(dot(ax, ab) / den, 0.0, 1.0)
    return np.linalg.norm(ax - s[..., None] * ab, axis=-1)
