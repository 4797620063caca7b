"""``lap-planner plan``: one contour or program, or a batch of programs, planned and reported.

Everything that can be refused is refused before any planning, for every program of a
batch: the options (their bounds, and options set that the plan would not use), the grid
against the verification rate, the output directories, and a part program's reachability
(:mod:`.programs.reach`: its programmed points before its time law is built, then the
executed path). Long programs (and any with ``--window`` or ``--scheduler``) are planned
in windows (:func:`.optimizer.windows.plan_program`); with ``--scheduler`` the windows go to
a Dask cluster, one connection for the whole batch.
"""
import contextlib
import json
import os
import sys
from pathlib import Path

from . import paths
from .errors import ConfigError
from .summary import format_plan, json_safe

MAX_CLOSURE_PLANS = 8            # segment counts in one --closure list
GRID_PER_VERIFICATION = 2        # verification samples per optimisation segment, at least
PAPER_MAX_SEGMENTS = 1000        # the paper's condensed method: dense rows, memory ~ m^2
MAX_BATCH = 1000                 # programs in one `plan A B ...`
IDENTITY_HINT = (' (a bare program is placed by the identity: try --placement auto, or the '
                 'placement lap-planner place prints, or a job file)')
try:
    PATH_MAX = os.pathconf('/', 'PC_PATH_MAX')      # bytes, with the terminating zero
except (AttributeError, OSError, ValueError):      # pragma: no cover - not POSIX
    PATH_MAX = 4096


def load(args, source, check_reach=True):
    """``(robot, contour)`` of one plan (the robot with the job's tool, where it has one);
    ``check_reach``: a part program with a programmed point out of reach is refused before
    its time law is built, its executed path after."""
    from .contours.loading import load_contour
    from .programs.reach import check_program_reach, toolpath_check
    from .robots import load_robot
    robot = load_robot(args.robot)
    reference = getattr(args, 'contour_reference', None)
    placement = getattr(args, 'placement', None)
    check = (toolpath_check(robot, reference or 'tool_tip',
                            hint='' if placement else IDENTITY_HINT) if check_reach else None)
    if getattr(args, 'kinematics', None) is not None or placement is not None:
        contour = _program_contour(source, args, robot, reference, check)
    else:
        contour = load_contour(source, reference, robot=robot, check=check)
    if getattr(contour, 'tool', None) is not None:     # a job's tool: the plan's
        from .programs.tooling import tooled_robot
        robot = tooled_robot(robot, contour.tool)
    if check_reach and hasattr(contour, 'toolpath'):
        check_program_reach(contour, robot, points=False)
    return robot, contour


def _program_contour(source, args, robot, reference, check):
    """A bare part program read with ``--kinematics`` and placed by ``--placement``."""
    from .programs.contour import is_program_file, job_contour
    from .programs.job import is_job_file, open_job
    from .programs.placement import load_placement
    if is_job_file(source) or not is_program_file(source):
        raise ConfigError('--kinematics/--placement', 'apply to a part program (.apt .cls '
                          '.ngc ...); a job file names its own kinematics and placement')
    job = open_job(source, kinematics=args.kinematics)
    job.placement = load_placement(args.placement or 'identity')
    return job_contour(job, reference, robot=robot, check=check)


def output_directory(path, flag):
    """Create (if needed) and check a directory the CLI will write to, before any planning:
    an error after minutes of planning loses the plan."""
    p = Path(path)
    if str(path) == '' or '\x00' in str(path):
        raise ConfigError(flag, 'must be a directory path')
    size = len(os.fsencode(os.path.abspath(str(path))))
    if size >= PATH_MAX:
        raise ConfigError(flag, f'the path is {size} bytes long; this system allows paths of '
                          f'at most {PATH_MAX - 1} bytes')
    try:
        if p.exists() and not p.is_dir():
            raise ConfigError(flag, f'{path} exists and is not a directory')
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(flag, f'cannot create directory {path}: '
                          f'{exc.strerror or exc}') from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise ConfigError(flag, f'directory {path} is not writable')
    return p


