"""Solver back-ends behind one call, :func:`solve`: Clarabel (LPs and QPs), HiGHS (LPs; QPs
too), OSQP (QPs).

The default method's problems (:class:`.sparse_problems.SparseProblem`) are handed to the
solvers' own Python APIs with their sparse data; the paper's (cvxpy) problems go through
:mod:`.cvxpy_solvers`, imported on first use. Both paths share the statuses (cvxpy's names),
the fallbacks and the settings:

- Clarabel without iterative refinement of the KKT solves (40-45 % less time per solve on our
  LP/QPs at m = 800, the same optima and iterations in every benchmark plan); a solve that does
  not end 'optimal' is repeated with refinement before the fallback. One solver object per
  problem and plan, updated in place (``solver.update``: the symbolic analysis is kept).
- HiGHS (warm-started dual simplex) and OSQP: :mod:`.highs_osqp`.
- A solve stops at its next iteration once the plan is cancelled (Clarabel's termination
  callback, HiGHS's interrupt callback; :mod:`.cancellation`).
"""
import functools
import time
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp

from .backends import BACKENDS, OK, failed, quiet_highs_banner, with_fallback
from .cancellation import should_stop
from .highs_osqp import highs, osqp_solve
from .settings import DEFAULT
from .stages import PER_POINT

# cvxpy's names of Clarabel's statuses (clarabel_conif)
CLARABEL_STATUS = {'Solved': 'optimal', 'AlmostSolved': 'optimal_inaccurate',
                   'PrimalInfeasible': 'infeasible', 'DualInfeasible': 'unbounded',
                   'AlmostPrimalInfeasible': 'infeasible_inaccurate',
                   'AlmostDualInfeasible': 'unbounded_inaccurate',
                   'MaxIterations': 'user_limit', 'MaxTime': 'user_limit'}


def solve(problem, backend, cancel=None, guess=None, settings=None, log=None):
    """Solve a built problem (a :class:`.sparse_problems.SparseProblem` with its data loaded,
    or a parametrised cvxpy problem); never raises on solver failure, raises
    :class:`PlanCancelled` within about 0.1 s (m = 3000) of ``cancel()`` turning true.
    ``guess``: a point near the answer in the problem's columns (an array, or a callable
    made to give one only if needed), which a direct problem's first solve in a plan is
    screened at (:class:`.settings.Screening`); it never changes the answer. ``settings``:
    a :class:`.settings.SolverSettings` (default: the defaults); ``log``: a list that gets
    one dict per screened Clarabel solve (status, first, rows, rounds, reused)."""
    if backend not in BACKENDS:
        raise ValueError(f'unknown solver backend {backend!r}; choose from {sorted(BACKENDS)}')
    if not getattr(problem, 'direct', False):
        from . import cvxpy_solvers      # the paper's method only: cvxpy on first use
        return cvxpy_solvers.solve(problem, backend, cancel)
    problem.solver_stats = None
    call = _Call(settings or DEFAULT.solver, guess, log)
    return with_fallback(problem, backend, cancel, functools.partial(_attempt, call=call))


@dataclass(frozen=True)
class SolverEvent:
    """What a direct problem's solver did, for the ``listener`` of
    :class:`.settings.SolverSettings`: ``action`` 'setup' (a Clarabel solver made: ``data``
    is its ``(P, q, A, b, cones)``, the solver's own arrays, not to be changed), 'update' (a
    kept Clarabel solver given new values) or 'solve'; ``seconds`` of wall time in that call,
    ``iterations`` (interior-point or simplex, a solve's), ``screened`` (rows screened:
    :class:`.settings.Screening`), the problem's stage ``kind`` and the solver's ``rows`` x
    ``columns``."""
    kind: str
    backend: str
    action: str
    seconds: float
    rows: int
    columns: int
    iterations: int = 0
    screened: bool = False
    status: str = None
    data: tuple = None


@dataclass(frozen=True)
class _Call:
    """What one :func:`solve` call passes down to its attempts."""
    settings: object
    guess: object = None
    log: object = None

    def tell(self, problem, backend, action, start, shape, **more):
        """A :class:`SolverEvent` to the listener (if any), timed from ``start``."""
        listener = self.settings.listener
        if listener is not None:
            listener(SolverEvent(problem.kind, backend, action, time.perf_counter() - start,
                                 *shape, **more))


def _attempt(problem, backend, call):
    """The status of one backend's solve of a direct problem (Clarabel: without, then with
    iterative refinement)."""
    if backend == 'clarabel':
        for refined in (False, True):
            status = _clarabel(problem, refined, call)
            if status == 'optimal' or should_stop():     # no careful repetition once cancelled
                break
        return status
    if backend == 'highs':
        quiet_highs_banner()
        return highs(problem, call)
    return osqp_solve(problem, call)


