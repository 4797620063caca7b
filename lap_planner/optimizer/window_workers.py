"""Worker side of windowed planning: the process pool, one window's plan in a worker, and
the runner that feeds windows to the pool, reports progress and answers cancel."""
import multiprocessing
import re
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import replace

import numpy as np

from ..errors import LapPlannerError
from .boundary import Boundary
from .cancellation import PlanCancelled
from .context import Seed
from .map import plan
from .setup_cache import workspace_band
from .window_types import WindowBand, WindowContour, WindowResult, ProgramProgress, _cuts

# Hz: the overlapping pass only proposes joint states and P2's force (the cores are verified
# at options.verify_rate); its dense check was a third of a window's time at 1 kHz
OVERLAP_VERIFY_RATE = 100.0
POLL = 0.1              # s, how often the caller's cancel() is polled while windows run


_WORKER = {}


def _init_worker(robot, contour, options, branch_t, branch_phi, home, cancel_event):
    _WORKER.update(robot=robot, contour=contour, options=options, branch_t=branch_t,
                   branch_phi=branch_phi, home=home, cancel=cancel_event)


def _solve_task(task, spec, solve=None):
    """One window on an executor's worker (:class:`.cluster.WindowTask`): the worker is
    initialised from the task once per plan (its token), then ``solve`` (default
    :func:`_solve_window`)."""
    if _WORKER.get('token') != task.token:
        _WORKER.clear()
        _init_worker(*task.args, None)
        _WORKER['token'] = task.token
    return (solve or _solve_window)(spec)


def _solve_window(spec):
    """Plan one window in this process (a worker, or the caller when ``workers == 1``); a
    ``band`` spec only scans the phi band of its grid (:func:`_scan_band`)."""
    w = _WORKER
    robot, parent, options = w['robot'], w['contour'], w['options']
    branch = float(np.interp(spec.t0, w['branch_t'], w['branch_phi']))
    contour = WindowContour(parent, spec.t0, spec.t1 - spec.t0, branch)
    if spec.stage == 'band':
        return _scan_band(spec, contour)
    if spec.counted is not None and options.problem == 'p2' and spec.force is None:
        _count_force_within(contour, spec)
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
    out = WindowResult(index=spec.index, stage=spec.stage, t0=spec.t0, t1=spec.t1,
                       lines=program_lines(parent, spec.t0, spec.t1))
    start = time.perf_counter()
    try:
        res = plan(robot, contour, opts, cancel=_cancel_check(), seed=_seed(spec),
                   boundary=Boundary(**(spec.boundary or {})))
    except LapPlannerError as exc:
        out.error = program_time_text(str(exc), spec.t0, parent)
        out.solve_time_s = time.perf_counter() - start
        return out
    return _window_result(out, res, spec, parent)


def _cancel_check():
    """``cancel()`` of a plan in this process: this worker's cancel event, or None."""
    event = _WORKER['cancel']
    return (lambda: event.is_set()) if event is not None else None


def _seed(spec):
    """What a window's plan is given (:class:`.context.Seed`): its band from the band pass
    (on a refined grid, ``refine > 1``, it does not fit: the plan scans its own)."""
    band = spec.band
    if spec.refine != 1 or band is None:
        return None
    return Seed(band=(band.reference, band.moved, band.bounds))


def _scan_band(spec, contour):
    """The band pass: the workspace check and phi band scan of ``contour``'s grid of
    ``spec.stop - spec.start`` segments around its reference, exactly as a plan of that
    window makes them (:class:`.context.PlanContext`), as a :class:`WindowResult` with
    ``band`` (or the error, in program time)."""
    robot = _WORKER['robot']
    out = WindowResult(index=spec.index, stage=spec.stage, t0=spec.t0, t1=spec.t1)
    samples = contour.grid(spec.stop - spec.start, robot.config.tool_length)
    reference = contour.reference_phi(samples.t, robot.home_rotation())[0]
    cancel = _cancel_check()

    def check():
        if cancel is not None and cancel():
            raise PlanCancelled('planning cancelled')
    try:
        moved, bounds = workspace_band(robot, samples, reference, check=check)
    except LapPlannerError as exc:
        out.error = program_time_text(str(exc), spec.t0, _WORKER['contour'])
        return out
    out.success, out.band = True, WindowBand(reference, moved, bounds)
    return out


