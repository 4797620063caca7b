"""A linear-time path through cvxpy's COO canonicalisation backend for ``Parameter * variable``.

cvxpy (1.9) compiles ``multiply(p, x)`` for a vector Parameter ``p`` of length ``P`` by
taking the Parameter's coefficient tensor (``P`` slices of one entry each), converting it to
a stacked sparse matrix of ``P x P`` rows and straight back (``CooCanonBackend
._to_coo_tensor``); building that matrix's row pointer costs O(P^2). With one Parameter per
actuator and coefficient of length ``R ~ 2 m`` this made compilation quadratic in the grid
size: 0.25 s of the 0.4 s compile of P2's force LP at m = 200, 5-12 s at m = 1600.

The round trip is the identity for a Parameter's own tensor (one entry per slice, no
duplicates), so :func:`install` short-cuts it: a tensor that already is in the backend's
compact form with the Parameter's slice count is passed on as it is. Everything else goes
through cvxpy's own code. ``test_canonicalisation`` checks that every problem this package
builds compiles to the same data with and without the short cut, and that it is in place
(``setup.py`` pins cvxpy to 1.9.x for that reason).
"""
import contextlib
import inspect
import threading

import numpy as np

try:
    from cvxpy.lin_ops.backends.coo_backend import CooCanonBackend, CooTensor
except ImportError:      # pragma: no cover - another cvxpy layout: keep cvxpy's own path
    CooCanonBackend = CooTensor = None

_original = getattr(CooCanonBackend, '_to_coo_tensor', None)


def _to_coo_tensor(self, matrix, param_id=None):
    if (param_id is not None and isinstance(matrix, CooTensor)
            and matrix.param_size == self.param_to_size[param_id]):
        return CooTensor(data=matrix.data.astype(np.float64), row=matrix.row.astype(np.int64),
                         col=matrix.col.astype(np.int64),
                         param_idx=matrix.param_idx.astype(np.int64), m=matrix.m, n=matrix.n,
                         param_size=matrix.param_size)
    return _original(self, matrix, param_id)


def _compatible():
    """The short cut replaces a private method: only where it has the signature it was
    written for (cvxpy 1.9's ``(self, matrix, param_id=None)``)."""
    if _original is None:
        return False
    params = list(inspect.signature(_original).parameters)
    return params == ['self', 'matrix', 'param_id']


_lock = threading.Lock()
_users = 0


@contextlib.contextmanager
def patched():
    """The short cut while the block runs (our compilations), cvxpy's own code otherwise:
    no lasting change to a host process's cvxpy. Nested and concurrent blocks share it."""
    global _users
    with _lock:
        if _users == 0 and not installed():
            install()
        _users += 1
    try:
        yield
    finally:
        with _lock:
            _users -= 1
            if _users == 0:
                uninstall()


def install():
    """Route ``CooCanonBackend._to_coo_tensor`` through the short cut (idempotent); with
    another cvxpy layout, leave cvxpy as it is."""
    if _compatible():
        CooCanonBackend._to_coo_tensor = _to_coo_tensor


def uninstall():
    """cvxpy's own conversion again (the tests compare both)."""
    if _original is not None:
        CooCanonBackend._to_coo_tensor = _original


def installed():
    return _original is not None and CooCanonBackend._to_coo_tensor is _to_coo_tensor
