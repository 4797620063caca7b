"""P3 against the two time laws it replaces, one run, the same program and force.

(a) today's: the Cartesian-limit time law of the job, then the given-force plan (problem
    margin) at the force;
(b) fixed phi: the time-optimal path speed with phi held at the reference (P3's own loop
    with phi pinned: what a time-optimal parameterisation of the fixed joint path gives);
(c) P3: path speed and phi together.

Per plan: cycle time, the share of the cycle at the programmed feed (tool-tip speed >= 99 %
of the move's feed, rapids at rapid_feed), the share where an actuator binds (its force
within 1 % of a bound, at 1 kHz) and which, verification, plan time (CPU seconds of this
process and its pool workers, and wall). Programs over P3's one-piece limit are planned in
windows (every row: ``planning.plan_job``); the peers (b') and (c') only where they fit one
piece.

    python bench/bench_p3.py --jobs config/jobs/*.yaml --force 200 [--flowline 20 [--ocl]]
"""
import argparse
import copy
import re
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from lap_planner.contours.loading import load_contour
from lap_planner.constraints.actuator_forces import normalised_margin
from lap_planner.optimizer.options import PlanOptions
from lap_planner.optimizer.planning import plan_job
from lap_planner.optimizer.time_optimal.grid import PathGrid
from lap_planner.optimizer.time_optimal.plan import MAX_DURATION, plan_p3, reference_rows
from lap_planner.optimizer.time_optimal.windowed import plan_windowed, wants_windows
from lap_planner.robots import load_robot
from lap_planner.verification import evaluate_dense

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_programs import _cpu  # noqa: E402
from make_program import make_program, write_apt  # noqa: E402
from peer_toppra import plan_toppra  # noqa: E402

BIND = 0.01        # an actuator binds within this share of its range from a bound


def shares(robot, contour, result, rate=1000.0):
    """(share of the cycle at the programmed feed, share with an actuator binding, the
    actuator binding most often (1..6) or None)."""
    t = np.linspace(0.0, contour.duration, int(contour.duration * rate) + 1)
    law = contour.time_law
    m = law.evaluate(t)
    speed = np.linalg.norm(m['tip_dot'], axis=1)
    feed = law.programmed_feed[m['move']]
    at_feed = float(np.mean(speed >= 0.99 * feed))
    phi, phid, phidd, f = result.sample(t)
    ev = evaluate_dense(robot, contour, t, phi, phid, phidd, f)
    margin = normalised_margin(ev.tau, ev.lower, ev.upper)
    bound = margin <= BIND
    which = int(np.argmax(bound.sum(axis=0))) + 1 if bound.any() else None
    return at_feed, float(np.mean(bound.any(axis=1))), which


def row(name, robot, contour, plan):
    """Run ``plan()`` and print its table row; returns its cycle time."""
    cpu, wall = _cpu(), time.perf_counter()
    result = plan()
    cpu, wall = _cpu() - cpu, time.perf_counter() - wall
    ok = result.success
    timed = result.contour or contour
    feed, bind, which = shares(robot, timed, result) if result.interpolant else (0, 0, None)
    v = result.verification
    frac = None if v is None else v.dense.fraction
    print(f'| {name} | {timed.duration:.3f} | {100 * feed:.1f} | {100 * bind:.1f} '
          f'({which}) | {ok} ({frac if frac is None else f"{100 * frac:.3f} %"}) | '
          f'{cpu:.1f} / {wall:.1f} | {result.error[:60]} |', flush=True)
    return timed.duration


def dynamic_job(job, scale, directory):
    """``job`` with every programmed feed times ``scale`` and a machine-tool's Cartesian
    limits (10 m/s^2, 5000 m/s^3, 0.5 m/s rapids): the regime where the actuators, not the
    feed or the path-speed jerk, bind. Written to ``directory``; returns its path."""
    job = Path(job).resolve()
    data = yaml.safe_load(job.read_text())
    program = (job.parent / data['program']).resolve()
    text = re.sub(r'F(\d+\.?\d*)', lambda m: f'F{float(m.group(1)) * scale:g}',
                  program.read_text())
    out = Path(directory) / f'{job.stem}_x{scale:g}{program.suffix}'
    out.write_text(text)
    data['program'] = str(out)
    data['robot'] = str((job.parent / data['robot']).resolve())
    data['time_law'] = dict(data.get('time_law') or {}, rapid_feed=0.5, max_jerk=5000.0,
                            max_tangential_acceleration=10.0, max_normal_acceleration=10.0)
    path = out.with_suffix('.yaml')
    path.write_text(yaml.safe_dump(data))
    return str(path)


