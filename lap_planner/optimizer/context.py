"""What one plan knows before and while it iterates: the grid, the phi band, the boundary
conditions, the collocation points, the compiled problems in use and the iteration log.

A :class:`PlanContext` is complete once made (band, ``phi0``, ``phi_end`` included) and
changes only through its own methods (:meth:`add_subpoints`, :meth:`record`, ...).
"""
import time

import numpy as np

from ..contours import MotionSamples
from ..errors import ConfigError
from .boundary import DEFAULT_MODES, Boundary
from .cancellation import PlanCancelled
from .formulations import collocation_maps, subpoints
from .pool import POOL
from .results import Iteration
from .setup_cache import workspace_band

BAND_MARGIN = 0.005   # rad kept from the edges of the phi band


class PlanContext:
    """The fixed data of a plan and its mutable progress (problems, sub-points, log)."""

    def __init__(self, robot, contour, options, progress=None, cancel=None, boundary=None):
        self.problems = {}
        self.robot, self.contour, self.options = robot, contour, options
        self.progress, self.cancel = progress or (lambda it: None), cancel or (lambda: False)
        self.cancel_given = cancel is not None      # else no solver callbacks
        self.boundary = Boundary() if boundary is None else boundary
        if not isinstance(self.boundary, Boundary):
            raise ConfigError('boundary', f'must be a Boundary, got {type(boundary).__name__}')
        self.samples = contour.grid(options.segments, robot.config.tool_length)
        self.n = len(self.samples)
        self.h = contour.duration / options.segments
        self.cutting = cutting_mask(contour, self.samples.t)
        if self.cutting is not None and not self.cutting.any() and options.problem != 'margin':
            raise ConfigError('cutting_mask', f'no cutting point on the grid: '
                              f'{options.problem} has no force to maximise')
        self.first_cut = 0 if self.cutting is None else int(np.argmax(self.cutting))
        self.midpoints = options.method == 'default'
        self.log = []
        self.start = time.perf_counter()
        self.check_cancel()
        self._set_subpoints(None)
        self._boundary_values()
        self.band = self._band()

    def _boundary_values(self):
        """The phi band on the grid, ``phi0`` and ``phi_end`` (boundary, options or the
        reference: a closed contour returns the platform to its start pose, so phi winds like
        the reference)."""
        robot, samples, bc = self.robot, self.samples, self.boundary
        # the workspace check and band scan are kept across plans (SETUP_CACHE)
        reference, self.bounds = workspace_band(
            robot, samples, self.contour.reference_phi(samples.t, robot.home_rotation())[0],
            check=self.check_cancel)
        self.reference = reference
        if bc.phi0 is not None:
            self.phi0 = bc.phi0
        else:
            self.phi0 = reference[0] if self.options.phi0 is None else float(self.options.phi0)
        if bc.phi_end is not None:
            self.phi_end = bc.phi_end
        elif self.contour.is_closed(robot.config.tool_length):
            self.phi_end = self.phi0 + reference[-1] - reference[0]
        else:
            self.phi_end = None
        self._check_in_band('boundary.phi0' if bc.phi0 is not None else 'phi0', self.phi0, 0)
        if bc.phi_end is not None:
            self._check_in_band('boundary.phi_end', bc.phi_end, -1)

    def _check_in_band(self, field, value, index):
        lo, hi = self.bounds.lower[index], self.bounds.upper[index]
        if not lo < value < hi:
            raise ConfigError(field, f'{value:.4f} rad is outside the feasible band '
                              f'[{lo:.4f}, {hi:.4f}] at t = {self.samples.t[index]:.4g} s')

    def _band(self):
        """The phi band the LP/QP sees at its collocation points: the grid's, linearly
        interpolated to the sub-points, shrunk by ``BAND_MARGIN`` (the limits bend between
        points; the dense verification checks the exact ones)."""
        lo, hi = self.bounds.lower, self.bounds.upper
        if self.midpoints:
            j, a = self.sub_seg, self.sub_frac
            lo = np.concatenate([lo, (1 - a) * lo[j] + a * lo[j + 1]])
            hi = np.concatenate([hi, (1 - a) * hi[j] + a * hi[j + 1]])
        margin = np.minimum(BAND_MARGIN, 0.25 * (hi - lo))
        lo, hi = lo + margin, hi - margin
        # a fixed phi(0) / phi(T) inside the band but within the margin stays feasible
        lo[0], hi[0] = min(lo[0], self.phi0), max(hi[0], self.phi0)
        if self.phi_end is not None:
            lo[self.n - 1] = min(lo[self.n - 1], self.phi_end)
            hi[self.n - 1] = max(hi[self.n - 1], self.phi_end)
        return lo, hi

    def _set_subpoints(self, extra):
        """Collocate at the midpoints and at ``extra = (segment, fraction)`` points too."""
        self.extra = extra
        self.release()
        self.points = self.samples
        if self.midpoints:
            self.sub_seg, self.sub_frac = subpoints(self.n, extra)
            t = self.samples.t[self.sub_seg] + self.sub_frac * self.h
            self.points = MotionSamples.concatenate(
                [self.samples, self.contour.sample(t, self.robot.config.tool_length)])
            self.point_maps = collocation_maps(self.n, self.h, True, False, extra)

    def add_subpoints(self, new):
        """Collocate at the sub-points ``new`` ([(segment, fraction)]) too: new problems,
        a new band."""
        old = list(zip(*self.extra)) if self.extra is not None else []
        seg, frac = zip(*(old + list(new)))
        self._set_subpoints((np.array(seg), np.array(frac)))
        self.band = self._band()

    def grid_point(self, row):
        """The grid point at or just before collocation point ``row`` (grid points first,
        then the sub-points in :func:`formulations.subpoints` order)."""
        return row if row < self.n else int(self.sub_seg[row - self.n])

    def problem(self, stage):
        """The compiled LP/QP of ``stage`` for this plan (from the pool)."""
        if stage.name not in self.problems:
            paper = self.options.method == 'paper'
            # structure beyond the paper's only where asked for: the pool keys (and so the
            # compiled problems) of plans without a boundary or a cutting mask are unchanged
            more = {}
            modes = self.boundary.modes()
            if modes != DEFAULT_MODES:
                more['boundary'] = tuple(sorted(modes.items()))
            if self.cutting is not None and stage.chooses_force:
                more['masked'] = True
            self.problems[stage.name] = POOL.acquire(
                self.n, self.h, self.options.scheme, stage.name, condensed=paper,
                trust_region=True, step_penalty=not paper and stage.step_penalty,
                force_rate=self.options.force_rate if stage.force_rate else None,
                midpoints=self.midpoints, closed=self.phi_end is not None, extra=self.extra,
                **more)
        return self.problems[stage.name]

    def release(self):
        """Return the problems to the pool (end of the plan, or new collocation points);
        one whose compilation was abandoned on cancel is dropped (a worker still has it)."""
        for problem in self.problems.values():
            if not getattr(problem.problem, 'abandoned', False):
                POOL.release(problem)
        self.problems = {}

    def on_cutting(self, f):
        """The force ``f`` (scalar or (n,)) on the cutting grid points, 0 elsewhere."""
        if self.cutting is None:
            return f
        return np.where(self.cutting, f, 0.0)

    def level(self, f):
        """P2's constant force of a grid force ``f``: its value at the first cutting point."""
        return float(f[0] if self.cutting is None else f[self.first_cut])

    def min_force(self, f):
        """The smallest force on the cutting points."""
        return float(np.min(f if self.cutting is None else f[self.cutting]))

    def given_force(self, t=None):
        """The margin problem's force on the grid (``t`` None) or at times ``t``; 0 where the
        contour does not cut."""
        on_grid = t is None
        t = self.samples.t if on_grid else t
        if self.options.force is not None:
            f = np.full(len(t), float(self.options.force))
        elif self.contour.force_profile is not None:
            f = np.asarray(self.contour.force_profile(t), dtype=float)
        else:
            raise ConfigError('force', 'the margin problem needs a force (option or contour '
                              'file)')
        return self.on_cutting(f) if on_grid else mask_force(self.contour, t, f)

    def check_cancel(self):
        """Raise :class:`PlanCancelled` if the caller's ``cancel()`` says so."""
        if self.cancel():
            raise PlanCancelled('planning cancelled')

    def record(self, **kw):
        it = Iteration(index=len(self.log) + 1, seconds=time.perf_counter() - self.start, **kw)
        self.log.append(it)
        self.progress(it)
        return it


def cutting_mask(contour, t):
    """The contour's ``cutting_mask(t)`` (bool, (N,)), or ``None`` where it has none or it
    is all true (then the plan is the one of a contour without a mask)."""
    fn = getattr(contour, 'cutting_mask', None)
    if fn is None:
        return None
    mask = np.asarray(fn(t))
    if mask.shape != np.shape(t) or mask.dtype != bool:
        raise ConfigError('cutting_mask', f'must give one bool per instant, got '
                          f'{mask.dtype} of shape {mask.shape} for {np.size(t)} instants')
    return None if mask.all() else mask


def mask_force(contour, t, f):
    """``f`` at times ``t`` with 0 where the contour does not cut."""
    fn = getattr(contour, 'cutting_mask', None)
    return f if fn is None else np.where(np.asarray(fn(t), dtype=bool), f, 0.0)
