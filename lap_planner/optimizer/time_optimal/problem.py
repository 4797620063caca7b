"""P3's convex subproblem and its trust-region loop: minimum time over ``b = sigma_dot^2``
and ``phi(sigma)`` together, on the linearised actuator-force rows.

Objective: the cycle time ``T(b) = sum 2 ds / (sqrt(b_k) + sqrt(b_k+1))`` (``3 ds /
sqrt(b)`` on the constant-jerk end segments), convex in ``b``, taken to second order at the
iterate (a QP); a tiny price on ``r = d2phi/dsigma2`` picks the smooth phi among equals.
Rows (the Clarabel problem is built as scipy.sparse data, solved by
:func:`..solverwrapper.solve`): the segment laws (equalities), rest at both ends, the phi
band, ``b <= cap^2`` (programmed feed, rapids at ``rapid_feed``), the path-speed jerk
``|da/dsigma| sqrt(b) <= max_jerk`` (an inner approximation, :func:`_jerk_rows`), ``|g| <=
G_MAX`` linearised (:mod:`.rows`, screened by the solver) and the trust region. Each
candidate is evaluated exactly (one second-order correction of the force rows where it
exceeds them); the ratio of actual to predicted merit decrease grows or shrinks the region,
as in the MAP loop.
"""
import copy
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp

from ...errors import PlanningError
from ..solverwrapper import solve
from ..stages import CONSTANT
from .rows import evaluate, linearise, row_state

G_MAX = 0.995             # |g| the rows keep: the rest of the range absorbs the sampling
B_MIN = 1e-6              # (m/s)^2: the path speed never quite stops inside the program
PENALTY = 100.0           # merit: per unit of summed normalised force excess, in cycle times
SMOOTH = 1e-7             # price of mean r^2 (relative to the time), rad^-2 m^4
PHI_RADIUS = 0.05         # rad: first trust radius on phi (free phi)
P_SCALE = 50.0            # rad/m per rad of the phi radius, the trust radius on p
RHO_MIN = 1e-4
FEASIBLE = 1e-6          # summed excess over G_MAX still counted as none (G_MAX leaves 0.5 %)
STOP = 1e-5              # converged once the QP predicts less than this share of T


@dataclass
class Iterate:
    x: np.ndarray            # [phi, p, r, b, a] on the grid (5 n)
    time: float              # the objective T(b)
    excess: float            # summed normalised force excess over G_MAX at the rows
    merit: float = 0.0
    g: np.ndarray = field(default=None, repr=False)


def split(x, n):
    return {k: x[i * n:(i + 1) * n] for i, k in enumerate(('phi', 'p', 'r', 'b', 'a'))}


def quadratic_segments(n, rest):
    """Indices of the segments with the quadratic ``b`` (all but the end segments that start
    or end at rest, ``rest = (start, end)``)."""
    return np.arange(int(rest[0]), n - 1 - int(rest[1]))


def cycle_time(ds, b, rest=(True, True)):
    """T(b) of the module docstring, its gradient and its (tridiagonal) Hessian."""
    n = len(b)
    sb = np.sqrt(np.maximum(b, 1e-300))
    k = quadratic_segments(n, rest)
    x, y, d = sb[k], sb[k + 1], ds[k]
    S = x + y
    T = float(np.sum(2.0 * d / S))
    grad = np.zeros(n)
    gx, gy = -d / (S ** 2 * x), -d / (S ** 2 * y)
    np.add.at(grad, k, gx)
    np.add.at(grad, k + 1, gy)
    hxx = d * (1.0 / (S ** 3 * x * x) + 0.5 / (S ** 2 * x ** 3))
    hyy = d * (1.0 / (S ** 3 * y * y) + 0.5 / (S ** 2 * y ** 3))
    diag = np.zeros(n)
    np.add.at(diag, k, hxx)
    np.add.at(diag, k + 1, hyy)
    for j, d0, on in ((1, ds[0], rest[0]), (n - 2, ds[-1], rest[1])):
        if on:                          # the constant-jerk end segment: 3 ds / sqrt(b)
            T += 3.0 * d0 / sb[j]
            grad[j] += -1.5 * d0 / sb[j] ** 3
            diag[j] += 2.25 * d0 / sb[j] ** 5
    off = np.zeros(n - 1)
    off[k] = d / (S ** 3 * x * y)
    H = sp.diags(diag) + sp.diags(off, 1)
    return T, grad, H


