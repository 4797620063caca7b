"""Programs of any length: the plan decomposed in time windows, solved in parallel.

A part program runs for tens of minutes; one LP/QP over all of it would be far too large
(and a monolithic plan's memory grows with it). :func:`plan_program` plans it in two
parallel passes over windows of the time axis (docs/long_programs.md has the why):

1. **Overlapping pass.** The program is cut into ``K`` cores of equal length
   ``[c_k, c_{k+1}]``; window ``k`` is its core extended by ``overlap`` on both sides and is
   planned with the requested problem, its ends free (only the program's own start and end
   are at rest). For P2 each window finds the largest constant force it can carry, ``f_k``.
2. **Agreement.** The joint state at each ``c_k`` (``phi``, ``phi_dot``, ``phi_ddot``) is the
   mean of the two windows that overlap there; both saw ``overlap`` seconds beyond it, so the
   state no longer depends on their cut ends. P2's constant force is the program's bottleneck,
   ``f* = min_k f_k`` over the windows with cutting moves: no window can carry more at the
   same constant force, and every window can carry ``f*``.
3. **Core pass.** Every core is planned again with its joint states as boundary conditions
   at both ends (``optimizer.Boundary``), so ``phi``, ``phi_dot``, ``phi_ddot`` are continuous
   across joints (a grid point shared by both windows, equal to solver accuracy; the published
   values are the joint's exactly). P2's cores run at the agreed ``f*``: the given-force
   margin problem at ``f*`` (each core maximises its smallest actuator-force margin instead of
   P2's Eq. 45 distribution, which needs no new optimizer stage); should a core be unable to
   carry ``f*`` with its joint states, ``f*`` is lowered by ``RETRY_BACKOFF`` and the cores
   are planned again (at most ``RETRIES`` times).

Every core's plan is verified by the full nonlinear model at ``verify_rate`` (1 kHz) inside
its worker; the cores tile the program and the published trajectory is the cores' own
piecewise cubics, so the union is the whole program's verification, streamed one window at
a time (memory bounded by one window, not by the program).

Windows run in worker processes (``concurrent.futures.ProcessPoolExecutor``; the robot and
the contour are sent once per worker by the pool's initializer); ``workers = 1`` plans in the
calling process. ``progress`` receives a :class:`ProgramProgress` after every window (with an
estimated time left), ``cancel()`` is polled every ``POLL`` seconds and stops the workers
within one MAP iteration; a failed window is reported with its time range and reason.
"""
import inspect
import math
import multiprocessing
import os
import re
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace

import numpy as np

from ..contours import Contour, MotionSamples
from ..errors import ConfigError, LapPlannerError
from ..verification import Verification, Violation
from .discretisation import interpolate
from .map import PlanResult, plan
from .options import PlanOptions

try:                               # h4-optimizer's boundary conditions
    from .boundary import Boundary
except ImportError:                # pragma: no cover - until that branch is merged
    Boundary = None

THRESHOLD = 60.0        # s: `lap-planner plan` plans contours longer than this in windows
WINDOW_MIN, WINDOW_MAX = 5.0, 20.0   # s, the automatic core length's range
WINDOWS_PER_WORKER = 4  # automatic core length: at least this many windows per worker
OVERLAP = 2.0           # s, each window's overlap into its neighbours' cores (at least)
OVERLAP_SHARE = 0.2     # ... or this share of the core, whichever is longer
SEGMENTS_PER_WINDOW = 100   # default grid of a core when the options keep the default 200
RETRIES = 2
RETRY_BACKOFF = 1e-3    # P2: f* is lowered by this share below what a failed core can carry
# Hz: the overlapping pass only proposes joint states and P2's force (the cores are verified
# at options.verify_rate); its dense check was a third of a window's time at 1 kHz
OVERLAP_VERIFY_RATE = 100.0
POLL = 0.1              # s, how often the caller's cancel() is polled while windows run
MAX_WINDOWS = 100000


