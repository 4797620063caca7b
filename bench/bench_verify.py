"""Benchmark: the 1 kHz verification's kinematic check and the phi band scan, bounded (the
package's) against the plain evaluation of every limit at every pose, in one process.

    .venv/bin/python bench/bench_verify.py [--robots stewart,hexaglide] [--segments 200]
        [--repeats 5] [--steps 4,8,16] [--baseline main] [--baseline-segments 200,800]

For each robot: a P2 plan of ``--segments``; then, best of ``--repeats``:

- ``kinematics``: every kinematic limit at the 10 001 instants of the plan's dense grid,
  ``phi_bounds.kinematically_feasible`` (given the motion's leg geometry, as
  ``verification.dense_check`` calls it) against ``phi_bounds.plain_feasible``;
- ``dense_check``: the whole 1 kHz verification (Eq. 16 model included), against the same
  loop with the plain check (the code before the bounded check);
- ``band``: ``check_workspace`` + ``phi_bounds`` on the plan's grid, against the same scan
  with the plain check;
- ``repeat plan``: a P2 plan again in the same process, with the set-up cache off and the
  plain check everywhere (the code before) against the package as it is;
- the share of poses the bounds decided (exact link distances / condition numbers needed
  elsewhere), for each anchor step of ``--steps``.

With ``--baseline REF`` (a git revision of this repository, e.g. ``main``), the band scan of
that revision's ``constraints/phi_bounds.py`` is timed against the package's and the plain
check's, at each of ``--baseline-segments``.

Every bounded answer is compared with the plain one (equal masks and limit names, equal
band to 1e-9 rad); a difference stops the bench. Times depend on the machine's load: read
the ratios (the load average is printed).
"""
import argparse
import importlib.util
import os
import subprocess
import tempfile
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np  # noqa: E402

from lap_planner import verification  # noqa: E402
from lap_planner.constraints import phi_bounds as pb  # noqa: E402
from lap_planner.contours import load_contour  # noqa: E402
from lap_planner.optimizer import PlanOptions, plan  # noqa: E402
from lap_planner.optimizer.setup_cache import SETUP_CACHE  # noqa: E402
from lap_planner.paths import config_dir, default_contour  # noqa: E402
from lap_planner.robots import load_robot  # noqa: E402