class _QP:
    """One convex subproblem in the solver wrapper's protocol (``data()``, ``solvers()``,
    ``load_solution``): ``min 1/2 x'Px + q'x, A x + s = b, s in {0}^n_eq x R+``."""

    direct, sign = True, 1.0
    stage = SimpleNamespace(force=CONSTANT)     # the solver's row screening: a share kept

    def __init__(self, P, q, eq, ineq, forces):
        (Ae, be), (Ai, bi) = eq, ineq
        self.P, self.q = sp.triu(P, format='csc'), q
        self.A = sp.vstack([Ae, Ai], format='csc')
        self.b = np.r_[be, bi]
        self.n_eq = Ae.shape[0]
        self.force_rows = np.arange(2 * forces)     # the first inequalities: +-J
        self._solvers = {}
        self.x, self.status, self.value = None, '', float('nan')

    def shifted(self, shift):
        """The same QP with the force rows' bounds lowered by ``shift`` (6 R: the two-sided
        rows ``|g| <= G_MAX`` become ``|g + shift| <= G_MAX``)."""
        out = copy.copy(self)
        k, m = self.n_eq, len(shift)        # the first inequalities: J, then -J
        out.b = self.b.copy()
        out.b[k:k + m] -= shift
        out.b[k + m:k + 2 * m] += shift
        out._solvers = {}
        return out

    def data(self):
        return self.P, self.q, self.A, self.b, self.n_eq

    def solvers(self):
        return self._solvers

    def load_solution(self, x, status, value, seconds, iterations=0):
        self.x, self.status, self.value = x, status, value


def equalities(grid, phi0, phi_end, fixed_phi, ends=(None, None)):
    """The segment laws and the boundary values as ``(A, b)`` over the grid vector: rest at
    the ends where the grid has them (``grid.rest``), ``phi0`` / ``phi_end`` (None: free)
    and ``ends``: the first / last point's ``(phi, p, r, b, a)`` held (a window's joint
    states; None: free)."""
    n, ds = grid.n, grid.ds
    m = n - 1
    k = np.arange(m)
    rows, cols, vals, rhs = [], [], [], []

    def row(entries, value):
        r = len(rhs)
        for c, v in entries:
            rows.append(r)
            cols.append(c)
            vals.append(v)
        rhs.append(value)
    PHI, PP, RR, B, A = (i * n for i in range(5))
    if fixed_phi:                  # phi is the reference's, outside the grid vector
        for c in range(3 * n):
            row([(c, 1.0)], 0.0)
    else:
        for j in k:
            d = ds[j]
            row([(PHI + j + 1, 1.0), (PHI + j, -1.0), (PP + j, -d), (RR + j, -d * d / 3.0),
                 (RR + j + 1, -d * d / 6.0)], 0.0)
            row([(PP + j + 1, 1.0), (PP + j, -1.0), (RR + j, -d / 2.0), (RR + j + 1, -d / 2.0)],
                0.0)
        if phi0 is not None:
            row([(PHI, 1.0)], phi0)
        if phi_end is not None:
            row([(PHI + n - 1, 1.0)], phi_end)
    for j in quadratic_segments(n, grid.rest):
        row([(B + j + 1, 1.0), (B + j, -1.0), (A + j, -ds[j]), (A + j + 1, -ds[j])], 0.0)
    if grid.rest[0]:
        row([(B, 1.0)], 0.0)
        row([(A, 1.0)], 0.0)
        row([(B + 1, 1.0), (A + 1, -1.5 * ds[0])], 0.0)
    if grid.rest[1]:
        row([(B + n - 1, 1.0)], 0.0)
        row([(A + n - 1, 1.0)], 0.0)
        row([(B + n - 2, 1.0), (A + n - 2, 1.5 * ds[-1])], 0.0)
    for point, state in ((0, ends[0]), (n - 1, ends[1])):
        if state is not None:
            for i in range(3 * bool(fixed_phi), 5):
                row([(i * n + point, 1.0)], float(state[i]))
    return sp.csr_matrix((vals, (rows, cols)), shape=(len(rhs), 5 * n)), np.array(rhs)