@dataclass
class WindowSpec:
    """One window: its grid range on the program's grid (``start .. stop`` points) and, for
    the core pass, its boundary states."""

    index: int
    stage: str              # 'overlap' | 'core'
    start: int              # first grid point (program grid index)
    stop: int               # last grid point
    h: float
    boundary: dict = None   # Boundary fields (core pass)
    force: float = None     # the given force (P2's agreed f* in the core pass)
    refine: int = 1         # grid points per program grid step (a core that failed its
    #                         dense check between grid points is planned again finer)

    @property
    def t0(self):
        return self.start * self.h

    @property
    def t1(self):
        return self.stop * self.h


@dataclass
class WindowResult:
    """What a worker sends back: a plan's grid values (program time) and verdict, no
    callables (picklable)."""

    index: int
    stage: str
    t0: float
    t1: float
    success: bool = False
    converged: bool = False
    error: str = ''
    t: np.ndarray = None
    phi: np.ndarray = None
    phi_dot: np.ndarray = None
    phi_ddot: np.ndarray = None
    f: np.ndarray = None
    tau: np.ndarray = None
    q: np.ndarray = None
    q_dot: np.ndarray = None
    tau_lower: np.ndarray = None
    tau_upper: np.ndarray = None
    phi_lower: np.ndarray = None
    phi_upper: np.ndarray = None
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

    def describe(self):
        """``window 3 [20.00, 34.00] s``: how failures name a window."""
        return f'window {self.index} ({self.stage} pass) [{self.t0:.2f}, {self.t1:.2f}] s'

    def summary(self):
        v = self.verification
        return {'index': self.index, 'stage': self.stage, 't0': self.t0, 't1': self.t1,
                'success': self.success, 'error': self.error, 'f_const': self.f_const,
                'margin': self.margin, 'objective': self.objective,
                'iterations': len(self.iterations), 'solve_time_s': self.solve_time_s,
                'max_violation_fraction': None if v is None else v.dense.fraction}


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

    def summary(self):
        out = super().summary()
        failed = [w for w in self.first_pass + self.probes + self.windows if w.error]
        out.update({'windowed': True, 'windows': len(self.windows),
                    'window_s': self.window_seconds, 'overlap_s': self.overlap_seconds,
                    'workers': self.workers, 'cancelled': self.cancelled,
                    'joint_mismatch': self.joint_mismatch,
                    'failed_windows': [{'index': w.index, 'stage': w.stage, 't0': w.t0,
                                        't1': w.t1, 'reason': w.error} for w in failed]})
        return out

    def to_json(self):
        out = super().to_json()
        out['window_results'] = [w.summary() for w in self.first_pass + self.probes
                                 + self.windows]
        return out


class WindowContour(Contour):
    """The part ``[t0, t0 + duration]`` of ``parent``, in its own time (0 at ``t0``).

    The reference ``phi`` is the parent's, on the program's continuous branch: ``branch`` is
    the parent's unwrapped reference at ``t0`` (adjacent windows agree on it to 2 pi)."""

    def __init__(self, parent, t0, duration, branch=None):
        self.parent, self.t0, self.duration = parent, float(t0), float(duration)
        self.branch = branch
        if parent.force_profile is not None:
            self.force_profile = lambda t: parent.force_profile(np.asarray(t) + self.t0)
        if hasattr(parent, 'cutting_mask'):
            self.cutting_mask = lambda t: parent.cutting_mask(np.asarray(t) + self.t0)

    def sample(self, t, tool_length):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = self.parent.sample(t + self.t0, tool_length)
        return MotionSamples(t, s.P, s.P_dot, s.P_ddot, s.R0, s.omega0, s.alpha0, s.u_t)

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


