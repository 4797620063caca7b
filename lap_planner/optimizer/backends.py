"""What both solver paths share (the direct problems of :mod:`.solverwrapper`, the cvxpy
problems of :mod:`.cvxpy_solvers`): the back-end names, the statuses that count as solved, the
fallback order, the result of a solve, and HiGHS's banner and cancel callback."""
import os
import sys
import threading
import time
from dataclasses import dataclass

from .cancellation import PlanCancelled, should_stop, stop_when

BACKENDS = ('clarabel', 'highs', 'osqp')
OK = ('optimal', 'optimal_inaccurate')
# HiGHS occasionally fails on a re-solve that succeeds from scratch; Clarabel serves as the
# second attempt for both LPs and QPs.
FALLBACK = {'highs': 'clarabel', 'clarabel': 'osqp', 'osqp': 'clarabel'}


def highs_module():
    """highspy, imported on first use (heavy, like osqp): a default-method plan on Clarabel
    never needs it."""
    import highspy
    return highspy


_banner = {'shown': False}
_banner_lock = threading.Lock()


def quiet_highs_banner():
    """HiGHS prints its banner on standard output (from C++) when the first solver object of
    the process is made; make that one with stdout pointed at /dev/null, once, at our first
    HiGHS solve (so ``--json`` and piped CLI output stay clean). Later calls do nothing:
    file descriptor 1 is redirected only for the construction of that one object."""
    with _banner_lock:
        if _banner['shown']:
            return
        hp = highs_module()
        sys.stdout.flush()
        saved = os.dup(1)
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 1)
            hp.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            os.close(null)
            _banner['shown'] = True


def interrupt_on_cancel(solver):
    """HiGHS stops its simplex / interior-point iterations once the plan is cancelled."""
    hp = highs_module()

    def callback(kind, message, data_out, data_in, user_data):
        data_in.user_interrupt = should_stop()
    solver.setCallback(callback, None)
    for kind in ('kCallbackSimplexInterrupt', 'kCallbackIpmInterrupt'):
        solver.startCallback(getattr(hp.cb.HighsCallbackType, kind))


@dataclass
class SolveResult:
    status: str
    value: float
    seconds: float

    @property
    def ok(self):
        return self.status in OK


def with_fallback(problem, backend, cancel, attempt, start=None):
    """``attempt(problem, backend)``, then ``attempt(problem, FALLBACK[backend])`` if the
    first ends in a solver error; the solves stop once ``cancel()`` is true (then
    :class:`PlanCancelled`). Shared by both paths (``attempt``: this module's for direct
    problems, :mod:`.cvxpy_solvers`' for cvxpy problems)."""
    start = time.perf_counter() if start is None else start
    status = ''
    with stop_when(cancel):
        for name in (backend, FALLBACK[backend]):
            status = attempt(problem, name)
            if cancel is not None and cancel():
                raise PlanCancelled('planning cancelled')
            if not status.startswith('solver_error'):
                break
    value = problem.value if status in OK else float('nan')
    return SolveResult(status=status, value=float(value), seconds=time.perf_counter() - start)


def failed(problem, backend, why):
    """A solver that raised or answered an unknown status: the problem gets no solution."""
    problem.load_solution(None, 'solver_error', float('nan'), 0.0)
    return f'solver_error ({backend}): {why}'