def inequalities(grid, it, g0, J, rho, fixed_phi, jerk):
    """``(A, b)`` with ``A x <= b``: band, feed, speed floor, jerk, forces, trust region."""
    n, ds, x = grid.n, grid.ds, it.x
    cur = split(x, n)
    blocks = []
    # forces: |g0 + J (x - x0)| <= G_MAX
    Jx = J @ x
    g = g0.T.ravel()
    blocks += [(J, G_MAX - g + Jx), (-J, G_MAX + g - Jx)]
    eye = sp.identity(5 * n, format='csr')
    blocks.append(_feed(grid, eye))
    inner = np.arange(int(grid.rest[0]), n - int(grid.rest[1]))
    blocks.append((-eye[3 * n + inner], np.full(len(inner), -B_MIN)))
    blocks += _jerk_rows(grid, cur, eye, jerk)
    if not fixed_phi:
        lo, hi = grid.band
        Mp = grid.maps['phi'][:len(lo)]
        blocks += [(Mp, hi), (-Mp, -lo)]
    blocks += _trust(n, x, cur, rho, fixed_phi, eye)
    A = sp.vstack([a for a, _ in blocks], format='csr')
    return A, np.concatenate([b for _, b in blocks])


def _jerk_rows(grid, cur, eye, jerk):
    """``|da| sqrt(b_j) <= jerk ds`` at both ends ``j`` of every segment (``da = a_k+1 -
    a_k``; the end segments: ``|a| sqrt(b) <= 3 jerk ds``), as ``|da| <= jerk ds /
    sqrt(b_j)`` with the right side, convex in ``b_j``, replaced by its tangent at the
    iterate: ``jerk ds (3 - b_j / b_j,k) / (2 sqrt(b_j,k))``. The tangent lies below the
    convex side, so every point of the QP meets the exact bound (an inner approximation:
    no step overshoots it, and the iterate is a point of the next QP)."""
    n, ds = grid.n, grid.ds
    m = n - 1
    bk = np.maximum(cur['b'], B_MIN)
    rows = [eye[4 * n + 1:5 * n] - eye[4 * n:5 * n - 1]]          # da per segment
    lim = jerk * ds
    left, right = np.arange(m), np.arange(1, m + 1)
    if grid.rest[0]:                # the end segment at rest: |a_1| sqrt(b_1) <= 3 J ds
        rows = [eye[4 * n + 1], rows[0][1:]]
        lim[0], left[0], right[0] = 3.0 * lim[0], 1, 1
    if grid.rest[1]:
        rows = [*rows[:-1], rows[-1][:-1], eye[5 * n - 2]]
        lim[-1], left[-1], right[-1] = 3.0 * lim[-1], n - 2, n - 2
    A = sp.vstack(rows, format='csr')
    out = []
    for end in (left, right):
        v = np.sqrt(bk[end])
        slope = sp.diags(lim / (2.0 * v * bk[end])) @ eye[3 * n + end]
        rhs = 1.5 * lim / v
        out += [(A + slope, rhs), (-A + slope, rhs)]
    return out