def _clarabel(problem, refined, call):
    P, q, A, b, n_eq = problem.data()
    solvers = problem.solvers()
    force_rows = getattr(problem, 'force_rows', None)
    screen = call.settings.screening
    if (screen.enabled and not refined and force_rows is not None
            and len(force_rows) >= screen.min_rows and not solvers.get('unscreened')):
        at, first = solvers.get('screen'), False
        if at is None and screen.guess and call.guess is not None:
            at, first = _guess(call.guess, A.shape[1]), True
        if at is not None:
            status = _screened(problem, P, q, A, b, n_eq, at, call, first)
            if status is not None:
                return status
    settings = _clarabel_settings(refined, call.settings.clarabel)
    solver = solvers.get('clarabel')
    try:
        if solver is not None and solver.is_data_update_allowed():
            _update(solver, P, q, A.data, b, settings, call, problem, A.shape)
        else:
            solver = solvers['clarabel'] = _made(P, q, A, b, n_eq, settings, call, problem)
        solver.set_termination_callback(_stop)
        try:
            out = _solved(solver, call, problem, A.shape)
        finally:
            solver.unset_termination_callback()
    except Exception as exc:        # a solver that raises: a status, like cvxpy's
        solvers.pop('clarabel', None)
        return failed(problem, 'clarabel', str(exc).splitlines()[0] if str(exc) else exc)
    status = CLARABEL_STATUS.get(str(out.status))
    if status is None:
        return failed(problem, 'clarabel', str(out.status))
    x = np.array(out.x) if status in OK else None
    problem.load_solution(x, status, problem.sign * out.obj_val, out.solve_time,
                          out.iterations)
    problem.duals = np.array(out.z) if x is not None else None
    if x is not None:
        solvers['screen'] = x
    return status


def _update(solver, P, q, a, b, settings, call, problem, shape, screened=False):
    """A kept Clarabel solver given the iteration's values in its pattern (``a``: the kept
    rows' entries of ``A``); P too where there is one, as the condensed QP's and the
    curvature's values change with the data."""
    start = time.perf_counter()
    solver.update(**({'P': P.data} if P.nnz else {}), q=q, A=a, b=b, settings=settings)
    call.tell(problem, 'clarabel', 'update', start, shape, screened=screened)


def _made(P, q, A, b, n_eq, settings, call, problem, screened=False):
    """A new Clarabel solver of ``A x + s = b``, ``s`` in the zero cone (``n_eq`` rows)
    then the nonnegative one."""
    start = time.perf_counter()
    cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(len(b) - n_eq)]
    solver = clarabel.DefaultSolver(P, q, A, b, cones, settings)
    call.tell(problem, 'clarabel', 'setup', start, A.shape, screened=screened,
              data=(P, q, A, b, cones))
    return solver


def _solved(solver, call, problem, shape, screened=False):
    """A Clarabel solver's answer."""
    start = time.perf_counter()
    out = solver.solve()
    call.tell(problem, 'clarabel', 'solve', start, shape, iterations=out.iterations,
              screened=screened, status=str(out.status))
    return out


def _stop(info):
    """Clarabel's termination callback: stop once the plan is cancelled."""
    return should_stop()


def _guess(guess, columns):
    """The guess as a column vector (``guess`` an array or a callable giving one), or None
    where it does not fit the problem."""
    x = np.asarray(guess() if callable(guess) else guess, dtype=float)
    return x if x.shape == (columns,) and np.all(np.isfinite(x)) else None


class _Rows:
    """Row subsets of one problem's constraint matrix, straight from its fixed CSC pattern
    (no CSR copy per solve): for a row mask, the entries it keeps and the sub-matrix's
    indices and column pointers. Made once per problem (the pattern never changes)."""

    def __init__(self, A):
        self.shape, self.nnz = A.shape, A.nnz
        self.indices = A.indices.copy()
        self.column = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))

    def fits(self, A):
        return A.shape == self.shape and A.nnz == self.nnz

    def select(self, keep):
        """``(entries, indices, indptr)`` of the rows ``keep`` (bool, every row), in order."""
        entries = np.flatnonzero(keep[self.indices])
        renumber = np.cumsum(keep) - 1
        counts = np.bincount(self.column[entries], minlength=self.shape[1])
        indptr = np.zeros(self.shape[1] + 1, dtype=np.int64)
        np.cumsum(counts, out=indptr[1:])
        return entries, renumber[self.indices[entries]], indptr