def default_workers():
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:           # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def layout(duration, options, workers):
    """``(cores K, segments per core S, overlap segments O, step h)`` for a program.

    The core length is ``options.window`` if set, else ``duration / (WINDOWS_PER_WORKER
    workers)`` clamped to [WINDOW_MIN, WINDOW_MAX] s; cores are equal (``duration / K``);
    ``options.segments`` is the grid of one core (the PlanOptions default 200 is read as
    SEGMENTS_PER_WINDOW, 0.1 s steps on a 10 s core)."""
    window = getattr(options, 'window', None)
    if window is None:
        window = min(WINDOW_MAX, max(WINDOW_MIN, duration / (WINDOWS_PER_WORKER * workers)))
    elif not (isinstance(window, (int, float)) and math.isfinite(window) and window > 0):
        raise ConfigError('window', f'must be a positive number of seconds, got {window!r}')
    cores = max(1, int(round(duration / float(window))))
    if cores > MAX_WINDOWS:
        raise ConfigError('window', f'{window:g} s makes {cores} windows (at most '
                          f'{MAX_WINDOWS}); choose a longer window')
    segments = SEGMENTS_PER_WINDOW if options.segments == 200 else options.segments
    h = duration / (cores * segments)
    overlap = max(OVERLAP, OVERLAP_SHARE * duration / cores)
    return cores, segments, int(math.ceil(overlap / h)), h


def _boundary(fields):
    """An ``optimizer.Boundary`` from a dict of its fields (free where absent)."""
    return Boundary(**fields)


# -- worker side ------------------------------------------------------------------------

_WORKER = {}


def _init_worker(robot, contour, options, branch_t, branch_phi, home, cancel_event):
    _WORKER.update(robot=robot, contour=contour, options=options, branch_t=branch_t,
                   branch_phi=branch_phi, home=home, cancel=cancel_event)


def _solve_window(spec):
    """Plan one window in this process (a worker, or the caller when ``workers == 1``)."""
    w = _WORKER
    robot, parent, options = w['robot'], w['contour'], w['options']
    branch = float(np.interp(spec.t0, w['branch_t'], w['branch_phi']))
    contour = WindowContour(parent, spec.t0, spec.t1 - spec.t0, branch)
    opts = replace(options, segments=(spec.stop - spec.start) * spec.refine)
    if spec.stage == 'overlap':
        opts = replace(opts, verify_rate=min(options.verify_rate, OVERLAP_VERIFY_RATE))
    if spec.force is not None:
        opts = replace(opts, problem='margin', force=None)
        contour.force_profile = _constant_force(contour, spec.force, opts.segments)
    elif options.problem == 'p2' and not _cuts(
            contour, np.linspace(0.0, contour.duration, opts.segments + 1)):
        opts = replace(opts, problem='margin', force=0.0)    # nothing to cut: no P2 force
    if spec.boundary and spec.boundary.get('phi0') is not None:
        opts = replace(opts, phi0=spec.boundary['phi0'])
    event = w['cancel']
    cancel = (lambda: event.is_set()) if event is not None else None
    kwargs = {}
    if Boundary is not None and 'boundary' in inspect.signature(plan).parameters:
        kwargs['boundary'] = _boundary(spec.boundary or {})
    out = WindowResult(index=spec.index, stage=spec.stage, t0=spec.t0, t1=spec.t1)
    start = time.perf_counter()
    try:
        res = plan(robot, contour, opts, cancel=cancel, **kwargs)
    except LapPlannerError as exc:
        out.error = str(exc)
        out.solve_time_s = time.perf_counter() - start
        return out
    return _window_result(out, res, spec)


def _constant_force(contour, force, segments):
    """P2's agreed constant force as the margin problem's given force ``f(t)``: ``force`` on
    the cutting grid points, linear in between (so where a cut ends between two grid points
    the force falls as P2's own grid force does, and the dense check sees the force the
    LP's collocation points saw; a plain constant would be applied in full up to the end of
    the cut, between points the LP never checked at that force)."""
    mask = getattr(contour, 'cutting_mask', None)
    if mask is None:
        return lambda t: np.full(np.shape(t), float(force))
    grid = np.linspace(0.0, contour.duration, segments + 1)
    level = force * np.asarray(mask(grid), dtype=float)
    return lambda t: np.interp(t, grid, level)


def _shift(v, t0):
    return None if v is None else replace(v, time=v.time + t0)


def _shift_text(message, t0):
    """A kinematic failure's ``at t = X s`` in program time."""
    match = re.search(r'at t = ([0-9.eE+-]+) s', message)
    if not match:
        return message
    return message.replace(match.group(0), f'at t = {float(match.group(1)) + t0:.4f} s')