def _feed(grid, eye):
    """``b <= cap^2`` everywhere: at the points and at the middle Bezier point ``b_k + a_k
    ds`` of every interior segment's quadratic ``b`` (which lies in its control points'
    hull), against the smallest cap of the segment's ends and midpoint."""
    n = grid.n
    cap = np.minimum(grid.feed_cap, 1e3) ** 2
    point, mid = cap[:n], cap[n:2 * n - 1]
    k = quadratic_segments(n, grid.rest)
    seg = np.minimum(np.minimum(point[:-1], point[1:]), mid)[k]
    hull = eye[3 * n + k] + sp.diags(grid.ds[k]) @ eye[4 * n + k]
    return sp.vstack([eye[3 * n:4 * n], hull], format='csr'), np.r_[point, seg]


def _trust(n, x, cur, rho, fixed_phi, eye):
    """The trust region: ``|b - b_k| <= rho max(b_k, b_scale)`` and, with free phi,
    ``|phi - phi_k| <= rho PHI_RADIUS``, ``|p - p_k| <= rho PHI_RADIUS P_SCALE``."""
    out = []
    b = cur['b']
    if np.isfinite(rho):
        scale = max(float(np.max(b)) * 0.05, B_MIN)
        radius = rho * np.maximum(b, scale)
        sel = eye[3 * n:4 * n]
        out = [(sel, b + radius), (-sel, -(b - radius))]
    rho = rho if np.isfinite(rho) else 1.0      # the first step: unlimited in b only
    if not fixed_phi:
        for i, r in ((0, PHI_RADIUS), (1, PHI_RADIUS * P_SCALE)):
            sel = eye[i * n:(i + 1) * n]
            xi = x[i * n:(i + 1) * n]
            out += [(sel, xi + rho * r), (-sel, -(xi - rho * r))]
    return out


def objective(grid, it, fixed_phi):
    """``(P, q)`` of the QP: T to second order at the iterate, the smoothness price."""
    n = grid.n
    b = split(it.x, n)['b']
    T, grad, H = cycle_time(grid.ds, b, grid.rest)
    P = sp.block_diag([sp.csr_matrix((3 * n, 3 * n)), H + H.T - sp.diags(H.diagonal()),
                       sp.csr_matrix((n, n))], format='csc')
    q = np.zeros(5 * n)
    q[3 * n:4 * n] = grad - (P[3 * n:4 * n, 3 * n:4 * n] @ b)
    if not fixed_phi:
        w = 2.0 * SMOOTH * T / n
        P = P + sp.block_diag([sp.csr_matrix((2 * n, 2 * n)), sp.identity(n) * w,
                               sp.csr_matrix((2 * n, 2 * n))], format='csc')
    return P, q


def score(grid, x, fixed, jerk):
    """The exact :class:`Iterate` of the grid vector ``x``: its time, and as its excess the
    summed normalised force excess over G_MAX plus the path-speed jerk's over its bound
    (the QP's jerk rows use the iterate's speed, so a step can overshoot them)."""
    vals = row_state(grid, x, fixed)
    ev = evaluate(grid, vals)
    b = split(x, grid.n)['b']
    excess = float(np.maximum(np.abs(ev.g) - G_MAX, 0.0).sum()
                   + np.maximum(path_jerk(grid, x) / jerk - 1.0, 0.0).sum())
    inner = b[int(grid.rest[0]):grid.n - int(grid.rest[1])]
    T = cycle_time(grid.ds, b, grid.rest)[0] if np.all(inner > 0) else np.inf
    return Iterate(x=x, time=T, excess=excess, merit=T * (1.0 + PENALTY * excess), g=ev.g)


def path_jerk(grid, x):
    """The largest ``|sigma_dddot| = |da/dsigma| sqrt(b)`` of every segment (end segments:
    the constant jerk ``|a| sqrt(b) / (3 ds)``)."""
    v = split(x, grid.n)
    sb, a, ds = np.sqrt(np.maximum(v['b'], 0.0)), v['a'], grid.ds
    out = np.abs(np.diff(a)) / ds * np.maximum(sb[:-1], sb[1:])
    if grid.rest[0]:
        out[0] = abs(a[1]) * sb[1] / (3 * ds[0])
    if grid.rest[1]:
        out[-1] = abs(a[-2]) * sb[-2] / (3 * ds[-1])
    return out


