"""P3 of a long program in windows of the path parameter, planned in parallel.

The time is P3's unknown, so the windows are spans of ``sigma`` (cut where the program's
time law passes the cores' equal time shares; their ends are grid points of the whole
program's P3 grid, so neighbours share their joint). Like P2's windows
(:mod:`..windows`), two passes on the same process pool (:class:`..window_workers._Runner`):

1. **Overlapping pass.** Window ``k`` is core ``k`` extended by the layout's overlap (in the
   time law's seconds) on both sides, planned by P3 with its ends free (only the program's
   own start and end at rest): the path speed it would run there, seeing that far ahead.
2. **Core pass.** At every joint the state ``(phi, p, r, b, a)`` (``p = dphi/dsigma``, ``r``,
   ``b = sigma_dot^2``, ``a = sigma_ddot``) is the mean of the two windows over it; every core
   is planned again from its window's answer with those states held at both ends.

The cores' grid values joined (each joint once, at its agreed state) are one grid vector of
the whole program: the segment laws are local, so the stitched path speed and ``phi(sigma)``
are C2 across joints (``phi``, ``phi_dot``, ``phi_ddot``, ``b`` and ``db/dsigma = 2 a``
equal by construction, the jerk rows of both sides hold at the shared point). That plan is
timed, published and verified at ``verify_rate`` like a one-piece P3 plan
(:func:`.plan.finish`, in the calling process: chunked, memory bounded).
"""
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from ...errors import ConfigError, LapPlannerError
from ..results import PlanResult
from ..window_workers import _WORKER, _Runner
from ..windows import default_workers, layout
from .dwells import dwell_spans
from .grid import VARIABLES, PathGrid, unit_contour
from .plan import MAX_DURATION, check_request, finish, reference_rows, solve_on_grid
from .problem import optimise, split

STAGES = ('overlap', 'core')


@dataclass
class P3WindowSpec:
    """One window: its span in sigma (program grid points), what its ends hold."""

    index: int
    stage: str
    s0: float
    s1: float
    t0: float               # the span under the program's own time law (for messages)
    t1: float
    phi0: float = None      # phi at the program's start (the first window)
    phi_end: float = None   # phi at the program's end (a closed program's last window)
    ends: tuple = (None, None)     # the core pass: the joint states held
    start: np.ndarray = None       # the core pass: the overlapping window's grid vector
    start_s: np.ndarray = None     # ... and its points
    fixed_phi: bool = False        # phi held at the reference (the bench's peer)
    segments: int = 200            # path steps of the whole program's grid
    core: tuple = None             # the overlapping pass: its core's (s0, s1, t0, t1)


@dataclass
class P3WindowResult:
    """A window's answer (picklable): its points, grid vector, band and verdict."""

    index: int
    stage: str
    t0: float
    t1: float
    s: np.ndarray = None
    x: np.ndarray = None
    lower: np.ndarray = None
    upper: np.ndarray = None
    reference: tuple = None          # the reference phi at the first and last point
    success: bool = False
    converged: bool = False
    error: str = ''
    iterations: list = field(default_factory=list)
    solve_time_s: float = 0.0

    def describe(self):
        return (f'window {self.index} ({self.stage} pass) [{self.t0:.2f}, {self.t1:.2f}] s '
                'of the time law')

    def verdict(self):
        """One word for progress lines (as a P2 window's): ``ok`` or ``failed``."""
        return 'ok' if self.success else 'failed'


def solve_window(spec):
    """Plan one window in this process (a pool worker, or the caller)."""
    w = _WORKER
    robot, contour, options = w['robot'], w['contour'], w['options']
    event = w['cancel']
    cancel = (lambda: event.is_set()) if event is not None else None
    out = P3WindowResult(index=spec.index, stage=spec.stage, t0=spec.t0, t1=spec.t1)
    start = time.perf_counter()
    try:
        grid = PathGrid(robot, contour, spec.segments, options.force, (spec.s0, spec.s1))
        it, converged = _solve(grid, contour, options, spec, cancel)
    except LapPlannerError as exc:
        out.error, out.solve_time_s = str(exc), time.perf_counter() - start
        return out
    out.s, out.x, out.converged, out.success = grid.s, it.x, converged, converged
    out.lower, out.upper = grid.bounds.lower, grid.bounds.upper
    out.reference = (float(grid.reference[0]), float(grid.reference[-1]))
    out.error = '' if converged else f'p3 did not converge in {options.max_iterations} QPs'
    out.solve_time_s = time.perf_counter() - start
    return out