def _window_result(out, res, spec):
    out.success, out.converged, out.error = res.success, res.converged, res.error
    out.iterations, out.solve_time_s = res.iterations, res.solve_time_s
    out.f_const, out.margin, out.objective = res.f_const, res.margin, res.objective
    out.explanation, out.refined_points, out.work = res.explanation, res.refined_points, res.work
    if res.t is not None:
        out.t = res.t + spec.t0
        out.phi_lower, out.phi_upper = res.phi_lower, res.phi_upper
    if res.phi is not None:
        for key in ('phi', 'phi_dot', 'phi_ddot', 'f', 'tau', 'q', 'q_dot', 'tau_lower',
                    'tau_upper'):
            setattr(out, key, getattr(res, key))
    if res.initial is not None:
        out.initial_phi, out.initial_f_max = res.initial['phi'], res.initial['f_max']
    v = res.verification
    if v is not None:
        out.verification = replace(v, grid=_shift(v.grid, spec.t0),
                                   dense=_shift(v.dense, spec.t0),
                                   kinematics_error=_shift_text(v.kinematics_error, spec.t0))
        if out.error.startswith('verification failed'):     # name program time, not local
            out.error = 'verification failed: ' + out.verification.failure()
    return out


# -- the caller's side ------------------------------------------------------------------

class _Runner:
    """Runs window specs on a process pool (or inline), reports progress, honours cancel."""

    def __init__(self, robot, contour, options, workers, branch, home, progress, cancel,
                 start_method):
        self.progress, self.cancel = progress, cancel or (lambda: False)
        self.start, self.done, self.total = time.perf_counter(), 0, 0
        self.cancelled = False
        self.pool = None
        self.event = None
        args = (robot, contour, options, branch[0], branch[1], home)
        if workers > 1:
            mp = multiprocessing.get_context(start_method or _start_method())
            self.event = mp.Event()
            self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp,
                                            initializer=_init_worker,
                                            initargs=args + (self.event,))
        else:
            self.event = threading.Event()
            self.saved = dict(_WORKER)
            _init_worker(*args, _CallerCancel(self))

    def run(self, specs):
        """Results of ``specs`` in their order; a cancel stops the remaining ones (they come
        back with ``error = 'cancelled'``)."""
        results = {}
        if self.pool is None:
            for spec in specs:
                if self._check_cancel():
                    results[spec.index] = _cancelled(spec)
                    continue
                results[spec.index] = self._finished(_solve_window(spec))
            return [results[s.index] for s in specs]
        futures = {self.pool.submit(_solve_window, s): s for s in specs}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, timeout=POLL, return_when=FIRST_COMPLETED)
            for fut in finished:
                spec = futures[fut]
                try:
                    res = fut.result()
                except Exception as exc:        # a worker died or raised: that window fails
                    res = WindowResult(index=spec.index, stage=spec.stage, t0=spec.t0,
                                       t1=spec.t1, error=f'worker failed: {exc!r}')
                results[spec.index] = self._finished(res)
            if pending and self._check_cancel():
                for fut in pending:
                    if fut.cancel():
                        results[futures[fut].index] = _cancelled(futures[fut])
                pending = {f for f in pending if not f.cancelled()}
        return [results[s.index] for s in specs]

    def _check_cancel(self):
        if not self.cancelled and self.cancel():
            self.cancelled = True
            self.event.set()
        return self.cancelled

    def _finished(self, res):
        self.done += 1
        if self.progress is not None:
            elapsed = time.perf_counter() - self.start
            eta = elapsed * (self.total - self.done) / self.done if self.done else None
            self.progress(ProgramProgress(stage=res.stage, done=self.done, total=self.total,
                                          elapsed_s=elapsed, eta_s=eta, window=res))
        return res

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        else:
            _WORKER.clear()
            _WORKER.update(self.saved)


class _CallerCancel:
    """Inline windows poll the caller's ``cancel()`` itself (no process to signal)."""

    def __init__(self, runner):
        self.runner = runner

    def is_set(self):
        return self.runner._check_cancel()


def _cancelled(spec):
    return WindowResult(index=spec.index, stage=spec.stage, t0=spec.t0, t1=spec.t1,
                        error='planning cancelled')


