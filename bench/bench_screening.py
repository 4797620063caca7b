"""Benchmark: row screening of the direct LP/QPs (``solverwrapper``, Clarabel) over whole
plans, configurations side by side in one process, and Clarabel's settings on pickled
problems.

    .venv/bin/python bench/bench_screening.py [--cases stewart:p2:200,...] [--repeats 5]
        [--configs whole,after_first,guess,...] [--dumps PATH] [--dump-repeats 5]

Plans: each case is planned once to warm up, then ``--repeats`` rounds in which every
configuration plans once in turn (so load changes hit all alike); the row of a
configuration is its fastest plan. Columns: plan time and its ratio to the first
configuration's, Clarabel solver objects made, interior-point iterations, Clarabel's set-up
(``DefaultSolver(...)`` and ``update``) and solve time, wall time in
``solverwrapper.solve`` (with the screens' Python), screened solves / extra rounds / whole
fallbacks, and the objective's relative difference to the first configuration's.
The counts come from the plan's own solver events (``SolverSettings.listener``,
``optimizer.solverwrapper.SolverEvent``) and its solve log (``PlanResult.solves``).
``--dumps``: a pickled list of ``(P, q, A, b, cones)`` (the lead's Stewart P2 m = 200 plan)
solved with each settings variant (set-up + solve ms / iterations per problem, best of
``--dump-repeats``). Run with ``taskset -c 1``; ``uptime`` is printed with the tables.
"""
import argparse
import os
import pickle
import subprocess
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import clarabel  # noqa: E402

from lap_planner.contours.loading import load_contour  # noqa: E402
from lap_planner.optimizer import PlanOptions, plan  # noqa: E402
from lap_planner.optimizer.settings import (OptimizerSettings, Screening,  # noqa: E402
                                            SolverSettings)
from lap_planner.paths import config_dir  # noqa: E402
from lap_planner.robots import load_robot  # noqa: E402

FORCE = {'stewart': 150.0, 'hexaglide': 100.0}
CASES = ('stewart:p2:200,stewart:p1:200,stewart:margin:200,hexaglide:p2:200,'
         'hexaglide:p1:200,hexaglide:margin:200')
# configurations: Screening fields, and clarabel= Clarabel settings (settings.SolverSettings)
CONFIGS = {
    'whole': dict(enabled=False),
    # before this branch: whole first solves, a new screen and solver each time, P1 like P2,
    # problems under 2000 screenable rows whole
    'today': dict(guess=False, reuse=0, keep_per_point=0.2,
                  min_rows=2000),
    'default': dict(),
    'no_guess': dict(guess=False),
    'no_reuse': dict(reuse=0),
    'eq3': dict(clarabel=dict(equilibrate_max_iter=3)),
    'no_equilibration': dict(clarabel=dict(equilibrate_enable=False)),
    'no_presolve': dict(clarabel=dict(presolve_enable=False)),
    'reuse25': dict(reuse=0.25),
    'reuse75': dict(reuse=0.75),
    'reuse100': dict(reuse=1.0),
    'tol7': dict(clarabel=dict(tol_gap_abs=1e-7, tol_gap_rel=1e-7)),
    'tol6': dict(clarabel=dict(tol_gap_abs=1e-6, tol_gap_rel=1e-6)),
    'step99': dict(clarabel=dict(max_step_fraction=0.995)),
    'eq1': dict(clarabel=dict(equilibrate_max_iter=1)),
    'faer': dict(clarabel=dict(direct_solve_method='faer')),
}
for _rows in (0, 500, 1000, 4000, 8000):
    CONFIGS[f'min{_rows}'] = dict(min_rows=_rows)
for _share in (10, 15, 20, 25, 30, 35, 40):
    CONFIGS[f'keep{_share}'] = dict(keep=_share / 100)
    CONFIGS[f'p1keep{_share}'] = dict(keep_per_point=_share / 100)
SETTINGS = {'default': {}, 'presolve off': dict(presolve_enable=False),
            'equilibration off': dict(equilibrate_enable=False),
            'equilibration 3 its': dict(equilibrate_max_iter=3),
            'equilibration 1 it': dict(equilibrate_max_iter=1),
            'faer': dict(direct_solve_method='faer')}


class Counts:
    """A plan's Clarabel work, from its solver events: solvers made, interior-point
    iterations, set-up (``DefaultSolver(...)`` and ``update``) and solve seconds."""

    def __init__(self):
        self.made = self.iterations = 0
        self.setup = self.solve = self.wall = 0.0

    def __call__(self, event):
        if event.backend != 'clarabel':
            return
        if event.action == 'solve':
            self.solve += event.seconds
            self.iterations += event.iterations
        else:
            self.setup += event.seconds
            self.made += event.action == 'setup'


