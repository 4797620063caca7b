"""Command-line interface ``lap-planner``: a thin layer over the plain-Python core.

Every error ends in one line on stderr, ``lap-planner: error: <field>: <problem>``, and exit
status 2 (a plan that ran but failed verification: status 1). Nothing the user can pass
reaches a traceback: :func:`main` catches everything at the top level.
"""
import argparse
import contextlib
import importlib
import json
import math
import os
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np

from .errors import ConfigError, LapPlannerError
from . import paths
from .summary import json_safe

PREFIX = 'lap-planner: error: '
MAX_MODEL_SEGMENTS = 20000       # the model summary's grid (as PlanOptions.segments)
MAX_ITERATIONS = 10000           # iterations per MAP loop (as the node's parameter)
MAX_CLOSURE_PLANS = 8            # segment counts in one --closure list
MAX_FORCE = 1e8                  # N, --force / --f (as a contour's force)
GRID_PER_VERIFICATION = 2        # verification samples per optimisation segment, at least
PAPER_MAX_SEGMENTS = 1000        # the paper's condensed method: dense rows, memory ~ m^2
SUBCOMMANDS_ELSEWHERE = ('node', 'replay', 'report')


class UsageError(LapPlannerError):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse with its errors raised (one line via :func:`main`), not printed with usage."""

    def error(self, message):
        raise UsageError(f'{message} (see {self.prog} --help)')


def _load(args):
    from .contours import load_contour
    from .robots import load_robot
    robot = load_robot(args.robot)
    contour = load_contour(args.contour, getattr(args, 'contour_reference', None), robot=robot)
    return robot, contour


def cmd_model(args):
    from .summary import format_summary, model_summary
    if not 4 <= args.segments <= MAX_MODEL_SEGMENTS:
        raise UsageError(f'--segments: must be an integer in [4, {MAX_MODEL_SEGMENTS}], got '
                         f'{args.segments}')
    robot, contour = _load(args)
    summary = model_summary(robot, contour, args.segments)
    print(json.dumps(summary) if args.json else format_summary(summary))


def cmd_dynamics(args):
    from .dynamics import actuator_forces, dtau_dphi, parametric_coefficients
    from .robots.base import platform_orientation
    robot, contour = _load(args)
    if not 0.0 <= args.t <= contour.duration:
        raise UsageError(f'--t: must lie in [0, {contour.duration:g}] s, got {args.t:g}')
    for name in ('phi', 'phi_dot', 'phi_ddot', 'f', 't'):
        if not np.isfinite(getattr(args, name)) or abs(getattr(args, name)) > MAX_FORCE:
            raise UsageError(f'--{name.replace("_", "-")}: must be finite (magnitude at most '
                             f'{MAX_FORCE:g})')
    if args.f < 0:
        raise UsageError('--f: the cutting force must be non-negative')
    s = contour.sample(np.array([args.t]), robot.config.tool_length)
    phi, pd, pdd, f = (np.array([getattr(args, k)]) for k in ('phi', 'phi_dot', 'phi_ddot', 'f'))
    if not np.all(robot.reachable(s.P, platform_orientation(s.R0, phi))):
        raise UsageError('--phi: pose not reachable at this time')
    motion = robot.motion(s, phi, pd, pdd)
    tau = actuator_forces(robot, s, phi, pd, pdd, f, motion=motion)
    par = parametric_coefficients(robot, s, phi)
    out = {'q': motion.q[0], 'q_dot': motion.q_dot[0], 'tau': tau[0],
           'A0': par.A0[0], 'A1': par.A1[0], 'A2': par.A2[0], 'A3': par.A3[0], 'A4': par.A4[0],
           'dtau_dphi': dtau_dphi(robot, s, phi, pd, pdd, f)[0],
           'jacobian_condition': float(np.linalg.cond(motion.jacobian[0]))}
    print(json.dumps({k: np.asarray(v).tolist() for k, v in out.items()}))


def _options(args):
    from .optimizer import PlanOptions
    kw = {k: getattr(args, k) for k in ('problem', 'method', 'segments', 'tolerance',
                                        'max_iterations', 'force', 'force_rate', 'phi0',
                                        'p2_search') if getattr(args, k, None) is not None}
    return PlanOptions(**kw)


def _progress(it):
    print(f'[{it.stage:>15}] iteration {it.index:3d}: objective {it.objective:12.6g}  '
          f'step {it.step:10.3g}  worst violation {it.max_violation_N:9.3g} N  '
          f'{"accepted" if it.accepted else "rejected"}  ({it.seconds:.2f} s)',
          file=sys.stderr, flush=True)


def output_directory(path, flag):
    """Create (if needed) and check a directory the CLI will write to, before any planning:
    an error after minutes of planning loses the plan."""
    p = Path(path)
    if str(path) == '' or '\x00' in str(path):
        raise ConfigError(flag, 'must be a directory path')
    if p.exists() and not p.is_dir():
        raise ConfigError(flag, f'{path} exists and is not a directory')
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(flag, f'cannot create directory {path}: '
                          f'{exc.strerror or exc}') from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise ConfigError(flag, f'directory {path} is not writable')
    return p


def check_plan_request(options, contour, closure=()):
    """Bounds the CLI adds to PlanOptions' own, so that no request runs for ever: finite
    tolerances, at most MAX_ITERATIONS iterations, and an optimisation grid no finer than
    GRID_PER_VERIFICATION samples of the verification grid per segment (a finer grid only
    costs time: m = 3000 plans in ~27 s, m = 20000 in > 300 s), and for the paper's
    condensed method at most PAPER_MAX_SEGMENTS (its P2 took 284 s at m = 100)."""
    for name in ('tolerance', 'force_step', 'force_tolerance', 'trust_region'):
        value = getattr(options, name, None)
        if name != 'trust_region' and value is not None and not math.isfinite(value):
            raise ConfigError(name, f'must be a finite positive number, got {value!r}')
    if options.max_iterations > MAX_ITERATIONS:
        raise ConfigError('max_iterations', f'must be at most {MAX_ITERATIONS}, got '
                          f'{options.max_iterations}')
    if options.force is not None and options.force > MAX_FORCE:
        raise ConfigError('force', f'must be at most {MAX_FORCE:g} N')
    finest = max(4, int(contour.duration * options.verify_rate / GRID_PER_VERIFICATION))
    for m in (options.segments, *closure):
        if m > finest:
            raise ConfigError('segments', f'{m} segments are finer than the '
                              f'{options.verify_rate:g} Hz verification grid allows on this '
                              f'{contour.duration:g} s contour (at most {finest})')
    if options.method == 'paper':
        for m in (options.segments, *closure):
            if m > PAPER_MAX_SEGMENTS:
                raise ConfigError('segments', f'the paper method condenses the problem into '
                                  f'dense rows (memory ~ m^2, time per iteration ~ m^1.8): at '
                                  f'most {PAPER_MAX_SEGMENTS} segments, got {m}')
    if len(closure) > MAX_CLOSURE_PLANS:
        raise ConfigError('closure', f'at most {MAX_CLOSURE_PLANS} segment counts')


def _closure(robot, contour, options, segments, progress):
    """:func:`energy_closure`'s plans, one progress line per plan (and per iteration)."""
    from .optimizer import plan
    out = []
    for i, m in enumerate(segments, 1):
        if progress:
            print(f'[energy closure] plan {i} of {len(segments)}: {m} segments',
                  file=sys.stderr, flush=True)
        res = plan(robot, contour, replace(options, segments=int(m)), progress=progress)
        if res.work is not None:
            out.append((int(m), res.work['total_J'], res.work['dense_total_J']))
    return out


