"""Command-line interface ``lap-planner``: a thin layer over the plain-Python core.

Every error the user can cause ends in one line on stderr and exit status 2.
"""
import argparse
import json
import sys

import numpy as np

from .errors import LapPlannerError
from . import paths
from .summary import json_safe


class UsageError(LapPlannerError):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f'{self.prog}: {message}')


def _load(args):
    from .contours import load_contour
    from .robots import load_robot
    robot = load_robot(args.robot)
    contour = load_contour(args.contour, getattr(args, 'contour_reference', None))
    return robot, contour


def cmd_model(args):
    from .summary import format_summary, model_summary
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
        if not np.isfinite(getattr(args, name)):
            raise UsageError(f'--{name.replace("_", "-")}: must be finite')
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


def _program_progress(p):
    """One progress-bar line per finished window (windowed plans of long programs)."""
    bar = int(round(30 * p.fraction))
    eta = '' if p.eta_s is None else f', about {p.eta_s:.0f} s left'
    w = p.window
    print(f'[{"#" * bar}{"." * (30 - bar)}] {p.done}/{p.total} windows ({p.stage} pass, '
          f'window {w.index} [{w.t0:.1f}, {w.t1:.1f}] s {"ok" if w.success else "FAILED"})'
          f'{eta}', file=sys.stderr, flush=True)


def cmd_plan(args):
    from .optimizer import plan
    from .optimizer.map import energy_closure
    from .optimizer.windows import plan_program, wants_windows
    robot, contour = _load(args)
    options = _options(args)
    if wants_windows(contour, options):      # long programs: windows over worker processes
        result = plan_program(robot, contour, options,
                              progress=None if args.quiet else _program_progress)
    else:
        result = plan(robot, contour, options, progress=None if args.quiet else _progress)
    data = result.to_json()
    closure = None
    if args.closure:
        closure = energy_closure(robot, contour, options, args.closure)
        data['energy_closure'] = [{'segments': m, 'total_J': w, 'dense_total_J': d}
                                  for m, w, d in closure]
    if args.bag and getattr(result, 'windows', None) is not None:
        from .ros.program_output import record_offline_program
        data['bag'] = str(record_offline_program(args.bag, robot, contour, options, result))
    elif args.bag:
        from .ros.recording import record_offline_plan
        data['bag'] = str(record_offline_plan(args.bag, robot, contour, options, result))
    if args.out:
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


def _segments_list(text):
    try:
        values = [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected comma-separated integers, got {text!r}')
    if not values or min(values) < 4:
        raise argparse.ArgumentTypeError('segment counts must be at least 4')
    return values


def _common(p):
    p.add_argument('--robot', default=str(paths.default_robot()),
                   help='robot configuration YAML (default: the Stewart example)')
    p.add_argument('--contour', default=str(paths.default_contour()),
                   help='contour file, YAML or CSV (default: the paper circle)')
    p.add_argument('--contour-reference', choices=('tool_tip', 'platform'), default=None,
                   help='override whether contour positions are the tool tip or platform centre')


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
    return parser


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ['node']:
        from .ros.node import main as node_main
        return node_main(['lap-planner-node'] + argv[1:])
    if argv[:1] in (['replay'], ['report']):
        from .ros import replay
        try:
            return replay.main(argv)
        except LapPlannerError as exc:
            print(f'lap-planner: error: {exc}', file=sys.stderr)
            return 2
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, 'segments', 2) is not None and getattr(args, 'segments', 2) < 2:
            raise UsageError('--segments: must be at least 2')
        return args.func(args) or 0
    except LapPlannerError as exc:
        print(f'lap-planner: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