def _solve(grid, contour, options, spec, cancel):
    """The window's P3: the overlapping pass as a one-piece plan (its ends free), the core
    pass from the overlapping window's answer with the joint states held."""
    if spec.stage == 'overlap':
        it, converged, _ = solve_on_grid(grid, contour, options, spec.fixed_phi, cancel,
                                         None, window=True)
        return it, converged
    x = np.concatenate([np.interp(grid.s, spec.start_s, v)
                        for v in split(spec.start, len(spec.start_s)).values()])
    for point, state in ((0, spec.ends[0]), (grid.n - 1, spec.ends[1])):
        if state is not None:
            x[point::grid.n] = state
    return optimise(grid, x, contour.settings.max_jerk, phi0=spec.phi0, phi_end=spec.phi_end,
                    fixed=reference_rows(grid) if spec.fixed_phi else None, ends=spec.ends,
                    max_iterations=options.max_iterations, cancel=cancel, rho=1.0)


def wants_windows(contour, options):
    """Whether P3 plans ``contour`` in windows: longer than ``plan.MAX_DURATION`` under its
    time law, or a window length or a Dask scheduler given."""
    return (contour.duration > MAX_DURATION or options.window is not None
            or options.scheduler is not None)


def plan_windowed(robot, contour, options, progress=None, cancel=None, executor=None,
                  fixed_phi=False):
    """The P3 plan of ``contour`` in windows (module docstring): a :class:`PlanResult` like
    a one-piece plan's. ``progress`` gets a :class:`..window_types.ProgramProgress` after
    every window; ``executor``: a ``concurrent.futures`` executor for the windows (a Dask
    client's), else the process pool of ``options.workers`` (default: every core)."""
    check_request(contour, options)
    if dwell_spans(contour.time_law) is not None:
        raise ConfigError('problem', 'p3 plans a program with dwells (G4) in one piece only '
                          f'(at most {MAX_DURATION:g} s under its time law, no --window); this '
                          f'one runs {contour.duration:.4g} s')
    start = time.perf_counter()
    if executor is None and options.scheduler is not None:
        from ..cluster import scheduler_executor
        with scheduler_executor(options.scheduler) as remote:
            return plan_windowed(robot, contour, options, progress, cancel, remote, fixed_phi)
    workers = options.workers or default_workers()
    if executor is not None:
        from ..cluster import workers_of
        workers = workers_of(executor, workers)
    first = _overlap_specs(contour, options, fixed_phi)
    result = PlanResult(options=options, robot=robot.config.name, iterations=[])
    runner = _Runner(robot, contour, options, workers, (np.zeros(1), np.zeros(1)),
                     robot.home_rotation(), progress, cancel, None, executor,
                     solve=solve_window)
    try:
        runner.total = 2 * len(first)
        windows = runner.run(first)
        if not _failed(result, windows, runner, start):
            joints = _joints(windows, first)
            windows = runner.run(_core_specs(windows, first, joints, contour, robot))
            if not _failed(result, windows, runner, start):
                grid, x, mismatch = stitch(robot, contour, windows, joints)
                result.converged = True
                result.joints_sigma = np.array([spec.core[0] for spec in first[1:]])
                result.joint_mismatch = mismatch
                return finish(robot, grid, _Point(x), result, fixed_phi, start, cancel)
    finally:
        runner.close()
    return result


class _Point:
    """The stitched grid vector as the iterate :func:`.plan.finish` reads."""

    def __init__(self, x):
        self.x = x


def _failed(result, windows, runner, start):
    """Whether a window failed (or the plan was cancelled): then ``result`` says which."""
    bad = [w for w in windows if not w.success]
    if not bad and not runner.cancelled:
        return False
    result.cancelled = runner.cancelled
    result.error = ('planning cancelled' if runner.cancelled else
                    f'p3: {bad[0].describe()}: {bad[0].error}')
    result.solve_time_s = time.perf_counter() - start
    return True


