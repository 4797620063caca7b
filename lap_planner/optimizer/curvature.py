"""EXPERIMENT (issue 11, brief h5): second-order steps for the default method's force LPs
(SLP -> SQP), behind a switch that is off by default (:func:`enabled`, :func:`using`).

The force LP of ``p2_force`` / ``p1`` models ``|g| <= 1`` to first order (Eq. 32 in Eq. 26)
and so steps along a curved bound with a trust radius that halves. Here its objective gets
the Lagrangian's curvature, ``1/2 dz' H dz`` with ``dz = z - z_k`` (``z`` the grid values
``phi, phi_dot, phi_ddot``),

    H = sum_k lambda_k Hess g_k,

``lambda_k`` the duals of the force-bound rows of the previous solve (upper minus lower
row), ``Hess g_k`` w.r.t. ``(phi, phi_dot, phi_ddot)`` at each collocation row from forward
differences of Eq. 32's coefficients (two extra linearisations per iteration), each row's
3x3 block clipped onto the PSD cone (the QP stays convex) and mapped to the grid through the
collocation maps ``(Mp, Mv, Ma)``. The cross terms with ``f`` are left out.
"""
import contextlib
import threading

import numpy as np
import scipy.sparse as sp

from ..constraints.actuator_forces import linearised_rows
from ..errors import ConfigError

EPS_PHI = 1e-5      # rad, the forward difference in phi
EPS_RATE = 1.0      # rad/s: Eq. 32's coefficients are affine in phi_dot (exact at any step)

_switch = threading.local()


def enabled():
    """True when the force LPs take second-order steps in this thread (default False)."""
    return getattr(_switch, 'value', False)


@contextlib.contextmanager
def using(on):
    """Plan with second-order force LPs (``on`` True) inside the ``with`` block."""
    if not isinstance(on, bool):
        raise ConfigError('curvature', f'must be a bool, got {type(on).__name__}')
    old = enabled()
    _switch.value = on
    try:
        yield on
    finally:
        _switch.value = old


def applies(stage, f_fixed):
    """The stages this applies to: the LPs that choose the force (``p2_force``, ``p1``)."""
    return enabled() and stage.chooses_force and not stage.quadratic and f_fixed is None


def row_hessians(ctx, ev, lp, coll, lin, frozen_speed=False):
    """``Hess g`` of every force row w.r.t. ``(phi, phi_dot, phi_ddot)``: (R, 6, 3, 3), at the
    LP's rows ``lp.row_points`` (``lin``: the linearisation there, ``coll`` at the points)."""
    rows = lp.row_points
    cfg = ctx.robot.config
    F, c = cfg.force_limit, cfg.speed_coefficient

    def coefficients(linearisation, phi, phid):
        got, _ = linearised_rows(linearisation, F, c, phi[rows], phid[rows],
                                 frozen_speed=frozen_speed)
        return got['D'], got['C'], got['B']
    phi, phid, phidd, f = coll
    base = coefficients(lin, phi, phid)
    at_phi = coefficients(ev.linearise((phi + EPS_PHI, phid, phidd, f)).take(rows),
                          phi + EPS_PHI, phid)
    at_rate = coefficients(ev.linearise((phi, phid + EPS_RATE, phidd, f)).take(rows),
                           phi, phid + EPS_RATE)
    d_phi = [(a - b) / EPS_PHI for a, b in zip(at_phi, base)]      # d(D, C, B) / d phi
    d_rate = [(a - b) / EPS_RATE for a, b in zip(at_rate, base)]   # d(D, C, B) / d phi_dot
    H = np.zeros(base[0].shape + (3, 3))
    H[..., 0, 0] = d_phi[0]
    H[..., 0, 1] = H[..., 1, 0] = 0.5 * (d_phi[1] + d_rate[0])
    H[..., 0, 2] = H[..., 2, 0] = d_phi[2]
    H[..., 1, 1] = d_rate[1]
    H[..., 1, 2] = H[..., 2, 1] = d_rate[2]
    return H


