r"""Bounds on the redundant rotation (Eq. 27) from the kinematic limits (docs/method.md §5).

.. math::  \varphi_l(t) \le \varphi(t) \le \varphi_u(t)

At each grid time the limits (:mod:`.kinematic_limits`) are scanned over ``phi`` around a
reference trajectory and the connected feasible interval holding the reference is kept; its
ends are refined by bisection. :func:`check_workspace` moves a reference that violates them
to the nearest feasible ``phi``, where there is one.
"""
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, KinematicsError
from ..robots.base import platform_orientation
from .kinematic_limits import kinematic_check

# poses evaluated per vectorised call of the scans: bounds their memory and the time between
# two polls of the caller's cancel check (bench/cancel_latency.py; 2000 was not slower than
# 8000 or one call for the band scan at m = 3000)
POSES = 2000
# poses per pass of the band scan at least (bench/bench_verify.py --baseline: passes of a
# few hundred poses cost more in call overhead than the offsets scanned beyond a limit)
SCAN_POSES = 800


@dataclass
class PhiBounds:
    """Feasible band of ``phi`` on the grid: ``lower``/``upper`` (N,) rad, and which limit
    ends the band at each side (``lower_limit``/``upper_limit``, names from ``LIMITS``, or
    ``'span'`` where the scan found no limit within the scanned span)."""

    lower: np.ndarray
    upper: np.ndarray
    lower_limit: np.ndarray
    upper_limit: np.ndarray

    def contains(self, phi, tol=0.0):
        return np.all((phi >= self.lower - tol) & (phi <= self.upper + tol))


class InfeasibleReference(KinematicsError):
    """The reference trajectory itself violates a kinematic limit (carries where and which);
    a :class:`LapPlannerError`, so the CLI and the node answer it as a user's error."""

    def __init__(self, index, limit):
        self.index, self.limit = index, limit
        super().__init__(f'{limit} limit violated at grid point {index}')


def _poses_feasible(robot, P, R0, phi):
    """:func:`.kinematic_limits.kinematically_feasible` from the poses' ``P`` and ``R0`` alone
    (the scan needs nothing else of the samples: no copies of their velocities and
    accelerations). The scans call it through this module's name (benchmarks and tests put
    the plain check there)."""
    R = platform_orientation(R0, phi)
    return kinematic_check(robot, P, R, robot.geometry(P, R))


def _feasible(robot, samples, phi, rows=None, check=None):
    """:func:`.kinematic_limits.kinematically_feasible` at ``phi`` for the points ``rows`` of
    ``samples`` (all if None), ``POSES`` at a time, with ``check()`` (raises to cancel)
    between the pieces."""
    n = len(samples) if rows is None else len(rows)
    P, R0 = samples.P, samples.R0
    if n <= POSES and check is None:
        if rows is None:
            return _poses_feasible(robot, P, R0, phi)
        return _poses_feasible(robot, P[rows], R0[rows], phi)
    oks, whys = [], []
    for i in range(0, n, POSES):
        if check is not None:
            check()
        idx = np.arange(i, min(n, i + POSES)) if rows is None else rows[i:i + POSES]
        ok, why = _poses_feasible(robot, P[idx], R0[idx], phi[i:i + POSES])
        oks.append(ok)
        whys.append(why)
    return np.concatenate(oks), np.concatenate(whys)


