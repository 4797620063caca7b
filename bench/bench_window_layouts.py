"""P2 of one program in several window layouts: P2 is one number for the whole program (the
largest constant force every cutting move carries), so the layouts must agree to the
issue's 0.1 %. Prints one line per layout (windows, core length, step, P2 force, its
deviation from the first layout, verdict, seconds) and exits 1 if two disagree.

    .venv/bin/python bench/bench_window_layouts.py --minutes 1 --windows 13.7,6.9,5
    .venv/bin/python bench/bench_window_layouts.py --minutes 2 --windows 18.9,14.2

The first is the 22:32 idle-machine case (216.18 N in 4 windows vs 235.74 N in 8 before the
overlapping pass counted a window's force only near its core)."""
import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from make_program import make_program, program_contour  # noqa: E402

from lap_planner import paths  # noqa: E402
from lap_planner.optimizer import PlanOptions  # noqa: E402
from lap_planner.optimizer.windows import plan_program  # noqa: E402
from lap_planner.robots import load_robot  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--minutes', type=float, default=1.0)
    p.add_argument('--windows', default='13.7,6.9,5', help='core lengths, s')
    p.add_argument('--window-segments', type=int, default=PlanOptions().window_segments,
                   help='grid segments per core (PlanOptions.window_segments)')
    p.add_argument('--workers', type=int, default=1)
    p.add_argument('--robot', default='stewart')
    args = p.parse_args(argv)
    robot = load_robot(paths.config_dir() / f'{args.robot}.yaml')
    contour = program_contour(make_program(minutes=args.minutes))
    print(f'program {contour.duration:.1f} s, {args.window_segments} segments per core, '
          f'{args.workers} workers')
    first, ok = None, True
    for window in (float(w) for w in args.windows.split(',')):
        t0 = time.perf_counter()
        r = plan_program(robot, contour, PlanOptions(problem='p2',
                                                     window_segments=args.window_segments,
                                                     window=window), workers=args.workers)
        f = r.f_const
        first = f if first is None else first
        dev = 100.0 * (f - first) / first if f and first else float('nan')
        ok = ok and r.success and abs(dev) <= 0.1
        print(f'{len(r.windows):3d} windows x {r.window_seconds:5.2f} s, h {r.t[1] - r.t[0]:.4f} '
              f's: P2 {f:8.3f} N ({dev:+.4f} %), {"verified" if r.success else r.error[:80]}, '
              f'{time.perf_counter() - t0:.1f} s', flush=True)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
