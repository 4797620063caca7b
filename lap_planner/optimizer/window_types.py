"""Types of windowed planning: the windows, their results, the program result, and the
contour a window sees (a time slice of the program on the program's own phi branch)."""
import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from ..constraints.phi_bounds import PhiBounds
from ..contours.base import Contour, MotionSamples
from ..verification import Verification
from .results import PlanResult
from .results import GridSeries


@dataclass
class WindowSpec:
    """One window: its grid range on the program's grid (``start .. stop`` points) and, for
    the core pass, its boundary states."""

    index: int
    stage: str              # 'band' (the band pass: its grid's phi band) | 'overlap' | 'core'
    start: int              # first grid point (program grid index)
    stop: int               # last grid point
    h: float
    boundary: dict = None   # Boundary fields (core pass)
    force: float = None     # the given force (P2's agreed f* in the core pass)
    refine: int = 1         # grid points per program grid step (a core that failed its
    #                         dense check between grid points is planned again finer)
    counted: tuple = None   # (first, last) program grid points where P2's force counts in
    #                         the overlapping pass (None: the whole window)
    band: 'WindowBand' = None   # the window's phi band, from the band pass

    @property
    def t0(self):
        return self.start * self.h

    @property
    def t1(self):
        return self.stop * self.h


@dataclass
class WindowResult(GridSeries):
    """What a worker sends back: a plan's grid values (program time) and verdict, no
    callables (picklable)."""

    index: int
    stage: str
    t0: float
    t1: float
    success: bool = False
    converged: bool = False
    error: str = ''
    initial_phi: np.ndarray = None
    initial_f_max: np.ndarray = None
    f_const: float = None
    margin: float = None
    objective: float = None
    verification: Verification = None
    work: dict = None
    iterations: list = field(default_factory=list)
    refined_points: int = 0
    solve_time_s: float = 0.0
    explanation: dict = None
    lines: tuple = None     # (first, last) program lines in the window (part programs)
    band: 'WindowBand' = None   # the band pass: the phi band of the window's grid

    def describe(self):
        """``window 3 (core pass) [20.00, 34.00] s, lines 120-245``: how failures name a
        window (program time, and the program's lines)."""
        text = f'window {self.index} ({self.stage} pass) [{self.t0:.2f}, {self.t1:.2f}] s'
        return text + (f', lines {self.lines[0]}-{self.lines[1]}' if self.lines else '')

    def proposes(self):
        """Whether an overlapping window gives the core pass its force and joint states: it
        converged (a failed coarse dense check does not matter: the cores are verified)."""
        return self.phi is not None and self.converged and (
            self.success or self.error.startswith('verification'))

    def verdict(self):
        """One word for progress lines: ``ok``, ``proposed`` (an overlapping window that
        converged but failed its coarse check: its core is planned again and verified) or
        ``failed``."""
        if self.success:
            return 'ok'
        return 'proposed' if self.stage == 'overlap' and self.proposes() else 'failed'

    def summary(self):
        v = self.verification
        return {'index': self.index, 'stage': self.stage, 't0': self.t0, 't1': self.t1,
                'success': self.success, 'error': self.error, 'f_const': self.f_const,
                'margin': self.margin, 'objective': self.objective,
                'iterations': len(self.iterations), 'solve_time_s': self.solve_time_s,
                'max_violation_fraction': None if v is None else v.dense.fraction}


