r"""The linearised problems of one MAP iteration, each built once with cvxpy Parameters.

Every problem shares the linearised dynamics (Eq. 32) and the actuator constraint in the
normalised form

.. math::

    g_{rk} = \frac{\tau_{rk} + c_k \dot q_{rk}}{F_k} \in [-1, 1]

which is Eq. 26 / 38: ``tau_l = -F - c q_dot <= tau <= F - c q_dot``. ``q_dot`` is either
frozen at the iterate (the paper's Eq. 37) or linearised with it (the default). The mid-point
of the bounds is ``-c q_dot``, so Eq. 45's ``(T - U)^T (T - U)`` is ``sum F^2 g^2``.

Constraints hold at collocation rows ``r``: the grid points and, for the default method, the
segment midpoints (for P1 twice, once with the force of either end; see ``rows``).

Kinds:

``p1``              maximise ``mean_j f_j``, ``f_j >= 0``                       (Eq. 38-40)
``p2_force``        maximise a constant ``f >= 0``                              (direct P2)
``p2_distribution`` minimise ``mean sum_k g^2`` at a fixed ``f`` (Eq. 45-46), plus a tiny
                    jerk term ``SMOOTHING h sum (delta phi_ddot / h)^2``
``margin``          maximise ``s`` with ``|g| <= 1 - 2 s`` at a fixed ``f(t)``   (given force)
``phase1``          minimise the mean excess ``max(|g| - 1, 0)`` at a fixed ``f`` (diagnosis)

The constant ``f`` of ``p2_force`` and ``s`` of ``margin`` are vectors over the grid chained
by ``x_{j+1} = x_j``, so every force row stays local (a scalar is a dense column, a known
burden for sparse factorisations; for HiGHS's simplex no difference was measured).
"""
import threading

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from . import canonicalisation
from .boundary import DEFAULT_MODES, GIVEN, ZERO
from .discretisation import difference_matrices, recursion_constraints

canonicalisation.install()

ACTUATORS = 6
KINDS = ('p1', 'p2_force', 'p2_distribution', 'margin', 'phase1')
# weight of the squared jerk (rad/s^3)^2 s in P2's force-distribution QP: the QP objective is
# flat in phi_ddot (A4 is small); this tie-breaker picks the smooth trajectory among the
# near-optimal ones (Stewart m = 200: 37 -> 22 iterations, same force, smaller violations)
SMOOTHING = 1e-6


