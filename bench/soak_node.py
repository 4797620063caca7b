"""Soak the node: N plans of random sizes over DDS, reporting the node's resident memory.

    PYTHONPATH=test .venv/bin/python bench/soak_node.py [--plans 200] [--seed 1]
        [--max-segments 300]
    PYTHONPATH=test .venv/bin/python bench/soak_node.py --sweep 100:3500:200 [--then 20]
        [--budget 1024] [--duration 10]

Each case sets a random ``segments`` (20 .. max) and problem, publishes a random small
circle (2 .. 12 s, 20 .. 200 poses) and calls ``~/plan``; the node's VmRSS (from
/proc/<pid>/status) is sampled after every plan. Prints the RSS after the first plan, the
largest, the last, and the growth over the second half (a leak shows as a steady slope).
``--sweep`` (``FIRST:LAST:STEP`` or a list): one p2 plan of a ``--duration`` circle per
``segments``, then ``--then`` plans at 200 segments, on a node with ``memory_budget_mb`` =
``--budget``; after each plan the node's VmRSS and VmHWM (its peak so far) against the
bound ``budget + base``, ``base`` the RSS after a first 20-segment plan (imports, robot,
solvers loaded). Exits 1 if any plan's RSS exceeds the bound.
"""
import argparse
import random
import shutil
import sys
import tempfile
import time
from pathlib import Path

from lap_planner.ros import messages as rm
from support.node import NodeProcess, Supervisor, small_circle


def rss_mb(pid, field='VmRSS'):
    """The node's ``VmRSS`` (or ``VmHWM``: the peak) in MB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith(f'{field}:'):
            return int(line.split()[1]) / 1024
    return float('nan')


def segment_list(text):
    """``FIRST:LAST:STEP`` or ``A,B,...`` as a list of ints."""
    if ':' in text:
        first, last, step = (int(x) for x in text.split(':'))
        return list(range(first, last + 1, step))
    return [int(x) for x in text.split(',')]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--plans', type=int, default=200)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--max-segments', type=int, default=300)
    ap.add_argument('--sweep', default='')
    ap.add_argument('--then', type=int, default=20)
    ap.add_argument('--budget', type=int, default=1024, help='memory_budget_mb, MB')
    ap.add_argument('--duration', type=float, default=10.0, help='s, the swept circle')
    args = ap.parse_args()
    if args.sweep:
        return sweep(segment_list(args.sweep), args.then, args.budget, args.duration)
    rng = random.Random(args.seed)
    tmp = tempfile.mkdtemp(prefix='lap_planner_soak_')
    node = NodeProcess(tmp, record=False)
    sup = Supervisor(node.domain, 'soak')
    try:
        assert sup.ready(), 'planner did not come up'
        rss, failures, t0 = [], 0, time.monotonic()
        for k in range(args.plans):
            res = sup.set(segments=rng.randrange(20, args.max_segments + 1),
                          problem=rng.choice(['p1', 'p2', 'margin']),
                          force=rng.uniform(0.0, 30.0))       # N, margin's given force
            assert all(r.successful for r in res), [r.reason for r in res]
            duration = rng.uniform(2.0, 12.0)
            msg = rm.contour_to_path(*small_circle(radius=rng.uniform(0.005, 0.04),
                                                   n=rng.randrange(20, 201),
                                                   duration=duration), start=10.0 * k)
            sup.send_contour(msg)
            ok, report = sup.plan(timeout=600)
            failures += not ok
            assert report['contour']['sha256'] == rm.path_digest(msg), report['contour']
            rss.append(rss_mb(node.proc.pid))
            if k % 20 == 19:
                print(f'{k + 1:4d} plans: RSS {rss[-1]:.0f} MB (max {max(rss):.0f} MB), '
                      f'{time.monotonic() - t0:.0f} s', flush=True)
        half = rss[len(rss) // 2:]
        print(f'node RSS over {args.plans} plans (segments 20..{args.max_segments}, '
              f'p1/p2/margin, 2-12 s contours): first {rss[0]:.0f} MB, max {max(rss):.0f} MB, '
              f'last {rss[-1]:.0f} MB, second-half growth {half[-1] - half[0]:+.0f} MB; '
              f'{failures} plans unsuccessful (answered), {time.monotonic() - t0:.0f} s')
    finally:
        sup.close()
        node.stop()
        shutil.rmtree(tmp, ignore_errors=True)


def sweep(segments, then, budget, duration):
    """RSS after one plan per ``segments`` value, then after ``then`` plans at 200, against
    ``budget + base``; 1 if any exceeds it."""
    tmp = tempfile.mkdtemp(prefix='lap_planner_soak_')
    node = NodeProcess(tmp, record=False, memory_budget_mb=budget)
    sup = Supervisor(node.domain, 'soak')
    over = 0
    try:
        assert sup.ready(), 'planner did not come up'
        start = rss_mb(node.proc.pid)
        for k, m in enumerate([20] + list(segments) + [200] * then):
            assert all(r.successful for r in sup.set(segments=m, problem='p2'))
            sup.send_contour(rm.contour_to_path(*small_circle(duration=duration),
                                                start=10.0 * k))
            ok, report = sup.plan(timeout=1200)
            rss, peak = rss_mb(node.proc.pid), rss_mb(node.proc.pid, 'VmHWM')
            if k == 0:
                base = rss
                print(f'budget {budget} MB; RSS at start {start:.0f} MB, after a 20-segment '
                      f'plan (base) {base:.0f} MB: bound {budget + base:.0f} MB', flush=True)
                continue
            over += rss > budget + base
            print(f'segments {m:5d}: {"ok" if ok else report["error"][:60]}, estimate '
                  f'{report.get("memory_estimate_mb") or 0:6.0f} MB, RSS {rss:5.0f} MB, '
                  f'peak {peak:5.0f} MB{"  OVER" if rss > budget + base else ""}', flush=True)
        print(f'{over} of {len(segments) + then} plans left the RSS above budget + base')
    finally:
        sup.close()
        node.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    return 1 if over else 0

if __name__ == '__main__':
    sys.exit(main())
