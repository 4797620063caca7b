"""Benchmark: long part programs planned P2 end to end in windows, verified at 1 kHz.

For each program length (minutes) and worker count, a fresh process generates the flowline
finishing program of ``bench/make_program.py`` (analytic surface, or opencamlib's
drop-cutter with ``--ocl``), builds its contour, plans it with
``lap_planner.optimizer.windows.plan_program`` and reports wall time (contour + plan), the
plan's share of the machining time, CPU seconds (the planning process and its workers: on
a shared machine the wall time mostly measures the other jobs; ``plan_cpu_s`` those of the
plan alone, and ``throughput``, machining seconds per planning CPU second), peak memory (the planning
process and its largest worker, and their sum as an upper bound of what was resident at
once) and the verdict.

    .venv/bin/python bench/bench_programs.py [--minutes 1,2,5,10,20] [--workers 1,2]
        [--robot stewart] [--window-segments 100] [--window 20] [--ocl] [--json]

Prints a Markdown table. The machine is shared (say so when quoting numbers).
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

sys.path.insert(0, str(Path(__file__).resolve().parent))     # make_program


def one(minutes, workers, robot_name, segments, window, use_ocl):
    """One measurement in this process; returns a dict."""
    from make_program import make_program, program_contour

    from lap_planner.optimizer import PlanOptions
    from lap_planner.optimizer.windows import plan_program
    from lap_planner.paths import config_dir
    from lap_planner.robots import load_robot
    robot = load_robot(config_dir() / f'{robot_name}.yaml')
    start = time.perf_counter()
    program = make_program(minutes=minutes, use_ocl=use_ocl)
    contour = program_contour(program)
    built = time.perf_counter() - start
    opts = PlanOptions(problem='p2', window_segments=segments, window=window)
    before = _cpu()
    res = plan_program(robot, contour, opts, workers=workers)
    plan_cpu = _cpu() - before
    total = time.perf_counter() - start
    self_use = resource.getrusage(resource.RUSAGE_SELF)
    kids_use = resource.getrusage(resource.RUSAGE_CHILDREN)
    me, kids = self_use.ru_maxrss / 1024.0, kids_use.ru_maxrss / 1024.0
    cpu = (self_use.ru_utime + self_use.ru_stime + kids_use.ru_utime + kids_use.ru_stime)
    v = res.verification
    return {'minutes': minutes, 'workers': workers, 'duration_s': contour.duration,
            'cl_points': len(program['t']), 'passes': program['passes'],
            'windows': len(res.windows), 'window_s': res.window_seconds,
            'overlap_s': res.overlap_seconds, 'segments': len(res.t) - 1 if res.t is not None
            else None, 'contour_s': built, 'plan_s': res.solve_time_s, 'total_s': total,
            'share_of_machining': total / contour.duration, 'cpu_s': cpu,
            'cpu_per_worker_s': cpu / workers, 'plan_cpu_s': plan_cpu,
            'throughput': contour.duration / plan_cpu, 'rss_main_mb': me,
            'rss_worker_mb': kids, 'rss_sum_mb': me + (workers if workers > 1 else 0) * kids,
            'success': res.success, 'f_const': res.f_const,
            'dense_rate_hz': None if v is None else v.dense_rate,
            'max_violation_fraction': None if v is None else v.dense.fraction,
            'joint_mismatch': res.joint_mismatch, 'error': res.error[:300],
            'iterations': len(res.iterations), 'source': program['source']}


def _cpu():
    """CPU seconds of this process and its reaped children (the pool's workers)."""
    me, kids = (resource.getrusage(who) for who in (resource.RUSAGE_SELF,
                                                    resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def main(argv=None):
    from lap_planner.optimizer import PlanOptions
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--minutes', default='1,2,5,10,20')
    p.add_argument('--workers', default='1,2')
    p.add_argument('--robot', default='stewart')
    p.add_argument('--window-segments', type=int, default=PlanOptions().window_segments,
                   help='grid segments per window (PlanOptions.window_segments)')
    p.add_argument('--window', type=float, default=None, help='core length, s (auto)')
    p.add_argument('--ocl', action='store_true', help="path by opencamlib's drop-cutter")
    p.add_argument('--json', action='store_true', help='one JSON object per line')
    p.add_argument('--one', nargs=2, metavar=('MINUTES', 'WORKERS'), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.one:
        out = one(float(args.one[0]), int(args.one[1]), args.robot, args.window_segments,
                  args.window, args.ocl)
        print(json.dumps(out))
        return 0
    rows = []
    for minutes in [float(m) for m in args.minutes.split(',')]:
        for workers in [int(w) for w in args.workers.split(',')]:
            cmd = [sys.executable, __file__, '--one', str(minutes), str(workers), '--robot',
                   args.robot, '--window-segments', str(args.window_segments)]
            if args.window:
                cmd += ['--window', str(args.window)]
            if args.ocl:
                cmd.append('--ocl')
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                print(done.stderr, file=sys.stderr)
                continue
            row = json.loads(done.stdout.strip().splitlines()[-1])
            rows.append(row)
            if args.json:
                print(json.dumps(row), flush=True)
            else:
                print(f'# {minutes:g} min, {workers} workers: {row["total_s"]:.1f} s, '
                      f'{"ok" if row["success"] else "FAILED " + row["error"]}',
                      file=sys.stderr, flush=True)
    if not args.json:
        print(table(rows))
    return 0


def table(rows):
    head = ('| program min | CL points | windows | workers | contour s | plan s | total s | '
            'CPU s (per worker) | % of machining | peak RSS main / worker / sum MB | P2 f [N] | '
            'worst violation | verified |')
    lines = [head, '|' + '---|' * 13]
    for r in rows:
        force = '' if r['f_const'] is None else f'{r["f_const"]:.2f}'
        worst = ('' if r['max_violation_fraction'] is None
                 else f'{100 * r["max_violation_fraction"]:.3f} %')
        lines.append(
            f'| {r["minutes"]:g} ({r["duration_s"]:.0f} s) | {r["cl_points"]} | '
            f'{r["windows"]} x {r["window_s"]:.1f} s | {r["workers"]} | {r["contour_s"]:.1f} | '
            f'{r["plan_s"]:.1f} | {r["total_s"]:.1f} | {r["cpu_s"]:.0f} '
            f'({r["cpu_per_worker_s"]:.0f}) | {100 * r["share_of_machining"]:.1f} | '
            f'{r["rss_main_mb"]:.0f} / {r["rss_worker_mb"]:.0f} / {r["rss_sum_mb"]:.0f} | '
            f'{force} | {worst} | {"ok" if r["success"] else "FAILED"} |')
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