def _overlap_specs(contour, options, fixed_phi):
    """The overlapping pass's windows: the layout's cores (equal shares of the time law's
    duration) and overlap, as spans of the program's P3 grid points. The grid has
    ``options.segments`` path steps per core (a one-piece plan has them over the whole
    path: a long program's would be too coarse to accelerate in)."""
    from .grid import _points
    law, T = contour.time_law, contour.duration
    cores, _, overlap, h = layout(T, options)
    segments = cores * options.segments
    points = _points(law, segments)
    snap = lambda t: points[np.argmin(np.abs(points - law.sigma(
        np.clip(t, 0.0, T), order=0)[0][:, None]), axis=1)]
    c = np.linspace(0.0, T, cores + 1)
    lo, hi = np.maximum(c[:-1] - overlap * h, 0.0), np.minimum(c[1:] + overlap * h, T)
    s_lo, s_hi, s_core = snap(lo), snap(hi), snap(c)
    specs = [P3WindowSpec(k, 'overlap', s_lo[k], s_hi[k], lo[k], hi[k], fixed_phi=fixed_phi,
                          segments=segments) for k in range(cores)]
    for k, spec in enumerate(specs):
        spec.core = (s_core[k], s_core[k + 1], c[k], c[k + 1])
    return specs


def _at(window, sigma):
    """A window's ``(phi, p, r, b, a)`` at its grid point ``sigma``."""
    k = int(np.argmin(np.abs(window.s - sigma)))
    return window.x[k::len(window.s)]


def _joints(windows, specs):
    """The agreed state at every joint: the mean of the two windows over it."""
    return [0.5 * (_at(windows[k - 1], specs[k].core[0]) + _at(windows[k], specs[k].core[0]))
            for k in range(1, len(specs))]


def _core_specs(windows, specs, joints, contour, robot):
    """The core pass: every core from its window's answer, the joints held; the program's
    start phi as the first window planned it, a closed program's end phi from it."""
    K = len(specs)
    phi0 = float(_at(windows[0], specs[0].core[0])[0])
    phi_end = None
    if contour.is_closed(robot.config.tool_length):
        phi_end = phi0 + windows[-1].reference[1] - windows[0].reference[0]
    out = []
    for k, spec in enumerate(specs):
        s0, s1, t0, t1 = spec.core
        out.append(P3WindowSpec(
            k, 'core', s0, s1, t0, t1, phi0=phi0 if k == 0 else None,
            phi_end=phi_end if k == K - 1 else None, fixed_phi=spec.fixed_phi,
            segments=spec.segments,
            ends=(joints[k - 1] if k > 0 else None, joints[k] if k < K - 1 else None),
            start=windows[k].x, start_s=windows[k].s))
    return out


class StitchedGrid:
    """The whole program's points and band, joined from the cores (what :func:`.plan.finish`
    and :class:`.plan.PathTrajectory` read of a grid)."""

    def __init__(self, robot, contour, s, lower, upper, reference0):
        self.robot, self.contour, self.s, self.n = robot, contour, s, len(s)
        self.unit = unit_contour(contour)
        self.bounds = SimpleNamespace(lower=lower, upper=upper)
        self.reference = np.array([reference0])
        self.rest = (True, True)


def stitch(robot, contour, windows, joints):
    """``(StitchedGrid, x, mismatch)``: the cores joined, each joint once at its agreed
    state; ``mismatch`` the largest difference of a core's own end value from it."""
    parts = {k: [] for k in ('s', 'lower', 'upper', *VARIABLES)}
    mismatch = 0.0
    for k, w in enumerate(windows):
        keep = slice(0, len(w.s) if k == len(windows) - 1 else len(w.s) - 1)
        v = split(w.x, len(w.s))
        if k > 0:
            mismatch = max(mismatch, float(np.max(np.abs(_at(w, w.s[0]) - joints[k - 1]))),
                           float(np.max(np.abs(_at(windows[k - 1], w.s[0]) - joints[k - 1]))))
            for name, value in zip(VARIABLES, joints[k - 1]):
                v[name] = v[name].copy()
                v[name][0] = value
        for name in VARIABLES:
            parts[name].append(v[name][keep])
        for name in ('s', 'lower', 'upper'):
            parts[name].append(getattr(w, name)[keep])
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    grid = StitchedGrid(robot, contour, cat['s'], cat['lower'], cat['upper'],
                        windows[0].reference[0])
    return grid, np.concatenate([cat[name] for name in VARIABLES]), mismatch
