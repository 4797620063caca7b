"""Benchmark: the 1 kHz verification's kinematic check and the phi band scan, bounded (the
package's) against the plain evaluation of every limit at every pose, in one process.

    .venv/bin/python bench/bench_verify.py [--robots stewart,hexaglide] [--segments 200]
        [--repeats 5] [--steps 4,8,16] [--baseline main] [--baseline-segments 200,800]

For each robot: a P2 plan of ``--segments``; then, best of ``--repeats``:

- ``kinematics``: every kinematic limit at the 10 001 instants of the plan's dense grid,
  ``kinematic_limits.kinematically_feasible`` (given the motion's leg geometry and blocks of
  ``DENSE_STEP``, as ``verification.dense_check`` calls it) against
  ``kinematic_limits.plain_feasible``;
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

With ``--dense REF`` only the 1 kHz dense check of a repeat P2 plan (``Evaluator.dense``:
interpolation, contour samples, Eq. 16, force bounds, kinematic check, the gather of flagged
instants and work) is timed, REF's whole package (exported with ``git archive`` and imported
as ``lap_planner_base`` in this process) against the package's, interleaved: the whole check,
its model part (``robot.motion`` + ``actuator_forces`` on the same chunks, each package's
own) and the rest; then a repeat plan of each. Both plans, checks, flagged sub-points and
work must agree (work to 1e-9 relative: sums in another order); if REF's model rounds
otherwise, the plans' difference is printed and only the verdicts compared.

    taskset -c 1 .venv/bin/python bench/bench_verify.py --dense dc30784 --repeats 20

Every bounded answer is compared with the plain one (equal masks and limit names, equal
band to 1e-9 rad); a difference stops the bench. Times depend on the machine's load: read
the ratios (the load average is printed).
"""
import argparse
import importlib.util
import os
import subprocess
import tempfile

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np  # noqa: E402

from lap_planner import verification  # noqa: E402
from lap_planner.constraints import kinematic_limits as kl  # noqa: E402
from lap_planner.constraints import phi_bounds as pb  # noqa: E402
from lap_planner.contours.loading import load_contour  # noqa: E402
from lap_planner.optimizer import PlanOptions, plan  # noqa: E402
from lap_planner.optimizer.setup_cache import SETUP_CACHE  # noqa: E402
from lap_planner.paths import config_dir, default_contour  # noqa: E402
from lap_planner.robots import load_robot  # noqa: E402

from timing import best, interleaved  # noqa: E402  (bench/ is the script's path)


def plain_dense_check(robot, contour, rate, trajectory, force):
    """``verification.dense_check`` as it was: the plain check on recomputed geometry."""
    saved = verification.kinematically_feasible
    verification.kinematically_feasible = lambda r, s, phi, **kw: kl.plain_feasible(r, s, phi)
    try:
        return verification.dense_check(robot, contour, rate, trajectory, force)
    finally:
        verification.kinematically_feasible = saved


def band(robot, samples, reference, plain=False):
    saved = pb._poses_feasible
    if plain:
        pb._poses_feasible = kl.plain_poses_feasible
    try:
        ref = pb.check_workspace(robot, samples, reference)
        return pb.phi_bounds(robot, samples, ref)
    finally:
        pb._poses_feasible = saved


class Counting:
    """Counts the poses whose link distances / condition numbers are computed exactly."""

    def __init__(self):
        self.rows = {'link_distance': 0, 'singularity': 0}
        self.saved = (kl.segment_distances, kl.segment_distances_c, kl.condition_number)

    def __enter__(self):
        seg, seg_c, cond = self.saved

        def segment_distances(a0, a1, b0, b1):
            self.rows['link_distance'] += a0.shape[0]
            return seg(a0, a1, b0, b1)

        def segment_distances_c(a0, a1, b0, b1):        # component-first: (3, poses, pairs)
            self.rows['link_distance'] += a0.shape[1]
            return seg_c(a0, a1, b0, b1)

        def condition_number(jac):
            self.rows['singularity'] += jac.shape[0]
            return cond(jac)

        kl.segment_distances, kl.segment_distances_c = segment_distances, segment_distances_c
        kl.condition_number = condition_number
        return self

    def __exit__(self, *exc):
        kl.segment_distances, kl.segment_distances_c, kl.condition_number = self.saved


