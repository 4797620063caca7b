"""Benchmark: the default method's plans through the direct sparse LP/QPs
(``optimizer.sparse_problems``) against the same plans through cvxpy (``formulations``), in
one process: plan time (first and best repeat), LP/QP count, time in ``solverwrapper.solve``
and the solvers' own time, and the force of both.

    .venv/bin/python bench/bench_solves.py [--cases stewart:p2:50,stewart:p2:200,...]
        [--repeats 3] [--lp-solvers clarabel,highs] [--fresh]
    .venv/bin/python bench/bench_solves.py --qp-forms [--cases stewart:p2:200,...]
        [--repeats 5]

``--fresh`` also times, for Stewart P2 m = 200, a first plan in a new process (imports
reported separately), as ``lap-planner plan`` and a node's first request see it. Run on an
idle machine (``taskset -c 1``); on a loaded one only the ratios within a row mean anything,
so ``uptime`` is printed with the table. Columns: the first plan of the grid size in the
process (cvxpy: with its compilation), the best repeat, the LP/QP count and, in the repeat,
the wall time in ``solverwrapper.solve`` and the solvers' own time inside it (cvxpy's path
reports only the last attempt of a solve that was retried with refinement, the direct path
all attempts), and the ratios of the cvxpy path's times to this row's.

``--qp-forms``: P2's force-distribution QP condensed (the default, ``g`` eliminated) against
the uncondensed form (``SparseProblem(g_variables=True)``), both direct, in one process, the
forms' plans interleaved: the repeat plan and the wall time of the distribution QPs'
``solverwrapper.solve`` calls (best and median of ``--repeats``), the plans' force and
largest ``tau`` difference, and each Clarabel solve of those QPs re-run on its captured data
(best of 5: setup = ``DefaultSolver(...)``, solve = ``.solve()``, IP iterations), with the
ratios condensed / uncondensed. Only the P2 cases of ``--cases`` are run.

The paths and forms are chosen by ``OptimizerSettings.formulation``; times and counts come
from the plans' solve logs (``PlanResult.solves``) and solver events
(``SolverSettings.listener``).
"""
import argparse
import os
import subprocess
import sys
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import clarabel  # noqa: E402
import numpy as np  # noqa: E402

from lap_planner.contours.loading import load_contour  # noqa: E402
from lap_planner.optimizer import PlanOptions, plan, solverwrapper  # noqa: E402
from lap_planner.optimizer.settings import (Formulation, OptimizerSettings,  # noqa: E402
                                            SolverSettings)
from lap_planner.paths import config_dir  # noqa: E402
from lap_planner.robots import load_robot  # noqa: E402

CASES = 'stewart:p2:50,stewart:p2:200,stewart:p2:800,hexaglide:p2:200,stewart:p1:200,' \
        'hexaglide:p1:200'
FRESH = r'''
import time
t0 = time.perf_counter()
from lap_planner.contours.loading import load_contour
from lap_planner.optimizer import PlanOptions, plan
from lap_planner.paths import config_dir
from lap_planner.robots import load_robot
t1 = time.perf_counter()
robot = load_robot(config_dir() / 'stewart.yaml')
contour = load_contour(config_dir() / 'contours' / 'paper_circle.yaml')
t2 = time.perf_counter()
res = plan(robot, contour, PlanOptions(problem='p2', segments=200))
t3 = time.perf_counter()
res2 = plan(robot, contour, PlanOptions(problem='p2', segments=200))
t4 = time.perf_counter()
import sys
print(f'{t1 - t0:.3f} {t2 - t1:.3f} {t3 - t2:.3f} {t4 - t3:.3f} {res.success} '
      f'{"cvxpy" in sys.modules}')
'''


def formulation(direct=True, g_variables=False, listener=None):
    """The settings of plans through the direct problems (``direct``) or cvxpy's, P2's
    distribution QP with its ``g`` variables or without, solver events to ``listener``."""
    return OptimizerSettings(formulation=Formulation(direct=direct, g_variables=g_variables),
                             solver=SolverSettings(listener=listener))


class SolveTimer:
    """Wall time in ``solverwrapper.solve`` (as the MAP loop calls it), the solvers' own
    reported time inside it and the count, of the solves of ``stages`` (None: all), from a
    plan's solve log."""

    def __init__(self, res, stages=None):
        solves = [s for s in res.solves if stages is None or s['stage'] in stages]
        self.seconds = sum(s['seconds'] for s in solves)
        self.own = sum(s['solver_s'] for s in solves)
        self.count = len(solves)