def _first_infeasible(robot, samples, reference, offsets, chunk, check=None):
    """Index of the first infeasible ``reference + offsets[i]`` per point (``len(offsets)``
    where none is) and the limit that fails there. Scans ``chunk`` offsets at a time and only
    the points still feasible so far: bands narrower than the span cost less."""
    n, k = len(samples), len(offsets)
    first = np.full(n, k)
    why_first = np.full(n, '', dtype=object)
    todo = np.arange(n)
    start = 0
    while start < k and len(todo):
        # at least SCAN_POSES poses per pass: with few points left (a coarse grid, the last
        # points of a wide band) more offsets per pass, fewer passes
        c = min(k - start, max(chunk, -(-SCAN_POSES // len(todo))))
        offs = offsets[start:start + c]
        # offset by offset, the points in order: neighbouring poses are close, so the
        # bounded check's anchors (kinematic_check) decide most of them
        rows = np.tile(todo, c)
        ok, why = _feasible(robot, samples, (offs[:, None] + reference[None, todo]).ravel(),
                            rows, check)
        hit = ~ok.reshape(c, len(todo)).T
        found = hit.any(axis=1)
        j = np.argmax(hit, axis=1)
        done = todo[found]
        first[done] = start + j[found]
        why_first[done] = why.reshape(c, len(todo)).T[found, j[found]]
        todo = todo[~found]
        start += c
    return first, why_first.astype(str)


def phi_bounds(robot, samples, reference, span=np.pi, step=0.05, refine=10, chunk=4,
               check=None):
    """The connected feasible interval of ``phi`` around ``reference`` (N,) at every point.

    Parameters
    ----------
    robot : Robot
    samples : MotionSamples, N points
    reference : array_like, shape (N,)
        A trajectory inside the band (e.g. the initial guess); raises
        :class:`InfeasibleReference` where it is not.
    span : float
        Half-width of the scan around the reference, rad.
    step : float
        Scan resolution, rad; the edges are then bisected ``refine`` times.
    chunk : int
        Offsets scanned per vectorised pass (points that have hit a limit drop out; a
        point scans at most ``chunk - 1`` offsets beyond its limit: 4 was 5-12 % faster
        than 8 at m = 200 and 1000, the same band).
    check : callable, optional
        Called between pieces of the scan (at most ``POSES`` poses each); raises to cancel.
    """
    reference = np.asarray(reference, dtype=float)
    ok0, why0 = _feasible(robot, samples, reference, check=check)
    if not np.all(ok0):
        bad = int(np.argmin(ok0))
        raise InfeasibleReference(bad, str(why0[bad]))
    offsets = np.arange(step, span + 0.5 * step, step)
    k = len(offsets)
    result = {}
    for sign, name in ((-1.0, 'lower'), (1.0, 'upper')):
        first, why_first = _first_infeasible(robot, samples, reference, sign * offsets, chunk,
                                             check)
        any_hit = first < k
        first = np.minimum(first, k - 1)
        inside = np.where(first > 0, offsets[np.maximum(first - 1, 0)], 0.0)
        outside = np.where(any_hit, offsets[first], offsets[-1])
        limit = np.where(any_hit, why_first, 'span')
        hits = np.flatnonzero(any_hit)      # where the scan found no limit, the span ends it
        for _ in range(refine if len(hits) else 0):
            mid = 0.5 * (inside + outside)
            good = np.ones(len(mid), dtype=bool)
            good[hits] = _feasible(robot, samples, reference[hits] + sign * mid[hits], hits,
                                   check)[0]
            inside = np.where(good, mid, inside)
            outside = np.where(good, outside, mid)
        result[name] = (reference + sign * inside, limit)
    return PhiBounds(lower=result['lower'][0], upper=result['upper'][0],
                     lower_limit=result['lower'][1], upper_limit=result['upper'][1])


def check_workspace(robot, samples, reference, check=None):
    """Raise :class:`ConfigError` ('contour') where no ``phi`` at all meets the limits.

    Where the reference is infeasible but another ``phi`` works, the feasible ``phi`` closest
    to the reference is returned in place of it, so a planner can start from there.
    """
    reference = np.array(reference, dtype=float)
    ok, why = _feasible(robot, samples, reference, check=check)
    if np.all(ok):
        return reference
    bad = np.flatnonzero(~ok)
    offsets = np.linspace(-np.pi, np.pi, 181)
    trial = (reference[bad, None] + offsets[None, :]).ravel()
    good, _ = _feasible(robot, samples, trial, np.repeat(bad, len(offsets)), check)
    good = good.reshape(len(bad), len(offsets))
    if not np.all(good.any(axis=1)):
        i = bad[int(np.argmin(good.any(axis=1)))]
        raise ConfigError('contour', f'outside the workspace at t = {samples.t[i]:.3f} s: no '
                          f'rotation about the spindle axis meets the limits (at the reference '
                          f'the {why[i]} limit fails; P = {np.round(samples.P[i], 4).tolist()} m)')
    best = np.argmin(np.where(good, np.abs(offsets), np.inf), axis=1)
    reference[bad] += offsets[best]
    return reference
