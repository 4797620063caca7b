"""The feed of the time law: per-piece speed caps, look-ahead and Ruckig's jerk-limited
``sigma(t)`` (docs/timelaw.md). Used by :class:`~.timelaw.TimeLaw` (a mixin)."""
import math

import numpy as np

from ..errors import ConfigError
from .timelaw_path import _axis_derivatives, _chunks

REASONS = ('none', 'ramp', 'normal_acceleration', 'jerk', 'axis_rate', 'axis_acceleration')
_PASS_MARGIN = 0.995       # look-ahead passes use this share of the limits Ruckig is given
FEED_RUN_SPREAD = 0.05     # pieces whose speed caps differ less share one feed segment
ACC_FLOOR = 0.05           # share of the tangential limit a corner blend's sigma_ddot keeps
ACC_FLOOR_RUN = 0.3        # the same on smooth runs (shared curvature)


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


def _look_ahead(speeds, lengths, acc, jerk):
    """The join speeds (a list, ``len(lengths) + 1``) lowered so that every segment can slow
    down in time for the next join (backward pass) and speed up in time from the last one
    (forward pass), with the segments' ``lengths`` and acceleration and jerk limits."""
    speeds = list(speeds)
    n = len(lengths)
    for i in range(n - 1, -1, -1):           # backward: able to slow down in time
        speeds[i] = min(speeds[i], _cap_reach(speeds[i + 1], lengths[i], acc[i], jerk[i]))
    for i in range(n):                       # forward: able to speed up in time
        speeds[i + 1] = min(speeds[i + 1], _cap_reach(speeds[i], lengths[i], acc[i], jerk[i]))
    return speeds