def one_plan(robot, contour, options, direct):
    """``(seconds, SolveTimer, result)`` of one plan through this formulation."""
    start = time.perf_counter()
    res = plan(robot, contour, options, settings=formulation(direct))
    total = time.perf_counter() - start
    return total, SolveTimer(res), res


def run(robot, contour, paths, repeats):
    """Per path ``{name: (direct, options)}``: its first plan of this grid size, then the best
    of ``repeats``, the paths' repeats interleaved (the load of a shared machine drifts)."""
    first = {name: one_plan(robot, contour, options, direct)
             for name, (direct, options) in paths.items()}
    best = {}
    for _ in range(repeats):
        for name, (direct, options) in paths.items():
            out = one_plan(robot, contour, options, direct)
            if name not in best or out[0] < best[name][0]:
                best[name] = out
    return {name: (first[name], best.get(name, first[name])) for name in paths}


class QPCapture:
    """The data of every Clarabel solver made for a plan's distribution QPs (whole and
    screened), copied, from the solver events."""

    def __init__(self):
        self.problems = []

    def __call__(self, event):
        if event.kind == 'p2_distribution' and event.action == 'setup':
            P, q, A, b, cones = event.data
            self.problems.append((P.copy(), q.copy(), A.copy(), b.copy(), cones))


def clarabel_times(P, q, A, b, cones, repeats=5):
    """``(setup s, solve s, iterations)`` of one captured problem, best of ``repeats``, with
    the wrapper's settings (no iterative refinement)."""
    best = None
    for _ in range(repeats):
        settings = solverwrapper._clarabel_settings(refined=False)
        start = time.perf_counter()
        solver = clarabel.DefaultSolver(P, q, A, b, cones, settings)
        made = time.perf_counter()
        out = solver.solve()
        done = time.perf_counter()
        if best is None or (made - start) + (done - made) < best[0] + best[1]:
            best = (made - start, done - made, out.iterations)
    return best


def qp_forms(robot, contour, m, repeats):
    """The condensed distribution QP against the uncondensed one, in whole plans and per
    Clarabel solve (see the module docstring); returns the table's rows."""
    options = PlanOptions(problem='p2', segments=m)
    runs = {True: [], False: []}
    for g_variables in runs:        # the first plan of this grid in the process: not timed
        plan(robot, contour, options, settings=formulation(g_variables=g_variables))
    for _ in range(repeats):
        for g_variables in runs:
            start = time.perf_counter()
            res = plan(robot, contour, options, settings=formulation(g_variables=g_variables))
            total = time.perf_counter() - start
            timer = SolveTimer(res, stages={'p2_distribution'})
            runs[g_variables].append((total, timer.seconds, timer.count, res))
    rows = {}
    for g_variables, done in runs.items():
        capture = QPCapture()      # one more plan: the problems, copied
        plan(robot, contour, options,
             settings=formulation(g_variables=g_variables, listener=capture))
        solves = [clarabel_times(*p) for p in capture.problems]
        shapes = ', '.join(f'{p[2].shape[0]}x{p[2].shape[1]}' for p in capture.problems)
        total, qp_wall = (np.array([d[i] for d in done]) for i in (0, 1))
        res = done[-1][3]
        rows[g_variables] = dict(
            total=(total.min(), np.median(total)), qp_wall=(qp_wall.min(), np.median(qp_wall)),
            qps=done[-1][2], shapes=shapes,
            setup=sum(s[0] for s in solves), solve=sum(s[1] for s in solves),
            its='/'.join(str(s[2]) for s in solves), force=res.f_const, tau=res.tau,
            ok=res.success and res.verification.passed)
    return rows


