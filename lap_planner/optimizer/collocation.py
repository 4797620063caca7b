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
    if not midpoints:
        eye = sp.identity(n, format='csr')
        zero = sp.csr_matrix((n, n))
        return (sp.hstack([eye, zero, zero]), sp.hstack([zero, eye, zero]),
                sp.hstack([zero, zero, eye]), eye)
    seg, frac = subpoints(n, extra)
    m = len(seg)
    fh = frac * h
    one, copies = np.ones(m), 2 if p1 else 1
    # a sub-point's row in each map: its columns and the cubic scheme's weights there (the
    # right end's weight subtracted from the left end's: the sum the scheme is written as),
    # in the entry order sparse sums of the left- and right-end maps give
    sub_p = ([seg, n + seg, 2 * n + seg + 1, 2 * n + seg],
             [one, fh, fh ** 3 / (6 * h), fh ** 2 / 2 + -(fh ** 3 / (6 * h))])
    sub_v = ([n + seg, 2 * n + seg + 1, 2 * n + seg],
             [one, fh ** 2 / (2 * h), fh + -(fh ** 2 / (2 * h))])
    sub_a = ([2 * n + seg + 1, 2 * n + seg], [frac, one + -frac])
    maps = [_stacked(n, offset, *sub, copies, 3 * n)
            for offset, sub in ((0, sub_p), (n, sub_v), (2 * n, sub_a))]
    if cutting is None:
        mf = ([[seg], [seg + 1]] if p1 else [[seg + 1, seg]],
              [[one], [one]] if p1 else [[frac, one + -frac]])
        Mf = sp.vstack([sp.identity(n, format='csr')]
                       + [_rows(c, w, n) for c, w in zip(*mf)], format='csr')
    else:
        cutting = np.asarray(cutting, dtype=bool)
        if cutting.shape != (n + m,):
            raise ValueError(f'cutting must have one flag per point ({n + m}), got '
                             f'{cutting.shape}')
        grid_cut, here = cutting[:n], cutting[n:]
        mf = [_weights_matrix(*w, m, n) for w in
              (step_weights(seg, frac, grid_cut, here, side) for side in
               (('left', 'right') if p1 else ('linear',)))]
        Mf = sp.vstack([sp.identity(n, format='csr')] + mf, format='csr')
    return (*maps, Mf)


def _rows(columns, weights, width):
    """A CSR matrix with one row per sub-point, ``len(columns)`` entries each, in that
    order."""
    k, m = len(columns), len(columns[0])
    return sp.csr_matrix((np.stack(weights, axis=1).ravel(), np.stack(columns, axis=1).ravel(),
                          np.arange(0, k * m + 1, k)), shape=(m, width))


def _stacked(n, offset, columns, weights, copies, width):
    """The grid's rows (the unit at column ``offset + j``) over ``copies`` of the
    sub-points' rows."""
    grid = sp.csr_matrix((np.ones(n), offset + np.arange(n), np.arange(n + 1)),
                         shape=(n, width))
    sub = _rows(columns, weights, width)
    return sp.vstack([grid] + [sub] * copies, format='csr')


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

