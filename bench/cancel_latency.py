"""Cancel latency in every phase of a plan: cancel at a series of instants into the plan and
measure the time from ``cancel()`` turning true to ``plan`` returning.

    .venv/bin/python bench/cancel_latency.py [--segments 3000] [--duration 10]
        [--delays 0.1,0.3,...] [--problem p2] [--method default]
    .venv/bin/python bench/cancel_latency.py --program [--passes 6] [--window 2.5]
        [--workers 2]

For each delay one plan (Stewart, the paper's circle stretched to ``--duration`` s) is
cancelled; the phase is the innermost lap_planner function the main thread was in when
the cancel came. The target is at most 0.5 s everywhere.

``--program``: a part program (``bench/make_program.py``) planned in windows over worker
processes (``windows.plan_program``, as the node plans a long ``~/program``), cancelled at
each delay; the node's ``~/cancel`` answer is this latency plus a DDS round trip. The
target is at most 1 s at a load of 4 on 2 cores.
"""
import argparse
import os
import sys
import threading
import time
import traceback

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

from lap_planner.contours.paper_circle import PaperCircle  # noqa: E402
from lap_planner.optimizer import PlanOptions, plan  # noqa: E402
from lap_planner.paths import config_dir  # noqa: E402
from lap_planner.robots import load_robot  # noqa: E402


def phase(frame):
    """``module.function`` of the innermost lap_planner frame in the stack of ``frame``."""
    frames = [f for f in traceback.extract_stack(frame) if f'{os.sep}lap_planner{os.sep}'
              in f.filename]
    if not frames:
        return '-'
    f = frames[-1]
    return f'{os.path.basename(f.filename)[:-3]}.{f.name}'


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--segments', type=int, default=3000)
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--problem', default='p2')
    parser.add_argument('--method', default='default')
    parser.add_argument('--delays', default='0.1,0.3,0.6,1,1.5,2,3,4,5,6,8,10,12,15,20')
    parser.add_argument('--program', action='store_true')
    parser.add_argument('--passes', type=int, default=6)
    parser.add_argument('--window', type=float, default=2.5)
    parser.add_argument('--workers', type=int, default=2)
    args = parser.parse_args()
    if args.program:
        return program_latency(args)
    robot = load_robot(config_dir() / 'stewart.yaml')
    contour = PaperCircle(duration=args.duration)
    opts = PlanOptions(problem=args.problem, method=args.method, segments=args.segments)
    print('| delay s | phase at cancel | latency s |')
    print('|---|---|---|')
    cancel_table(args.delays, lambda cancel: plan(robot, contour, opts, cancel=cancel),
                 lambda res: f'{res.solve_time_s:.1f} s')


def cancel_table(delays, run, ended):
    """For each delay: ``run(cancel)`` with ``cancel()`` turning true after it; one table
    row with the phase the main thread was in and the time from the cancel to the return
    (``ended(result)`` says what a plan that ended first did)."""
    main_id = threading.main_thread().ident
    worst = 0.0
    for delay in (float(d) for d in delays.split(',')):
        flag, fired = threading.Event(), {}

        def fire():
            fired['where'] = phase(sys._current_frames()[main_id])
            fired['t'] = time.perf_counter()
            flag.set()
        timer = threading.Timer(delay, fire)
        timer.start()
        res = run(flag.is_set)
        back = time.perf_counter()
        timer.cancel()
        if 't' not in fired:
            print(f'| {delay:g} | (plan ended first, {ended(res)}) | |')
            break
        worst = max(worst, back - fired['t'])
        print(f'| {delay:g} | {fired["where"]} | {back - fired["t"]:.3f} |', flush=True)
    print(f'\nworst latency {worst:.3f} s')


def program_latency(args):
    """Cancel a windowed program plan at each delay: the time to its return."""
    import importlib.util
    import tempfile

    from lap_planner.optimizer.windows import plan_program
    from lap_planner.programs.contour import job_contour
    from lap_planner.programs.job import job_from_text
    here = os.path.dirname(os.path.abspath(__file__))
    spec = importlib.util.spec_from_file_location('make_program',
                                                  os.path.join(here, 'make_program.py'))
    mp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mp)
    robot = load_robot(config_dir() / 'stewart.yaml')
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, 'part.apt')
        mp.write_apt(mp.make_program(passes=args.passes, width=0.03), path)
        with open(path) as f:
            job = job_from_text(f.read(), format='apt', placement='auto', source=path)
    contour = job_contour(job, robot=robot)
    opts = PlanOptions(problem=args.problem, window_segments=50, window=args.window,
                       workers=args.workers)
    print(f'program {contour.duration:.1f} s, window {args.window} s, {args.workers} '
          'workers\n\n| delay s | phase at cancel | latency s |\n|---|---|---|')
    cancel_table(args.delays, lambda cancel: plan_program(robot, contour, opts,
                                                          cancel=cancel),
                 lambda res: f'success {res.success}')


if __name__ == '__main__':
    main()