def print_qp_forms(cases, robots, contour, repeats):
    print(os.popen('uptime').read().strip())
    head = ['robot', 'm', 'QP form', 'repeat plan (s): best, median', 'distribution QPs',
            'their solve() wall (s): best, median', 'Clarabel problems (rows x cols)',
            'IP iterations', 'setup (ms)', 'solve (ms)', 'force (N)',
            'max |tau - tau_uncondensed| (N)', 'verified']
    print('| ' + ' | '.join(head) + ' |')
    print('|' + '---|' * len(head))
    for case in cases:
        name, problem, m = case.split(':')
        if problem != 'p2':
            continue
        rows = qp_forms(robots[name], contour, int(m), repeats)
        old = rows[True]
        for g_variables, label in ((True, 'uncondensed (g variables)'), (False, 'condensed')):
            r = rows[g_variables]
            print(f'| {name} | {m} | {label} | {r["total"][0]:.3f}, {r["total"][1]:.3f} | '
                  f'{r["qps"]} | {r["qp_wall"][0]:.3f}, {r["qp_wall"][1]:.3f} | {r["shapes"]} | '
                  f'{r["its"]} | {1e3 * r["setup"]:.1f} | {1e3 * r["solve"]:.1f} | '
                  f'{r["force"]:.6f} | {np.abs(r["tau"] - old["tau"]).max():.2e} | {r["ok"]} |')
        new = rows[False]
        ratio = (lambda key, i: new[key][i] / old[key][i])
        print(f'| {name} | {m} | condensed / uncondensed | {ratio("total", 0):.2f}, '
              f'{ratio("total", 1):.2f} | | {ratio("qp_wall", 0):.2f}, {ratio("qp_wall", 1):.2f} '
              f'| | | {new["setup"] / old["setup"]:.2f} | {new["solve"] / old["solve"]:.2f} '
              f'| | | |')
        sys.stdout.flush()
    print(os.popen('uptime').read().strip())


def fresh():
    """Stewart P2 m = 200 in a new process: imports, set-up, first plan, repeat."""
    done = subprocess.run([sys.executable, '-c', FRESH], capture_output=True, text=True,
                          check=True)
    imports, load, first, repeat, ok, cvxpy = done.stdout.split()
    print(f'\nFresh process, Stewart P2 m = 200: imports {imports} s, robot + contour {load} s, '
          f'first plan {first} s, repeat {repeat} s (success {ok}; cvxpy imported: {cvxpy})')


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--cases', default=CASES, help='robot:problem:m, comma-separated')
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--lp-solvers', default='clarabel',
                    help='LP solvers of the direct path to time (clarabel, highs)')
    ap.add_argument('--fresh', action='store_true', help='also a first plan in a new process')
    ap.add_argument('--qp-forms', action='store_true',
                    help="P2's distribution QP condensed against uncondensed (see above)")
    args = ap.parse_args()
    contour = load_contour(config_dir() / 'contours' / 'paper_circle.yaml')
    robots = {k: load_robot(config_dir() / f'{k}.yaml') for k in ('stewart', 'hexaglide')}
    if args.qp_forms:
        cases = args.cases if args.cases != CASES else 'stewart:p2:200,hexaglide:p2:200'
        print_qp_forms(cases.split(','), robots, contour, args.repeats)
        return
    lp_solvers = [s for s in args.lp_solvers.split(',') if s]
    print(os.popen('uptime').read().strip())
    head = ['robot', 'problem', 'm', 'path', 'LP/QPs', 'first (s)', 'repeat (s)', 'solves (s)',
            'solver own (s)', 'force (N)', 'ok', 'cvxpy / this: first', 'repeat', 'solves']
    print('| ' + ' | '.join(head) + ' |')
    print('|' + '---|' * len(head))
    for case in args.cases.split(','):
        name, problem, m = case.split(':')
        robot = robots[name]
        base = dict(problem=problem, segments=int(m))
        paths = {'cvxpy': (False, PlanOptions(**base))}
        paths.update({f'direct {s}': (True, PlanOptions(**base, lp_solver=s))
                      for s in lp_solvers})
        rows = run(robot, contour, paths, args.repeats)
        ref_first, (ref, ref_timer, _) = rows['cvxpy'][0][0], rows['cvxpy'][1]
        for path, (first, best) in rows.items():
            total, timer, res = best
            force = res.f_const if problem == 'p2' else res.objective
            print(f'| {name} | {problem} | {m} | {path} | {timer.count} | {first[0]:.3f} | '
                  f'{total:.3f} | {timer.seconds:.3f} | {timer.own:.3f} | '
                  f'{force:.6f} | {"ok" if res.success else "FAILED"} | '
                  f'{ref_first / first[0]:.2f} | {ref / total:.2f} | '
                  f'{ref_timer.seconds / timer.seconds:.2f} |')
        sys.stdout.flush()
    print(os.popen('uptime').read().strip())
    if args.fresh:
        fresh()


if __name__ == '__main__':
    main()
