"""Solver back-ends behind one call: HiGHS for LPs, Clarabel or OSQP for QPs, via cvxpy."""
import time
from dataclasses import dataclass

import cvxpy as cp

# COO canonicalisation: compiling the parametrised problems is many times faster than with
# the default backend for elementwise parameter-variable products (bench/README numbers).
_CANON = dict(canon_backend='COO')
BACKENDS = {
    'highs': dict(solver=cp.HIGHS, **_CANON),
    'clarabel': dict(solver=cp.CLARABEL, **_CANON),
    'osqp': dict(solver=cp.OSQP, eps_abs=1e-8, eps_rel=1e-8, max_iter=200000, polish=True,
                 **_CANON),
}
OK = ('optimal', 'optimal_inaccurate')
# HiGHS occasionally fails on a re-solve that succeeds from scratch; Clarabel serves as the
# second attempt for both LPs and QPs.
FALLBACK = {'highs': 'clarabel', 'clarabel': 'osqp', 'osqp': 'clarabel'}


@dataclass
class SolveResult:
    status: str
    value: float
    seconds: float

    @property
    def ok(self):
        return self.status in OK


def solve(problem, backend):
    """Solve a (parametrised, already built) cvxpy problem; never raises on solver failure."""
    if backend not in BACKENDS:
        raise ValueError(f'unknown solver backend {backend!r}; choose from {sorted(BACKENDS)}')
    start = time.perf_counter()
    status = ''
    for attempt in (backend, FALLBACK[backend]):
        try:
            problem.solve(**BACKENDS[attempt])
            status = problem.status
            break
        except cp.error.SolverError as exc:
            status = f'solver_error ({attempt}): {str(exc).splitlines()[0]}'
    value = problem.value if status in OK else float('nan')
    return SolveResult(status=status, value=float(value), seconds=time.perf_counter() - start)