def _rows(problem, A):
    rows = getattr(problem, '_screen_rows', None)
    if rows is None or not rows.fits(A):
        rows = problem._screen_rows = _Rows(A)
    return rows


def _screened(problem, P, q, A, b, n_eq, at, call, first=False):
    """Solve with the inequality rows nearest activity at ``at`` (:class:`.settings.Screening`;
    ``first``: ``at`` is the guess of a first solve); returns the status, or None where the
    whole problem must be solved."""
    screen = call.settings.screening
    force_rows = problem.force_rows + n_eq
    rows = len(b)
    slack = b - A @ at
    keep = np.ones(rows, dtype=bool)
    keep[force_rows] = False
    share = screen.keep_per_point if problem.stage.force == PER_POINT else screen.keep
    nearest = _least(slack[force_rows], int(share * len(force_rows)))
    keep[force_rows[nearest]] = True
    solvers = problem.solvers()
    held = solvers.get('screened')
    if (screen.reuse and held is not None
            and held[0][force_rows[nearest[:int(screen.reuse * len(nearest))]]].all()):
        keep, reused = held[0].copy(), True
    else:
        held, reused = None, False
    tolerance = screen.tolerance * (1.0 + np.abs(b))
    tolerance[:n_eq] = np.inf      # the equalities are always kept
    settings = _clarabel_settings(False, call.settings.clarabel)
    spent, iterations = 0.0, 0
    log = functools.partial(_logged, call.log, first=first, reused=reused)
    for round_ in range(1, screen.rounds + 1):
        kept = int(keep.sum())
        try:
            solver, entries = _screened_solver(problem, P, q, A, b, n_eq, keep, held,
                                               settings, call)
            held = None
            solver.set_termination_callback(_stop)
            out = _solved(solver, call, problem, (kept, A.shape[1]), screened=True)
            solved = CLARABEL_STATUS.get(str(out.status)) == 'optimal'
        except Exception:       # noqa: BLE001 - the whole problem decides
            solved = False
        if not solved:
            # a relaxation the solver cannot solve (phase 1's is unbounded without its rows
            # excess >= 0): this problem is solved whole for the rest of the plan
            solvers['unscreened'] = True
            return log(None, kept, round_)
        spent, iterations = spent + out.solve_time, iterations + out.iterations
        x = np.array(out.x)
        violated = (A @ x - b) > tolerance
        if not np.any(violated & ~keep):
            problem.load_solution(x, 'optimal', problem.sign * out.obj_val, spent,
                                  iterations)
            problem.duals = np.zeros(rows)
            problem.duals[keep] = out.z
            solvers['screen'] = x
            if screen.reuse:
                solvers['screened'] = (keep, solver, entries)
            return log('optimal', kept, round_)
        keep |= violated
    return log(None, kept, round_)


def _screened_solver(problem, P, q, A, b, n_eq, keep, held, settings, call):
    """``(solver, entries)`` of the rows ``keep``: the ``held`` one (its rows, kept with
    its solver) given this iteration's values, or a new one (``entries``: the kept rows'
    entries of ``A.data``)."""
    if held is not None and held[1].is_data_update_allowed():
        solver, entries = held[1], held[2]
        _update(solver, P, q, A.data[entries], b[keep], settings, call, problem,
                (int(keep.sum()), A.shape[1]), screened=True)
        return solver, entries
    entries, indices, indptr = _rows(problem, A).select(keep)
    sub = sp.csc_matrix((A.data[entries], indices, indptr), shape=(int(keep.sum()), A.shape[1]))
    return _made(P, q, sub, b[keep], n_eq, settings, call, problem, screened=True), entries


def _least(values, k):
    """The indices of the ``k`` least ``values``, least first (a partition, then a sort of
    those ``k`` only)."""
    if k <= 0:
        return np.zeros(0, dtype=np.intp)
    if k < len(values):
        part = np.argpartition(values, k - 1)[:k]
        return part[np.argsort(values[part], kind='stable')]
    return np.argsort(values, kind='stable')


def _logged(log, status, kept, rounds, first, reused):
    """``status``, after an entry in ``log`` (if a list): ``first`` (screened at a guess),
    the rows and rounds of the last round, ``reused`` (the held rows and solver)."""
    if log is not None:
        log.append(dict(status=status, first=first, rows=kept, rounds=rounds, reused=reused))
    return status


def _clarabel_settings(refined, options=()):
    """The project's Clarabel settings: quiet, iterative refinement only when asked, and
    ``options`` (``(name, value)`` pairs, :class:`.settings.SolverSettings`)."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.iterative_refinement_enable = refined
    for name, value in options:
        setattr(settings, name, value)
    return settings