def check_plan_request(options, contour, closure=(), given=()):
    """Bounds the CLI adds to PlanOptions' own (which already refuse non-finite tolerances,
    more than 10 000 iterations and forces beyond 1e6 N), so that no request runs for ever:
    an optimisation grid no finer than GRID_PER_VERIFICATION samples of the verification
    grid per segment (a finer grid only costs time: m = 3000 plans in ~27 s, m = 20000 in
    > 300 s), for the paper's condensed method at most PAPER_MAX_SEGMENTS (its P2 took
    284 s at m = 100), and no option set that the plan would not use
    (``PlanOptions.unused``; of the grids, ``segments`` on a windowed plan and
    ``window_segments`` on a one-piece one, among the options ``given``)."""
    for name, why in options.unused().items():
        raise ConfigError(name, why)
    name, other, plans = _grids(options, contour, closure)
    if other in given:
        raise ConfigError(other, f'this {contour.duration:g} s contour is planned '
                          f'{"in windows" if other == "segments" else "in one piece"}: its '
                          f'grid is {name}')
    for field, m, length, what in plans:
        finest = max(4, int(length * options.verify_rate / GRID_PER_VERIFICATION))
        if m > finest:
            raise ConfigError(field, f'{m} segments are finer than the '
                              f'{options.verify_rate:g} Hz verification grid allows on this '
                              f'{length:g} s {what} (at most {finest})')
    if options.method == 'paper':
        for m in (options.segments, *closure):
            if m > PAPER_MAX_SEGMENTS:
                raise ConfigError('segments', f'the paper method condenses the problem into '
                                  f'dense rows (memory ~ m^2, time per iteration ~ m^1.8): at '
                                  f'most {PAPER_MAX_SEGMENTS} segments, got {m}')
    if len(closure) > MAX_CLOSURE_PLANS:
        raise ConfigError('closure', f'at most {MAX_CLOSURE_PLANS} segment counts')


def _grids(options, contour, closure):
    """``(grid option, the other grid option, plans)``: the plan's grid option
    (``window_segments`` of each window's core, or ``segments`` of the contour in one piece)
    and, per plan it makes, ``(option, segments, seconds, what)`` (the energy closure's
    plans are one piece). P3 plans on ``segments`` in one piece or in windows (whose
    overlap it rounds on the ``window_segments`` grid): neither is refused."""
    from .optimizer.planning import windowed
    from .optimizer.windows import layout
    plans = [('segments', m, contour.duration, 'contour') for m in closure]
    if options.problem == 'p3':
        return 'segments', None, [('segments', options.segments, contour.duration,
                                   'contour')] + plans
    if windowed(contour, options):
        cores, segments, _, _ = layout(contour.duration, options)
        return 'window_segments', 'segments', [
            ('window_segments', segments, contour.duration / cores, 'window')] + plans
    return 'segments', 'window_segments', [
        ('segments', options.segments, contour.duration, 'contour')] + plans


def _iteration_progress(it):
    print(f'[{it.stage:>15}] iteration {it.index:3d}: objective {it.objective:12.6g}  '
          f'step {it.step:10.3g}  worst violation {it.max_violation_N:9.3g} N  '
          f'{"accepted" if it.accepted else "rejected"}  ({it.seconds:.2f} s)',
          file=sys.stderr, flush=True)


def _window_progress(p):
    """One progress-bar line per finished window (windowed plans of long programs)."""
    bar = int(round(30 * p.fraction))
    eta = '' if p.eta_s is None else f', about {p.eta_s:.0f} s left'
    w = p.window
    verdict = {'ok': 'ok', 'failed': 'FAILED',
               'proposed': 'proposed; its core is planned again and verified'}[w.verdict()]
    print(f'[{"#" * bar}{"." * (30 - bar)}] {p.done}/{p.total} windows ({p.stage} pass, '
          f'window {w.index} [{w.t0:.1f}, {w.t1:.1f}] s {verdict}){eta}', file=sys.stderr,
          flush=True)


def _progress_to(quiet, session, windowed=False):
    """The progress callback: stderr unless quiet, and the session's bag if recording."""
    if windowed:
        from .ros.program_output import session_progress
        sinks = (([] if quiet else [_window_progress])
                 + ([lambda p: session_progress(session, p)] if session else []))
    else:
        sinks = ([] if quiet else [_iteration_progress]) + ([session.progress] if session
                                                             else [])
    return (lambda it: [sink(it) for sink in sinks]) if sinks else None


def _closure(robot, contour, options, segments, quiet):
    """:func:`energy_closure`, one progress line per plan (and per iteration)."""
    from .optimizer.map import energy_closure

    def on_plan(i, count, m):
        print(f'[energy closure] plan {i} of {count}: {m} segments', file=sys.stderr,
              flush=True)
    return energy_closure(robot, contour, options, segments,
                          None if quiet else _iteration_progress, None if quiet else on_plan)