def _progress_to(quiet, session):
    """The progress callback: stderr unless quiet, and the session's bag if recording."""
    sinks = ([] if quiet else [_progress]) + ([session.progress] if session else [])
    return (lambda it: [sink(it) for sink in sinks]) if sinks else None


def cmd_plan(args):
    from .optimizer import plan
    robot, contour = _load(args)
    options = _options(args)
    check_plan_request(options, contour, args.closure or ())
    for flag in ('out', 'bag'):
        if getattr(args, flag) is not None:
            output_directory(getattr(args, flag), f'--{flag}')
    session = None
    if args.bag is not None:    # recorded as it runs: a killed plan leaves request, progress
        from .ros.recording import OfflineSession
        session = OfflineSession(args.bag, robot, contour, options)
    progress = None if args.quiet else _progress
    with session or contextlib.nullcontext():
        result = plan(robot, contour, options, progress=_progress_to(args.quiet, session))
        if session is not None:
            bag = str(session.finish(result))
    data = result.to_json()
    if hasattr(contour, 'plan_report'):              # a part program: its time law, per move
        data['program'] = contour.plan_report(result)
    closure = None
    if args.closure:
        closure = _closure(robot, contour, options, args.closure, progress)
        data['energy_closure'] = [{'segments': m, 'total_J': w, 'dense_total_J': d}
                                  for m, w, d in closure]
    if session is not None:
        data['bag'] = bag
    if args.out is not None:
        from .plots import plot_plan
        files = plot_plan(data, args.out, closure)
        if not args.json:
            print('plots: ' + ', '.join(files))
    if args.json:
        print(json.dumps(json_safe(data)))
    else:
        print(_format_plan(result, closure))
    return 0 if result.success else 1