def baseline_module(ref):
    """``lap_planner.constraints.phi_bounds`` as of git revision ``ref``, as a module."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    src = subprocess.run(['git', 'show', f'{ref}:lap_planner/constraints/phi_bounds.py'],
                         cwd=root, capture_output=True, text=True, check=True).stdout
    src = src.replace('from ..', 'from lap_planner.').replace('from .',
                                                              'from lap_planner.constraints.')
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


def base_package(ref):
    """The package ``lap_planner`` of git revision ``ref``, imported as ``lap_planner_base``
    (it imports itself relatively only)."""
    import atexit
    import shutil
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    where = tempfile.mkdtemp(prefix='lap_planner_base_')
    atexit.register(shutil.rmtree, where, True)
    tar = subprocess.run(['git', 'archive', ref, 'lap_planner'], cwd=root, capture_output=True,
                         check=True).stdout
    subprocess.run(['tar', '-x', '-C', where], input=tar, check=True)
    os.rename(os.path.join(where, 'lap_planner'), os.path.join(where, 'lap_planner_base'))
    sys.path.insert(0, where)
    return importlib.import_module('lap_planner_base')


class Captured:
    """A package's plan with its last dense check's evaluator and state (``Evaluator.dense``
    wrapped for the plan's duration)."""

    def __init__(self, pkg, robot_file, contour_file, segments):
        imp = importlib.import_module
        self.pkg = pkg
        ev_mod = imp(pkg + '.optimizer.evaluation')
        self.robot = imp(pkg + '.robots').load_robot(robot_file)
        self.contour = imp(pkg + '.contours').load_contour(contour_file)
        self.opts = imp(pkg + '.optimizer').PlanOptions(problem='p2', segments=segments)
        self.plan = imp(pkg + '.optimizer').plan
        self.verification = imp(pkg + '.verification')
        self.dynamics = imp(pkg + '.dynamics')
        calls = []
        dense = ev_mod.Evaluator.dense

        def recording(ev, state):
            calls.append((ev, state))
            return dense(ev, state)

        ev_mod.Evaluator.dense = recording
        try:
            self.result = self.plan(self.robot, self.contour, self.opts)
        finally:
            ev_mod.Evaluator.dense = dense
        self.ev, self.state = calls[-1]
        ctx = self.ev.ctx
        self.interp = imp(pkg + '.optimizer.discretisation').interpolate(
            ctx.samples.t, self.state.phi, self.state.phi_dot, ctx.options.scheme)

    def dense(self):
        self.ev._dense = None
        return self.ev.dense(self.state)

    def model(self):
        """Eq. 16 alone on the dense check's chunks (motion and actuator forces; their
        inputs prepared once, untimed)."""
        if not hasattr(self, '_inputs'):
            v, robot, traj = self.verification, self.robot, self.interp
            self._inputs = [
                (self.contour.sample(t, robot.config.tool_length), traj(t, 0), traj(t, 1),
                 traj(t, 2), np.full(len(t), self.state.f[0]))
                for t in v.dense_chunks(self.contour.duration, self.opts.verify_rate)]
        for samples, phi, phi_dot, phi_ddot, f in self._inputs:
            motion = self.robot.motion(samples, phi, phi_dot, phi_ddot)
            self.dynamics.actuator_forces(self.robot, samples, phi, phi_dot, phi_ddot, f,
                                          motion=motion)

    def sample(self):
        v = self.verification
        for t in v.dense_chunks(self.contour.duration, self.opts.verify_rate):
            self.contour.sample(t, self.robot.config.tool_length)

    def repeat_plan(self):
        return self.plan(self.robot, self.contour, self.opts)


def compare_dense(ref, robots, segments, repeats):
    """The dense check of a repeat P2 plan, ``ref``'s package against this one."""
    base_package(ref)
    print(f'\n1 kHz dense check of a repeat P2 plan (m = {segments}), {ref} against the package, '
          f'ms, best of {repeats} (interleaved); load average {os.getloadavg()[0]:.2f}\n')
    print(f'| robot | what | {ref} | now | {ref} - now | {ref} / now |')
    print('|---|---|---|---|---|---|')
    for name in robots:
        robot_file, contour_file = config_dir() / f'{name}.yaml', default_contour()
        old = Captured('lap_planner_base', robot_file, contour_file, segments)
        new = Captured('lap_planner', robot_file, contour_file, segments)
        # the same plan and check, bit for bit unless REF's model rounds otherwise
        same = np.array_equal(old.state.phi, new.state.phi)
        c0, f0, w0 = old.dense()
        c1, f1, w1 = new.dense()
        assert (c0.rate, c0.kinematics_ok) == (c1.rate, c1.kinematics_ok), (c0, c1)
        if same:        # (two packages' classes: compare the fields)
            assert (c0.force.__dict__, c0.kinematics_error) == \
                (c1.force.__dict__, c1.kinematics_error), (c0, c1)
            assert f0 == f1 and old.ev.finer_sub_points(old.state) == new.ev.finer_sub_points(
                new.state)
            for key in w0:
                assert abs(w0[key] - w1[key]) <= 1e-9 * max(1.0, abs(w0[key])), (key, w0, w1)
        else:
            print(f'| {name} | (plans differ: max |d phi| '
                  f'{np.max(np.abs(old.state.phi - new.state.phi)):.2g} rad, force '
                  f'{old.result.objective:.6f} / {new.result.objective:.6f} N) | | | | |')
        times = interleaved([old.dense, new.dense, old.model, new.model, old.sample,
                             new.sample], repeats)
        d0, d1, m0, m1, s0, s1 = (1e3 * x for x in times)
        for what, a, b in (('dense check', d0, d1), ('  model (motion + forces)', m0, m1),
                           ('  rest', d0 - m0, d1 - m1), ('  of it contour.sample', s0, s1)):
            print(f'| {name} | {what} | {a:.1f} | {b:.1f} | {a - b:.1f} | {a / b:.2f} |')
        p0, p1 = interleaved([old.repeat_plan, new.repeat_plan], max(3, repeats // 2))
        print(f'| {name} | repeat P2 plan | {1e3 * p0:.1f} | {1e3 * p1:.1f} | '
              f'{1e3 * (p0 - p1):.1f} | {p0 / p1:.2f} |')
    print(f'\nload average {os.getloadavg()[0]:.2f}')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', default='stewart,hexaglide')
    ap.add_argument('--segments', type=int, default=200)
    ap.add_argument('--repeats', type=int, default=5)
    ap.add_argument('--steps', default='4,8,16')
    ap.add_argument('--baseline', default=None, help='git revision to compare the scan with')
    ap.add_argument('--baseline-segments', default='200,800')
    ap.add_argument('--dense', default=None, metavar='REF',
                    help="only the dense check, REF's package against this one")
    args = ap.parse_args(argv)
    if args.dense:
        compare_dense(args.dense, args.robots.split(','), args.segments, args.repeats)
        return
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
        a = kl.plain_feasible(robot, ev.samples, ev.phi)
        b = kl.kinematically_feasible(robot, ev.samples, ev.phi, R=R, geo=geo,
                                      step=kl.DENSE_STEP)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
        tp = best(lambda: kl.plain_feasible(robot, ev.samples, ev.phi), args.repeats)
        tb = best(lambda: kl.kinematically_feasible(robot, ev.samples, ev.phi, R=R, geo=geo,
                                                    step=kl.DENSE_STEP), args.repeats)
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
                lambda r, s, phi, **kw: kl.plain_feasible(r, s, phi))
            pb._poses_feasible = kl.plain_poses_feasible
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
            saved = kl.ANCHOR_STEP
            kl.ANCHOR_STEP = step
            try:
                with Counting() as dense:
                    kl.kinematic_check(robot, ev.samples.P, R, geo, step)
                with Counting() as scan:
                    band(robot, s, ref)
                tk = best(lambda: kl.kinematic_check(robot, ev.samples.P, R, geo, step),
                          args.repeats)
                tband = best(lambda: band(robot, s, ref), max(1, args.repeats // 2))
            finally:
                kl.ANCHOR_STEP = saved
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