def collocation_maps(n, h, midpoints, p1, extra=None):
    """Constant sparse maps from the grid values to the collocation rows.

    Returns ``(Mp, Mv, Ma, Mf)``: ``phi_r = Mp @ [phi; phi_dot; phi_ddot]`` and likewise for
    ``phi_dot`` (Mv) and ``phi_ddot`` (Ma), each ``(R, 3n)``; ``f_r = Mf @ f`` (``(R, n)``).
    Rows: the ``n`` grid points, then the sub-points inside segments — the ``n - 1``
    midpoints and any ``extra = (segment, fraction)`` points added where a verification
    failed — with the cubic scheme's exact values. For P1 the sub-points come once more: P1's
    force is linear between grid points and is feasible at a sub-point if it is with the
    force of either end there (the feasible forces at a point form ``[0, f_max]``).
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
    mf = [left, right] if p1 else [left + sp.diags(frac) @ (right - left)]
    return (stack(grid[0], sub_p), stack(grid[1], sub_v), stack(grid[2], sub_a),
            sp.vstack([eye] + mf, format='csr'))


def _tile(M):
    """``M`` once per actuator, stacked: rows actuator-major like the coefficient Parameters."""
    return sp.vstack([M] * ACTUATORS, format='csr')


def _grid_differences(n, R):
    """``(6 (n - 1), 6 R)``: differences between consecutive grid rows of every actuator."""
    diff = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, R))
    return sp.block_diag([diff] * ACTUATORS, format='csr')


def subpoints(n, extra=None):
    """Segments and fractions of the sub-points: every midpoint, then ``extra``."""
    seg, frac = np.arange(n - 1), np.full(n - 1, 0.5)
    if extra is not None and len(extra[0]):
        seg = np.concatenate([seg, np.asarray(extra[0], dtype=int)])
        frac = np.concatenate([frac, np.asarray(extra[1], dtype=float)])
    return seg, frac


class LinearisedProblem:
    """One parametrised LP/QP over the grid.

    Parameters
    ----------
    n : int
        Grid points (``segments + 1``).
    h : float
        Step, s.
    scheme : {'cubic', 'euler'}
    kind : str, one of ``KINDS``
    condensed : bool
        Eliminate ``phi``, ``phi_dot`` through Eq. 30-31 (the paper's dense Eq. 33) instead
        of keeping them as variables linked by the sparse difference equations.
    trust_region : bool
        Add ``|phi_ddot - phi_ddot^k| <= rho``.
    step_penalty : bool
        Subtract ``w mean_j |phi_ddot_j - phi_ddot_j^k|`` from the objective (``w`` the
        Parameter ``step_weight``; with ``trust_region``). The LPs' objectives (one force, one
        margin) leave most of ``phi_ddot`` free, so an unpenalised LP vertex moves every
        point to the trust-region boundary and the linearisation fails where nothing was
        gained; the penalty moves only the points that pay.
    force_rate : float or None
        Bound on ``|d tau / dt|`` between grid points, N/s (fixed-force kinds only).
    closed : bool
        Add ``phi_m = phi_end`` (a Parameter): on a closed contour the platform returns to
        its start pose, so the cycle can repeat and the energy balance closes.
    midpoints : bool
        Also enforce the force bounds at the segment midpoints (``cubic`` scheme only). This
        keeps an LP from exploiting the grid with a ``phi_ddot`` that alternates between
        grid points.
    extra : tuple of arrays (segment, fraction), optional
        More sub-points (with ``midpoints``), where a dense verification found violations.
    boundary : tuple of (name, mode) pairs, optional
        :meth:`Boundary.modes` of the rate conditions (``phi_dot0``, ``phi_ddot0``,
        ``phi_dot_end``, ``phi_ddot_end``): 'free', 'zero' or 'given' (a Parameter of that
        name); default the paper's (at rest at both ends, ``phi_ddot0`` free).
    masked : bool
        P1 / P2 force only: the contour has non-cutting points, where the force is 0
        (Parameter ``idle``, 1 there, for P1; ``cutting``, 1 on cutting points, for P2,
        whose constant ``level`` applies on the cutting points only).

    Attributes
    ----------
    rows : int
        Collocation rows ``R``; every coefficient Parameter has this length.
    row_points : ndarray of int, shape (R,)
        The distinct collocation point (grid, then midpoints) of each row.
    maps : tuple of scipy.sparse matrices
        :func:`collocation_maps`, to evaluate iterates at the rows.
    """

    def __init__(self, n, h, scheme, kind, condensed=False, trust_region=True, force_rate=None,
                 midpoints=False, closed=False, extra=None, step_penalty=False, boundary=None,
                 masked=False):
        if kind not in KINDS:
            raise ValueError(f'unknown problem kind {kind!r}')
        if midpoints and scheme != 'cubic':
            raise ValueError('midpoints need the cubic scheme')
        self.kind, self.n = kind, n
        self.maps = collocation_maps(n, h, midpoints, kind == 'p1', extra)
        R = self.rows = self.maps[0].shape[0]
        self.points = points = n + len(subpoints(n, extra)[0]) if midpoints else n
        self.row_points = np.concatenate([np.arange(points), np.arange(n, points)])[:R]
        # one stacked Parameter per coefficient, actuator-major (row k R + r is actuator k at
        # row r): four parametrised products for all six actuators instead of 24
        names = ('B', 'C', 'D', 'E', 'K') + (('Bt', 'Ct', 'Dt', 'Kt') if force_rate else ())
        self.columns = {name: cp.Parameter(ACTUATORS * R, name=name) for name in names}
        p = self.params = {'phi_lower': cp.Parameter(points, name='phi_lower'),
                           'phi_upper': cp.Parameter(points, name='phi_upper'),
                           'phi0': cp.Parameter(name='phi0')}
        phidd = self.phi_ddot = cp.Variable(n, name='phi_ddot')
        modes = dict(DEFAULT_MODES if boundary is None else boundary)

        def fix(expr, name):
            """The boundary condition ``name`` on ``expr``, as its mode says."""
            if modes[name] == ZERO:
                return [expr == 0]
            if modes[name] == GIVEN:
                p[name] = cp.Parameter(name=name)
                return [expr == p[name]]
            return []

        cons = fix(phidd[-1], 'phi_ddot_end')
        if condensed:
            Ap, Av = difference_matrices(n - 1, h, scheme)
            start = cp.Variable(name='phi_start')      # keeps phi affine in variables (DPP)
            cons.append(start == p['phi0'])
            phi = start + Ap @ phidd
            phid = Av @ phidd
            if modes['phi_dot0'] != ZERO:
                # Eq. 33 with phi_dot_0 != 0: phi_j += j h phi_dot_0, phi_dot_j += phi_dot_0
                rate0 = cp.Variable(name='phi_dot_start')
                cons += fix(rate0, 'phi_dot0')
                phi = phi + (h * np.arange(n)) * rate0
                phid = phid + rate0
            cons += fix(phid[-1], 'phi_dot_end')
        else:
            phi = cp.Variable(n, name='phi')
            phid = cp.Variable(n, name='phi_dot')
            cons += recursion_constraints(phi, phid, phidd, h, scheme)
            cons += [phi[0] == p['phi0']] + fix(phid[0], 'phi_dot0')
            cons += fix(phid[-1], 'phi_dot_end')
        cons += fix(phidd[0], 'phi_ddot0')
        self.phi, self.phi_dot = phi, phid
        if closed:
            p['phi_end'] = cp.Parameter(name='phi_end')
            cons.append(phi[-1] == p['phi_end'])
        if trust_region:
            p['phi_ddot_ref'] = cp.Parameter(n, name='phi_ddot_ref')
            p['rho'] = cp.Parameter(nonneg=True, name='rho')
            # |phi_ddot - ref| <= move <= rho; the move also carries the step penalty (DPP:
            # the penalty weight multiplies a variable, not a parametrised expression)
            self.move = cp.Variable(n, nonneg=True, name='move')
            cons += [phidd - p['phi_ddot_ref'] <= self.move,
                     p['phi_ddot_ref'] - phidd <= self.move, self.move <= p['rho']]
        z = cp.hstack([phi, phid, phidd])
        # the rows as expressions of the grid values, not variables: a smaller LP/QP
        Mp, Mv, Ma, Mf = self.maps
        cons += [Mp[:points] @ z >= p['phi_lower'], Mp[:points] @ z <= p['phi_upper']]
        self.f = self.level = None
        if kind in ('p1', 'p2_force'):
            self.f = cp.Variable(n, nonneg=True, name='f')
        if kind == 'p2_force' and masked:
            # the constant force on the cutting points, 0 elsewhere
            p['cutting'] = cp.Parameter(n, nonneg=True, name='cutting')
            self.level = cp.Variable(n, nonneg=True, name='level')
            cons += [self.level[1:] == self.level[:-1],
                     self.f == cp.multiply(p['cutting'], self.level)]
        elif kind == 'p2_force':
            cons.append(self.f[1:] == self.f[:-1])
        if kind == 'p1' and masked:
            p['idle'] = cp.Parameter(n, nonneg=True, name='idle')
            cons.append(cp.multiply(p['idle'], self.f) == 0)
        col = self.columns
        # g for all actuators, (6 R,): the normalised forces of Eq. 38 at every row
        g = (cp.multiply(col['B'], _tile(Ma) @ z) + cp.multiply(col['C'], _tile(Mv) @ z)
             + cp.multiply(col['D'], _tile(Mp) @ z) + col['K'])
        if self.f is not None:
            g = g + cp.multiply(col['E'], _tile(Mf) @ self.f)
        if condensed or kind == 'p2_distribution':
            # g as a variable: the QP's squares act on a plain variable (a diagonal P), and a
            # condensed row (dense in phi_ddot) appears once, not once per bound. In the
            # sparse LPs bounds on the expression solve faster (no 6 R equalities: 30 % less
            # time per Clarabel iteration at m = 800)
            gv = cp.Variable(ACTUATORS * R, name='g')
            cons.append(gv == g)
            g = gv
        self.s = None
        if kind == 'margin':
            self.s = cp.Variable(n, name='margin')
            cons.append(self.s[1:] == self.s[:-1])
            s_r = _tile(Mf) @ self.s
            cons += [g <= 1 - 2 * s_r, g >= -1 + 2 * s_r]
            objective = cp.Maximize(self.s[0])
        elif kind == 'phase1':
            self.slack = cp.Variable(ACTUATORS * R, nonneg=True, name='excess')
            cons += [g <= 1 + self.slack, g >= -1 - self.slack]
            objective = cp.Minimize(cp.sum(self.slack) / R)
        else:
            cons += [g <= 1, g >= -1]
            if kind == 'p2_distribution':
                jerk = cp.diff(phidd) / h
                objective = cp.Minimize(cp.sum_squares(g) / R
                                        + SMOOTHING * h * cp.sum_squares(jerk))
            else:
                top = self.f[0] if self.level is None else self.level[0]
                objective = cp.Maximize(cp.sum(self.f) / n if kind == 'p1' else top)
        if force_rate:
            tau = (cp.multiply(col['Bt'], _tile(Ma) @ z) + cp.multiply(col['Ct'], _tile(Mv) @ z)
                   + cp.multiply(col['Dt'], _tile(Mp) @ z) + col['Kt'])
            rate = _grid_differences(n, R) @ tau
            cons += [rate <= force_rate * h, rate >= -force_rate * h]
        if trust_region and step_penalty:
            # mean |delta phi_ddot| at the price step_weight (objective units per rad/s^2)
            p['step_weight'] = cp.Parameter(nonneg=True, name='step_weight', value=0.0)
            penalty = p['step_weight'] * cp.sum(self.move) / n
            objective = (cp.Maximize(objective.args[0] - penalty)
                         if isinstance(objective, cp.Maximize)
                         else cp.Minimize(objective.args[0] + penalty))
        self.problem = cp.Problem(objective, cons)

    def set(self, lin, force_limit, speed_coefficient, lower, upper, phi0, phi_r, phi_dot_r,
            f_fixed=None, phi_ddot_ref=None, rho=None, frozen_speed=False, phi_end=None,
            boundary_values=None, cutting=None):
        """Load one iteration's data.

        Parameters
        ----------
        lin : Linearisation
            At the collocation rows (``R`` points).
        force_limit, speed_coefficient : ndarray, shape (6,)
            ``F`` (N) and ``c`` (N s/m) of Eq. 26.
        lower, upper : ndarray, shape (points,)
            The phi band at the distinct collocation points (grid, then midpoints).
        phi0 : float
        phi_r, phi_dot_r : ndarray, shape (R,)
            The iterate at the rows (the linearised ``q_dot`` is expanded about it).
        f_fixed : ndarray, shape (R,), optional
            A fixed force; its term ``E f`` is folded into ``K``.
        frozen_speed : bool
            Freeze ``q_dot`` at the iterate (the paper's Eq. 37).
        boundary_values : dict, optional
            :meth:`Boundary.values`: the given rate conditions.
        cutting : ndarray of bool, shape (n,), optional
            The cutting mask on the grid (``masked`` problems).
        """
        c, F = np.asarray(speed_coefficient, float), np.asarray(force_limit, float)
        if frozen_speed:
            qd_v = qd_p = np.zeros_like(lin.q_dot)
        else:
            qd_v, qd_p = lin.q_dot_dphi_dot, lin.q_dot_dphi
        q0 = lin.q_dot - qd_v * phi_dot_r[:, None] - qd_p * phi_r[:, None]
        K = lin.K if f_fixed is None else lin.K + lin.E * np.asarray(f_fixed)[:, None]
        data = {'B': lin.B / F, 'C': (lin.C + c * qd_v) / F, 'D': (lin.D + c * qd_p) / F,
                'E': lin.E / F, 'K': (K + c * q0) / F}
        if 'Bt' in self.columns:
            data.update(Bt=lin.B, Ct=lin.C, Dt=lin.D, Kt=K)
        for name, value in data.items():
            self.columns[name].value = value.T.ravel()
        p = self.params
        p['phi_lower'].value = lower
        p['phi_upper'].value = upper
        p['phi0'].value = phi0
        if 'phi_end' in p:
            p['phi_end'].value = phi_end
        for name, value in (boundary_values or {}).items():
            p[name].value = value
        if 'idle' in p:
            p['idle'].value = 1.0 - np.asarray(cutting, float)
        if 'cutting' in p:
            p['cutting'].value = np.asarray(cutting, float)
        if 'rho' in p:
            p['phi_ddot_ref'].value = phi_ddot_ref
            p['rho'].value = rho

    def objective_value(self):
        """The last solve's objective without the step penalty: the linear model's
        prediction of the stage objective."""
        value = self.problem.value
        if 'step_weight' in self.params:
            pen = float(self.params['step_weight'].value * np.mean(self.move.value))
            value = value + pen if isinstance(self.problem.objective, cp.Maximize) else value - pen
        return value

    def at_rows(self, phi, phi_dot, phi_ddot, f):
        """An iterate's values at the collocation rows: ``phi, phi_dot, phi_ddot, f``."""
        z = np.concatenate([phi, phi_dot, phi_ddot])
        return (self.maps[0] @ z, self.maps[1] @ z, self.maps[2] @ z, self.maps[3] @ f)

    def solution(self):
        """``phi, phi_dot, phi_ddot`` and ``f`` (or ``None``) of the last solve."""
        f = None if self.f is None else np.broadcast_to(self.f.value, (self.n,)).copy()
        return (np.asarray(self.phi.value), np.asarray(self.phi_dot.value),
                np.asarray(self.phi_ddot.value), f)


class ProblemPool:
    """Built problems kept for reuse across plans, keyed by their structure.

    Building and compiling a :class:`LinearisedProblem` costs about one of its solves (cvxpy
    canonicalisation: 0.03-0.06 s at m = 200, 0.1-0.3 s at m = 1600, linear in m with
    :mod:`.canonicalisation`); a node that plans the same grid size again takes the compiled
    problem from here. A problem is handed to one plan at a time
    (taken out while in use, returned by :meth:`release`), so concurrent plans never share
    one. At most ``size`` idle problems are kept, holding at most ``budget`` bytes
    (:func:`problem_nbytes`), the least recently returned dropped first.
    """

    def __init__(self, size=24, budget=512 * 2**20):
        self.size, self.budget = size, budget
        self._idle = []            # [(key, problem)], oldest first
        self._lock = threading.Lock()

    def acquire(self, n, h, scheme, kind, **options):
        key = (n, float(h), scheme, kind, _hashable(options))
        with self._lock:
            for i, (k, problem) in enumerate(self._idle):
                if k == key:
                    del self._idle[i]
                    # no warm start from another plan: the same request gives the same plan
                    problem.problem._solver_cache.clear()
                    return problem
        problem = LinearisedProblem(n, h, scheme, kind, **options)
        problem.pool_key = key
        return problem

    def release(self, problem):
        # the solver's own state (a Clarabel KKT factorisation) is not reused by the next
        # plan (acquire clears it): free it now
        problem.problem._solver_cache.clear()
        problem.nbytes = problem_nbytes(problem)
        with self._lock:
            self._idle.append((problem.pool_key, problem))
            del self._idle[:-self.size]
            while self._idle and self.nbytes() > self.budget:
                del self._idle[0]

    def nbytes(self):
        """Bytes held by the idle problems (:func:`problem_nbytes`)."""
        return sum(problem.nbytes for _, problem in self._idle)

    def __len__(self):
        return len(self._idle)


def problem_nbytes(problem):
    """Bytes of the arrays a built (and compiled) problem holds: every numpy array and
    scipy sparse matrix reachable from it (its maps, cvxpy's expression constants and the
    compiled parameter tensors, which dominate: about 19 kB per grid point for P2's LP).
    Python objects' own overhead is not counted. Memoised once compiled (the sizes no
    longer change)."""
    compiled = problem.problem._cache.param_prog is not None
    if compiled and getattr(problem, '_nbytes_compiled', None) is not None:
        return problem._nbytes_compiled
    seen, total, stack = set(), 0, [problem]
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, np.ndarray):
            total += obj.nbytes
        elif sp.issparse(obj):
            for name in ('data', 'indices', 'indptr', 'row', 'col'):
                part = getattr(obj, name, None)
                total += part.nbytes if isinstance(part, np.ndarray) else 0
        elif isinstance(obj, dict):
            stack.extend(obj.keys())
            stack.extend(obj.values())
        elif isinstance(obj, (list, tuple, set, frozenset)):
            stack.extend(obj)
        elif hasattr(obj, '__dict__') and not isinstance(obj, type):
            stack.append(vars(obj))
    if compiled:
        problem._nbytes_compiled = total
    return total


def _hashable(options):
    def freeze(v):
        if isinstance(v, (tuple, list, np.ndarray)):
            return tuple(freeze(x) for x in v)
        return v.item() if isinstance(v, np.generic) else v
    return tuple(sorted((k, freeze(v)) for k, v in options.items()))


POOL = ProblemPool()