def _format_plan(result, closure):
    s = result.summary()
    head = (f"{s['robot']} {s['problem'].upper()} ({s['method']}, {s['segments']} segments): "
            + ('OK' if result.success else 'FAILED'))
    lines = [head, f"  iterations {s['iterations']}, converged {s['converged']}, "
                   f"{s['solve_time_s']:.2f} s"]
    if result.f is not None:
        lines.append(f"  cutting force: min {s['f_min']:.2f} N, max {s['f_max']:.2f} N"
                     + (f", constant {s['f_const']:.2f} N" if s['f_const'] is not None else '')
                     + (f", smallest margin {100 * s['margin']:.2f} % of the range"
                        if s['margin'] is not None else ''))
        init = result.initial['f_max']
        lines.append(f"  initial trajectory allowed at least {np.min(init):.2f} N pointwise")
    if s['max_violation_N'] is not None:
        lines.append(f"  verification (nonlinear, {result.options.verify_rate:g} Hz): worst "
                     f"violation {s['max_violation_N']:.3g} N "
                     f"({100 * s['max_violation_fraction']:.3g} % of the range)")
    if s['work']:
        lines.append(f"  work: actuators {s['work']['actuators_J']:.4f} J, cutting "
                     f"{s['work']['cutting_J']:.4f} J, total {s['work']['total_J']:.2e} J")
    if closure:
        lines.append('  energy closure (grid / dense): ' + ', '.join(
            f'm={m}: {w:.2e} / {d:.2e} J' for m, w, d in closure))
    if s['error']:
        lines.append(f"  error: {s['error']}")
    return '\n'.join(lines)


def cmd_place(args):
    from .programs.placement import format_place, place_program
    report = place_program(args.program, args.robot, args.format, args.kinematics)
    print(json.dumps(json_safe(report)) if args.json else format_place(report))
    return 0 if report['reachable'] == report['points'] else 1


