r"""The default method's LP/QPs as scipy.sparse data, solved through the solvers' own APIs.

The same problems as :class:`.formulations.LinearisedProblem` (``condensed=False``; that
module's docstring states them), without cvxpy in the loop. A :class:`SparseProblem` is a
problem's :class:`.sparse_structure.Structure` (its variables and one fixed sparsity pattern,
every entry affine in the iteration's data: Eq. 32's coefficients, the band, the trust region,
...) with the values of the iteration loaded into it, ``A.data = A0 + sum_X W_X X`` (and
likewise ``b``): a few sparse products, no Python loop over rows, and the pattern the solver
analysed stays the same (Clarabel's ``update`` keeps its symbolic factorisation, HiGHS restarts
from the last basis). It also holds what one plan's solves leave: the solvers, the last answer
and its duals, the condensed QP's origin. P2's distribution QP is condensed onto the
trajectory (:mod:`.condensed_qp`) and solved in ``x - origin``; :meth:`SparseProblem.point` is
an iterate in a problem's columns (the screen's guess).
"""
import numpy as np

from ..constraints.actuator_forces import linearised_rows
from .sparse_structure import Structure

# what a problem reads from its structure, under the same names
SHARED = ('kind', 'stage', 'n', 'h', 'maps', 'rows', 'points', 'row_points', 'cols', 'sizes',
          'columns', 'force_rows', 'equalities', 'affine', 'sign', 'scale')


