r"""The linearised problems of one MAP iteration, each built once with cvxpy Parameters: the
paper's method (``condensed``) and the independent formulation the default method's direct
sparse problems (:mod:`.sparse_problems`) are tested against.

Every problem shares the linearised dynamics (Eq. 32) and the actuator constraint in the
normalised form

.. math::

    g_{rk} = \frac{\tau_{rk} + c_k \dot q_{rk}}{F_k} \in [-1, 1]

which is Eq. 26 / 38: ``tau_l = -F - c q_dot <= tau <= F - c q_dot``. ``q_dot`` is either
frozen at the iterate (the paper's Eq. 37) or linearised with it (the default). The mid-point
of the bounds is ``-c q_dot``, so Eq. 45's ``(T - U)^T (T - U)`` is ``sum F^2 g^2``.

Constraints hold at collocation rows ``r``: the grid points and, for the default method, the
segment midpoints (for P1 twice, once with the force of either end; see ``rows``).

The stages (objective, sense, variables, stop rule) are described in :mod:`.stages`.

The constant ``f`` of ``p2_force`` and ``s`` of ``margin`` are vectors over the grid chained
by ``x_{j+1} = x_j``, so every force row stays local (a scalar is a dense column, a known
burden for sparse factorisations; for HiGHS's simplex no difference was measured).
"""
import cvxpy as cp
import numpy as np

from ..constraints.actuator_forces import linearised_rows
from .boundary import DEFAULT_MODES, GIVEN, ZERO
from .discretisation import difference_matrices, recursion_constraints
from .collocation import ACTUATORS, collocation_maps, grid_differences, subpoints, tile
from .condensed_qp import SMOOTHING
from .stages import CONSTANT, PER_POINT, STAGES