def _start_method():
    """``fork`` (no pickling, no re-import) where the platform has it and the caller runs a
    single thread; ``forkserver`` otherwise (a ROS node's executor threads)."""
    methods = multiprocessing.get_all_start_methods()
    if 'fork' in methods and threading.active_count() == 1:
        return 'fork'
    return 'forkserver' if 'forkserver' in methods else 'spawn'


def plan_program(robot, contour, options=None, progress=None, cancel=None, workers=None,
                 start_method=None):
    """Plan a program of any length in windows (module docstring); returns a
    :class:`ProgramResult` (``success`` only if every core converged and verified).

    ``workers``: worker processes (default ``options.workers``, else all cores); ``progress``
    gets a :class:`ProgramProgress` after each window; ``cancel()`` true stops the plan
    (the result then has ``cancelled`` and ``error`` set). Invalid input raises
    :class:`ConfigError`."""
    options = options or PlanOptions()
    if options.method != 'default':
        raise ConfigError('method', 'windowed planning needs the default method (the '
                          "paper's condensed LPs are O(m^2) and have no boundary states)")
    if workers is None:
        workers = getattr(options, 'workers', None) or default_workers()
    if not (isinstance(workers, int) and 1 <= workers <= 1024):
        raise ConfigError('workers', f'must be an integer in [1, 1024], got {workers!r}')
    start = time.perf_counter()
    cores, S, overlap, h = layout(contour.duration, options, workers)
    n = cores * S
    home = robot.home_rotation()
    grid_t = np.arange(n + 1) * h
    branch = (grid_t, reference_branch(contour, grid_t, home))
    result = ProgramResult(options=options, robot=robot.config.name, workers=workers,
                           window_seconds=S * h, overlap_seconds=overlap * h)
    closed_end = None
    if contour.is_closed(robot.config.tool_length):
        phi0 = branch[1][0] if options.phi0 is None else float(options.phi0)
        closed_end = phi0 + branch[1][-1] - branch[1][0]
    first = [WindowSpec(k, 'overlap', max(0, k * S - overlap), min(n, (k + 1) * S + overlap), h,
                        boundary=_overlap_boundary(k, cores, S, overlap, branch[1],
                                                   closed_end))
             for k in range(cores)]
    runner = _Runner(robot, contour, options, workers, branch, home, progress, cancel,
                     start_method)
    try:
        if cores == 1:      # one window: it is the plan (no joints, nothing to agree on)
            runner.total = 1
            result.windows = runner.run([WindowSpec(0, 'core', 0, n, h, boundary=(
                {} if closed_end is None else {'phi_end': closed_end}))])
            _failed(result, result.windows, runner)
            _stitch(result, {}, result.windows[0].f_const, h, contour)
            return _done(result, start)
        runner.total = 2 * cores
        result.first_pass = runner.run(first)
        # an overlapping window only has to propose: one that converged but failed its
        # (coarser) dense check still gives its force and states; the cores are verified
        if _failed(result, result.first_pass, runner, usable=lambda w: w.phi is not None
                   and w.converged and (w.success or w.error.startswith('verification'))):
            return _done(result, start)
        force = _agreed_force(options, result.first_pass, contour, h)
        joints = _joints(result.first_pass, S, cores, h)
        specs = [_core_spec(k, cores, S, h, joints, closed_end, force) for k in range(cores)]
        result.windows = runner.run(specs)
        for _ in range(RETRIES):
            failed = [w for w in result.windows if not w.success]
            if not failed or runner.cancelled:
                break
            if all(w.converged and w.error.startswith('verification failed') for w in failed):
                # the dense check found what the grid did not resolve: plan just those
                # cores again on a grid twice as fine (the same joint states and force)
                again = [replace(specs[w.index], refine=2 * specs[w.index].refine)
                         for w in failed]
                runner.total += len(again)
                for spec, w in zip(again, runner.run(again)):
                    specs[spec.index], result.windows[spec.index] = spec, w
                continue
            if force is None:
                break
            # P2: a core cannot carry f* with its joint states; ask those cores for the
            # largest constant force they can carry (P2 with the same boundary states) and
            # plan every core again at the least of them
            probes = runner.run([replace(specs[w.index], stage='probe', force=None)
                                 for w in failed])
            result.probes += probes
            found = [p.f_const for p in probes if p.f_const is not None]
            if len(found) < len(probes) or runner.cancelled:
                break
            force = min([force] + found) * (1.0 - RETRY_BACKOFF)
            runner.total += cores + len(probes)
            specs = [replace(sp, force=force) for sp in specs]
            result.windows = runner.run(specs)
        _failed(result, result.windows, runner)
        _stitch(result, joints, force, h, contour)
    finally:
        runner.close()
    return _done(result, start)