class SparseProblem:
    """The default method's LP/QP of one stage, with the interface of
    :class:`.formulations.LinearisedProblem` (``set``, ``solution``, ``objective_value``,
    ``params['step_weight']``, ``rows``, ``row_points``, ``maps``, ``stage``); ``problem`` is
    the problem itself, what :func:`.solverwrapper.solve` is given.

    Options as :class:`.formulations.LinearisedProblem` (``condensed`` is not: that is the
    paper's method, kept in cvxpy), or a built ``structure`` of that shape to share.
    """

    direct = True

    def __init__(self, n, h, scheme, kind, condensed=False, structure=None, **options):
        if condensed:
            raise ValueError('the condensed (paper) problems are cvxpy formulations')
        if structure is None:
            structure = Structure(n, h, scheme, kind, **options)
        self.structure = structure
        for name in SHARED:
            setattr(self, name, getattr(structure, name))
        self.problem, self.abandoned = self, False
        self.solver_stats = None
        self._solvers = {}
        # step_weight as in LinearisedProblem (a dict of objects with a .value)
        self.params = {'step_weight': _Value(0.0)} if structure.step_penalty else {}
        self.offset = 0.0       # the loaded objective's constant (minimisation form)
        self.origin = None      # the condensed QP's variables are x - origin (see set)
        self._new_origin = True     # take a new origin at the next set (a new plan)
        self._loaded = None     # the condensed objective at the loaded data
        self._curvature = None  # (P, q shift) of optimizer.curvature (an experiment)
        self.duals = None       # the last solve's duals, every row (0 where screened out)

    # -- data --------------------------------------------------------------------------------
    def set(self, lin, force_limit, speed_coefficient, lower, upper, phi0, phi_r, phi_dot_r,
            f_fixed=None, phi_ddot_ref=None, rho=None, frozen_speed=False, phi_end=None,
            boundary_values=None, cutting=None):
        """Load one iteration's data (the arguments of ``LinearisedProblem.set``)."""
        rows, K = linearised_rows(lin, force_limit, speed_coefficient, phi_r, phi_dot_r,
                                  f_fixed, frozen_speed)
        data = {name: value.T.ravel() for name, value in rows.items()}
        st = self.structure
        if st.force_rate:
            data.update(Bt=lin.B.T.ravel(), Ct=lin.C.T.ravel(), Dt=lin.D.T.ravel(),
                        Kt=K.T.ravel())
        data.update(lower=np.asarray(lower, float), upper=np.asarray(upper, float),
                    phi0=np.atleast_1d(float(phi0)))
        if st.closed:
            data['phi_end'] = np.atleast_1d(float(phi_end))
        for name in st.given:
            data[name] = np.atleast_1d(float((boundary_values or {})[name]))
        if 'cutting' in self.affine.maps or 'idle' in self.affine.maps:
            mask = np.asarray(cutting, float)
            data.update(cutting=mask, idle=1.0 - mask)
        if st.trust_region:
            data.update(ref=np.asarray(phi_ddot_ref, float), rho=np.atleast_1d(float(rho)))
        self._values = self.affine.values(data)
        if st.distribution is not None:
            if self._new_origin:        # phi of the plan's first iterate (see condensed_qp)
                self.origin = np.zeros(self.columns)
                self.origin[:self.n] = phi_r[:self.n]
                self._new_origin = False
            values, b = self._values
            # b - A origin: the origin is in the phi columns, CSC's first entries
            end = self.affine.indptr[self.n]
            at_origin = np.repeat(self.origin[:self.n], np.diff(self.affine.indptr[:self.n + 1]))
            self._values = values, b - np.bincount(self.affine.indices[:end],
                                                   weights=values[:end] * at_origin,
                                                   minlength=len(b))
            P, q, self.offset, self._loaded = st.distribution.objective(data, self.origin)
            P.data *= self.scale
            self._objective_data = P, q * self.scale

    def data(self):
        """``(P, q, A, b, equalities)`` of the loaded iteration (minimisation form; the
        condensed QP's in its variables ``x - origin``, times ``scale``)."""
        values, b = self._values
        P, q = self.structure.P, self.structure.q
        if self.structure.distribution is not None:
            P, q = self._objective_data
        if 'step_weight' in self.params:
            q = q + float(self.params['step_weight'].value) * self.structure.q_move
        if self.curvature is not None:      # the experiment's second-order term (curvature)
            P, q = self.curvature[0], q + self.curvature[1]
        return P, q, self.affine.matrix(values), b, self.equalities

    def load_solution(self, x, status, value, solve_time, iterations=0):
        """A solver's answer (:mod:`.solverwrapper`); ``solver_stats.solve_time`` and
        ``num_iters`` sum the solver's own time and iterations over the attempts of one
        :func:`.solverwrapper.solve`. ``x`` and
        ``value`` are the solver's (``sign`` applied): the condensed QP's ``origin``, ``scale``
        and constant ``offset`` are undone here."""
        if x is not None and self.origin is not None:
            x = x + self.origin
        self.x, self.status = x, status
        self.value = value / self.scale + self.sign * self.offset
        before = self.solver_stats or _Stats(0.0, 0)
        self.solver_stats = _Stats(before.solve_time + solve_time, before.num_iters + iterations)

    def solver_variables(self, x):
        """The columns ``x`` (this problem's variables, as ``solution`` and ``x``) in the
        solver's: ``x - origin`` for the condensed QP, else ``x``. A point handed to the
        solver (a screening guess) must be in its variables, as the answers it keeps are."""
        return x if self.origin is None else x - self.origin

    def objective_value(self):
        """The last solve's objective without the step penalty: the linear model's
        prediction of the stage objective."""
        x = self.x
        if self._loaded is not None:
            return self.sign * self._loaded.value(x)
        st = self.structure
        return self.sign * float(st.q @ x + 0.5 * x @ (st.P_full @ x))

    def solution(self):
        """``phi, phi_dot, phi_ddot`` and ``f`` (or ``None``) of the last solve."""
        x, n, c = self.x, self.n, self.cols
        f = None if 'f' not in c else x[c['f']:c['f'] + n].copy()
        return (x[:n].copy(), x[n:2 * n].copy(), x[2 * n:3 * n].copy(), f)

    # -- the pool's view ---------------------------------------------------------------------
    def forget_solver(self):
        """Drop the solvers' own state (factorisation, basis): a plan does not depend on the
        plans before it. The condensed QP takes a new ``origin`` at its next ``set`` (the data
        loaded keeps its own)."""
        self._solvers.clear()
        self._new_origin = True
        self.duals = None

    def solvers(self):
        """The solver objects of this plan's solves, by back-end (kept between iterations)."""
        return self._solvers

    @property
    def curvature(self):
        """The second-order term ``(P, q shift)`` of :mod:`.curvature` (an experiment), or
        None."""
        return self._curvature

    @curvature.setter
    def curvature(self, value):
        if (value is None) != (self._curvature is None):
            # another P pattern: Clarabel's solvers (whole and screened) are set up anew
            self._solvers.pop('clarabel', None)
            self._solvers.pop('screened', None)
        self._curvature = value

    def compiled(self):
        """Built is compiled: the pattern and its maps are made once, in the constructor."""
        return True

    # -- a guess for the solver --------------------------------------------------------------
    def point(self, phi, phi_dot, phi_ddot, f=None, ref=None):
        """The column vector of the trajectory ``phi, phi_dot, phi_ddot`` (grid values) with
        the force ``f`` (n) in the loaded iteration (call after :meth:`set`), in the solver's
        variables (:meth:`solver_variables`): the guess the solver screens a problem's first
        solve in a plan at (:mod:`.solverwrapper`).

        ``move`` is ``|phi_ddot - ref|`` (0 without ``ref``), ``level`` the largest ``f``. The
        columns the rows define are read off the loaded rows: ``g`` from its equalities
        (Eq. 32 in Eq. 26), ``excess`` the least and ``s`` the largest that meet their
        inequalities. Only the columns this problem has are filled."""
        cols, sizes = self.cols, self.sizes
        x = np.zeros(self.columns)

        def put(name, value):
            if name in cols:
                x[cols[name]:cols[name] + sizes[name]] = value
        put('phi', phi)
        put('phi_dot', phi_dot)
        put('phi_ddot', phi_ddot)
        if ref is not None:
            put('move', np.abs(np.asarray(phi_ddot, float) - ref))
        if f is not None:
            put('f', f)
            put('level', np.max(f))
        x = self.solver_variables(x)        # the loaded rows are in them
        derived = [name for name in ('g', 'excess', 's') if name in cols]
        if not derived:
            return x
        values, b = self._values
        A, n_eq = self.affine.matrix(values), self.equalities
        for name in derived:
            lo, size = cols[name], sizes[name]
            r = A @ x - b              # the residuals with this block still 0
            span = slice(A.indptr[lo], A.indptr[lo + size])
            rows, coef = A.indices[span], A.data[span]
            if name == 'g':
                # each g column's first entry is its equality g_k - (Eq. 32's terms) = K
                first = A.indptr[lo:lo + size]
                x[lo:lo + size] = -r[A.indices[first]] / A.data[first]
            elif name == 'excess':
                # the least e >= 0 with r_i - e <= 0 in each row of its column
                col = np.repeat(np.arange(size), np.diff(A.indptr[lo:lo + size + 1]))
                least = np.zeros(size)
                np.maximum.at(least, col, np.where(coef < 0, r[rows] / -coef, 0.0))
                x[lo:lo + size] = least
            else:
                # one margin (its columns are chained equal): the largest meeting every
                # inequality it is in, r_i + c_i s <= 0 with c_i its row's coefficient sum
                c = np.bincount(rows, weights=coef, minlength=len(b))[n_eq:]
                pos = c > 0
                x[lo:lo + size] = np.min(-r[n_eq:][pos] / c[pos]) if np.any(pos) else 0.0
        return x



class _Value:
    """A settable value, like a cvxpy Parameter's ``.value``."""

    def __init__(self, value):
        self.value = value


class _Stats:
    """A direct problem's solver statistics, named like cvxpy's ``SolverStats``."""

    def __init__(self, solve_time, num_iters):
        self.solve_time, self.num_iters = solve_time, num_iters
