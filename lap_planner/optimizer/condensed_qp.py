"""P2's force-distribution QP condensed onto the trajectory: its objective's fixed pattern
(:class:`Distribution`, part of a problem's structure) and its values at one iteration's
data (:class:`LoadedDistribution`)."""
import numpy as np
import scipy.sparse as sp

# weight of the squared jerk (rad/s^3)^2 s in P2's force-distribution QP: the QP objective is
# flat in phi_ddot (A4 is small); this tie-breaker picks the smooth trajectory among the
# near-optimal ones (Stewart m = 200: 37 -> 22 iterations, same force, smaller violations)
SMOOTHING = 1e-6
# the condensed distribution QP goes to the solver as CONDENSED_SCALE times its objective (about
# the optimum, see Distribution): Clarabel's gap test (1e-8 absolute) then stops within 1e-9
# of the objective's optimum; at 1e-8 the flat phi_ddot directions (A4 is small) ended up to
# 3e-4 rad/s^2 from the exact optimum against 1e-4 in the uncondensed form (Stewart and
# Hexaglide P2, m = 200: 0-1 more IP iterations, measured)
CONDENSED_SCALE = 10.0


class Distribution:
    r"""P2's force-distribution objective condensed onto the trajectory ``z = (phi, phi_dot,
    phi_ddot)`` (Eq. 45-46 with Eq. 32 in Eq. 26).

    The normalised forces at the ``R`` collocation rows are affine in ``z``,
    ``g = G z + k`` (``G = diag(B) M_a + diag(C) M_v + diag(D) M_p`` tiled over the
    actuators, ``k = K`` with the fixed force folded in), so

    .. math::

        \frac{1}{R} \lVert g \rVert^2 + \sigma h \lVert J \ddot\phi \rVert^2
        = \tfrac12 z^T P z + q^T z + c, \quad
        P = \tfrac{2}{R} G^T G + 2 \sigma h J^T J, \quad
        q = \tfrac{2}{R} G^T k, \quad c = \tfrac{1}{R} k^T k

    (``J`` the jerk differences over ``h``, ``sigma`` = SMOOTHING). ``G`` has a fixed pattern
    (a grid row touches one grid point's ``phi, phi_dot, phi_ddot``, a sub-point row also
    ``phi_ddot`` of its segment's right end: <= 4 entries), and with it ``P``: every pair of
    entries of a row lands in one entry of ``P``'s upper triangle, found once here, so an
    iteration's ``P.data`` is one ``bincount`` over the pairs.

    The solver's variables are measured from an origin ``z0``: phi of the plan's first
    iterate, phi_dot and phi_ddot 0 (``SparseProblem.origin``); then
    ``q = (2/R) G^T g(z0) + 2 sigma h J^T J z0`` and ``c`` is the objective at ``z0``. About
    the origin 0 the constant is five times the objective (phi is ~10 rad), and Clarabel,
    whose gap test is relative to the objective it sees, stopped up to 4e-4 rad/s^2 (phi_ddot)
    from the exact optimum; about ``z0`` within 1e-7..6e-5 (Stewart and Hexaglide P2, m = 200,
    the same or one fewer IP iterations; measured). Not the whole iterate: that is a
    degenerate start (many force rows active) on which HiGHS's QP solver cycled (11 million
    iterations in one QP of a Stewart P2 m = 20 plan).
    """

    def __init__(self, forces, columns, a0, n, h, R):
        self.forces, self.R, self.a0, self.n = forces, R, a0, n
        counts = np.diff(forces.indptr)
        self.g_rows = forces.indices
        self.g_cols = np.repeat(np.arange(len(counts)), counts)
        order = np.lexsort((self.g_cols, self.g_rows))
        per_row = np.bincount(self.g_rows, minlength=forces.shape[0])
        start = np.cumsum(per_row) - per_row
        first, second = [], []
        for i in range(per_row.max(initial=0)):      # a row's entries i <= j: <= 10 pairs
            for j in range(i, per_row.max(initial=0)):
                has = start[per_row > j]
                first.append(order[has + i])
                second.append(order[has + j])
        self.first, self.second = np.concatenate(first), np.concatenate(second)
        ca, cb = self.g_cols[self.first], self.g_cols[self.second]
        jerk = (sp.eye(n - 1, n, 1) - sp.eye(n - 1, n)) / h
        self.smooth = (jerk.T @ jerk * (2.0 * SMOOTHING * h)).tocsr()
        upper = sp.triu(self.smooth).tocoo()
        rows = np.concatenate([np.minimum(ca, cb), upper.row + a0]).astype(np.int64)
        cols = np.concatenate([np.maximum(ca, cb), upper.col + a0]).astype(np.int64)
        keys, inverse = np.unique(cols * columns + rows, return_inverse=True)
        self.slot, self.entries = inverse[:len(ca)], len(keys)
        self.data0 = np.bincount(inverse[len(ca):], weights=upper.data, minlength=len(keys))
        per_column = np.bincount(keys // columns, minlength=columns)
        indptr = np.concatenate([[0], np.cumsum(per_column)])
        self.P0 = sp.csc_matrix((self.data0.copy(), keys % columns, indptr),
                                shape=(columns, columns))
        self.columns = columns

    def objective(self, data, origin):
        """``(P, q, c, loaded)`` of the iteration's data in the variables ``x - origin`` (P:
        upper triangle, CSC, the fixed pattern; ``loaded``: a :class:`LoadedDistribution`)."""
        values, _ = self.forces.values(data)
        loaded = LoadedDistribution(self, values, data['K'])
        scale = 2.0 / self.R
        P = sp.csc_matrix((self.data0 + scale * np.bincount(
            self.slot, weights=values[self.first] * values[self.second], minlength=self.entries),
            self.P0.indices, self.P0.indptr), shape=self.P0.shape)
        g = loaded.forces_at(origin)
        a = origin[self.a0:self.a0 + self.n]
        jerk = self.smooth @ a
        q = np.zeros(self.columns)
        q[:3 * self.n] = scale * np.bincount(self.g_cols, weights=values * g[self.g_rows],
                                             minlength=3 * self.n)
        q[self.a0:self.a0 + self.n] += jerk
        return P, q, float(g @ g) / self.R + 0.5 * float(a @ jerk), loaded


class LoadedDistribution:
    """The condensed objective at one iteration's data: ``G``'s values (the pattern's) and
    ``k``."""

    def __init__(self, pattern, G, k):
        self.pattern, self.G, self.k = pattern, G, k

    def forces_at(self, x):
        """``g = G z + k`` of the loaded data at the columns ``x``."""
        p = self.pattern
        return self.k + np.bincount(p.g_rows, weights=self.G * x[p.g_cols],
                                    minlength=len(self.k))

    def value(self, x):
        """The objective at ``x`` from its forces ``g = G z + k`` (no cancellation)."""
        p = self.pattern
        g = self.forces_at(x)
        a = x[p.a0:p.a0 + p.n]
        return float(g @ g) / p.R + 0.5 * float(a @ (p.smooth @ a))
