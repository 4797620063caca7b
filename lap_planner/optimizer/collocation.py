"""The collocation maps of the direct and the cvxpy LP/QPs: from a grid's values
``phi, phi_dot, phi_ddot`` (and the force ``f``) to the rows where the actuator forces are
bounded (the grid points, then the sub-points inside segments with the cubic scheme's exact
values), the cutting force there as a step in time, and the tilings over the six actuators."""
import numpy as np
import scipy.sparse as sp

ACTUATORS = 6


def collocation_maps(n, h, midpoints, p1, extra=None, cutting=None):
    """Constant sparse maps from the grid values to the collocation rows.

    Returns ``(Mp, Mv, Ma, Mf)``: ``phi_r = Mp @ [phi; phi_dot; phi_ddot]`` and likewise for
    ``phi_dot`` (Mv) and ``phi_ddot`` (Ma), each ``(R, 3n)``; ``f_r = Mf @ f`` (``(R, n)``).
    Rows: the ``n`` grid points, then the sub-points inside segments — the ``n - 1``
    midpoints and any ``extra = (segment, fraction)`` points added where a verification
    failed — with the cubic scheme's exact values. For P1 the sub-points come once more: P1's
    force is linear between grid points and is feasible at a sub-point if it is with the
    force of either end there (the feasible forces at a point form ``[0, f_max]``).

    ``cutting`` (bool, one per distinct point: grid, then sub-points) makes the row force the
    step the cutting force is in time (:func:`step_weights`): 0 at a sub-point that does not
    cut, the grid force of its cutting ends at one that does, so a cut that ends inside a
    segment is seen at its full force up to its end (None: linear, as without a mask).
    """
    eye = sp.identity(n, format='csr')
    zero = sp.csr_matrix((n, n))
    grid = [sp.hstack([eye, zero, zero]), sp.hstack([zero, eye, zero]),
            sp.hstack([zero, zero, eye])]
    if not midpoints:
        return (*grid, eye)
    seg, frac = subpoints(n, extra)
    m = len(seg)
    rows = np.arange(m)
    left = sp.csr_matrix((np.ones(m), (rows, seg)), shape=(m, n))
    right = sp.csr_matrix((np.ones(m), (rows, seg + 1)), shape=(m, n))
    s = sp.diags(frac * h)
    s2, s3 = sp.diags((frac * h) ** 2 / 2), sp.diags((frac * h) ** 3 / (6 * h))
    z = sp.csr_matrix((m, n))
    sub_p = sp.hstack([left, s @ left, s2 @ left + s3 @ (right - left)])
    sub_v = sp.hstack([z, left, s @ left + sp.diags((frac * h) ** 2 / (2 * h)) @ (right - left)])
    sub_a = sp.hstack([z, z, left + sp.diags(frac) @ (right - left)])
    copies = 2 if p1 else 1
    stack = (lambda g, mm: sp.vstack([g] + [mm] * copies, format='csr'))
    if cutting is None:
        mf = [left, right] if p1 else [left + sp.diags(frac) @ (right - left)]
    else:
        cutting = np.asarray(cutting, dtype=bool)
        if cutting.shape != (n + m,):
            raise ValueError(f'cutting must have one flag per point ({n + m}), got '
                             f'{cutting.shape}')
        grid_cut, here = cutting[:n], cutting[n:]
        mf = [_weights_matrix(*w, m, n) for w in
              (step_weights(seg, frac, grid_cut, here, side) for side in
               (('left', 'right') if p1 else ('linear',)))]
    return (stack(grid[0], sub_p), stack(grid[1], sub_v), stack(grid[2], sub_a),
            sp.vstack([eye] + mf, format='csr'))


def step_weights(seg, frac, grid_cut, here, side='linear'):
    """The grid points and weights the cutting force at sub-points ``(seg, frac)`` is made
    of, as a step in time: ``(rows, columns, weights)``, one or two entries per sub-point.

    ``here``: whether each sub-point cuts (none: its force is 0); ``grid_cut``: whether each
    grid point does. At a cutting sub-point only the cutting ends of its segment count:
    ``side`` 'linear' interpolates between them (one cutting end: its value), 'left' /
    'right' take that end (P1's two copies; the other end where that one does not cut);
    where neither end cuts (a cut shorter than a segment), the nearest cutting grid point
    (P2's level, the margin's given force)."""
    seg = np.asarray(seg, dtype=int)
    frac = np.asarray(frac, dtype=float)
    here = np.asarray(here, dtype=bool)
    cl, cr = grid_cut[seg], grid_cut[seg + 1]
    if side == 'linear':
        wl = np.where(cl & cr, 1.0 - frac, np.where(cl, 1.0, 0.0))
        wr = np.where(cl & cr, frac, np.where(cr, 1.0, 0.0))
    elif side == 'left':
        wl, wr = np.where(cl, 1.0, 0.0), np.where(cl, 0.0, np.where(cr, 1.0, 0.0))
    else:
        wl, wr = np.where(cr, 0.0, np.where(cl, 1.0, 0.0)), np.where(cr, 1.0, 0.0)
    rows = np.arange(len(seg))
    r, c, w = [rows, rows], [seg, seg + 1], [wl * here, wr * here]
    lonely = np.flatnonzero(here & ~cl & ~cr)
    cut_points = np.flatnonzero(grid_cut)
    if len(lonely) and len(cut_points):
        t = seg[lonely] + frac[lonely]
        k = np.searchsorted(cut_points, t)
        before = cut_points[np.maximum(k - 1, 0)]
        after = cut_points[np.minimum(k, len(cut_points) - 1)]
        nearest = np.where(np.abs(t - before) <= np.abs(after - t), before, after)
        r.append(lonely)
        c.append(nearest)
        w.append(np.ones(len(lonely)))
    r, c, w = (np.concatenate(x) for x in (r, c, w))
    keep = w != 0
    return r[keep], c[keep], w[keep]


def _weights_matrix(rows, cols, weights, m, n):
    return sp.csr_matrix((weights, (rows, cols)), shape=(m, n))


def subpoints(n, extra=None):
    """Segments and fractions of the sub-points: every midpoint, then ``extra``."""
    seg, frac = np.arange(n - 1), np.full(n - 1, 0.5)
    if extra is not None and len(extra[0]):
        seg = np.concatenate([seg, np.asarray(extra[0], dtype=int)])
        frac = np.concatenate([frac, np.asarray(extra[1], dtype=float)])
    return seg, frac


def tile(M):
    """``M`` once per actuator, stacked: rows actuator-major like the coefficient vectors."""
    return sp.vstack([M] * ACTUATORS, format='csr')


def grid_differences(n, R):
    """``(6 (n - 1), 6 R)``: differences between consecutive grid rows of every actuator."""
    diff = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, R))
    return sp.block_diag([diff] * ACTUATORS, format='csr')

