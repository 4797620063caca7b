"""Cancelling a plan within 0.5 s in every phase.

The caller's ``cancel()`` is polled between chunks of work (band scan, dense verification,
iterations); inside a Clarabel solve by its termination callback (once per interior-point
iteration, about 0.1 s at m = 3000); and while cvxpy compiles a problem (pure Python that
cannot be interrupted) from the calling thread, the compilation running in a worker thread
that is abandoned on cancel (it finishes in the background; its problem is discarded).
"""
import contextlib
import threading

from ..errors import LapPlannerError

POLL_S = 0.05      # s between polls of cancel() while waiting for a worker thread

_local = threading.local()


class PlanCancelled(LapPlannerError):
    """The caller's ``cancel()`` returned true."""


@contextlib.contextmanager
def stop_when(cancel):
    """Solves in this thread stop at their next iteration once ``cancel()`` is true (the
    solver wrappers ask :func:`should_stop`)."""
    saved = getattr(_local, 'cancel', None)
    _local.cancel = cancel
    try:
        yield
    finally:
        _local.cancel = saved


def active():
    """Whether a cancel function is set for this thread's solves."""
    return getattr(_local, 'cancel', None) is not None


def should_stop():
    """Whether the current thread's solve should stop (see :func:`stop_when`)."""
    cancel = getattr(_local, 'cancel', None)
    return bool(cancel is not None and cancel())


def run_cancellable(fn, cancel, poll=POLL_S):
    """``fn()`` in a worker thread while this one polls ``cancel()``: its result, or
    :class:`PlanCancelled` (the worker is left to finish on its own, a daemon)."""
    out = {}

    def work():
        try:
            out['value'] = fn()
        except BaseException as exc:     # re-raised in the calling thread
            out['error'] = exc

    worker = threading.Thread(target=work, name='lap_planner-compile', daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(poll)
        if worker.is_alive() and cancel():
            raise PlanCancelled('planning cancelled')
    if 'error' in out:
        raise out['error']
    return out.get('value')
