"""Time law cost and result vs program size (not a test): synthetic raster finishing passes
over a wavy surface with tool tilts and rapids between passes, like a CAM flowline output.

    python bench/bench_timelaw.py --moves 10000,100000

Prints a Markdown table: moves, build CPU/wall s, sampling at 1 kHz (CPU s), cycle time vs
nominal, the largest path deviation and the feed-reduction reasons.
"""
import argparse
import time

import numpy as np

from lap_planner.programs.contour import ProgramContour
from lap_planner.programs.toolpath import LINEAR, RAPID, Toolpath


def raster(moves, passes=20, feed=0.03):
    """``passes`` back-and-forth passes of ``moves / passes`` chords each over a 40 mm
    square, z on a wavy surface, the tool tilted along the pass; a 3-move rapid (lift,
    traverse, plunge) between passes."""
    per = max(2, moves // passes - 3)
    pts, axes, kind = [], [], []
    for p in range(passes):
        s = np.linspace(0, 1, per + 1)
        x = 0.04 * (s - 0.5) * (1 if p % 2 == 0 else -1)
        y = np.full_like(s, 0.04 * (p / max(passes - 1, 1) - 0.5))
        z = 0.25 + 0.002 * np.sin(2 * np.pi * 3 * x / 0.04) * np.cos(2 * np.pi * y / 0.04)
        tilt = 0.1 * np.sin(2 * np.pi * s)
        a = np.stack([np.sin(tilt), 0 * tilt, np.cos(tilt)], 1)
        seg = np.stack([x, y, z], 1)
        if pts:
            last = pts[-1][-1]
            lift = [last + [0, 0, 0.003], seg[0] + [0, 0, 0.003]]
            pts.append(np.array(lift))
            axes.append(np.tile(axes[-1][-1], (2, 1)))
            kind += [RAPID] * 3
            # the plunge is the rapid to the next pass's first point
            axes[-1][-1] = a[0]
        pts.append(seg)
        axes.append(a)
        kind += [LINEAR] * per
    pts, axes = np.vstack(pts), np.vstack(axes)
    kind = np.array(kind)
    n = len(kind)
    return Toolpath(pts, axes, np.where(kind == RAPID, np.nan, feed), np.full(n, np.nan), kind,
                    kind != RAPID, np.arange(1, n + 1), source='raster', frame='machine')


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--moves', default='10000,100000')
    args = parser.parse_args()
    print('| moves | build CPU s | build wall s | sample 1 kHz CPU s | cycle s | nominal s | '
          'ratio | max deviation mm | reductions (moves) |')
    print('|---|---|---|---|---|---|---|---|---|')
    for moves in (int(m) for m in args.moves.split(',')):
        tp = raster(moves)
        c0, w0 = time.process_time(), time.perf_counter()
        contour = ProgramContour(tp)
        build_cpu, build_wall = time.process_time() - c0, time.perf_counter() - w0
        t = np.linspace(0, contour.duration, int(contour.duration * 1000) + 1)
        c0 = time.process_time()
        for chunk in np.array_split(t, max(1, len(t) // 100_000)):
            contour.sample(chunk, 0.1)
        sample_cpu = time.process_time() - c0
        rep = contour.report(moves=False)
        red = ', '.join(f"{k} {v['moves']}" for k, v in rep['feed_reductions'].items())
        print(f"| {tp.moves} | {build_cpu:.2f} | {build_wall:.2f} | {sample_cpu:.2f} | "
              f"{rep['cycle_time_s']:.1f} | {rep['nominal_time_s']:.1f} | "
              f"{rep['cycle_time_ratio']:.3f} | {1e3 * rep['path_deviation']['max_m']:.4f} | "
              f"{red} |", flush=True)


if __name__ == '__main__':
    main()
