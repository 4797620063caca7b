"""Command-line interface ``lap-planner``: a thin layer over the plain-Python core.

Every error the user can cause ends in one line on stderr and exit status 2.
"""
import argparse
import json
import sys

import numpy as np

from .errors import LapPlannerError
from . import paths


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
    return parser


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, 'segments', 2) is not None and getattr(args, 'segments', 2) < 2:
            raise UsageError('--segments: must be at least 2')
        args.func(args)
    except LapPlannerError as exc:
        print(f'lap-planner: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
