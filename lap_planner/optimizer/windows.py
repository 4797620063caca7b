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

The layout is the user's (:class:`PlanOptions`): ``window`` (core length, else automatic),
``window_segments`` (the grid of one core), ``window_threshold`` (the contour length beyond
which :func:`wants_windows` says windows).

Windows run in worker processes (``concurrent.futures.ProcessPoolExecutor``; the robot and
the contour are sent once per worker by the pool's initializer); ``workers = 1`` plans in the
calling process. ``progress`` receives a :class:`ProgramProgress` after every window (with an
estimated time left), ``cancel()`` is polled every ``POLL`` seconds and stops the workers
within one MAP iteration; a failed window is reported with its time range and reason.
"""
import math
import os
import time
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ConfigError
from .options import PlanOptions
from .window_stitch import stitch
from .window_types import ProgramResult, WindowBand, WindowContour, WindowResult, \
    WindowSpec, _cuts, reference_branch
from .window_workers import OVERLAP_VERIFY_RATE, _Runner


WINDOW_MIN, WINDOW_MAX = 5.0, 20.0   # s, the automatic core length's range
# automatic core length: the program in this many cores (clamped to the range above). Not
# per worker: the layout, and so the plan, must not depend on the machine
AUTO_WINDOWS = 8
OVERLAP = 2.0           # s, each window's overlap into its neighbours' cores (at least)
OVERLAP_SHARE = 0.2     # ... or this share of the core, whichever is longer
RETRIES = 2
RETRY_BACKOFF = 1e-3    # P2: f* is lowered by this share below what a failed core can carry
MAX_WINDOWS = 100000


def default_workers():
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:           # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def layout(duration, options, workers=None):
    """``(cores K, segments per core S, overlap segments O, step h)`` for a program.

    The core length is ``options.window`` if set, else ``duration / AUTO_WINDOWS`` clamped
    to [WINDOW_MIN, WINDOW_MAX] s, whatever ``workers`` (kept for callers: a layout that
    followed the worker count gave another plan on another machine); cores are equal
    (``duration / K``), each of ``options.window_segments`` segments."""
    window = options.window
    if window is None:
        window = min(WINDOW_MAX, max(WINDOW_MIN, duration / AUTO_WINDOWS))
    elif not (isinstance(window, (int, float)) and math.isfinite(window) and window > 0):
        raise ConfigError('window', f'must be a positive number of seconds, got {window!r}')
    cores = max(1, int(round(duration / float(window))))
    if cores > MAX_WINDOWS:
        raise ConfigError('window', f'{window:g} s makes {cores} windows (at most '
                          f'{MAX_WINDOWS}); choose a longer window')
    segments = options.window_segments
    h = duration / (cores * segments)
    overlap = max(OVERLAP, OVERLAP_SHARE * duration / cores)
    return cores, segments, int(math.ceil(overlap / h)), h


@dataclass
class _Grid:
    """A program's windows on its grid: ``cores`` cores of ``S`` segments of step ``h``,
    windows reaching ``overlap`` segments into their neighbours' cores, the program's
    reference ``phi`` on its grid (``branch``: times, values) and, on a closed contour, the
    ``phi`` its end must reach (``closed_end``)."""

    cores: int
    S: int
    overlap: int
    h: float
    branch: tuple
    closed_end: float = None

    @property
    def n(self):
        return self.cores * self.S


def _grid(robot, contour, options, workers):
    cores, S, overlap, h = layout(contour.duration, options, workers)
    grid_t = np.arange(cores * S + 1) * h
    branch = (grid_t, reference_branch(contour, grid_t, robot.home_rotation()))
    closed_end = None
    if contour.is_closed(robot.config.tool_length):
        phi0 = branch[1][0] if options.phi0 is None else float(options.phi0)
        closed_end = phi0 + branch[1][-1] - branch[1][0]
    return _Grid(cores, S, overlap, h, branch, closed_end)


def _checked_workers(options, workers, executor):
    """The worker count of a plan (``options.workers``, else all cores; an executor's own
    count), after refusing a method windows cannot plan."""
    if options.method != 'default':
        raise ConfigError('method', 'windowed planning needs the default method (the '
                          "paper's condensed LPs are O(m^2) and have no boundary states)")
    if workers is None:
        workers = options.workers or default_workers()
    if not (isinstance(workers, int) and 1 <= workers <= 1024):
        raise ConfigError('workers', f'must be an integer in [1, 1024], got {workers!r}')
    if executor is not None:
        from .cluster import workers_of
        workers = workers_of(executor, workers)
    return workers


def plan_program(robot, contour, options=None, progress=None, cancel=None, workers=None,
                 start_method=None, executor=None):
    """Plan a program of any length in windows (module docstring); returns a
    :class:`ProgramResult` (``success`` only if every core converged and verified).

    ``workers``: worker processes (default ``options.workers``, else all cores); ``progress``
    gets a :class:`ProgramProgress` after each window; ``cancel()`` true stops the plan
    (the result then has ``cancelled`` and ``error`` set). ``executor``: a
    ``concurrent.futures`` executor the windows run on instead of the process pool (a Dask
    client's, :mod:`.cluster`; the same plan); without one, ``options.scheduler`` names a
    Dask scheduler to connect to. Invalid input raises :class:`ConfigError`."""
    options = options or PlanOptions()
    if executor is None and options.scheduler is not None:
        from .cluster import scheduler_executor
        with scheduler_executor(options.scheduler) as remote:
            return plan_program(robot, contour, options, progress, cancel, workers,
                                start_method, remote)
    workers = _checked_workers(options, workers, executor)
    start = time.perf_counter()
    grid = _grid(robot, contour, options, workers)
    result = ProgramResult(options=options, robot=robot.config.name, workers=workers,
                           window_seconds=grid.S * grid.h,
                           overlap_seconds=grid.overlap * grid.h)
    runner = _Runner(robot, contour, options, workers, grid.branch, robot.home_rotation(),
                     progress, cancel, start_method, executor)
    try:
        if grid.cores == 1:
            _plan_one_window(result, runner, grid, contour)
        else:
            _plan_two_passes(result, runner, grid, contour)
    finally:
        runner.close()
    return _done(result, start)


def _plan_one_window(result, runner, grid, contour):
    """A program of one core: its window is the plan (no joints, nothing to agree on)."""
    runner.total = 1
    result.windows = runner.run([WindowSpec(0, 'core', 0, grid.n, grid.h, boundary=(
        {} if grid.closed_end is None else {'phi_end': grid.closed_end}))])
    _failed(result, result.windows, runner)
    stitch(result, {}, result.windows[0].f_const, grid.h, contour)


def _plan_two_passes(result, runner, grid, contour):
    """The band pass (every program grid point's phi band, scanned once, core by core: each
    window takes its part; a core whose scan failed leaves its windows to scan their own and
    fail as they would), the overlapping pass, the agreement on joint states (and P2's force),
    the core pass with its retries, and the stitched program (module docstring)."""
    runner.total = 2 * grid.cores
    bands = [w.band for w in runner.run([WindowSpec(k, 'band', k * grid.S, (k + 1) * grid.S,
                                                    grid.h) for k in range(grid.cores)])]
    program = None if any(b is None for b in bands) else WindowBand.join(bands)
    result.first_pass = runner.run([_overlap_spec(k, grid, program)
                                    for k in range(grid.cores)])
    # an overlapping window only has to propose: one that converged but failed its
    # (coarser) dense check still gives its force and states; the cores are verified
    if _failed(result, result.first_pass, runner, usable=WindowResult.proposes):
        return
    result.supersede(result.first_pass, 'the overlapping pass only proposes the joint '
                     f'states and the force (checked at {OVERLAP_VERIFY_RATE:g} Hz); the '
                     'core pass planned this core again from them and verified it at '
                     f'{result.options.verify_rate:g} Hz')
    force = _agreed_force(result.options, result.first_pass, contour, grid.h)
    joints = _joints(result.first_pass, grid)
    specs = [WindowSpec(k, 'core', k * grid.S, (k + 1) * grid.S, grid.h, force=force,
                        band=bands[k], boundary=_core_boundary(k, grid, joints))
             for k in range(grid.cores)]
    result.windows = runner.run(specs)
    force = _retry_cores(result, runner, specs, force)
    _failed(result, result.windows, runner)
    stitch(result, joints, force, grid.h, contour)


def _retry_cores(result, runner, specs, force):
    """Plan failed cores again, at most ``RETRIES`` times: on a grid twice as fine where
    only their dense checks failed, else (P2) every core at a force they all can carry;
    ``specs`` is updated in place. Returns the force the cores were last planned at."""
    for _ in range(RETRIES):
        failed = [w for w in result.windows if not w.success]
        if not failed or runner.cancelled:
            break
        if all(w.converged and w.error.startswith('verification failed') for w in failed):
            _refine(result, runner, specs, failed)
            continue
        lowered = None if force is None else _lowered_force(result, runner, specs, failed,
                                                            force)
        if lowered is None:
            break
        force = lowered
        specs[:] = [replace(sp, force=force) for sp in specs]
        result.windows = runner.run(specs)
    return force


def _refine(result, runner, specs, failed):
    """The dense check found what the grid did not resolve: plan just the ``failed`` cores
    again on a grid twice as fine (the same joint states and force)."""
    again = [replace(specs[w.index], refine=2 * specs[w.index].refine) for w in failed]
    result.supersede(failed, 'its dense check found violations between grid points: '
                     'planned again on a grid twice as fine')
    runner.total += len(again)
    for spec, w in zip(again, runner.run(again)):
        specs[spec.index], result.windows[spec.index] = spec, w


def _lowered_force(result, runner, specs, failed, force):
    """P2, cores that cannot carry ``force`` with their joint states: the largest constant
    force each of them can carry (P2 with the same boundary states), and the force every
    core is planned at next (the least of them, less ``RETRY_BACKOFF``); None where a probe
    found none or the plan was cancelled."""
    probes = runner.run([replace(specs[w.index], stage='probe', force=None) for w in failed])
    result.probes += probes
    found = [p.f_const for p in probes if p.f_const is not None]
    if len(found) < len(probes) or runner.cancelled:
        return None
    result.supersede(failed, 'it could not carry the agreed force with its joint states: '
                     'the force was lowered to what every core can carry and every core '
                     'planned again')
    runner.total += len(specs) + len(probes)
    return min([force] + found) * (1.0 - RETRY_BACKOFF)


def _overlap_spec(k, grid, band):
    """Window ``k`` of the overlapping pass: core ``k`` and ``overlap`` beyond (clipped to
    the program), P2's force counted on the core and half the overlap, its part of the
    program's ``band`` (None: it scans its own)."""
    S, o = grid.S, grid.overlap
    start, stop = max(0, k * S - o), min(grid.n, (k + 1) * S + o)
    return WindowSpec(k, 'overlap', start, stop, grid.h, boundary=_overlap_boundary(k, grid),
                      counted=(max(0, k * S - o // 2), min(grid.n, (k + 1) * S + o // 2)),
                      band=None if band is None else band.part(start, stop))


def _overlap_boundary(k, grid):
    """The overlapping pass: the program's own ends at rest, cut ends free (``phi`` at a cut
    start on the reference, its rates free)."""
    b = {}
    if k > 0:
        b.update(phi0=float(grid.branch[1][max(0, k * grid.S - grid.overlap)]),
                 phi_dot0=None, phi_ddot0=None)
    if k < grid.cores - 1:
        b.update(phi_dot_end=None, phi_ddot_end=None)
    elif grid.closed_end is not None:
        b['phi_end'] = grid.closed_end
    return b


def _core_boundary(k, grid, joints):
    """The core pass: the joint states at both cut ends, the program's own ends as in the
    overlapping pass."""
    b = {}
    if k > 0:
        b.update(phi0=joints[k][0], phi_dot0=joints[k][1], phi_ddot0=joints[k][2])
    if k < grid.cores - 1:
        b.update(phi_end=joints[k + 1][0], phi_dot_end=joints[k + 1][1],
                 phi_ddot_end=joints[k + 1][2])
    elif grid.closed_end is not None:
        b['phi_end'] = grid.closed_end
    return b


def _joints(first, grid):
    """``joints[k] = (phi, phi_dot, phi_ddot)`` at ``c_k`` (k = 1 .. K-1): the mean of the
    two overlapping windows' states there (both ``overlap`` away from their cut ends)."""
    S, h = grid.S, grid.h
    joints = {}
    for k in range(1, grid.cores):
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
        workers = options.workers or default_workers()
    cores, S, overlap, h = layout(contour.duration, options, workers)
    segments = min(cores * S, S + 2 * overlap)
    one = memory_estimate(WindowContour(contour, 0.0, segments * h),
                          replace(options, segments=segments))
    return int(workers * one + 60 * 8 * (cores * S + 1) * 2 + one)


def wants_windows(contour, options):
    """Whether ``contour`` is planned in windows: longer than ``options.window_threshold``
    seconds, or a window length or a Dask scheduler given."""
    return (contour.duration > options.window_threshold or options.window is not None
            or options.scheduler is not None)


__all__ = ['plan_program', 'wants_windows', 'memory_estimate_program', 'layout']