def plan_one(args, robot, contour, options, out=None, bag=None, executor=None):
    """Plan one contour; returns ``(result, data, closure)`` (``data``: the JSON, with the
    program report, the energy closure, the bag and the plots written)."""
    from .optimizer.planning import plan_job, windowed
    session = None
    if bag is not None:    # recorded as it runs: a killed plan leaves request, progress
        from .ros.recording import OfflineSession
        session = OfflineSession(bag, robot, contour, options)
    in_windows = windowed(contour, options)
    with session or contextlib.nullcontext():
        result = plan_job(robot, contour, options, executor=executor,
                          progress=_progress_to(args.quiet, session),
                          window_progress=_progress_to(args.quiet, session, True))
        if session is not None and in_windows:
            from .ros.program_output import finish_program
            bag = str(finish_program(session, result))
        elif session is not None:
            bag = str(session.finish(result))
    data = result.to_json()
    timed = getattr(result, 'contour', None) or contour   # P3: the program under its timing
    if hasattr(timed, 'plan_report'):                # a part program: its time law, per move
        data['program'] = timed.plan_report(result)
    if result.t is not None:                         # what the forces assume, on the grid
        import numpy as np
        from .cutting_data import plan_cutting_data
        data['cutting'] = {k: np.asarray(v).tolist() for k, v in
                           plan_cutting_data(robot, timed, result).items()}
    closure = None
    if args.closure:
        closure = _closure(robot, contour, options, args.closure, args.quiet)
        data['energy_closure'] = [{'segments': m, 'total_J': w, 'dense_total_J': d}
                                  for m, w, d in closure]
    if session is not None:
        data['bag'] = bag
    if out is not None:
        from .plots import plot_plan
        data['plots'] = plot_plan(data, out, closure)
    return result, data, closure


def _sources(args):
    """The contours of this run: ``--contour`` or the positional programs (a batch)."""
    if not args.programs:
        return [args.contour]
    if args.contour is not None and args.contour != str(paths.default_contour()):
        raise ConfigError('--contour', 'give either --contour or programs, not both')
    if len(args.programs) > MAX_BATCH:
        raise ConfigError('programs', f'at most {MAX_BATCH} programs in one batch, got '
                          f'{len(args.programs)}')
    return list(args.programs)


def _subdirectory(root, source, taken):
    """``root/<program stem>`` for one program of a batch (numbered if the stem repeats)."""
    stem = Path(str(source)).stem or 'program'
    name, k = stem, 1
    while name in taken:
        k += 1
        name = f'{stem}_{k}'
    taken.add(name)
    return str(Path(root) / name)


def _executor(options, count):
    """One Dask connection for a batch of several programs (a single plan connects itself
    through ``options.scheduler``)."""
    if options.scheduler is None or count < 2:
        return contextlib.nullcontext()
    from .optimizer.cluster import scheduler_executor
    return scheduler_executor(options.scheduler)


def run(args):
    """The ``plan`` command (module docstring); exit 0 if every plan verified, else 1."""
    from .optimizer.options import from_arguments, specs
    options = from_arguments(args)
    given = {name for name in specs() if getattr(args, name, None) is not None}
    sources = _sources(args)
    batch = len(sources) > 1 or bool(args.programs)
    loaded = [load(args, s) for s in sources]           # every refusal before any plan
    for _, contour in loaded:
        check_plan_request(options, contour, args.closure or (), given)
    for flag in ('out', 'bag'):
        if getattr(args, flag) is not None:
            output_directory(getattr(args, flag), f'--{flag}')
    taken = {'out': set(), 'bag': set()}
    dirs = [{f: (None if getattr(args, f) is None else getattr(args, f) if not batch
                 else _subdirectory(getattr(args, f), s, taken[f])) for f in ('out', 'bag')}
            for s in sources]
    for where in dirs if batch else ():
        for flag, path in where.items():
            if path is not None:
                output_directory(path, f'--{flag}')
    outcomes = []
    with _executor(options, len(sources)) as executor:
        for source, (robot, contour), where in zip(sources, loaded, dirs):
            result, data, closure = plan_one(args, robot, contour, options, where['out'],
                                             where['bag'], executor)
            data['source'] = str(source)
            outcomes.append((source, result, data, closure))
    _print(args, outcomes, batch)
    return 0 if all(r.success for _, r, _, _ in outcomes) else 1


def _print(args, outcomes, batch):
    if args.json:
        items = [json_safe(d) for _, _, d, _ in outcomes]
        print(json.dumps({'programs': items} if batch else items[0]))
        return
    from .programs.report import format_program_report
    for source, result, data, closure in outcomes:
        if batch:
            print(f'== {source}')
        if data.get('plots'):
            print('plots: ' + ', '.join(data['plots']))
        print(format_plan(result, closure))
        for line in _replanned_lines(data.get('replanned_windows') or []):
            print(line)
        if data.get('program'):
            print(format_program_report(data['program']))


def _replanned_lines(rows):
    """Windows a later pass planned again, grouped by why (a verified plan lists these,
    not failures)."""
    by_why = {}
    for r in rows:
        by_why.setdefault(r['replanned'], []).append(f"{r['stage']} {r['index']}")
    return [f"  {len(names)} window(s) re-planned ({', '.join(names[:8])}"
            f"{', ...' if len(names) > 8 else ''}): {why}" for why, names in by_why.items()]