@dataclass
class WindowBand:
    """A window's phi band scan on its grid (:func:`.setup_cache.workspace_band`): the
    reference it scanned around, that reference moved into the workspace, and the band.

    The scan is pointwise (each grid point's interval depends only on its pose and its
    reference), so a program's grid points are scanned once, core by core (the band pass),
    and every window of both passes takes its part instead of scanning it again."""

    reference: np.ndarray
    moved: np.ndarray
    bounds: PhiBounds

    @staticmethod
    def join(parts):
        """One band of consecutive windows' bands, each part's first point the previous
        one's last (taken from the later part)."""
        def cat(get):
            return np.concatenate([get(p)[:-1] for p in parts[:-1]] + [get(parts[-1])])
        return WindowBand(cat(lambda p: p.reference), cat(lambda p: p.moved), PhiBounds(
            *(cat(lambda p, k=k: getattr(p.bounds, k)) for k in
              ('lower', 'upper', 'lower_limit', 'upper_limit'))))

    def part(self, first, last):
        """The band on grid points ``first .. last`` (inclusive) of this window."""
        cut = slice(first, last + 1)
        b = self.bounds
        return WindowBand(self.reference[cut].copy(), self.moved[cut].copy(),
                          PhiBounds(lower=b.lower[cut].copy(), upper=b.upper[cut].copy(),
                                    lower_limit=b.lower_limit[cut].copy(),
                                    upper_limit=b.upper_limit[cut].copy()))


@dataclass
class ProgramProgress:
    """Progress of a windowed plan, after every finished window."""

    stage: str              # 'overlap' | 'core'
    done: int               # windows finished (both passes)
    total: int              # windows to plan (both passes; grows on a P2 retry)
    elapsed_s: float
    eta_s: float            # estimated time left, s (None before the first window)
    window: WindowResult    # the window just finished

    @property
    def fraction(self):
        return self.done / self.total if self.total else 1.0

    def as_dict(self):
        return {'stage': self.stage, 'done': self.done, 'total': self.total,
                'elapsed_s': self.elapsed_s, 'eta_s': self.eta_s,
                'window': self.window.index, 'window_t0': self.window.t0,
                'window_t1': self.window.t1, 'window_ok': self.window.success,
                'window_error': self.window.error}


@dataclass
class ProgramResult(PlanResult):
    """A windowed plan: a :class:`PlanResult` over the whole program (grid series, the
    stitched C2 ``phi(t)``, the verification of all cores) plus the windows' own results."""

    windows: list = field(default_factory=list)      # the core pass, in time order
    first_pass: list = field(default_factory=list)   # the overlapping pass
    probes: list = field(default_factory=list)       # P2 cores asked for their force
    window_seconds: float = None
    overlap_seconds: float = None
    workers: int = 1
    cancelled: bool = False
    joint_mismatch: float = None   # max |difference| of the windows' states at the joints
    # windows whose result a later pass superseded: {index, stage, t0, t1, lines, reason,
    # replanned} (why it was planned again, and how)
    replanned: list = field(default_factory=list)

    def supersede(self, windows, why):
        """Record ``windows`` (those with an error) as planned again, ``why``."""
        self.replanned += [dict(_window_row(w), replanned=why) for w in windows if w.error]

    def summary(self):
        out = super().summary()
        # the failures that stand: the last pass's (the first pass's if no core ran)
        final = self.windows if self.windows else self.first_pass
        failed = [w for w in final if w.error] + (
            [p for p in self.probes if p.error] if not self.success else [])
        cores = len(self.windows or self.first_pass)          # one window per core per pass
        out.update({'segments': (len(self.t) - 1 if self.t is not None    # the program's grid
                                 else cores * self.options.window_segments),
                    'window_segments': self.options.window_segments,
                    'windowed': True, 'windows': len(self.windows),
                    'window_s': self.window_seconds, 'overlap_s': self.overlap_seconds,
                    'workers': self.workers, 'cancelled': self.cancelled,
                    'joint_mismatch': self.joint_mismatch,
                    'failed_windows': [_window_row(w) for w in failed],
                    'replanned_windows': list(self.replanned)})
        return out

    def to_json(self):
        out = super().to_json()
        out['window_results'] = [w.summary() for w in self.first_pass + self.probes
                                 + self.windows]
        return out


def _window_row(w):
    return {'index': w.index, 'stage': w.stage, 't0': w.t0, 't1': w.t1,
            'lines': None if w.lines is None else list(w.lines), 'reason': w.error}


