"""A realistic 5-axis finishing program of any length, for the long-program benchmark.

A flowline finishing pass with a ball-end mill over a free-form surface (two crossed waves
and a saddle, about 6 mm of relief over an 80 x 80 mm patch): one-way (climb) passes along
X at a constant programmed feed, each followed by a retract along the tool axis, a rapid
back to the start of the next pass at clearance height and a plunge; the tool axis is the
surface normal with a lead angle in the feed direction (what a CAM system's 5-axis
"surface normal + lead" strategy writes). The path comes either from the analytic surface or,
with ``--ocl``, from opencamlib's drop-cutter over an STL triangulation of it (a real CAM
kernel: ``BallCutter`` + ``PathDropCutter``); the tool axis is then the normal of the
ball-centre surface, estimated from the CL points themselves.

The time law is the one of a CNC that stops exactly at every move end (G61): every move is
rest to rest, its speed rising and falling by a quintic smoothstep over ``ramp`` seconds
(C2 speed, so the feed-forward forces are continuous), at the programmed feed on cutting
moves and at ``rapid_feed`` on rapids. The stepover is chosen so that the program lasts the
requested number of minutes.

Frames: the program is made in the workpiece frame (Z up, machined side up, CAM tool axis
from the tip towards the spindle); the placement used for the machine is a half turn about
X plus a translation to ``centre``, so that the tool points up into a workpiece above the
platform as in the paper's example (the planner's ``w`` from the platform towards the tip is
minus the CAM axis in the machine frame).

    .venv/bin/python bench/make_program.py --minutes 20 --csv out/program.csv \\
        [--apt out/program.apt] [--ocl]

Library use (bench and tests): ``make_program(minutes=...) -> dict`` and
``program_contour(program) -> ProgramCLContour`` (a ``CutterLocationContour`` with a
``cutting_mask``).
"""
import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lap_planner.contours.cutter_location import CutterLocationContour

PATCH = 0.080           # m, side of the machined patch (workpiece frame, centred at 0)
BALL = 0.005            # m, ball-end radius
FEED = 1.0 / 60.0       # m/s, programmed finishing feed (1000 mm/min)
RAPID = 0.08            # m/s, rapid feed
RAMP = 1.0              # s, speed ramp of every move (rest to rest)
CLEARANCE = 0.004       # m, retract along the tool axis
LEAD = np.radians(5.0)  # lead angle, rad, tool tilted in the feed direction
CENTRE = np.array([0.0, 0.0, 0.275])   # machine-frame tool tip at the patch centre, m
RATE = 20.0             # Hz, time stamps of the CL table


def surface(x, y):
    """Height of the free-form surface (workpiece frame), m, and its gradient."""
    a, b, c = 0.002, 0.0015, 0.4
    kx, ky = 2 * np.pi / 0.09, 2 * np.pi / 0.13
    z = (a * np.sin(kx * x + 0.5) * np.cos(ky * y) + b * np.cos(0.7 * kx * y + 0.3 * kx * x)
         + c * (x * x - 0.6 * y * y))
    zx = (a * kx * np.cos(kx * x + 0.5) * np.cos(ky * y)
          - 0.3 * kx * b * np.sin(0.7 * kx * y + 0.3 * kx * x) + 2 * c * x)
    zy = (-a * ky * np.sin(kx * x + 0.5) * np.sin(ky * y)
          - 0.7 * kx * b * np.sin(0.7 * kx * y + 0.3 * kx * x) - 1.2 * c * y)
    return z, zx, zy