def bench(job, force, segments, p3_segments, robot_file):
    robot = load_robot(robot_file)
    contour = load_contour(job, robot=robot)
    print(f'\n{job}, {force:g} N, time law {contour.duration:.3f} s, robot '
          f'{robot.config.name}\n')
    print('| time law | cycle s | at feed % | binding % (actuator) | verified (max excess) '
          '| plan CPU / wall s | error |')
    print('|---|---|---|---|---|---|---|')
    ta = row('(a) time law + margin', robot, contour, lambda: plan_job(
        robot, contour, PlanOptions(problem='margin', force=force, segments=segments)))
    opts = PlanOptions(problem='p3', force=force, segments=p3_segments)
    fixed = plan_windowed if wants_windows(contour, opts) else plan_p3
    tb = row('(b) fixed phi = reference', robot, contour,
             lambda: fixed(robot, contour, opts, fixed_phi=True))
    one_piece = contour.duration <= MAX_DURATION
    if one_piece:
        def toppra():
            grid = PathGrid(robot, contour, p3_segments, force)
            return plan_toppra(grid, reference_rows(grid), opts)
        row("(b') toppra, phi = reference", robot, contour, toppra)
    tc = row('(c) P3', robot, contour, lambda: plan_job(robot, contour, opts))
    if one_piece:
        free = copy.copy(contour)        # the constraints toppra sees: no path-speed jerk bound
        free.settings = replace(contour.settings, max_jerk=1e6)
        row("(c') P3, no jerk bound", robot, contour, lambda: plan_job(robot, free, opts))
    print(f'\n(c) <= (b): {tc <= tb * (1 + 1e-9)}, (c) <= (a): {tc <= ta}; '
          f'(c)/(a) = {tc / ta:.4f}, (c)/(b) = {tc / tb:.4f}')


def flowline_job(minutes, use_ocl, directory):
    """The flowline finishing program of bench/make_program.py (analytic surface, or
    opencamlib's drop-cutter) as APT CL data in a job on the Stewart platform (placed as
    the program's header says); returns the job's path."""
    program = make_program(minutes=minutes, use_ocl=use_ocl)
    name = f'flowline_{minutes:g}min' + ('_ocl' if use_ocl else '')
    apt = Path(directory) / f'{name}.apt'
    write_apt(program, str(apt))
    job = apt.with_suffix('.yaml')
    job.write_text(yaml.safe_dump(dict(
        program=str(apt), format='apt',
        robot=str(Path(__file__).resolve().parents[1] / 'config' / 'stewart.yaml'),
        placement=dict(translation=[0.0, 0.0, 0.275], rotation=dict(rpy_deg=[180, 0, 0])),
        time_law=dict(path_tolerance=5.0e-5, rapid_feed=0.05))))
    return str(job)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--jobs', nargs='*', default=['config/jobs/corners_fast.yaml'])
    p.add_argument('--force', type=float, nargs='+', default=[200.0])
    p.add_argument('--segments', type=int, default=800, help='segments of plan (a)')
    p.add_argument('--p3-segments', type=int, default=400, help='path steps of P3')
    p.add_argument('--robot', default='config/stewart.yaml')
    p.add_argument('--dynamic', type=float, default=None, metavar='SCALE',
                   help='also each job with its feeds times SCALE and high Cartesian limits')
    p.add_argument('--flowline', type=float, default=None, metavar='MINUTES',
                   help="also bench/make_program.py's flowline program of this length")
    p.add_argument('--ocl', action='store_true', help="the flowline by opencamlib's "
                   'drop-cutter')
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        jobs = list(args.jobs)
        if args.dynamic:
            jobs += [dynamic_job(job, args.dynamic, tmp) for job in args.jobs]
        if args.flowline:
            jobs.append(flowline_job(args.flowline, args.ocl, tmp))
        for job in jobs:
            for force in args.force:
                bench(job, force, args.segments, args.p3_segments, args.robot)


if __name__ == '__main__':
    main()