def _model_time(grid, it, x):
    """The QP's model of T at ``x`` (second order about the iterate)."""
    n = grid.n
    b0, b1 = split(it.x, n)['b'], split(x, n)['b']
    T, grad, H = cycle_time(grid.ds, b0, grid.rest)
    d = b1 - b0
    return T + grad @ d + 0.5 * d @ ((H + H.T - sp.diags(H.diagonal())) @ d)


def _step(grid, it, qp, g0, J, fixed, jerk, cancel, correct):
    """The QP's answer from ``it`` as a scored :class:`Iterate` (None: the QP failed).
    ``correct``: where the answer exceeds a force row, a second-order correction: the QP
    again with the force rows shifted by the linearisation's error at the answer (the
    exact ``g`` minus its model), kept if its merit is better."""
    if not solve(qp, 'clarabel', cancel, guess=it.x).ok:
        return None
    cand = score(grid, qp.x, fixed, jerk)
    if not correct or cand.excess <= FEASIBLE:
        return cand
    model = g0.T.ravel() + J @ (qp.x - it.x)
    second = qp.shifted(cand.g.T.ravel() - model)
    if not solve(second, 'clarabel', cancel, guess=qp.x).ok:
        return cand
    other = score(grid, second.x, fixed, jerk)
    return other if other.merit < cand.merit else cand


def optimise(grid, x0, jerk, phi0=0.0, phi_end=None, fixed=None, max_iterations=50,
             tolerance=STOP, cancel=None, record=None, rho=np.inf, ends=(None, None)):
    """The trust-region loop from ``x0`` (which need not meet the segment laws: its first
    step is taken, limited by the trust radius ``rho`` in b only: unlimited by default).
    ``fixed``: phi at the rows held (``{phi, p, r}``); ``ends``: the first / last point's
    ``(phi, p, r, b, a)`` held (:func:`equalities`).
    Returns ``(iterate, converged)``; an infeasible first QP raises PlanningError."""
    fixed_phi = fixed is not None
    eq = equalities(grid, phi0, phi_end, fixed_phi, ends)
    it, first = score(grid, x0, fixed, jerk), True
    for _ in range(max_iterations):
        g0, J = linearise(grid, row_state(grid, it.x, fixed), fixed_phi)
        P, q = objective(grid, it, fixed_phi)
        qp = _QP(P, q, eq, inequalities(grid, it, g0, J, rho, fixed_phi, jerk), J.shape[0])
        cand = _step(grid, it, qp, g0, J, fixed, jerk, cancel, correct=not first)
        if cand is None:
            if first:
                raise PlanningError(f'p3: the path-speed QP is {qp.status} at the start: the '
                                    'force cannot be held along the path at any speed')
            rho *= 0.25
            if rho < RHO_MIN:
                return it, False
            continue
        predicted = it.merit - _model_time(grid, it, cand.x)
        if not first and it.excess <= FEASIBLE and predicted <= tolerance * it.time:
            return (cand, True) if cand.excess <= FEASIBLE and cand.time < it.time else (it, True)
        actual = it.merit - cand.merit
        ratio = actual / predicted if predicted > 0 else -np.inf
        accept = first or (cand.merit < it.merit and ratio > 0.05)
        if record is not None:
            record(objective=cand.time, accepted=accept, trust_radius=rho,
                   excess=cand.excess)
        if accept:
            it, first = cand, False
            rho = 1.0 if not np.isfinite(rho) else (min(2.0 * rho, 4.0) if ratio > 0.75 else rho)
        else:
            rho = (1.0 if not np.isfinite(rho) else rho) * 0.25
            if rho < RHO_MIN:
                return it, it.excess <= FEASIBLE      # no better point nearby
    return it, False
