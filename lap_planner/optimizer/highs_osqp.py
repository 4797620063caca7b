"""The HiGHS and OSQP back-ends of :func:`.solverwrapper.solve` for the default method's
direct problems (Clarabel, the default, is :mod:`.solverwrapper`'s own).

- HiGHS's dual simplex restarted from the last optimal basis of the problem (presolve off:
  HiGHS 1.16's presolve crashed the process on the P1 LP at m = 800); QPs get the Hessian.
- OSQP with a new setup per solve: it is the fallback, and a QP back-end on request.

Each takes the problem and the :func:`~.solverwrapper.solve` call's ``call`` (its settings
and listener), loads the answer into the problem and returns its status (cvxpy's names).
"""
import time

import numpy as np

from .backends import OK, failed, highs_module, interrupt_on_cancel
from .cancellation import active, should_stop

OSQP_SETTINGS = dict(eps_abs=1e-8, eps_rel=1e-8, max_iter=200000, polishing=True, verbose=False)
# cvxpy's names of the solvers' statuses (highs_conif, osqp_qpif)
HIGHS_STATUS = {'kOptimal': 'optimal', 'kInfeasible': 'infeasible',
                'kUnboundedOrInfeasible': 'infeasible_or_unbounded', 'kUnbounded': 'unbounded',
                'kTimeLimit': 'user_limit', 'kIterationLimit': 'user_limit',
                'kInterrupt': 'user_limit'}
OSQP_STATUS = {'solved': 'optimal', 'solved inaccurate': 'optimal_inaccurate',
               'primal infeasible': 'infeasible', 'primal infeasible inaccurate':
               'infeasible_inaccurate', 'dual infeasible': 'unbounded',
               'dual infeasible inaccurate': 'unbounded_inaccurate',
               'maximum iterations reached': 'user_limit', 'run time limit reached':
               'user_limit'}


def highs(problem, call):
    """HiGHS on the problem's data, from the basis of its last optimal solve (if any; a
    warm start that fails is retried cold). QPs get the Hessian."""
    hp = highs_module()
    P, q, A, b, n_eq = problem.data()
    solvers = problem.solvers()
    inf = hp.kHighsInf
    model = hp.HighsModel()
    lp = model.lp_
    lp.num_col_, lp.num_row_ = A.shape[1], A.shape[0]
    lp.col_cost_ = q
    lp.col_lower_ = np.full(A.shape[1], -inf)
    lp.col_upper_ = np.full(A.shape[1], inf)
    lp.row_lower_ = np.concatenate([b[:n_eq], np.full(len(b) - n_eq, -inf)])
    lp.row_upper_ = b
    lp.a_matrix_.format_ = hp.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    if P.nnz:
        lower = P.T.tocsc()        # HiGHS: the lower triangle, column-wise
        model.hessian_.dim_ = P.shape[0]
        model.hessian_.format_ = hp.HessianFormat.kTriangular
        model.hessian_.start_, model.hessian_.index_ = lower.indptr, lower.indices
        model.hessian_.value_ = lower.data
    solver, basis = solvers.get('highs', (None, None))
    if solver is None:
        solver = hp.Highs()
        solver.setOptionValue('output_flag', False)
        solver.setOptionValue('presolve', 'off')
    if active():
        interrupt_on_cancel(solver)
    start = time.perf_counter()
    for warm in ((basis, None) if basis is not None else (None,)):
        solver.passModel(model)
        if warm is not None:
            solver.setBasis(warm)
        solver.run()
        name = solver.getModelStatus().name
        if name == 'kOptimal' or should_stop():
            break
    own = time.perf_counter() - start
    status = HIGHS_STATUS.get(name)
    info = solver.getInfo()
    iterations = int(info.simplex_iteration_count) + int(info.qp_iteration_count)
    call.tell(problem, 'highs', 'solve', start, A.shape, iterations=iterations, status=name)
    if status is None:
        solvers.pop('highs', None)
        return failed(problem, 'highs', name)
    basis = solver.getBasis() if status == 'optimal' and not P.nnz else None
    solvers['highs'] = (solver, basis)
    x = np.array(solver.getSolution().col_value) if status in OK else None
    value = info.objective_function_value
    problem.load_solution(x, status, problem.sign * value, own, iterations)
    return status


def osqp_solve(problem, call):
    """OSQP (a new setup per solve: it is the fallback, and a QP back-end on request)."""
    import osqp      # on first use (heavy), as backends.highs_module
    P, q, A, b, n_eq = problem.data()
    lower = np.concatenate([b[:n_eq], np.full(len(b) - n_eq, -np.inf)])
    solver = osqp.OSQP()
    start = time.perf_counter()
    try:
        solver.setup(P, q, A, lower, b, **OSQP_SETTINGS)
        out = solver.solve(raise_error=False)
    except Exception as exc:
        return failed(problem, 'osqp', str(exc).splitlines()[0] if str(exc) else exc)
    status = OSQP_STATUS.get(str(out.info.status))
    call.tell(problem, 'osqp', 'solve', start, A.shape, iterations=int(out.info.iter),
              status=str(out.info.status))
    if status is None:
        return failed(problem, 'osqp', str(out.info.status))
    x = np.array(out.x) if status in OK else None
    problem.load_solution(x, status, problem.sign * out.info.obj_val,
                          out.info.setup_time + out.info.solve_time, int(out.info.iter))
    return status