def _smoothstep(u):
    """Quintic smoothstep: 0 -> 1 with zero first and second derivatives at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u * u)


def _profile(length, feed, ramp, rate):
    """Rest-to-rest arc length ``s(t)`` of one move sampled at ``rate``: the speed rises to
    ``feed`` by a quintic smoothstep over ``ramp`` s, runs and falls again (C2 speed); a move
    too short to reach the feed is one quintic smoothstep of position over
    ``max(ramp, 1.875 length / feed)`` (peak speed <= feed). Returns ``(times from the move's
    start, s)``; the last time is the duration."""
    if length <= feed * ramp:
        duration = max(ramp, 1.875 * length / feed)
        n = max(4, int(np.ceil(duration * rate)))
        t = np.linspace(0.0, duration, n + 1)
        return t, length * _smoothstep(t / duration)
    duration = length / feed + ramp
    n = max(4, int(np.ceil(duration * rate)))
    t = np.linspace(0.0, duration, n + 1)
    fine = np.linspace(0.0, duration, 40 * n + 1)
    v = feed * np.minimum(_smoothstep(fine / ramp), _smoothstep((duration - fine) / ramp))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(fine))])
    s *= length / s[-1]
    return t, np.interp(t, fine, s)


def _pass_points(y, n, use_ocl, stl_cutter=None, width=PATCH):
    """Tool tip and CAM axis along one pass at ``y`` (n points from -width/2 to +width/2)."""
    x = np.linspace(-width / 2, width / 2, n)
    if use_ocl:
        centre = _ocl_pass(stl_cutter, x, y)
        # normal of the ball-centre surface (parallel to the surface normal at the contact)
        zx = np.gradient(centre[:, 2], x)
        zy = (_ocl_pass(stl_cutter, x, y + 1e-4)[:, 2]
              - _ocl_pass(stl_cutter, x, y - 1e-4)[:, 2]) / 2e-4
    else:
        z, zx, zy = surface(x, np.full(n, y))
        normal = np.stack([-zx, -zy, np.ones(n)], axis=1)
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        centre = np.stack([x, np.full(n, y), z], axis=1) + BALL * normal
    normal = np.stack([-zx, -zy, np.ones(n)], axis=1)
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    # lead: tilt the axis about the pass's cross direction, leaning into the feed (+X)
    c, s = np.cos(LEAD), np.sin(LEAD)
    axis = np.stack([c * normal[:, 0] + s * normal[:, 2], normal[:, 1],
                     -s * normal[:, 0] + c * normal[:, 2]], axis=1)
    tip = centre - BALL * axis          # a ball's centre does not move when the axis tilts
    return tip, axis


def _ocl_surface():
    """opencamlib's STL surface of :func:`surface` and a ball cutter."""
    import opencamlib as ocl
    stl = ocl.STLSurf()
    g = np.linspace(-PATCH / 2 - 0.01, PATCH / 2 + 0.01, 81)
    X, Y = np.meshgrid(g, g, indexing='ij')
    Z = surface(X, Y)[0]
    P = [[ocl.Point(*map(float, (X[i, j], Y[i, j], Z[i, j]))) for j in range(len(g))]
         for i in range(len(g))]
    for i in range(len(g) - 1):
        for j in range(len(g) - 1):
            stl.addTriangle(ocl.Triangle(P[i][j], P[i + 1][j], P[i + 1][j + 1]))
            stl.addTriangle(ocl.Triangle(P[i][j], P[i + 1][j + 1], P[i][j + 1]))
    cutter = ocl.BallCutter(2 * BALL, 0.05)
    return ocl, stl, cutter


def _ocl_pass(stl_cutter, x, y):
    """Ball centres along a line at ``y`` by opencamlib's drop-cutter."""
    ocl, stl, cutter = stl_cutter
    pdc = ocl.PathDropCutter()
    pdc.setSTL(stl)
    pdc.setCutter(cutter)
    pdc.setZ(-0.1)
    pdc.setSampling(float(x[1] - x[0]) / 2)
    path = ocl.Path()
    path.append(ocl.Line(ocl.Point(float(x[0]), float(y), 0.0),
                         ocl.Point(float(x[-1]), float(y), 0.0)))
    pdc.setPath(path)
    pdc.run()
    cl = np.array([[p.x, p.y, p.z] for p in pdc.getCLPoints()])
    order = np.argsort(cl[:, 0])
    cl = cl[order]
    z = np.interp(x, cl[:, 0], cl[:, 2])
    return np.stack([x, np.full(len(x), y), z + BALL], axis=1)   # CL tip + r: ball centre


