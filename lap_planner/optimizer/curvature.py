"""Second-order steps for the default method's force LPs (SLP -> SQP): an experiment, off by
default (:class:`.settings.Curvature`).

The force LP of ``p2_force`` / ``p1`` models ``|g| <= 1`` to first order (Eq. 32 in Eq. 26)
and so steps along a curved bound with a trust radius that halves. Here its objective gets
the Lagrangian's curvature, ``1/2 dz' H dz`` with ``dz = z - z_k`` (``z`` the grid values
``phi, phi_dot, phi_ddot``),

    H = sum_k lambda_k Hess g_k,

``lambda_k`` the duals of the force-bound rows of the previous solve (upper minus lower
row), ``Hess g_k`` w.r.t. ``(phi, phi_dot, phi_ddot)`` at each collocation row from forward
differences of Eq. 32's coefficients (one extra linearisation per iteration), each row's
3x3 block clipped onto the PSD cone (the QP stays convex) and mapped to the grid through the
collocation maps ``(Mp, Mv, Ma)``. The cross terms ``d2 g / d phi d f`` are optional
(``WITH_FORCE``, off). Clarabel only (its duals are kept, ``SparseProblem.duals``).

Why it is off: it saves force LPs where the first-order ones crawl along a curved bound
(the Hexaglide), and costs one more linearisation per LP where they do not (the Stewart
platform); ``bench/bench_sqp.py`` measures both (docs/performance.md).
"""
import numpy as np
import scipy.sparse as sp

from ..constraints.actuator_forces import linearised_rows
from .sparse_pattern import product

EPS_PHI = 1e-7      # rad, the forward difference in phi (truncation 1e-5 relative, measured)
EPS_RATE = 1.0      # rad/s: Eq. 32's coefficients are affine in phi_dot (exact at any step)
RATES = False       # the phi_dot column of Hess g too (row_hessians)
WITH_FORCE = False  # the cross terms with the force in the force LPs (row_hessians)


def applies(settings, stage, f_fixed):
    """The stages this applies to (``settings``: a :class:`.settings.Curvature`): the LPs
    that choose the force (``p2_force``, ``p1``)."""
    return settings.enabled and stage.chooses_force and not stage.quadratic and f_fixed is None


def applies_distribution(settings, stage):
    """The distribution QP takes its exact Hessian (:func:`load_distribution`)."""
    return settings.enabled and settings.distribution and stage.objective == 'distribution'


def row_hessians(ctx, ev, lp, coll, lin, frozen_speed=False, rates=RATES, force=False):
    """``Hess g`` of every force row w.r.t. ``(phi, phi_dot, phi_ddot)``: (R, 6, 3, 3), at the
    LP's rows ``lp.row_points`` (``lin``: the linearisation there, ``coll`` at the points).

    The ``phi`` column from one extra linearisation at ``phi + EPS_PHI``; with ``rates`` the
    ``phi_dot`` column too (``2 A3 / F``, a second one): measured, it changed no LP/QP count
    and no force by more than 1e-6 (Stewart, Hexaglide P1/P2 m = 200), so it is off.
    With ``force`` a 4th variable, the row's force ``f`` (``d E / d phi`` from the same
    linearisation; ``g`` is affine in ``f``): (R, 6, 4, 4)."""
    rows = lp.row_points
    cfg = ctx.robot.config
    F, c = cfg.force_limit, cfg.speed_coefficient

    def coefficients(linearisation, phi, phid):
        got, _ = linearised_rows(linearisation, F, c, phi[rows], phid[rows],
                                 frozen_speed=frozen_speed)
        return got['D'], got['C'], got['B'], got['E']
    phi, phid, phidd, f = coll
    base = coefficients(lin, phi, phid)
    at_phi = coefficients(ev.linearise((phi + EPS_PHI, phid, phidd, f)).take(rows),
                          phi + EPS_PHI, phid)
    d_phi = [(a - b) / EPS_PHI for a, b in zip(at_phi, base)]      # d(D, C, B) / d phi
    H = np.zeros(base[0].shape + ((4, 4) if force else (3, 3)))
    if force:
        H[..., 0, 3] = H[..., 3, 0] = d_phi[3]
    H[..., 0, 0] = d_phi[0]
    H[..., 0, 1] = H[..., 1, 0] = d_phi[1]
    H[..., 0, 2] = H[..., 2, 0] = d_phi[2]
    if rates:
        at_rate = coefficients(ev.linearise((phi, phid + EPS_RATE, phidd, f)).take(rows),
                               phi, phid + EPS_RATE)
        d_rate = [(a - b) / EPS_RATE for a, b in zip(at_rate, base)]   # d(...) / d phi_dot
        H[..., 1, 1] = d_rate[1]            # (D is quadratic in phi_dot: d_rate[0] is not)
        H[..., 1, 2] = H[..., 2, 1] = d_rate[2]
    return H