def _segments_list(text):
    try:
        values = [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected comma-separated integers, got {text!r}')
    if not values or min(values) < 4 or max(values) > 20000:
        raise argparse.ArgumentTypeError('segment counts must lie in [4, 20000]')
    return values


def _common(p):
    p.add_argument('--robot', default=str(paths.default_robot()),
                   help='robot configuration YAML (default: the Stewart example)')
    p.add_argument('--contour', default=str(paths.default_contour()),
                   help='contour file, YAML or CSV (default: the paper circle)')
    p.add_argument('--contour-reference', choices=('tool_tip', 'platform'), default=None,
                   help='override whether contour positions are the tool tip or platform centre')


NODE_HELP = """Run the ROS 2 planning node (the same as ``ros2 run lap_planner planner``).

Everything after ``node`` is passed to ROS, e.g.
  lap-planner node --ros-args --params-file config/planner.yaml -r __ns:=/cell2
Services ~/plan and ~/cancel; topics ~/contour (in), ~/joint_trajectory, ~/result, ~/status
(out); see the README. Parameters (-p name:=value):"""


def _node_help():
    """The node's usage and parameters (from the node's own table when ROS is installed)."""
    lines = ['usage: lap-planner node [--ros-args ...]', '', NODE_HELP]
    try:
        from .ros import node
        for name, (default, descriptor) in getattr(node, 'PARAMETERS', {}).items():
            text = getattr(descriptor, 'description', '') or ''
            lines.append(textwrap.fill(f'{name} (default {default!r}): {text}', width=99,
                                       initial_indent='  ', subsequent_indent='      '))
    except Exception as exc:    # noqa: BLE001 - help must print whatever ROS does
        lines.append(f'  (parameters unavailable: ROS 2 is not importable: {exc})')
    return '\n'.join(lines)


def build_parser():
    parser = _Parser(prog='lap-planner', description='Dynamic trajectory planning of the '
                     'redundant spindle rotation of a linearly actuated platform.')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)
    p = sub.add_parser('model', help='model summary of a robot on a contour')
    _common(p)
    p.add_argument('--segments', type=int, default=200)
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_model)
    p = sub.add_parser('dynamics', help='inverse dynamics at one time, as JSON')
    _common(p)
    for name, default in (('--t', None), ('--phi', 0.0), ('--phi-dot', 0.0),
                          ('--phi-ddot', 0.0), ('--f', 0.0)):
        p.add_argument(name, type=float, default=default, required=default is None)
    p.set_defaults(func=cmd_dynamics)
    p = sub.add_parser('place', help='a placement centring a part program (or job) on the '
                       'robot, and its reachability')
    p.add_argument('program', help='part program (.apt .cls .ngc ...) or job file (.yaml)')
    p.add_argument('--robot', help='robot configuration YAML (default: the job\'s, else '
                   'the Stewart example)')
    p.add_argument('--format', choices=('apt', 'gcode'))
    p.add_argument('--kinematics', help='G-code reference kinematics: xyz, xyzac-trt, '
                   'xyzbc-trt, xyzbc-head')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_place)
    p = sub.add_parser('plan', help='plan phi(t) and the feed-forward forces')
    _common(p)
    p.add_argument('--problem', choices=('p1', 'p2', 'margin'), default='p2')
    p.add_argument('--method', choices=('default', 'paper'), default='default')
    p.add_argument('--segments', type=int, default=200)
    p.add_argument('--force', type=float, help='given cutting force for margin, N')
    p.add_argument('--force-rate', type=float, help='bound on |d tau/dt|, N/s (margin, p2)')
    p.add_argument('--tolerance', type=float)
    p.add_argument('--max-iterations', type=int)
    p.add_argument('--phi0', type=float, help='phi(0), rad (default: the reference)')
    p.add_argument('--p2-search', choices=('direct', 'bisection'))
    p.add_argument('--closure', type=_segments_list,
                   help='also plan at these segment counts and report the energy closure')
    p.add_argument('--out', help='directory for PNG plots')
    p.add_argument('--bag', help='directory to record the session to, as MCAP')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    p.set_defaults(func=cmd_plan)
    # parsed by the ROS wing (lap_planner.ros): listed here so --help shows every subcommand
    sub.add_parser('node', help='run the ROS 2 planning node (lap-planner node --help)',
                   add_help=False)
    sub.add_parser('replay', help="republish a bag's outputs with their timing", add_help=False)
    sub.add_parser('report', help='plots and summary from a bag alone', add_help=False)
    return parser


def one_line(exc):
    """An exception as one line: its message's lines joined, at most 500 characters."""
    text = ' '.join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 500 else text[:497] + '...'


def _ros(command, module):
    """``lap_planner.ros.<module>``; without ROS 2 installed, one line saying so."""
    try:
        return importlib.import_module(f'.ros.{module}', __package__)
    except ImportError as exc:
        raise UsageError(f'{command}: needs ROS 2 (rclpy, rosbags/mcap), which is not '
                         f'importable here ({exc}); source /opt/ros/jazzy/setup.bash') from None


def _run(argv):
    if argv[:1] == ['node']:
        own = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
        if '-h' in own or '--help' in own:
            print(_node_help())
            return 0
        node_main = _ros(argv[0], 'node').main
        return node_main(['lap-planner-node'] + argv[1:])
    if argv[:1] in (['replay'], ['report']):
        replay = _ros(argv[0], 'replay')
        try:
            return replay.main(argv, parser_class=_Parser)
        except TypeError as exc:    # a replay.main without parser_class (older ROS wing)
            if 'parser_class' not in str(exc):
                raise
            return replay.main(argv)
    args = build_parser().parse_args(argv)
    return args.func(args) or 0


def main(argv=None):
    """Run the CLI; every error is one line on stderr and status 2 (see the module doc)."""
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    try:
        return _run(argv)
    except LapPlannerError as exc:
        print(PREFIX + one_line(exc), file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        return 130
    except SystemExit as exc:      # argparse's --help, or a wing's own exit
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except BrokenPipeError:        # stdout closed early (| head): nothing left to say
        return 0
    except MemoryError:
        print(PREFIX + 'out of memory (the input asks for more than this machine has; '
              'reduce --segments or the contour)', file=sys.stderr, flush=True)
        return 2
    except RecursionError:
        print(PREFIX + 'input nested too deeply', file=sys.stderr, flush=True)
        return 2
    except Exception as exc:       # noqa: BLE001 - the promise: one line, never a traceback
        print(f'{PREFIX}unexpected {type(exc).__name__}: {one_line(exc)} (this is a bug in '
              'lap_planner; please report it with the command line)', file=sys.stderr,
              flush=True)
        return 2


if __name__ == '__main__':
    sys.exit(main())