def best(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def interleaved(fns, repeats):
    """Best time of each of ``fns``, run in turn ``repeats`` times (a load change then hits
    all of them alike)."""
    times = [float('inf')] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            start = time.perf_counter()
            fn()
            times[i] = min(times[i], time.perf_counter() - start)
    return times


def plain_dense_check(robot, contour, rate, trajectory, force):
    """``verification.dense_check`` as it was: the plain check on recomputed geometry."""
    saved = verification.kinematically_feasible
    verification.kinematically_feasible = lambda r, s, phi, **kw: pb.plain_feasible(r, s, phi)
    try:
        return verification.dense_check(robot, contour, rate, trajectory, force)
    finally:
        verification.kinematically_feasible = saved


def band(robot, samples, reference, plain=False):
    saved = pb._poses_feasible
    if plain:
        pb._poses_feasible = pb.plain_poses_feasible
    try:
        ref = pb.check_workspace(robot, samples, reference)
        return pb.phi_bounds(robot, samples, ref)
    finally:
        pb._poses_feasible = saved


class Counting:
    """Counts the poses whose link distances / condition numbers are computed exactly."""

    def __init__(self):
        self.rows = {'link_distance': 0, 'singularity': 0}
        self.saved = (pb.segment_distances, pb.condition_number)

    def __enter__(self):
        seg, cond = self.saved

        def segment_distances(a0, a1, b0, b1):
            self.rows['link_distance'] += a0.shape[0]
            return seg(a0, a1, b0, b1)

        def condition_number(jac):
            self.rows['singularity'] += jac.shape[0]
            return cond(jac)

        pb.segment_distances, pb.condition_number = segment_distances, condition_number
        return self

    def __exit__(self, *exc):
        pb.segment_distances, pb.condition_number = self.saved


def baseline_module(ref):
    """``lap_planner.constraints.phi_bounds`` as of git revision ``ref``, as a module."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    src = subprocess.run(['git', 'show', f'{ref}:lap_planner/constraints/phi_bounds.py'],
                         cwd=root, capture_output=True, text=True, check=True).stdout
    src = src.replace('from ..', 'from lap_planner.')
    with tempfile.NamedTemporaryFile('w', suffix='.py', delete=False) as f:
        f.write(src)
    spec = importlib.util.spec_from_file_location('phi_bounds_baseline', f.name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    os.unlink(f.name)
    return module


def compare_baseline(ref, segments, contour, robots, repeats):
    old = baseline_module(ref)
    print(f'\nBand scan (check_workspace + phi_bounds) of {ref} against the package, s:\n')
    print(f'| robot | m | {ref} | now | now, plain check | {ref} / now |')
    print('|---|---|---|---|---|---|')
    for name in robots:
        robot = load_robot(config_dir() / f'{name}.yaml')
        for m in segments:
            s = contour.grid(m, robot.config.tool_length)
            ref_phi = contour.reference_phi(s.t, robot.home_rotation())[0]

            def before():
                return old.phi_bounds(robot, s, old.check_workspace(robot, s, ref_phi))

            b0, b1 = before(), band(robot, s, ref_phi)
            b2 = band(robot, s, ref_phi, plain=True)
            for b in (b1, b2):
                for side in ('lower', 'upper'):
                    assert np.max(np.abs(getattr(b, side) - getattr(b0, side))) <= 1e-9
                    assert np.array_equal(getattr(b, side + '_limit'),
                                          getattr(b0, side + '_limit'))
            t0, t1, t2 = interleaved([before, lambda: band(robot, s, ref_phi),
                                      lambda: band(robot, s, ref_phi, plain=True)], repeats)
            print(f'| {name} | {m} | {t0:.3f} | {t1:.3f} | {t2:.3f} | {t0 / t1:.2f} |')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', default='stewart,hexaglide')
    ap.add_argument('--segments', type=int, default=200)
    ap.add_argument('--repeats', type=int, default=5)
    ap.add_argument('--steps', default='4,8,16')
    ap.add_argument('--baseline', default=None, help='git revision to compare the scan with')
    ap.add_argument('--baseline-segments', default='200,800')
    args = ap.parse_args(argv)
    contour = load_contour(default_contour())
    print(f'load average {os.getloadavg()[0]:.2f}; times in s, best of {args.repeats}')
    print('| robot | what | poses | plain | bounded | plain / bounded |')
    print('|---|---|---|---|---|---|')
    shares = []
    for name in args.robots.split(','):
        robot = load_robot(config_dir() / f'{name}.yaml')
        res = plan(robot, contour, PlanOptions(problem='p2', segments=args.segments))
        traj = res.interpolant

        def force(t):
            return np.full(len(t), res.objective)

        t = verification.dense_times(contour.duration, 1000.0)
        ev = verification.evaluate_dense(robot, contour, t, traj(t, 0), traj(t, 1), traj(t, 2),
                                         force(t))
        geo, R = ev.motion.geometry, ev.motion.R
        a = pb.plain_feasible(robot, ev.samples, ev.phi)
        b = pb.kinematically_feasible(robot, ev.samples, ev.phi, R=R, geo=geo)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
        tp = best(lambda: pb.plain_feasible(robot, ev.samples, ev.phi), args.repeats)
        tb = best(lambda: pb.kinematically_feasible(robot, ev.samples, ev.phi, R=R, geo=geo),
                  args.repeats)
        print(f'| {name} | kinematics | {len(t)} | {tp:.4f} | {tb:.4f} | {tp / tb:.1f} |')

        c0 = plain_dense_check(robot, contour, 1000.0, traj, force)
        c1 = verification.dense_check(robot, contour, 1000.0, traj, force)
        assert c0 == c1, (c0, c1)
        tp = best(lambda: plain_dense_check(robot, contour, 1000.0, traj, force), args.repeats)
        tb = best(lambda: verification.dense_check(robot, contour, 1000.0, traj, force),
                  args.repeats)
        print(f'| {name} | dense_check | {len(t)} | {tp:.4f} | {tb:.4f} | {tp / tb:.1f} |')

        s = contour.grid(args.segments, robot.config.tool_length)
        ref = contour.reference_phi(s.t, robot.home_rotation())[0]
        b0, b1 = band(robot, s, ref, plain=True), band(robot, s, ref)
        for side in ('lower', 'upper'):
            assert np.max(np.abs(getattr(b0, side) - getattr(b1, side))) <= 1e-9
            assert np.array_equal(getattr(b0, side + '_limit'), getattr(b1, side + '_limit'))
        tp = best(lambda: band(robot, s, ref, plain=True), args.repeats)
        tb = best(lambda: band(robot, s, ref), args.repeats)
        print(f'| {name} | band | {len(s)} points | {tp:.4f} | {tb:.4f} | {tp / tb:.1f} |')

        opts = PlanOptions(problem='p2', segments=args.segments)

        def before():
            saved = verification.kinematically_feasible, pb._poses_feasible
            verification.kinematically_feasible = (
                lambda r, s, phi, **kw: pb.plain_feasible(r, s, phi))
            pb._poses_feasible = pb.plain_poses_feasible
            SETUP_CACHE.enabled = False
            try:
                return plan(robot, contour, opts)
            finally:
                verification.kinematically_feasible, pb._poses_feasible = saved
                SETUP_CACHE.enabled = True

        r0, r1 = before(), plan(robot, contour, opts)
        assert r0.objective == r1.objective and np.array_equal(r0.phi, r1.phi)
        tp = best(before, args.repeats)
        tb = best(lambda: plan(robot, contour, opts), args.repeats)
        print(f'| {name} | repeat P2 plan, m = {args.segments} | | {tp:.4f} | {tb:.4f} | '
              f'{tp / tb:.2f} |')

        for step in (int(x) for x in args.steps.split(',')):
            saved = pb.ANCHOR_STEP
            pb.ANCHOR_STEP = step
            try:
                with Counting() as dense:
                    pb.kinematic_check(robot, ev.samples.P, R, geo, step)
                with Counting() as scan:
                    band(robot, s, ref)
                tk = best(lambda: pb.kinematic_check(robot, ev.samples.P, R, geo, step),
                          args.repeats)
                tband = best(lambda: band(robot, s, ref), max(1, args.repeats // 2))
            finally:
                pb.ANCHOR_STEP = saved
            shares.append((name, step, dense.rows, len(t), scan.rows, tk, tband))
    print('\nExactly evaluated poses (link: anchors + undecided; cond: undecided, its anchors '
          'use eigvalsh) per anchor step:\n')
    print('| robot | step | 1 kHz: link distance | 1 kHz: cond | 1 kHz check s | '
          'band scan: link distance | band scan: cond | band s |')
    print('|---|---|---|---|---|---|---|---|')
    for name, step, dense, n, scan, tk, tband in shares:
        print(f'| {name} | {step} | {dense["link_distance"] / n:.1%} | '
              f'{dense["singularity"] / n:.1%} | {tk:.4f} | {scan["link_distance"]} | '
              f'{scan["singularity"]} | {tband:.4f} |')
    if args.baseline:
        compare_baseline(args.baseline, [int(x) for x in args.baseline_segments.split(',')],
                         contour, args.robots.split(','), args.repeats)
    print(f'\nload average {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
