"""What one plan knows before and while it iterates: the grid, the phi band, the boundary
conditions, the collocation points, the compiled problems in use and the iteration log.

A :class:`PlanContext` is complete once made (band, ``phi0``, ``phi_end`` included) and
changes only through its own methods (:meth:`add_subpoints`, :meth:`record`, ...).
"""
import time
from dataclasses import dataclass

import numpy as np

from ..constraints.phi_bounds import PhiBounds
from ..contours.base import MotionSamples
from ..errors import ConfigError
from .boundary import DEFAULT_MODES, Boundary
from .cancellation import PlanCancelled
from .collocation import collocation_maps, step_weights, subpoints
from .pool import POOL
from .results import Iteration
from .settings import DEFAULT, OptimizerSettings
from .setup_cache import workspace_band

BAND_MARGIN = 0.005   # rad kept from the edges of the phi band
# sub-points this share of a segment before and after every cut / rapid switch inside a
# segment: the LP/QP sees the force on both sides of the step (the motion is the same there)
SWITCH_OFFSET = 1e-4
SWITCH_BISECTIONS = 48   # locating a switch between two grid points of a contour's mask
# rad: a seed's band is used where its reference and the plan's agree this well
SEED_REFERENCE_TOL = 1e-12


@dataclass(frozen=True)
class Seed:
    """Set-up a plan is given instead of making it (a windowed plan's, from its band pass).
    ``band``: ``(reference, moved, bounds)`` on the plan's grid, as
    :func:`.setup_cache.workspace_band` gives them (the scan is pointwise: a program's grid
    points are scanned once), used where the plan's own reference is that reference to
    ``SEED_REFERENCE_TOL`` (else the plan scans its own)."""

    band: tuple = None


