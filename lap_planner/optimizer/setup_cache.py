"""The plan's fixed set-up kept across plans in a running process: the workspace check and
the phi band scan (``check_workspace`` + ``phi_bounds``, ~17 % of a repeat plan before).

They depend only on the robot, the grid's poses (``t``, ``P``, ``R0``: the contour, the
segments, the tool length) and the reference ``phi``, so a node that plans the same robot
and contour again (another problem, force, solver option or boundary) does not rescan. The
key is a content digest of exactly those inputs (the pickled robot, the arrays' bytes, the
scan's parameters), never an ``id()``: a changed robot or contour, or a new object at a
reused address, cannot hit. Everything else of the set-up (the grid and sub-point samples,
the reference, the cutting mask) costs well under a millisecond and is recomputed, so the
digest covers what the scan read.

Bounded in entries and bytes (least recently used out), thread-safe (the node plans in a
worker thread), per process (window workers have their own; a forked child starts with a
fresh lock). Hits return copies: a caller that edits its band cannot change the cache.
"""
import hashlib
import os
import pickle
import threading
from collections import OrderedDict

import numpy as np

from ..constraints.phi_bounds import PhiBounds, check_workspace, phi_bounds

SCAN = {'span': np.pi, 'step': 0.05, 'refine': 10}     # the plan's phi_bounds scan
MAX_ENTRIES = 16
MAX_BYTES = 64 * 2**20          # arrays held, all entries
_VERSION = b'setup-cache 1'     # change when the scan's algorithm changes


def _array_bytes(h, a):
    a = np.ascontiguousarray(a)
    h.update(f'{a.dtype.str}{a.shape}'.encode())
    h.update(a.tobytes())


def band_key(robot, samples, reference, **scan):
    """Digest of everything the workspace check and band scan read, or ``None`` where the
    robot cannot be pickled (then nothing is cached)."""
    try:
        robot_bytes = pickle.dumps(robot, protocol=4)
    except Exception:        # an unpicklable robot: no safe key, no caching
        return None
    h = hashlib.blake2b(_VERSION, digest_size=32)
    h.update(robot_bytes)
    h.update(repr(sorted(scan.items())).encode())
    for a in (samples.t, samples.P, samples.R0, reference):
        _array_bytes(h, a)
    return h.digest()


def _copy(bounds):
    return PhiBounds(lower=bounds.lower.copy(), upper=bounds.upper.copy(),
                     lower_limit=bounds.lower_limit.copy(),
                     upper_limit=bounds.upper_limit.copy())


def _nbytes(reference, bounds):
    return reference.nbytes + sum(a.nbytes for a in (bounds.lower, bounds.upper,
                                                     bounds.lower_limit, bounds.upper_limit))


class SetupCache:
    """Least-recently-used memo of :func:`workspace_band` results."""

    def __init__(self, max_entries=MAX_ENTRIES, max_bytes=MAX_BYTES):
        self.max_entries, self.max_bytes = int(max_entries), int(max_bytes)
        self.enabled = True
        self.hits = self.misses = 0
        self._entries = OrderedDict()     # key -> (reference, bounds, nbytes)
        self._bytes = 0
        self._lock = threading.Lock()

    def _after_fork(self):
        self._lock = threading.Lock()

    def __len__(self):
        return len(self._entries)

    @property
    def nbytes(self):
        return self._bytes

    def clear(self):
        with self._lock:
            self._entries.clear()
            self._bytes = 0
            self.hits = self.misses = 0

    def get(self, key):
        """Copies of the cached ``(reference, bounds)`` of ``key``, or ``None``."""
        if key is None or not self.enabled:
            return None
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                self.misses += 1
                return None
            self._entries.move_to_end(key)
            self.hits += 1
        return entry[0].copy(), _copy(entry[1])

    def put(self, key, reference, bounds):
        """Keep copies of ``reference`` and ``bounds`` under ``key`` (not if they alone exceed
        the byte bound), dropping the least recently used entries beyond the bounds."""
        if key is None or not self.enabled:
            return
        size = _nbytes(reference, bounds)
        if size > self.max_bytes or self.max_entries <= 0:
            return
        entry = (np.array(reference, copy=True), _copy(bounds), size)
        with self._lock:
            old = self._entries.pop(key, None)
            if old is not None:
                self._bytes -= old[2]
            self._entries[key] = entry
            self._bytes += size
            while len(self._entries) > self.max_entries or self._bytes > self.max_bytes:
                _, dropped = self._entries.popitem(last=False)
                self._bytes -= dropped[2]


SETUP_CACHE = SetupCache()
if hasattr(os, 'register_at_fork'):
    os.register_at_fork(after_in_child=SETUP_CACHE._after_fork)


def workspace_band(robot, samples, reference, check=None, cache=SETUP_CACHE):
    """``(reference, bounds)``: :func:`check_workspace` (the reference moved to a feasible
    ``phi`` where it is not) and :func:`phi_bounds` around it, from ``cache`` when the same
    robot, poses and reference were scanned before in this process. Errors are not cached."""
    key = band_key(robot, samples, reference, **SCAN) if cache is not None else None
    found = cache.get(key) if cache is not None else None
    if found is not None:
        return found
    moved = check_workspace(robot, samples, reference, check=check)
    bounds = phi_bounds(robot, samples, moved, check=check, **SCAN)
    if cache is not None:
        cache.put(key, moved, bounds)
    return moved, bounds