KINDS = tuple(STAGES)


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
    cutting : ndarray of bool, optional
        The cutting mask at the distinct collocation points (grid, then sub-points): the
        sub-points' force is the step :func:`collocation_maps` makes of it.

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
                 masked=False, cutting=None):
        if kind not in KINDS:
            raise ValueError(f'unknown problem kind {kind!r}')
        if midpoints and scheme != 'cubic':
            raise ValueError('midpoints need the cubic scheme')
        stage = self.stage = STAGES[kind]
        self.kind, self.n = kind, n
        self.maps = collocation_maps(n, h, midpoints, stage.force == PER_POINT, extra,
                                     cutting=cutting)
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
        cons = self._trajectory(h, scheme, condensed, closed,
                                dict(DEFAULT_MODES if boundary is None else boundary))
        if trust_region:
            p['phi_ddot_ref'] = cp.Parameter(n, name='phi_ddot_ref')
            p['rho'] = cp.Parameter(nonneg=True, name='rho')
            # |phi_ddot - ref| <= move <= rho; the move also carries the step penalty (DPP:
            # the penalty weight multiplies a variable, not a parametrised expression)
            self.move = cp.Variable(n, nonneg=True, name='move')
            cons += [phidd - p['phi_ddot_ref'] <= self.move,
                     p['phi_ddot_ref'] - phidd <= self.move, self.move <= p['rho']]
        z = self.z = cp.hstack([self.phi, self.phi_dot, phidd])
        # the rows as expressions of the grid values, not variables: a smaller LP/QP
        Mp = self.maps[0]
        cons += [Mp[:points] @ z >= p['phi_lower'], Mp[:points] @ z <= p['phi_upper']]
        cons += self._forces(stage, masked)
        g, more = self._normalised_rows(condensed or stage.quadratic)
        cons += more
        objective, more = self._objective(stage, g, h)
        cons += more
        if force_rate:
            tau = self._rows(('Bt', 'Ct', 'Dt', 'Kt'))
            rate = grid_differences(n, R) @ tau
            cons += [rate <= force_rate * h, rate >= -force_rate * h]
        if trust_region and step_penalty:
            # mean |delta phi_ddot| at the price step_weight (objective units per rad/s^2)
            p['step_weight'] = cp.Parameter(nonneg=True, name='step_weight', value=0.0)
            penalty = p['step_weight'] * cp.sum(self.move) / n
            objective = (cp.Maximize(objective.args[0] - penalty)
                         if isinstance(objective, cp.Maximize)
                         else cp.Minimize(objective.args[0] + penalty))
        self.problem = cp.Problem(objective, cons)

    def _trajectory(self, h, scheme, condensed, closed, modes):
        """``phi``, ``phi_dot`` of ``phi_ddot`` (Eq. 28-31 or the cubic scheme; condensed:
        Eq. 33) and the boundary conditions (:class:`.boundary.Boundary` modes)."""
        n, p, phidd = self.n, self.params, self.phi_ddot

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
        return cons

    def _forces(self, stage, masked):
        """The cutting-force variables of a stage that chooses the force (none otherwise)."""
        n, p, cons = self.n, self.params, []
        self.f = self.level = None
        if stage.chooses_force:
            self.f = cp.Variable(n, nonneg=True, name='f')
        if stage.force == CONSTANT and masked:
            # the constant force on the cutting points, 0 elsewhere
            p['cutting'] = cp.Parameter(n, nonneg=True, name='cutting')
            self.level = cp.Variable(n, nonneg=True, name='level')
            cons += [self.level[1:] == self.level[:-1],
                     self.f == cp.multiply(p['cutting'], self.level)]
        elif stage.force == CONSTANT:
            cons.append(self.f[1:] == self.f[:-1])
        if stage.force == PER_POINT and masked:
            p['idle'] = cp.Parameter(n, nonneg=True, name='idle')
            cons.append(cp.multiply(p['idle'], self.f) == 0)
        return cons

    def _rows(self, names):
        """``B phi_ddot + C phi_dot + D phi + K`` at every row of every actuator, (6 R,), with
        the coefficient Parameters ``names``."""
        col, z, (Mp, Mv, Ma, _) = self.columns, self.z, self.maps
        b, c, d, k = names
        return (cp.multiply(col[b], tile(Ma) @ z) + cp.multiply(col[c], tile(Mv) @ z)
                + cp.multiply(col[d], tile(Mp) @ z) + col[k])

    def _normalised_rows(self, as_variable):
        """``g`` of Eq. 26 for all actuators at every row (linearised, Eq. 32)."""
        g = self._rows(('B', 'C', 'D', 'K'))
        if self.f is not None:
            g = g + cp.multiply(self.columns['E'], tile(self.maps[3]) @ self.f)
        if not as_variable:
            return g, []
        # g as a variable: the QP's squares act on a plain variable (a diagonal P), and a
        # condensed row (dense in phi_ddot) appears once, not once per bound. In the sparse
        # LPs bounds on the expression solve faster (no 6 R equalities: 30 % less time per
        # Clarabel iteration at m = 800)
        gv = cp.Variable(ACTUATORS * self.rows, name='g')
        return gv, [gv == g]

    def _objective(self, stage, g, h):
        """The stage's objective (:mod:`.stages`) and the force-bound rows it comes with."""
        n, R = self.n, self.rows
        self.s = None
        if stage.objective == 'margin':
            self.s = cp.Variable(n, name='margin')
            s_r = tile(self.maps[3]) @ self.s
            return cp.Maximize(self.s[0]), [self.s[1:] == self.s[:-1], g <= 1 - 2 * s_r,
                                            g >= -1 + 2 * s_r]
        if stage.objective == 'excess':
            self.slack = cp.Variable(ACTUATORS * R, nonneg=True, name='excess')
            return (cp.Minimize(cp.sum(self.slack) / R),
                    [g <= 1 + self.slack, g >= -1 - self.slack])
        cons = [g <= 1, g >= -1]
        if stage.objective == 'distribution':
            jerk = cp.diff(self.phi_ddot) / h
            return cp.Minimize(cp.sum_squares(g) / R + SMOOTHING * h * cp.sum_squares(jerk)), cons
        if stage.force == PER_POINT:
            return cp.Maximize(cp.sum(self.f) / n), cons
        return cp.Maximize(self.f[0] if self.level is None else self.level[0]), cons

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
        data, K = linearised_rows(lin, force_limit, speed_coefficient, phi_r, phi_dot_r,
                                  f_fixed, frozen_speed)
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

    def forget_solver(self):
        """Drop the solvers' own state (a Clarabel factorisation, a HiGHS basis): a plan does
        not depend on the plans before it."""
        self.problem._solver_cache.clear()

    def compiled(self):
        """Whether cvxpy has compiled the problem (its sizes no longer change)."""
        return self.problem._cache.param_prog is not None

    def objective_value(self):
        """The last solve's objective without the step penalty: the linear model's
        prediction of the stage objective."""
        value = self.problem.value
        if 'step_weight' in self.params:
            pen = float(self.params['step_weight'].value * np.mean(self.move.value))
            value = value + pen if isinstance(self.problem.objective, cp.Maximize) else value - pen
        return value

    def solution(self):
        """``phi, phi_dot, phi_ddot`` and ``f`` (or ``None``) of the last solve."""
        f = None if self.f is None else np.broadcast_to(self.f.value, (self.n,)).copy()
        return (np.asarray(self.phi.value), np.asarray(self.phi_dot.value),
                np.asarray(self.phi_ddot.value), f)