class WindowContour(Contour):
    """The part ``[t0, t0 + duration]`` of ``parent``, in its own time (0 at ``t0``).

    The reference ``phi`` is the parent's, on the program's continuous branch: ``branch`` is
    the parent's unwrapped reference at ``t0`` (adjacent windows agree on it to 2 pi).

    A window's plan samples the same instants again and again (its grid for the set-up and
    the reference, the dense check's instants in every refinement round and the final
    verification), and a program's samples are spline evaluations over the whole program:
    :meth:`sample` keeps its last ``SAMPLE_MEMO`` answers (at most ``SAMPLE_MEMO_BYTES``)
    and answers a repeated request with a copy."""

    SAMPLE_MEMO = 16
    SAMPLE_MEMO_BYTES = 16 * 2**20     # a 20 s core's 1 kHz check: about 5 MB

    def __init__(self, parent, t0, duration, branch=None):
        self.parent, self.t0, self.duration = parent, float(t0), float(duration)
        self.branch = branch
        self._memo = OrderedDict()      # (tool length, instants' digest) -> (samples, bytes)
        if parent.force_profile is not None:
            self.force_profile = lambda t: parent.force_profile(np.asarray(t) + self.t0)
        if hasattr(parent, 'cutting_mask'):
            self.cutting_mask = lambda t: parent.cutting_mask(np.asarray(t) + self.t0)
        if hasattr(parent, 'cutting_switches'):
            self.cutting_switches = lambda: np.asarray(parent.cutting_switches()) - self.t0

    def sample(self, t, tool_length):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        key = (float(tool_length), t.shape,
               hashlib.blake2b(np.ascontiguousarray(t).tobytes(), digest_size=16).digest())
        found = self._memo.get(key)
        if found is None:
            s = self.parent.sample(t + self.t0, tool_length)
            found = (s, sum(getattr(s, k).nbytes for k in s.__dataclass_fields__
                            if getattr(s, k) is not None))
            self._memo[key] = found
            while len(self._memo) > self.SAMPLE_MEMO or sum(
                    b for _, b in self._memo.values()) > self.SAMPLE_MEMO_BYTES:
                self._memo.popitem(last=False)
        else:
            self._memo.move_to_end(key)
        s = found[0]
        return MotionSamples(t.copy(), *(None if getattr(s, k) is None else getattr(s, k).copy()
                                         for k in list(s.__dataclass_fields__)[1:]))

    def reference_phi(self, t, home=None):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if _own_reference(self.parent):
            return self.parent.reference_phi(t + self.t0, home)
        phi, pd, pdd = super().reference_phi(t, home)
        if self.branch is not None:
            start = super().reference_phi(np.array([0.0]), home)[0][0]
            phi = phi + 2.0 * np.pi * np.round((self.branch - start) / (2.0 * np.pi))
        return phi, pd, pdd

    def is_closed(self, tool_length, tol=1e-6):
        return False


def _own_reference(contour):
    return type(contour).reference_phi is not Contour.reference_phi


def reference_branch(contour, times, home, rate=20.0):
    """The parent's reference ``phi`` unwrapped along the whole program at ``times``: each
    window's reference is put on this branch (its own unwrapping starts in (-pi, pi])."""
    if _own_reference(contour):
        return contour.reference_phi(np.asarray(times, float), home)[0]
    n = max(2, int(math.ceil(contour.duration * rate)) + 1)
    fine = np.linspace(0.0, contour.duration, n)
    raw = np.concatenate([contour._home_angle(chunk, home)[0]
                          for chunk in np.array_split(fine, max(1, n // 20000))])
    return np.interp(times, fine, np.unwrap(raw))


def _cuts(contour, t):
    """Whether ``contour`` cuts at any of the times ``t``."""
    mask = getattr(contour, 'cutting_mask', None)
    return True if mask is None else bool(np.any(mask(t)))