def psd(W):
    """Each 3x3 block of ``W`` (R, 3, 3) with its negative eigenvalues set to 0."""
    vals, vecs = np.linalg.eigh(W)
    return np.einsum('rij,rj,rkj->rik', vecs, np.clip(vals, 0.0, None), vecs)


class GridCurvature:
    """The fixed pattern of ``sum_r S_r' W_r S_r`` (``S_r`` the rows ``Mp, Mv, Ma`` of row
    ``r``, and ``Mf`` with the force) in the LP's columns, upper triangle, CSC, and the
    sparse map from the blocks ``W`` (R, k, k) to its values (one product per iteration):
    one per problem structure. ``offsets``: each map's first column."""

    def __init__(self, maps, columns, offsets=(0, 0, 0)):
        maps = [sp.csr_matrix(M) for M in maps[:len(offsets)]]
        R, k = maps[0].shape[0], len(maps)
        rows, cols, weights, sources = [], [], [], []
        for i in range(k):
            for j in range(k):
                a, b, w, r = product(maps[i].T, maps[j])     # M_i' diag(W_ij) M_j
                rows.append(a + offsets[i])
                cols.append(b + offsets[j])
                weights.append(w)
                sources.append(k * k * r + k * i + j)
        a, b, w, src = (np.concatenate(x) for x in (rows, cols, weights, sources))
        upper = a <= b
        a, b, w, src = (a[upper].astype(np.int64), b[upper].astype(np.int64), w[upper],
                        src[upper])
        keys, slot = np.unique(b * columns + a, return_inverse=True)
        self.columns = columns
        self.indices = (keys % columns).astype(np.int64)
        self.indptr = np.concatenate(
            [[0], np.cumsum(np.bincount(keys // columns, minlength=columns))]).astype(np.int64)
        self.values = sp.csr_matrix((w, (slot, src)), shape=(len(keys), k * k * R))

    def matrix(self, W):
        """``sum_r S_r' W_r S_r`` in the fixed pattern: upper triangle, CSC."""
        return sp.csc_matrix((self.values @ W.ravel(), self.indices, self.indptr),
                             shape=(self.columns, self.columns))


def times(upper, x):
    """``P x`` of the symmetric ``P`` whose upper triangle is ``upper``."""
    return upper @ x + upper.T @ x - upper.diagonal() * x


def _grid(lp, force):
    grids = lp.__dict__.setdefault('_curvature_grids', {})
    if force not in grids:
        offsets = (0, 0, 0, lp.cols['f']) if force else (0, 0, 0)
        grids[force] = GridCurvature(lp.maps, lp.columns, offsets)
    return grids[force]


def _point(lp, state, force, x=None):
    """The iterate in the curvature's columns (0 elsewhere), or ``x`` less it there."""
    n = lp.n
    z = np.zeros(lp.columns)
    z[:3 * n] = np.concatenate([state.phi, state.phi_dot, state.phi_ddot])
    if force:
        c = lp.cols['f']
        z[c:c + n] = state.f
    if x is None:
        return z
    dz = np.zeros(lp.columns)
    dz[:3 * n] = x[:3 * n] - z[:3 * n]
    if force:
        dz[c:c + n] = x[c:c + n] - z[c:c + n]
    return dz


def load(ctx, ev, lp, state, lin):
    """Give ``lp`` (loaded for this iteration) the curvature term of its last solve's duals
    (zero at a plan's first solve: same pattern). Returns ``H`` (its upper triangle, for
    the ratio test's prediction)."""
    force = WITH_FORCE and 'f' in lp.cols
    grid = _grid(lp, force)
    R = lp.maps[0].shape[0]
    duals = getattr(lp, 'duals', None)
    size = 4 if force else 3
    W = np.zeros((R, size, size))
    if duals is not None and len(duals) == lp.affine.shape[0]:
        first = lp.equalities + lp.force_rows[-12 * R]      # |g| <= 1: upper, then lower
        up = duals[first:first + 6 * R].reshape(6, R).T
        lo = duals[first + 6 * R:first + 12 * R].reshape(6, R).T
        weight = up - lo
        if np.any(weight):
            coll = ev.collocation(state)
            H = row_hessians(ctx, ev, lp, coll, lin,
                             frozen_speed=ctx.options.method == 'paper', force=force)
            W = psd(np.einsum('ra,raij->rij', weight, H))
    upper = grid.matrix(W)
    lp.curvature = (upper, -times(upper, _point(lp, state, force)))
    lp.curvature_force = force
    return upper


def quadratic(upper, lp, state):
    """``1/2 dz' H dz`` of the last solve's step (the model's curvature term)."""
    dz = _point(lp, state, getattr(lp, 'curvature_force', False), lp.x)
    return 0.5 * float(dz @ times(upper, dz))


def load_distribution(ctx, ev, lp, state, lin):
    """Give P2's condensed distribution QP (loaded for this iteration) the rest of its exact
    Hessian: its ``P`` is Gauss-Newton, ``(2/R) G'G``; the exact one adds
    ``(2/R) sum_k g_k Hess g_k`` (``g`` at the iterate), here PSD-clipped per row like
    :func:`load`. Returns ``H`` (its upper triangle, unscaled) for the ratio test."""
    grid = _grid(lp, False)
    P, q = lp._objective_data
    slots = getattr(lp, '_curvature_slots', None)
    if slots is None:
        columns = lp.columns
        keys_p = (np.repeat(np.arange(columns), np.diff(P.indptr)) * columns + P.indices)
        keys_h = np.repeat(np.arange(columns), np.diff(grid.indptr)) * columns + grid.indices
        slots = np.searchsorted(keys_p, keys_h)
        if np.any(slots >= len(keys_p)) or np.any(keys_p[np.minimum(
                slots, len(keys_p) - 1)] != keys_h):
            raise ValueError('the curvature is not inside the distribution QP\'s pattern')
        lp._curvature_slots = slots
    rows = lp.row_points
    coll = ev.collocation(state)
    cfg = ctx.robot.config
    phi, phid, phidd = (x[rows] for x in coll[:3])
    got, _ = linearised_rows(lin, cfg.force_limit, cfg.speed_coefficient, phi, phid,
                             f_fixed=coll[3][rows])
    g = (got['B'] * phidd[:, None] + got['C'] * phid[:, None] + got['D'] * phi[:, None]
         + got['K'])
    R = len(rows)
    H = row_hessians(ctx, ev, lp, coll, lin)
    upper = grid.matrix(psd(np.einsum('ra,raij->rij', (2.0 / R) * g, H)))
    n = lp.n
    y = np.concatenate([state.phi, state.phi_dot, state.phi_ddot]) - lp.origin[:3 * n]
    P = P.copy()
    P.data[slots] += lp.scale * upper.data
    lp._objective_data = P, q - lp.scale * times(upper, y)
    return upper