class _CountedMask:
    """A window's cutting mask where P2's force counts: the program's, and only inside
    ``[a, b]`` (window time)."""

    def __init__(self, mask, a, b):
        self.mask, self.a, self.b = mask, a, b

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return np.asarray(self.mask(t), dtype=bool) & (t >= self.a) & (t <= self.b)


def _count_force_within(contour, spec):
    """P2 in an overlapping window: the force counts on ``spec.counted`` only. A cut end
    pins ``phi`` to the reference there (its rates are free); where the program cuts at that
    instant, the pinned ``phi`` alone can cap the window's constant force (the 1-minute
    bench program: 224.7 N at a cut start that the whole program carries at 247 N), and
    ``f*`` (the least over the windows) is then that cap, not the program's bottleneck.
    Outside ``counted`` the tool moves as programmed with no cutting force, so ``phi`` has
    time to leave the reference before the force is asked of it."""
    a, b = (i * spec.h - spec.t0 for i in spec.counted)
    if getattr(contour, 'cutting_mask', None) is None:
        contour.cutting_mask = _CountedMask(lambda t: np.ones(np.shape(t), dtype=bool), a, b)
    else:
        contour.cutting_mask = _CountedMask(contour.cutting_mask, a, b)
    if hasattr(contour, 'cutting_switches'):
        parent = contour.cutting_switches
        contour.cutting_switches = lambda: np.r_[parent(), a, b]


def _constant_force(contour, force, segments=None):
    """P2's agreed constant force as the margin problem's given force ``f(t)``: ``force``
    wherever the contour cuts, 0 elsewhere, a step up to the very end of every cut (the
    LP/QP rows see both sides of a switch: :func:`.context.switch_subpoints`). ``segments``
    is not used (kept for callers)."""
    mask = getattr(contour, 'cutting_mask', None)
    if mask is None:
        return lambda t: np.full(np.shape(t), float(force))
    return lambda t: float(force) * np.asarray(mask(t), dtype=float)


def _shift(v, t0):
    return None if v is None else replace(v, time=v.time + t0)


_TIME = re.compile(r'\bt = ([0-9.eE+-]+) s\b')


def program_time_text(message, t0, program=None):
    """``message`` with every ``t = X s`` of a window (its own time) in program time and,
    for a part program (``program`` has ``move_at`` and a time law), the program line of
    the block executing then: ``t = 123.4560 s (line 812)``."""
    if not message:
        return message

    def shifted(match):
        try:
            t = float(match.group(1)) + t0
        except ValueError:
            return match.group(0)
        return f't = {t:.4f} s' + line_text(program, t)
    return _TIME.sub(shifted, message)


def line_text(program, t):
    """`` (line N)``: the program line executing at program time ``t`` ('' for a contour
    that is not a part program)."""
    law = getattr(program, 'time_law', None)
    if law is None or not hasattr(program, 'move_at'):
        return ''
    move = int(np.asarray(program.move_at(np.array([float(t)])))[0])
    return f' (line {int(law.line[move])})'


def program_lines(program, t0, t1):
    """``(first, last)`` program lines executing in ``[t0, t1]``, or None."""
    law = getattr(program, 'time_law', None)
    if law is None or not hasattr(program, 'move_at'):
        return None
    moves = np.asarray(program.move_at(np.array([float(t0), float(t1)])))
    return int(law.line[int(moves[0])]), int(law.line[int(moves[1])])


def _window_result(out, res, spec, program=None):
    """A window's :class:`WindowResult` from its plan: grid series in program time, every
    time in its messages in program time with the program line (``program``: the parent)."""
    out.success, out.converged = res.success, res.converged
    out.error = program_time_text(res.error, spec.t0, program)
    out.iterations, out.solve_time_s = res.iterations, res.solve_time_s
    out.f_const, out.margin, out.objective = res.f_const, res.margin, res.objective
    out.refined_points, out.work = res.refined_points, res.work
    out.explanation = _explanation_in_program_time(res.explanation, spec.t0, program)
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
                                   kinematics_error=program_time_text(
                                       v.kinematics_error, spec.t0, program))
        if out.error.startswith('verification failed'):     # name program time, not local
            out.error = 'verification failed: ' + program_time_text(
                out.verification.failure(), 0.0, program)
    return out