class PlanContext:
    """The fixed data of a plan and its mutable progress (problems, sub-points, log)."""

    def __init__(self, robot, contour, options, progress=None, cancel=None, boundary=None,
                 settings=None, seed=None):
        self.problems = {}
        self.settings = DEFAULT if settings is None else settings
        if not isinstance(self.settings, OptimizerSettings):
            raise ConfigError('settings', 'must be an OptimizerSettings, got '
                              f'{type(settings).__name__}')
        # what the plan's LP/QP solves did (one dict per solve, one per screened solve) and
        # how often it evaluated its model
        self.solves, self.screens = [], []
        self.condensed_maps = None    # the second-order correction's maps (iteration.py)
        self.evaluations = {'exact': 0, 'linearise': 0}
        self.robot, self.contour, self.options = robot, contour, options
        self.progress, self.cancel = progress or (lambda it: None), cancel or (lambda: False)
        self.cancel_given = cancel is not None      # else no solver callbacks
        self.seed = Seed() if seed is None else seed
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
        switches = None
        if self.cutting is not None and self.midpoints:
            switches = switch_subpoints(contour, self.samples.t, self.h)
        self.switch_points = 0 if switches is None else len(switches[0])
        self._set_subpoints(switches if self.switch_points else None)
        self._boundary_values()
        self.band = self._band()

    def _boundary_values(self):
        """The phi band on the grid, ``phi0`` and ``phi_end`` (boundary, options or the
        reference: a closed contour returns the platform to its start pose, so phi winds like
        the reference)."""
        robot, samples, bc = self.robot, self.samples, self.boundary
        reference, self.bounds = self._workspace_band(
            self.contour.reference_phi(samples.t, robot.home_rotation())[0])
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

    def _workspace_band(self, reference):
        """The seed's band where it was scanned around ``reference``, else the workspace
        check and band scan (kept across plans: SETUP_CACHE)."""
        band = self.seed.band
        if band is not None and band[0].shape == reference.shape and np.max(
                np.abs(band[0] - reference)) <= SEED_REFERENCE_TOL:
            b = band[2]
            return band[1].copy(), PhiBounds(b.lower.copy(), b.upper.copy(),
                                             b.lower_limit.copy(), b.upper_limit.copy())
        return workspace_band(self.robot, self.samples, reference, check=self.check_cancel)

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
        self.point_cutting = self._given_rows = None
        if self.midpoints:
            self.sub_seg, self.sub_frac = subpoints(self.n, extra)
            t = self.samples.t[self.sub_seg] + self.sub_frac * self.h
            self.points = MotionSamples.concatenate(
                [self.samples, self.contour.sample(t, self.robot.config.tool_length)])
            if self.cutting is not None:
                # the mask at every distinct collocation point: the row force is a step
                self.point_cutting = np.concatenate(
                    [self.cutting, np.asarray(self.contour.cutting_mask(t), dtype=bool)])
            self.point_maps = collocation_maps(self.n, self.h, True, False, extra,
                                               cutting=self.point_cutting)

    def add_subpoints(self, new):
        """Collocate at the sub-points ``new`` ([(segment, fraction)]) too: new problems,
        a new band."""
        old = list(zip(*self.extra)) if self.extra is not None else []
        seg, frac = zip(*(old + list(new)))
        self._set_subpoints((np.array(seg), np.array(frac)))
        self.band = self._band()

    def grid_point(self, row):
        """The grid point at or just before collocation point ``row`` (grid points first,
        then the sub-points in :func:`.collocation.subpoints` order)."""
        return row if row < self.n else int(self.sub_seg[row - self.n])

    def problem(self, stage):
        """The LP/QP of ``stage`` for this plan (from the pool): the direct sparse problem
        for the default method, the cvxpy formulation for the paper's (and for the default
        method's where ``settings.formulation`` asks for it)."""
        if stage.name not in self.problems:
            paper = self.options.method == 'paper'
            form = self.settings.formulation
            direct = not paper and form.direct
            # structure beyond the paper's only where asked for: the pool keys (and so the
            # compiled problems) of plans without a boundary or a cutting mask are unchanged
            more = {}
            modes = self.boundary.modes()
            if modes != DEFAULT_MODES:
                more['boundary'] = tuple(sorted(modes.items()))
            if self.cutting is not None and stage.chooses_force:
                more['masked'] = True
                if self.point_cutting is not None:
                    more['cutting'] = self.point_cutting
            if direct and form.g_variables:
                more['g_variables'] = True
            self.problems[stage.name] = POOL.acquire(
                self.n, self.h, self.options.scheme, stage.name, direct=direct,
                condensed=paper, trust_region=True,
                step_penalty=not paper and stage.step_penalty,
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
        """The smallest force on the cutting points; NaN where no point cuts (a stretch
        with the spindle off has no cutting force to report)."""
        on = f if self.cutting is None else f[self.cutting]
        return float(np.min(on)) if len(on) else float('nan')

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

    def given_rows(self):
        """The given force at every distinct collocation point (the law at the point's
        time, 0 where it does not cut): the margin problem's row force."""
        if self._given_rows is None:
            self._given_rows = self.given_force(self.points.t)
        return self._given_rows

    def step_force(self, f):
        """``f(t)`` of a grid force ``f`` as the step the cutting force is
        (:class:`StepForce`); without a mask, ``f`` linear between grid points."""
        return StepForce(self.samples.t, f, self.cutting, self.contour)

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


class StepForce:
    """The cutting force at any instant of a grid force ``f``: 0 where the contour does not
    cut, else the grid force of the cutting ends of the instant's segment (linear between
    two, the one where one cuts, the nearest cutting grid point where neither does: see
    :func:`.collocation.step_weights`), so P2's constant level holds up to the very end of
    a cut. The same weights form the LP/QP's row force. Without a mask (``cutting`` None):
    ``f`` linear, masked by the contour (picklable, unlike a closure)."""

    def __init__(self, grid_t, f, cutting, contour):
        self.grid_t, self.f, self.cutting, self.contour = grid_t, np.asarray(f), cutting, contour

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        if self.cutting is None:
            return mask_force(self.contour, t, np.interp(t, self.grid_t, self.f))
        g = self.grid_t
        seg = np.clip(np.searchsorted(g, t, side='right') - 1, 0, len(g) - 2)
        frac = np.clip((t - g[seg]) / (g[seg + 1] - g[seg]), 0.0, 1.0)
        here = np.asarray(self.contour.cutting_mask(t), dtype=bool)
        rows, cols, w = step_weights(seg, frac, self.cutting, here)
        return np.bincount(rows, weights=w * self.f[cols], minlength=len(t))


def switch_times(contour, grid_t):
    """Instants inside ``(0, T)`` where cutting starts or stops: the contour's own
    ``cutting_switches()`` where it has them (exact), else found by bisection in every grid
    segment whose ends differ (a cut shorter than a segment is then missed)."""
    T = grid_t[-1]
    fn = getattr(contour, 'cutting_switches', None)
    if fn is not None:
        t = np.asarray(fn(), dtype=float)
        return t[(t > 0) & (t < T)]
    mask = np.asarray(contour.cutting_mask(grid_t), dtype=bool)
    j = np.flatnonzero(mask[1:] != mask[:-1])
    lo, hi, side = grid_t[j].copy(), grid_t[j + 1].copy(), mask[j]
    for _ in range(SWITCH_BISECTIONS if len(j) else 0):
        mid = 0.5 * (lo + hi)
        same = np.asarray(contour.cutting_mask(mid), dtype=bool) == side
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    return 0.5 * (lo + hi)


def switch_subpoints(contour, grid_t, h):
    """``(segment, fraction)`` sub-points ``SWITCH_OFFSET`` of a segment before and after
    every cut / rapid switch (:func:`switch_times`), those that fall inside a segment."""
    t = switch_times(contour, grid_t)
    d = SWITCH_OFFSET * h
    near = np.concatenate([t - d, t + d]) / h
    seg = np.clip(np.floor(near).astype(int), 0, len(grid_t) - 2)
    frac = near - seg
    keep = (frac > 1e-9) & (frac < 1.0 - 1e-9)
    pairs = sorted(set(zip(seg[keep].tolist(), frac[keep].tolist())))
    if not pairs:
        return np.zeros(0, dtype=int), np.zeros(0)
    seg, frac = zip(*pairs)
    return np.array(seg, dtype=int), np.array(frac, dtype=float)
