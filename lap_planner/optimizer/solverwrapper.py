"""Solver back-ends behind one call: HiGHS for LPs, Clarabel or OSQP for QPs, via cvxpy."""
import os
import sys
import time
from dataclasses import dataclass

import cvxpy as cp


def _silence_highs_banner():
    """HiGHS prints its banner on standard output (from C++) when the first solver object
    is made; make that object with stdout pointed at /dev/null, so ``--json`` output and
    piped CLI output stay clean."""
    try:
        import highspy
    except ImportError:     # pragma: no cover - highspy is a dependency
        return
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


_silence_highs_banner()

# COO canonicalisation: compiling the parametrised problems is many times faster than with
# the default backend for elementwise parameter-variable products (bench/README numbers).
_CANON = dict(canon_backend='COO')
BACKENDS = {
    # presolve off: HiGHS 1.16's presolve crashed the process (segfault, stack overflow) on
    # the P1 LP at m = 800 in our benchmark; without it the same LP solves
    'highs': dict(solver=cp.HIGHS, presolve='off', **_CANON),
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
        except (cp.error.SolverError, ValueError) as exc:
            status = f'solver_error ({attempt}): {str(exc).splitlines()[0]}'
    value = problem.value if status in OK else float('nan')
    return SolveResult(status=status, value=float(value), seconds=time.perf_counter() - start)