def _core_spec(k, cores, S, h, joints, closed_end, force):
    return WindowSpec(k, 'core', k * S, (k + 1) * S, h,
                      boundary=_core_boundary(k, cores, joints, closed_end), force=force)


def _overlap_boundary(k, cores, S, overlap, branch_phi, closed_end):
    """The overlapping pass: the program's own ends at rest (today's rule), cut ends free
    (``phi`` at a cut start on the reference, its rates free)."""
    b = {}
    if k > 0:
        b.update(phi0=float(branch_phi[max(0, k * S - overlap)]), phi_dot0=None,
                 phi_ddot0=None)
    if k < cores - 1:
        b.update(phi_dot_end=None, phi_ddot_end=None)
    elif closed_end is not None:
        b['phi_end'] = closed_end
    return b


def _core_boundary(k, cores, joints, closed_end):
    b = {}
    if k > 0:
        b.update(phi0=joints[k][0], phi_dot0=joints[k][1], phi_ddot0=joints[k][2])
    if k < cores - 1:
        b.update(phi_end=joints[k + 1][0], phi_dot_end=joints[k + 1][1],
                 phi_ddot_end=joints[k + 1][2])
    elif closed_end is not None:
        b['phi_end'] = closed_end
    return b


def _joints(first, S, cores, h):
    """``joints[k] = (phi, phi_dot, phi_ddot)`` at ``c_k`` (k = 1 .. K-1): the mean of the
    two overlapping windows' states there (both ``overlap`` away from their cut ends)."""
    joints = {}
    for k in range(1, cores):
        left, right = first[k - 1], first[k]
        states = []
        for w in (left, right):
            i = int(round((k * S * h - w.t0) / h))
            states.append(np.array([w.phi[i], w.phi_dot[i], w.phi_ddot[i]]))
        joints[k] = tuple(float(v) for v in 0.5 * (states[0] + states[1]))
    return joints


def _agreed_force(options, first, contour, h):
    """P2's constant force over the program: the least of the windows' (only windows with a
    cutting move count: elsewhere f = 0 and a window's constant force is unbounded)."""
    if options.problem != 'p2':
        return None
    forces = [w.f_const for w in first if w.f_const is not None and _cuts(contour, w.t)]
    if not forces:
        raise ConfigError('contour', 'the program has no cutting move (P2 needs one)')
    return float(min(forces))


def _cuts(contour, t):
    """Whether ``contour`` cuts at any of the times ``t``."""
    mask = getattr(contour, 'cutting_mask', None)
    return True if mask is None else bool(np.any(mask(t)))


def _failed(result, windows, runner, usable=lambda w: w.success):
    """Set the result's error from failed windows (time range and reason); True if any."""
    result.cancelled = result.cancelled or runner.cancelled
    bad = [w for w in windows if not usable(w)]
    if runner.cancelled:
        result.error = 'planning cancelled'
    elif bad:
        result.error = '; '.join(f'{w.describe()}: {w.error or "failed"}' for w in bad[:5]) + (
            f' (and {len(bad) - 5} more windows)' if len(bad) > 5 else '')
        result.explanation = next((w.explanation for w in bad if w.explanation), None)
    return bool(bad) or runner.cancelled