def _explanation_in_program_time(explanation, t0, program):
    """A failure's explanation (:mod:`.explain`) with its message and ``t`` in program
    time, and the program line."""
    if not explanation:
        return explanation
    out = dict(explanation)
    if 'message' in out:
        out['message'] = program_time_text(out['message'], t0, program)
    if isinstance(out.get('t'), (int, float)):
        out['t'] = float(out['t']) + t0
        text = line_text(program, out['t'])
        if text:
            out['line'] = int(text.strip(' ()').split()[1])
    return out


class _Runner:
    """Runs window specs on a process pool, a given executor (a Dask cluster's) or inline,
    reports progress, honours cancel (on an executor: the windows not started). ``solve``:
    what plans one window spec in a worker (default :func:`_solve_window`, P2's windows;
    P3's windows bring their own)."""

    def __init__(self, robot, contour, options, workers, branch, home, progress, cancel,
                 start_method, executor=None, solve=None):
        self.solve = solve or _solve_window
        self.progress, self.cancel = progress, cancel or (lambda: False)
        self.start, self.done, self.total = time.perf_counter(), 0, 0
        self.cancelled = False
        self.pool = None
        self.event = None
        self.task = None
        args = (robot, contour, options, branch[0], branch[1], home)
        if executor is not None:
            from .cluster import WindowTask, share
            self.pool, self.own_pool = executor, False
            self.event = threading.Event()
            self.task = share(executor, WindowTask(args))
        elif workers > 1:
            mp = multiprocessing.get_context(start_method or _start_method())
            self.event = mp.Event()
            self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp,
                                            initializer=_init_worker,
                                            initargs=args + (self.event,))
            self.own_pool = True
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
                results[spec.index] = self._finished(self.solve(spec))
            return [results[s.index] for s in specs]
        futures = self._submit_all(specs)
        if futures is None:               # cancelled while the pool's workers started
            return [_cancelled(s) for s in specs]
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
                    if fut.cancel() or self.own_pool:
                        results[futures[fut].index] = _cancelled(futures[fut])
                # the own pool's running windows are stopped by close(), not waited for
                pending = set() if self.own_pool else {f for f in pending
                                                       if not f.cancelled()}
        return [results[s.index] for s in specs]

    def _submit_all(self, specs):
        """``{future: spec}``, submitted from a helper thread: the first submissions start
        the pool's worker processes (seconds at load), and a cancel meanwhile is answered
        at once (None) instead of after they started."""
        futures, ready = {}, threading.Event()

        def submit():
            try:
                for s in specs:
                    futures[self.pool.submit(self.solve, s) if self.task is None
                            else self.pool.submit(_solve_task, self.task, s, self.solve)] = s
            except RuntimeError:          # the pool was shut down by a cancel meanwhile
                pass
            finally:
                ready.set()
        threading.Thread(target=submit, daemon=True, name='lap_planner_submit').start()
        while not ready.wait(POLL):
            if self._check_cancel() and self.own_pool:
                return None
        return futures

    def _check_cancel(self):
        if not self.cancelled and self.cancel():
            self.cancelled = True
            self.event.set()
        return self.cancelled

    def _finished(self, res):
        if res.stage == 'band':         # the band pass is set-up, not a window's plan
            return res
        self.done += 1
        if self.progress is not None:
            elapsed = time.perf_counter() - self.start
            eta = elapsed * (self.total - self.done) / self.done if self.done else None
            self.progress(ProgramProgress(stage=res.stage, done=self.done, total=self.total,
                                          elapsed_s=elapsed, eta_s=eta, window=res))
        return res

    def close(self):
        """Shut the own pool down (a given executor stays its owner's), or restore the
        caller's worker state after inline windows."""
        if self.pool is not None:
            if self.own_pool and self.cancelled:
                # a cancelled plan answers at once: the pool is shut down behind it (its
                # workers see the cancel within their window's next step; a submission
                # still starting them holds the pool's lock meanwhile)
                threading.Thread(target=self.pool.shutdown, daemon=True,
                                 kwargs={'wait': True, 'cancel_futures': True},
                                 name='lap_planner_pool_shutdown').start()
            elif self.own_pool:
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
