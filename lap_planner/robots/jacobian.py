"""``J_p^T`` factored per pose for the inverse dynamics' many right-hand sides (Eq. 16), and
the choice of the pivot legs that factorisation is best conditioned with."""
import numpy as np

from ..geometry import inverse3_c, matmul_c, matvec_c

WELL_CONDITIONED = 0.05     # Hadamard ratio of the pivot block below which LAPACK solves

# leg triples that are slices of the legs' axis: the pivot candidates (best_pivot)
PIVOT_SLICES = {(0, 1, 2): slice(0, 3), (3, 4, 5): slice(3, 6), (0, 2, 4): slice(0, 6, 2),
                (1, 3, 5): slice(1, 6, 2)}


def best_pivot(columns):
    """The leg triple of :data:`PIVOT_SLICES` whose directions make the best-conditioned
    pivot block over a set of poses: the largest smallest Hadamard ratio, from the first
    three rows of ``J_p^T`` at those poses, ``columns`` (T, 3, 6)."""
    best, pick = -1.0, (0, 1, 2)
    for tri in PIVOT_SLICES:
        block = columns[:, :, list(tri)]
        ratio = np.abs(np.linalg.det(block)) / np.prod(np.linalg.norm(block, axis=1), -1)
        if np.min(ratio) > best + 1e-9:
            best, pick = float(np.min(ratio)), tri
    return pick


class TransposedJacobian:
    """``J_p^T`` (6, 6, N) factored for many right-hand sides: ``x = J_p^-T b`` (Eq. 16).

    Two 3x3 blocks of columns (legs): ``J_p^T = [[P, Q], [S1, S2]]`` with ``P`` the
    directions of three legs ``pivot`` (chosen per robot, :func:`best_pivot`), so
    ``x_2 = (S2 - S1 P^-1 Q)^-1 (b_2 - S1 P^-1 b_1)``, ``x_1 = P^-1 (b_1 - Q x_2)``, with
    explicit 3x3 inverses: vectorised over the grid, ~2x faster than LAPACK's batched 6x6
    solves. Points where ``P`` or the Schur complement are ill-conditioned (Hadamard ratio
    below :data:`WELL_CONDITIONED`) or a singular ``J_p`` are solved by LAPACK (partial
    pivoting)."""

    def __init__(self, jacobian_c, pivot=(0, 1, 2), unit_columns=False):
        rest = tuple(i for i in range(6) if i not in pivot)
        # the pivot legs and the rest as slices where they are (views, no gathers)
        pivot, rest = (PIVOT_SLICES.get(tuple(x), list(x)) for x in (pivot, rest))
        self.order = pivot, rest
        self.jacobian_c = jacobian_c
        self.P_inv, ratio_p = inverse3_c(jacobian_c[:3, pivot], unit_columns)
        self.Q = jacobian_c[:3, rest]
        self.S1 = jacobian_c[3:, pivot]
        self.X = matmul_c(self.P_inv, self.Q)                   # P^-1 Q
        self.schur_inv, ratio_s = inverse3_c(jacobian_c[3:, rest] - matmul_c(self.S1, self.X),
                                              True)
        # a singular J_p (a zero or non-finite Schur determinant): LAPACK says so
        self.fallback = np.flatnonzero(~((ratio_p >= WELL_CONDITIONED) & (ratio_s > 0.0)
                                         & np.isfinite(ratio_s)))

    def solve(self, b):
        """``J_p^-T b`` for ``b`` (6, ..., N) -> (6, ..., N)."""
        pi, xi = self.P_inv, self.X
        t = matvec_c(pi, b[:3])
        x2 = matvec_c(self.schur_inv, b[3:] - matvec_c(self.S1, t))
        x1 = t - matvec_c(xi, x2)
        x = np.empty(np.broadcast_shapes(b.shape, (6,) + b.shape[1:]),
                     np.result_type(b, self.P_inv))
        x[self.order[0]] = x1
        x[self.order[1]] = x2
        if len(self.fallback):
            bad = self.fallback
            A = np.moveaxis(self.jacobian_c[..., bad], -1, 0)        # (M, 6, 6) J_p^T
            rhs = np.moveaxis(b[..., bad], (0, -1), (-1, 0))          # (M, ..., 6)
            rhs = rhs.reshape(len(bad), -1, 6).transpose(0, 2, 1)    # (M, 6, k)
            sol = np.linalg.solve(A, rhs).transpose(0, 2, 1).reshape(
                (len(bad),) + b.shape[1:-1] + (6,))
            x[..., bad] = np.moveaxis(sol, (-1, 0), (0, -1))
        return x