def _stitch(result, joints, force, h, result_contour):
    """The program's grid series from the cores (joint points once, with the joint state),
    the stitched C2 ``phi(t)``, the combined verification."""
    wins = result.windows
    if any(w.phi is None for w in wins):
        return
    mismatch = 0.0
    for k, w in enumerate(wins):
        if k in joints:
            j = np.array(joints[k])
            mismatch = max(mismatch, float(np.max(np.abs(
                np.array([w.phi[0], w.phi_dot[0], w.phi_ddot[0]]) - j))))
            mismatch = max(mismatch, float(np.max(np.abs(np.array(
                [wins[k - 1].phi[-1], wins[k - 1].phi_dot[-1], wins[k - 1].phi_ddot[-1]]) - j))))
    result.joint_mismatch = mismatch

    def cat(key):
        parts = [getattr(w, key) for w in wins]
        return np.concatenate([parts[0]] + [p[1:] for p in parts[1:]])

    for key in ('t', 'phi', 'phi_dot', 'phi_ddot', 'f', 'tau', 'q', 'q_dot', 'tau_lower',
                'tau_upper', 'phi_lower', 'phi_upper'):
        setattr(result, key, cat(key))
    for k in joints:                     # the joint's state, exactly, on both sides
        i = int(np.searchsorted(result.t, wins[k].t0 - 0.5 * h))
        result.phi[i], result.phi_dot[i], result.phi_ddot[i] = joints[k]
    result.initial = {'phi': np.concatenate([wins[0].initial_phi] + [w.initial_phi[1:]
                                                                     for w in wins[1:]]),
                      'f_max': np.concatenate([wins[0].initial_f_max]
                                              + [w.initial_f_max[1:] for w in wins[1:]])}
    result.interpolant = interpolate(result.t, result.phi, result.phi_dot, 'cubic')
    result.cutting_mask = getattr(result_contour, 'cutting_mask', None)
    if result.cutting_mask is not None:
        result.cutting = np.asarray(result.cutting_mask(result.t), dtype=bool)
    result.iterations = [it for w in result.first_pass + wins for it in w.iterations]
    result.refined_points = sum(w.refined_points for w in wins)
    result.converged = all(w.converged for w in wins)
    result.f_const = force if result.options.problem == 'p2' else None
    margins = [w.margin for w in wins if w.margin is not None]
    if result.options.problem == 'margin' and margins:
        result.margin = min(margins)
    result.verification = _combined(w.verification for w in wins)
    result.work = {k: sum(w.work[k] for w in wins) for k in wins[0].work}


def _combined(verifications):
    vs = list(verifications)
    if any(v is None for v in vs):
        return None
    grid = max((v.grid for v in vs), key=lambda x: x.fraction)
    dense = max((v.dense for v in vs), key=lambda x: x.fraction)
    bad = [v for v in vs if not v.kinematics_ok]
    return Verification(grid=grid, dense=dense, dense_rate=min(v.dense_rate for v in vs),
                        kinematics_ok=not bad,
                        kinematics_error=bad[0].kinematics_error if bad else '',
                        max_fraction=vs[0].max_fraction)


def _done(result, start):
    result.solve_time_s = time.perf_counter() - start
    return result


def memory_estimate_program(contour, options, workers=None):
    """Bytes a windowed plan needs at most: every worker planning its largest window
    (``optimizer.memory_estimate`` of one overlapping window) plus the caller's program-long
    grid series (about 60 floats per grid point: phi and rates, forces and bounds, q, q_dot,
    two passes' results)."""
    from .memory import memory_estimate
    if workers is None:
        workers = getattr(options, 'workers', None) or default_workers()
    cores, S, overlap, h = layout(contour.duration, options, workers)
    segments = min(cores * S, S + 2 * overlap)
    one = memory_estimate(WindowContour(contour, 0.0, segments * h),
                          replace(options, segments=segments))
    return int(workers * one + 60 * 8 * (cores * S + 1) * 2 + one)


def wants_windows(contour, options):
    """Whether ``lap-planner plan`` plans ``contour`` in windows: longer than THRESHOLD
    seconds, or a window length given."""
    return contour.duration > THRESHOLD or getattr(options, 'window', None) is not None


__all__ = ['plan_program', 'ProgramResult', 'ProgramProgress', 'WindowResult',
           'WindowContour', 'wants_windows', 'memory_estimate_program', 'THRESHOLD',
           'Violation']
