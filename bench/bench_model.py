"""Benchmark: the model's evaluations, the reference (pre-issue-11) model against the fast
paths and the CasADi peer, in one process.

    .venv/bin/python bench/bench_model.py [--repeats 7] [--robots stewart,hexaglide]
        [--jit] [--no-peer] [--plan]

Rows (paper circle, a wobbling ``phi`` about its reference, ``f = 120 N``):

- ``linearise`` at 401 and 1601 points: Eq. 32's ``tau, B, C, D, E, K, q_dot`` and its
  derivatives (``test/reference_model.linearise``: 4 tiled evaluations plus a complex one;
  ``dynamics.linearise``: one pose, 4 rate levels, one ``J_p^-T``). Peer: CasADi's ``tau``
  and its 6x4 Jacobian by AD (``bench/casadi_model.py``).
- ``exact`` at 401: ``tau0``, ``A1``, ``q``, ``q_dot`` as ``Evaluator.exact`` needs them
  (reference: motion, a solve, the geometry again and a second solve; now
  ``dynamics.force_split``: one pose, one solve for both).
- ``dense`` at 4000: ``robot.motion`` plus ``actuator_forces``, what the 1 kHz verification
  (``verification.evaluate_dense``) evaluates per chunk. Peer: CasADi's ``tau, q_dot``.

With ``--plan``, also the best CPU time of a repeat Stewart P2 plan (m = 200) with whichever
``lap_planner`` is imported: ``PYTHONPATH=<a checkout of the old code>`` gives the other
side of that comparison (the model's share of a plan; the LP/QPs and verification are
other work).

Each cell is the best of ``--repeats`` of the process's CPU time (``time.process_time``: other
processes on a loaded machine then slow it less than the wall clock; all threads are capped
at one), old and new interleaved so they see the same load; the load average is printed
with the table. The peer runs in CasADi's virtual machine
(``--jit``: compiled to C with gcc, which takes a while to build).
"""
import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
sys.path.insert(0, str(ROOT / 'bench'))

from lap_planner.contours import load_contour  # noqa: E402
from lap_planner.paths import config_dir  # noqa: E402
from lap_planner.robots import load_robot  # noqa: E402


def _state(contour, robot, n):
    s = contour.grid(n - 1, robot.config.tool_length)
    t = s.t
    p, pd, pdd = contour.reference_phi(t)
    a, r = 0.3, 1.3
    return (s, p + 0.05 + a * np.sin(r * t), pd + a * r * np.cos(r * t),
            pdd - a * r**2 * np.sin(r * t), np.full(n, 120.0))


def _best(fns, repeats):
    """Best CPU time (s) of each callable, calls interleaved ``repeats`` times."""
    best = [np.inf] * len(fns)
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0 = time.process_time()
            fn()
            best[k] = min(best[k], time.process_time() - t0)
    return best


def _peer(robot, jit):
    """CasADi functions of one point: ``tau, q_dot`` and ``tau`` with its Jacobian in x."""
    import casadi as ca
    import casadi_model
    point = casadi_model.point_function(robot, jit=jit)
    x, d = ca.SX.sym('x', 4), ca.SX.sym('d', casadi_model.DATA)
    tau = point(x, d)[0]
    jac = ca.Function('tau_jac', [x, d], [tau, ca.jacobian(tau, x)])
    return point, jac, casadi_model.point_data


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeats', type=int, default=7)
    ap.add_argument('--robots', default='stewart,hexaglide')
    ap.add_argument('--jit', action='store_true', help='compile the CasADi peer to C')
    ap.add_argument('--no-peer', action='store_true')
    ap.add_argument('--plan', action='store_true',
                    help='also time a repeat Stewart P2 plan, m = 200 (CPU time)')
    ap.add_argument('--plan-only', action='store_true',
                    help='only the repeat plan (runs against an old lap_planner too)')
    args = ap.parse_args(argv)
    contour = load_contour(config_dir() / 'contours' / 'paper_circle.yaml')
    print('load average at start:', ' '.join(f'{x:.2f}' for x in os.getloadavg()))
    if not args.plan_only:
        _model_table(args, contour)
    if args.plan or args.plan_only:
        _plan(contour, args.repeats)
    print('load average at end:', ' '.join(f'{x:.2f}' for x in os.getloadavg()))


def _model_table(args, contour):
    """The table: reference vs new vs peer for each evaluation."""
    # imported here, not at the top: --plan-only must run against an old lap_planner too
    import reference_model as ref
    from lap_planner.dynamics import actuator_forces, force_split, linearise
    print('| robot | evaluation | points | reference ms | new ms | speed-up | peer ms | '
          'peer / new |')
    print('|---|---|---|---|---|---|---|---|')
    for name in args.robots.split(','):
        robot = load_robot(config_dir() / f'{name}.yaml')
        peer = None if args.no_peer else _peer(robot, args.jit)
        for what, n in (('linearise', 401), ('linearise', 1601), ('exact', 401),
                        ('dense', 4000)):
            s, phi, pd, pdd, f = _state(contour, robot, n)
            if what == 'linearise':
                old = lambda: ref.linearise(robot, s, phi, pd, pdd, f)     # noqa: E731
                new = lambda: linearise(robot, s, phi, pd, pdd, f)         # noqa: E731
            elif what == 'exact':
                old = lambda: ref.exact(robot, s, phi, pd, pdd, f)         # noqa: E731
                new = lambda: force_split(robot, s, phi, pd, pdd)          # noqa: E731
            else:
                def old():
                    mot = ref.motion(robot, s, phi, pd, pdd)
                    return ref.actuator_forces(robot, s, None, None, None, f, mot=mot)

                def new():
                    mot = robot.motion(s, phi, pd, pdd)
                    return actuator_forces(robot, s, phi, pd, pdd, f, motion=mot)
            fns = [old, new]
            if peer is not None and what != 'exact':
                fn = (peer[1] if what == 'linearise' else peer[0]).map(n)
                x, data = np.vstack([phi, pd, pdd, f]), peer[2](s)
                fns.append(lambda: fn(x, data))
            times = _best(fns, args.repeats)
            peer_cells = (f'{times[2] * 1e3:.1f} | {times[2] / times[1]:.1f}' if len(times) > 2
                          else '– | –')
            print(f'| {name} | {what} | {n} | {times[0] * 1e3:.1f} | {times[1] * 1e3:.1f} | '
                  f'{times[0] / times[1]:.1f} | {peer_cells} |', flush=True)


def _plan(contour, repeats):
    """Best CPU time of a repeat plan (after a first one), with its objective."""
    import lap_planner
    from lap_planner.optimizer import PlanOptions, plan
    robot = load_robot(config_dir() / 'stewart.yaml')
    opts = PlanOptions(problem='p2', segments=200)
    res = plan(robot, contour, opts)
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        res = plan(robot, contour, opts)
        best = min(best, time.process_time() - t0)
    print(f'repeat plan, Stewart P2, m = 200 ({os.path.dirname(lap_planner.__file__)}): '
          f'{best:.3f} s CPU, force {res.objective:.9f} N, {len(res.iterations)} iterations')


if __name__ == '__main__':
    main()