def configured(config, listener=None):
    """The optimizer settings of ``config`` (a CONFIGS entry), events to ``listener``."""
    config = dict(config)
    clarabel_options = tuple(config.pop('clarabel', {}).items())
    return OptimizerSettings(solver=SolverSettings(screening=Screening(**config),
                                                   clarabel=clarabel_options,
                                                   listener=listener))


def one_plan(robot, contour, opts, config):
    counts = Counts()
    start = time.perf_counter()
    res = plan(robot, contour, opts, settings=configured(config, counts))
    seconds = time.perf_counter() - start
    counts.wall = sum(s['seconds'] for s in res.solves)
    return seconds, res, counts, res.screens


def bench_plans(cases, configs, repeats):
    print('| case | config | plan s | ratio | solvers made | IP its | set-up ms | solve ms | '
          'solve() wall ms | screened / extra rounds / whole | objective | rel. diff |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|')
    for case in cases:
        robot_name, problem, m = case.split(':')
        robot = load_robot(config_dir() / f'{robot_name}.yaml')
        contour = load_contour(config_dir() / 'contours' / 'paper_circle.yaml', robot=robot)
        opts = PlanOptions(problem=problem, segments=int(m),
                           force=FORCE[robot_name] if problem == 'margin' else None)
        plan(robot, contour, opts, settings=configured(CONFIGS[configs[0]]))
        best = {}
        for _ in range(repeats):
            for name in configs:
                run = one_plan(robot, contour, opts, CONFIGS[name])
                if name not in best or run[0] < best[name][0]:
                    best[name] = run
        ref = best[configs[0]]
        for name in configs:
            seconds, res, c, log = best[name]
            extra = sum(e['rounds'] - 1 for e in log if e['status'] == 'optimal')
            whole = sum(e['status'] is None for e in log)
            obj, ref_obj = res.objective, ref[1].objective
            diff = ('' if obj is None or ref_obj is None
                    else f'{abs(obj - ref_obj) / max(abs(ref_obj), 1e-300):.1e}')
            print(f'| {case} | {name} | {seconds:.3f} | {seconds / ref[0]:.2f} | {c.made} | '
                  f'{c.iterations} | {1e3 * c.setup:.1f} | {1e3 * c.solve:.1f} | '
                  f'{1e3 * c.wall:.1f} | {len(log)} / {extra} / {whole} | '
                  f'{"" if obj is None else f"{obj:.6g}"} | {diff} |', flush=True)


def bench_dumps(path, repeats):
    with open(path, 'rb') as fh:
        problems = pickle.load(fh)
    print('\n| settings | total ms | ' + ' | '.join(
        f'{A.shape[0]}x{A.shape[1]}' for _, _, A, _, _ in problems) + ' |')
    print('|---|---|' + '---|' * len(problems))
    best = {}
    for _ in range(repeats):
        for name, options in SETTINGS.items():
            for i, (P, q, A, b, cones) in enumerate(problems):
                settings = clarabel.DefaultSettings()
                settings.verbose = False
                settings.iterative_refinement_enable = False
                for key, value in options.items():
                    setattr(settings, key, value)
                made = [getattr(clarabel, kind)(size) for kind, size in cones]
                start = time.perf_counter()
                solver = clarabel.DefaultSolver(P, q, A, b, made, settings)
                mid = time.perf_counter()
                out = solver.solve()
                run = (mid - start, time.perf_counter() - mid, out.iterations, out.obj_val)
                key = (name, i)
                if key not in best or sum(run[:2]) < sum(best[key][:2]):
                    best[key] = run
    for name in SETTINGS:
        runs = [best[(name, i)] for i in range(len(problems))]
        same = ['' if abs(r[3] - best[('default', i)][3])
                <= 1e-6 * (1 + abs(best[('default', i)][3])) else ' (other optimum)'
                for i, r in enumerate(runs)]
        print(f'| {name} | {1e3 * sum(r[0] + r[1] for r in runs):.1f} | ' + ' | '.join(
            f'{1e3 * r[0]:.1f} + {1e3 * r[1]:.1f} / {r[2]}{s}' for r, s in zip(runs, same))
            + ' |')


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--cases', default=CASES)
    ap.add_argument('--configs', default='whole,today,default')
    ap.add_argument('--repeats', type=int, default=5)
    ap.add_argument('--dumps', default=None)
    ap.add_argument('--dump-repeats', type=int, default=5)
    args = ap.parse_args()
    configs = args.configs.split(',')
    unknown = sorted(set(configs) - set(CONFIGS))
    if unknown:
        ap.error(f'unknown configs {unknown}; choose from {sorted(CONFIGS)}')
    print(subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip())
    if args.cases:
        bench_plans(args.cases.split(','), configs, args.repeats)
    if args.dumps:
        bench_dumps(args.dumps, args.dump_repeats)
    print(subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip())


if __name__ == '__main__':
    main()