def psd(W):
    """Each 3x3 block of ``W`` (R, 3, 3) with its negative eigenvalues set to 0."""
    vals, vecs = np.linalg.eigh(W)
    return np.einsum('rij,rj,rkj->rik', vecs, np.clip(vals, 0.0, None), vecs)


class GridCurvature:
    """The fixed pattern of ``sum_r S_r' W_r S_r`` (``S_r`` the rows ``Mp, Mv, Ma`` of row
    ``r``) in the LP's columns, upper triangle, CSC: one per problem structure."""

    def __init__(self, maps, columns):
        self.maps = [sp.csr_matrix(M) for M in maps[:3]]
        self.columns = columns
        ones = np.ones((self.maps[0].shape[0], 3, 3))
        rows, cols, _ = self._triplets(ones)
        keys = np.unique(cols * columns + rows)
        self.keys = keys
        self.indices = (keys % columns).astype(np.int64)
        self.indptr = np.concatenate(
            [[0], np.cumsum(np.bincount(keys // columns, minlength=columns))]).astype(np.int64)

    def _triplets(self, W):
        out_r, out_c, out_v = [], [], []
        for i in range(3):
            for j in range(3):
                M = (self.maps[i].T @ sp.diags(W[:, i, j]) @ self.maps[j]).tocoo()
                out_r.append(M.row)
                out_c.append(M.col)
                out_v.append(M.data)
        r, c, v = (np.concatenate(x) for x in (out_r, out_c, out_v))
        upper = r <= c
        return r[upper].astype(np.int64), c[upper].astype(np.int64), v[upper]

    def matrix(self, W):
        """``(P_upper, P_full)``: ``sum_r S_r' W_r S_r`` in the fixed pattern (CSC) and
        symmetric (CSR, for ``dz' P dz``)."""
        r, c, v = self._triplets(W)
        slot = np.searchsorted(self.keys, c * self.columns + r)
        data = np.bincount(slot, weights=v, minlength=len(self.keys))
        upper = sp.csc_matrix((data, self.indices, self.indptr),
                              shape=(self.columns, self.columns))
        full = (upper + sp.triu(upper, 1).T).tocsr()
        return upper, full


def load(ctx, ev, lp, state, lin):
    """Give ``lp`` (loaded for this iteration) the curvature term of its last solve's duals
    (zero at a plan's first solve: same pattern). Returns the symmetric ``H`` (for the ratio
    test's prediction)."""
    grid = getattr(lp, '_curvature_grid', None)
    if grid is None:
        grid = lp._curvature_grid = GridCurvature(lp.maps, lp.columns)
    R = lp.maps[0].shape[0]
    duals = getattr(lp, 'duals', None)
    W = np.zeros((R, 3, 3))
    if duals is not None and len(duals) == lp.affine.shape[0]:
        first = lp.equalities + lp.force_rows[-12 * R]      # |g| <= 1: upper, then lower
        up = duals[first:first + 6 * R].reshape(6, R).T
        lo = duals[first + 6 * R:first + 12 * R].reshape(6, R).T
        weight = up - lo
        if np.any(weight):
            coll = ev.collocation(state)
            H = row_hessians(ctx, ev, lp, coll, lin,
                             frozen_speed=ctx.options.method == 'paper')
            W = psd(np.einsum('ra,raij->rij', weight, H))
    upper, full = grid.matrix(W)
    z = np.zeros(lp.columns)
    n = lp.n
    z[:3 * n] = np.concatenate([state.phi, state.phi_dot, state.phi_ddot])
    lp.curvature = (upper, -(full @ z))
    return full


def quadratic(full, lp, state):
    """``1/2 dz' H dz`` of the last solve's step (the model's curvature term)."""
    n = lp.n
    dz = np.zeros(lp.columns)
    dz[:3 * n] = lp.x[:3 * n] - np.concatenate([state.phi, state.phi_dot, state.phi_ddot])
    return 0.5 * float(dz @ (full @ dz))