class FeedProfile:
    """Speed caps and the feed ``sigma(t)`` of :class:`~.timelaw.TimeLaw`."""

    def _derivative_bounds(self, samples):
        """Per piece, the largest ``|dtip/dsigma|``, ``|d2tip|``, ``|d3tip|``, ``|dw|``,
        ``|d2w|`` over ``samples`` points (the last four with 2 % to spare)."""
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
        return q1, 1.02 * q2, 1.02 * q3, 1.02 * w1, 1.02 * w2

    def _limits(self, samples=9):
        """Per-piece cap on d sigma/dt, acceleration and jerk of sigma, and the reason."""
        s = self.settings
        q1, q2, q3, w1, w2 = self._derivative_bounds(samples)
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
        starts, cap, acc, jerk, lengths, speeds, hold = self._segments()
        speeds = _look_ahead(speeds, lengths.tolist(), (_PASS_MARGIN * acc).tolist(),
                             (_PASS_MARGIN * jerk).tolist())
        self.join_speed = np.array(speeds)
        phases = self._profiles(starts, cap, acc, jerk, lengths, speeds)
        self._phase_table(phases, hold)

    def _segments(self):
        """The feed segments: their first pieces, the smallest cap on speed, acceleration
        and jerk of their pieces, their lengths in ``sigma``, the largest speeds at their
        joins before look-ahead and the time held at rest at each join (a dwell at an
        interior vertex: a segment starts there, at rest, an exact stop)."""
        P = self.path
        starts = _feed_runs(self.piece_cap.tolist(), FEED_RUN_SPREAD)
        dwell = self.vertex_dwell
        stops = np.flatnonzero(dwell[1:-1] > 0) + 1
        stop_pieces = np.searchsorted(P.start, self.S[stops])
        starts = np.union1d(starts, stop_pieces).astype(int)
        cap = np.minimum.reduceat(self.piece_cap, starts)
        acc = np.minimum.reduceat(self.piece_acc, starts)
        jerk = np.minimum.reduceat(self.piece_jerk, starts)
        lengths = np.diff(np.r_[P.start[starts], P.end])
        n = len(starts)
        self.segment_piece = starts
        V = np.zeros(n + 1)
        V[1:-1] = np.minimum(cap[1:], cap[:-1])
        hold = np.zeros(n + 1)                  # s at rest at each segment join
        hold[0], hold[-1] = dwell[0], dwell[-1]
        stop_join = np.searchsorted(starts, stop_pieces)
        V[stop_join] = 0.0
        hold[stop_join] = dwell[stops]
        return starts, cap, acc, jerk, lengths, V.tolist(), hold

    def _profiles(self, starts, cap, acc, jerk, lengths, speeds):
        """Ruckig's jerk-limited profile of every segment, from its start speed to its end
        speed (``speeds`` at the joins) at zero acceleration: per segment the durations and
        jerks of its 7 phases, and the acceleration, speed and position at their 8
        boundaries, ``(t, j, a, v, p)``."""
        InputParameter, Result, Ruckig, Trajectory = self._ruckig
        n = len(starts)
        otg, traj, inp = Ruckig(1), Trajectory(1), InputParameter(1)
        phase_t = np.empty((n, 7))
        phase_j = np.empty((n, 7))
        phase_a = np.empty((n, 8))
        phase_v = np.empty((n, 8))
        phase_p = np.empty((n, 8))
        capl, accl, jerkl, lens = cap.tolist(), acc.tolist(), jerk.tolist(), lengths.tolist()
        inp.current_acceleration, inp.target_acceleration = [0.0], [0.0]
        inp.current_position = [0.0]
        for i in range(n):
            inp.current_velocity = [speeds[i]]
            inp.target_position, inp.target_velocity = [lens[i]], [speeds[i + 1]]
            inp.max_velocity = [max(capl[i], speeds[i], speeds[i + 1])]
            inp.max_acceleration, inp.max_jerk = [accl[i]], [jerkl[i]]
            res = otg.calculate(inp, traj)
            if res not in (Result.Working, Result.Finished):
                raise ConfigError('time_law', f'no jerk-limited feed profile for the move of '
                                  f'line {self.line[self.piece_owner[starts[i]]]} ({res})')
            prof = traj.profiles[0][0]
            phase_t[i], phase_j[i] = prof.t, prof.j
            phase_a[i], phase_v[i], phase_p[i] = prof.a, prof.v, prof.p
        return phase_t, phase_j, phase_a, phase_v, phase_p

    def _phase_table(self, phases, hold):
        """The feed as one table of constant-jerk phases in time order (what :meth:`sigma`
        and :meth:`time_at` look up): the segments' profiles one after the other, and the
        holds at rest (``hold`` at each join) as phases of zero speed; the dwells' times and
        the pieces' times."""
        phase_t, phase_j, phase_a, phase_v, phase_p = phases
        P = self.path
        n = len(phase_t)
        seg_start = P.start[self.segment_piece]
        dur = phase_t.sum(axis=1)
        # segment i starts after the segments before it and the holds up to its start
        self.segment_time = np.concatenate([[0.0], np.cumsum(dur)]) + np.cumsum(hold)
        self.segment_time[-1] -= hold[-1]        # the last segment's end, before its hold
        start = self.segment_time[:-1, None] + np.concatenate(
            [np.zeros((n, 1)), np.cumsum(phase_t, axis=1)[:, :-1]], axis=1)
        # holds: phases at rest (sigma constant), before segment i or after the last
        held = np.flatnonzero(hold > 0)
        hold_t0 = np.where(held < n, self.segment_time[np.minimum(held, n - 1)] - hold[held],
                           self.segment_time[-1])
        hold_p0 = np.r_[seg_start, P.end][held]
        t0 = np.concatenate([start.ravel(), hold_t0])
        order = np.argsort(t0, kind='stable')
        zeros = np.zeros(len(held))
        self._ph_t0 = t0[order]
        self._ph_p0 = np.concatenate([(phase_p[:, :7] + seg_start[:, None]).ravel(),
                                      hold_p0])[order]
        self._ph_v0 = np.concatenate([phase_v[:, :7].ravel(), zeros])[order]
        self._ph_a0 = np.concatenate([phase_a[:, :7].ravel(), zeros])[order]
        self._ph_j = np.concatenate([phase_j.ravel(), zeros])[order]
        self._ph_dur = np.concatenate([phase_t.ravel(), hold[held]])[order]
        self.duration = float(self.segment_time[-1] + hold[-1])
        # the dwells in time: [hold_start, hold_end) per dwelling vertex, its cutting state
        dwell = self.vertex_dwell
        vertex = np.flatnonzero(dwell > 0)
        self.hold_vertex = vertex
        self.hold_start = np.sort(hold_t0)
        self.hold_end = self.hold_start + dwell[vertex]
        self.hold_cutting = self.vertex_dwell_cutting[vertex]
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

    def cutting_at(self, t, cutting=None, hold_cutting=None):
        """Whether the force acts at times ``t``: the move's flag, a dwell's own (spindle
        on) while the tool dwells (or the flags ``cutting`` per move, ``hold_cutting`` per
        dwell given)."""
        cutting = self.cutting if cutting is None else cutting
        hold_cutting = self.hold_cutting if hold_cutting is None else hold_cutting
        t = np.atleast_1d(np.asarray(t, dtype=float))
        cut = cutting[self.move_at(self.sigma(t, order=0)[0])]
        if len(self.hold_start):
            k = np.maximum(np.searchsorted(self.hold_start, t, side='right') - 1, 0)
            inside = (t >= self.hold_start[k]) & (t < self.hold_end[k])
            cut = np.where(inside, hold_cutting[k], cut)
        return cut

    def cutting_switches(self, cutting=None, hold_cutting=None):
        """Instants where the force starts or stops (sorted, s): between moves of different
        flags, and at the start and end of a dwell whose state differs from its moves'
        (flags as in :meth:`cutting_at`)."""
        cutting = self.cutting if cutting is None else cutting
        hold_cutting = self.hold_cutting if hold_cutting is None else hold_cutting
        leave = self.time_at(self.S[:-1])        # leaving each move's first vertex
        states = np.r_[cutting, hold_cutting]
        times = np.r_[leave, self.hold_start]
        # at one instant a dwell comes first (it ends when its vertex is left)
        rank = np.r_[np.ones(len(leave)), np.zeros(len(self.hold_start))]
        order = np.lexsort((rank, times))
        states, times = states[order], times[order]
        change = np.flatnonzero(states[1:] != states[:-1]) + 1
        return times[change]

    def move_at(self, sigma):
        """Index of the (kept) move whose programmed span contains ``sigma``."""
        return np.clip(np.searchsorted(self.S, sigma, side='right') - 1, 0, len(self.kind) - 1)