def make_program(minutes=20.0, feed=FEED, rapid_feed=RAPID, ramp=RAMP, use_ocl=False,
                 rate=RATE, passes=None, width=PATCH):
    """The program as a CL table in the machine frame: ``t`` (s), ``positions`` (tool tip,
    m), ``axes`` (``w``, platform towards tip), ``cutting`` (per point: on a cutting pass),
    plus the workpiece-frame ``moves`` (for the APT writer) and the ``stepover``.
    ``passes`` (default: as many as fill ``minutes``) of length ``width`` (m) each, spread
    over the patch."""
    cut_t, cut_s = _profile(width, feed, ramp, rate)
    per_pass = 2 * _profile(CLEARANCE, feed, ramp, rate)[0][-1] + cut_t[-1] + \
        _profile(width, rapid_feed, ramp, rate)[0][-1]       # the rapid back (about width)
    if passes is None:
        passes = max(1, int(round(minutes * 60.0 / per_pass)))
    ys = np.linspace(-PATCH / 2, PATCH / 2, passes) if passes > 1 else np.array([0.0])
    stl_cutter = _ocl_surface() if use_ocl else None
    n_pts = max(50, int(round(width / 0.0005)))
    t_all, tip_all, axis_all, cut_all, moves = [], [], [], [], []
    clock = 0.0

    def add(times, tips, axes, cutting, kind):
        nonlocal clock
        start = 1 if t_all else 0      # the first sample repeats the previous move's end
        t_all.append(clock + times[start:])
        tip_all.append(tips[start:])
        axis_all.append(axes[start:])
        cut_all.append(np.full(len(times) - start, cutting))
        moves.append((kind, tips, axes))
        clock += times[-1]

    def straight(a, b, wa, wb, f, cutting, kind):
        length = float(np.linalg.norm(b - a))
        times, s = _profile(max(length, 1e-6), f, ramp, rate)
        u = (s / s[-1])[:, None]
        axes = (1 - u) * wa + u * wb
        add(times, a + u * (b - a), axes / np.linalg.norm(axes, axis=1)[:, None], cutting,
            kind)

    for k, y in enumerate(ys):
        tip, axis = _pass_points(y, n_pts, use_ocl, stl_cutter, width)
        if k > 0:
            prev_tip, prev_axis = tip_all[-1][-1], axis_all[-1][-1]
            up_end = prev_tip + CLEARANCE * prev_axis
            straight(prev_tip, up_end, prev_axis, prev_axis, feed, False, 'retract')
            above = tip[0] + CLEARANCE * axis[0]
            straight(up_end, above, prev_axis, axis[0], rapid_feed, False, 'rapid')
            straight(above, tip[0], axis[0], axis[0], feed, False, 'plunge')
        # the pass itself at the programmed feed, arc length along the polyline
        seg = np.linalg.norm(np.diff(tip, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        times, s = _profile(arc[-1], feed, ramp, rate)
        pos = np.stack([np.interp(s, arc, tip[:, i]) for i in range(3)], axis=1)
        ax = np.stack([np.interp(s, arc, axis[:, i]) for i in range(3)], axis=1)
        add(times, pos, ax / np.linalg.norm(ax, axis=1)[:, None], True, 'cut')
        moves[-1] = ('cut', tip, axis)
    t = np.concatenate(t_all)
    tip_w = np.concatenate(tip_all)
    axis_w = np.concatenate(axis_all)
    # placement: half turn about X, then the patch centre to CENTRE; w = -(CAM axis)
    flip = np.array([1.0, -1.0, -1.0])
    positions = tip_w * flip + CENTRE
    axes = -(axis_w * flip)
    return {'t': t, 'positions': positions, 'axes': axes, 'cutting': np.concatenate(cut_all),
            'moves': moves, 'stepover': float(ys[1] - ys[0]) if passes > 1 else 0.0,
            'passes': passes, 'feed': feed, 'rapid_feed': rapid_feed,
            'source': 'opencamlib drop-cutter' if use_ocl else 'analytic surface'}


class ProgramCLContour(CutterLocationContour):
    """A CL table with a cutting flag per point: ``cutting_mask(t)`` is the flag of the
    nearest point (False on retracts, rapids and plunges: no cutting force there).

    The rotation-minimising frame is integrated in time steps of ``FRAME_STEP`` by composing
    the exact rotations ``exp([omega0] dt)`` (``omega0 = w x w_dot`` at each step's midpoint)
    with a parallel prefix product, instead of the base class's adaptive ODE solve with one
    Python call per step (11 s per minute of program, measured): 0.1 s for 20 minutes.
    """

    FRAME_STEP = 1e-3

    def __init__(self, t, positions, axes, cutting, reference='tool_tip'):
        super().__init__(t, positions, axes, reference=reference)
        self.cutting = np.asarray(cutting, dtype=bool)

    def _integrate_frame(self):
        n = max(2, int(np.ceil(self.duration / self.FRAME_STEP)))
        grid = np.linspace(0.0, self.duration, n + 1)
        mid = 0.5 * (grid[1:] + grid[:-1])
        w, wd, _ = self._axis_derivatives(mid)
        rotvec = np.cross(w, wd) * np.diff(grid)[:, None]
        steps = Rotation.from_rotvec(rotvec).as_matrix()            # (n, 3, 3)
        prefix = _prefix_products(steps)                             # R_k ... R_1
        w0 = self._axis_derivatives(np.array([0.0]))[0][0]
        seed = np.eye(3)[np.argmin(np.abs(w0))]
        u0 = seed - w0 * (seed @ w0)
        u0 /= np.linalg.norm(u0)
        u = np.concatenate([u0[None], prefix @ u0], axis=0)          # (n + 1, 3)
        return _Transport(grid, u)

    def cutting_mask(self, t):
        t = np.asarray(t, dtype=float)
        idx = np.clip(np.searchsorted(self.times, t), 0, len(self.times) - 1)
        prev = np.clip(idx - 1, 0, None)
        near = np.where(np.abs(self.times[prev] - t) < np.abs(self.times[idx] - t), prev, idx)
        # a sample is cutting only if both neighbouring table points are (pass ends are rest)
        return self.cutting[near] & self.cutting[prev] & self.cutting[idx]


class _Transport:
    """``u(t)`` of the rotation-minimising frame, linear between the integration steps
    (a class, not a closure: the contour pickles, for spawned worker processes). The
    components are kept as contiguous rows: ``np.interp`` copies a strided column, a
    million steps each, on every call."""

    def __init__(self, grid, u):
        self.grid, self.u = grid, np.ascontiguousarray(np.asarray(u).T)

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.stack([np.interp(t, self.grid, row) for row in self.u])


def _prefix_products(m):
    """``[m0, m1 m0, m2 m1 m0, ...]`` for (n, 3, 3) matrices by a Hillis-Steele scan
    (log2 n batched products)."""
    out = m.copy()
    shift = 1
    while shift < len(out):
        out[shift:] = out[shift:] @ out[:-shift]
        shift *= 2
    return out


def program_contour(program):
    return ProgramCLContour(program['t'], program['positions'], program['axes'],
                            program['cutting'])


def write_csv(program, path):
    """The CL table, ``t,x,y,z,wx,wy,wz,cutting`` (machine frame, m, s)."""
    data = np.column_stack([program['t'], program['positions'], program['axes'],
                            program['cutting'].astype(float)])
    np.savetxt(path, data, delimiter=',', header='t,x,y,z,wx,wy,wz,cutting', comments='',
               fmt='%.9g')


def write_apt(program, path):
    """The same program as APT CL data (ISO 4343), workpiece frame, mm: what the CAM system
    would export before post-processing (feeds and rapids; the CNC's time law decides the
    times)."""
    lines = ['PARTNO/FLOWLINE FINISH', 'UNITS/MM', 'MULTAX/ON', 'LOADTL/1', 'SPINDL/18000,CLW',
             f'$$ {program["passes"]} passes, stepover {1e3 * program["stepover"]:.3f} mm, '
             f'ball {2e3 * BALL:.1f} mm, path from {program["source"]}',
             '$$ placement for the machine: half turn about X, tool tip at patch centre -> '
             f'{", ".join(f"{1e3 * c:g}" for c in CENTRE)} mm']
    feed_mm = 60e3 * program['feed']
    for kind, tips, axes in program['moves']:
        if kind == 'rapid':
            lines.append('RAPID')
            tips, axes = tips[-1:], axes[-1:]
        else:
            lines.append(f'FEDRAT/{feed_mm:.1f},MMPM')
            if kind != 'cut':
                tips, axes = tips[-1:], axes[-1:]
        for p, a in zip(tips, axes):
            lines.append('GOTO/' + ','.join(f'{1e3 * v:.4f}' for v in p) + ','
                         + ','.join(f'{v:.6f}' for v in a))
    lines += ['SPINDL/OFF', 'END', 'FINI']
    Path(path).write_text('\n'.join(lines) + '\n')


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--minutes', type=float, default=20.0)
    p.add_argument('--csv', help='write the machine-frame CL table here')
    p.add_argument('--apt', help='write the workpiece-frame APT CL data here')
    p.add_argument('--ocl', action='store_true', help="path by opencamlib's drop-cutter")
    args = p.parse_args(argv)
    prog = make_program(args.minutes, use_ocl=args.ocl)
    if args.csv:
        write_csv(prog, args.csv)
    if args.apt:
        write_apt(prog, args.apt)
    print(f'{prog["passes"]} passes, stepover {1e3 * prog["stepover"]:.3f} mm, '
          f'{prog["t"][-1]:.1f} s, {len(prog["t"])} CL points, path from {prog["source"]}')


if __name__ == '__main__':
    main()
