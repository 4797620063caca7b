"""Programmed dwells (G4, APT DELAY) in P3: the path is planned in pieces between the
dwelling vertices, each from rest to rest, and the tool held at each such vertex for its
whole dwell (path speed 0).

:func:`dwell_spans` cuts the path, :class:`HeldSpeed` is the program's ``sigma(t)``: the
pieces' laws one after the other with the holds between them, :class:`ChainedTrajectory`
``phi(t)`` through the pieces' ``phi(sigma)`` (phi is continuous at a dwelling vertex: each
piece starts where the one before it stopped; ``phi_dot`` and ``phi_ddot`` vanish there, at
rest, whatever ``dphi/dsigma``)."""
import numpy as np


def dwell_spans(law):
    """``(cuts, holds)``: the path's cut points in sigma (its ends and every dwelling vertex
    inside, increasing) and the dwell at each cut (s; the dwells of vertices at one sigma
    summed); None where the program has no dwell."""
    dwell = law.vertex_dwell
    if not np.any(dwell > 0):
        return None
    at = law.S[:len(dwell)]
    cuts = np.union1d([law.path.start[0], law.path.end], at[dwell > 0])
    holds = np.zeros(len(cuts))
    k = np.clip(np.searchsorted(cuts, at[dwell > 0]), 0, len(cuts) - 1)
    np.add.at(holds, k, dwell[dwell > 0])
    return cuts, holds


class HeldSpeed:
    """``sigma(t)`` of the pieces' path-speed laws (each at rest at both ends, its time 0 at
    its first point) in order, the path held for ``holds[k]`` at cut ``k`` (before the
    first piece, between pieces, after the last); picklable."""

    def __init__(self, pieces, holds):
        self.pieces = pieces
        start, t = [], float(holds[0])
        for piece, hold in zip(pieces, holds[1:]):
            start.append(t)
            t += piece.duration + float(hold)
        self.start = np.array(start)
        self.duration = t
        self.sigma0 = np.array([piece.p[0] for piece in pieces])
        arrive = np.r_[0.0, self.start + [p.duration for p in pieces]]
        self.holds = np.asarray(holds, dtype=float)
        self.hold_arrive = arrive                       # per cut: when the tool arrives

    def sigma(self, t, order=3):
        """``[sigma, sigma_dot, sigma_ddot, sigma_dddot][:order + 1]`` at times ``t``: the
        piece's, its end value (derivatives 0) while held."""
        t = np.asarray(t, dtype=float)
        flat = np.clip(np.atleast_1d(t).ravel(), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.start, flat, side='right') - 1, 0,
                    len(self.pieces) - 1)
        out = [np.zeros_like(flat) for _ in range(order + 1)]
        for j in np.unique(k):
            m = k == j
            local = flat[m] - self.start[j]
            vals = self.pieces[j].sigma(local, order)
            held = (local <= 0.0) | (local >= self.pieces[j].duration)
            for i, v in enumerate(vals):
                out[i][m] = v if i == 0 else np.where(held, 0.0, v)
        return [o.reshape(t.shape) for o in out]

    def time_at(self, sigma):
        """The times at which ``sigma`` is passed (at a dwelling vertex: when the tool
        leaves it)."""
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        k = np.clip(np.searchsorted(self.sigma0, sigma, side='right') - 1, 0,
                    len(self.pieces) - 1)
        out = np.empty_like(sigma)
        for j in np.unique(k):
            m = k == j
            out[m] = self.pieces[j].time_at(sigma[m]) + self.start[j]
        return out

    def hold_times(self, sigma):
        """``(start, end)`` of the hold at each dwelling vertex ``sigma``."""
        cuts = np.r_[self.sigma0, self.pieces[-1].p[-1]]
        k = np.clip(np.searchsorted(cuts, np.asarray(sigma, dtype=float) - 1e-12), 0,
                    len(cuts) - 1)
        return self.hold_arrive[k], self.hold_arrive[k] + self.holds[k]


class ChainedTrajectory:
    """``phi(t)`` through the pieces' trajectories (:class:`.plan.PathTrajectory`, each
    ``of_sigma`` on its own piece of the path) under a :class:`HeldSpeed`; picklable."""

    def __init__(self, speed, pieces):
        self.speed, self.pieces = speed, pieces

    def of_sigma(self, sigma):
        k = np.clip(np.searchsorted(self.speed.sigma0, sigma, side='right') - 1, 0,
                    len(self.pieces) - 1)
        out = [np.empty_like(sigma) for _ in range(3)]
        for j in np.unique(k):
            m = k == j
            for i, v in enumerate(self.pieces[j].of_sigma(sigma[m])):
                out[i][m] = v
        return out

    def __call__(self, t, nu=0):
        sig, sd, sdd = self.speed.sigma(np.atleast_1d(t), order=2)
        phi, p, r = self.of_sigma(sig)
        return (phi, p * sd, r * sd * sd + p * sdd)[nu]
