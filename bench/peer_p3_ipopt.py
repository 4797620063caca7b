"""An independent optimum of P3's discretised problem: CasADi + IPOPT on the same grid.

    PYTHONPATH=test python bench/peer_p3_ipopt.py [--job config/jobs/corners_fast.yaml]
        [--force 200] [--dynamic 10] [--segments 30] [--starts slow,p3] [--json FILE]

The same problem as P3 (docs/method.md, "P3"), written as one nonlinear program:

- P3's grid in sigma (``time_optimal.grid.PathGrid``) and its variables ``x = [phi, p, r,
  b, a]`` at the points (``b = sigma_dot^2``, ``a = sigma_ddot``), the rows' values by the
  grid's own linear maps (cubic phi, quadratic b, constant-jerk end segments);
- the same linear rows: the segment laws, phi_0 (and phi_end on a closed program), rest at
  both ends, the phi band, the feed caps (points and Bezier hull), ``b >= B_MIN`` inside;
- the actuator force-speed rows ``|g| <= G_MAX`` (Eq. 26) at every row with the *full
  nonlinear* model (Eq. 16 in CasADi, ``test/support/casadi_model.py``, the chain rule
  ``P_dot = P' sqrt(b)``, ``phi_dot = p sqrt(b)``, ``phi_ddot = r b + p a``), where P3
  linearises and iterates;
- the path-speed jerk exact: ``|a_k+1 - a_k| sqrt(b_j) <= J ds`` at both ends ``j`` of every
  segment, ``|a| sqrt(b) <= 3 J ds`` on the end segments;
- the objective P3's: the cycle time ``T(b)`` with its smoothness price on ``r`` (``T (1 +
  SMOOTH mean(r^2))``, whose stationary points are P3's up to a factor ``1 + SMOOTH mean(r^2)``
  on the time's gradient); with ``--no-price`` the time alone, and P3 is run with its price
  off too (``problem.SMOOTH`` set to 0 here, for the run only): the price's cost in time.

IPOPT (MUMPS, exact Hessian by CasADi's automatic differentiation, variables scaled by their
magnitudes at the start) runs from two starts: a feasible slow profile made without P3 (the
reference phi and the time law's speed projected onto the segment laws, the speed scaled
down until every row holds) and, separately, P3's own answer. Both answers are checked by
lap_planner's verification (1 kHz, the full model) and P3's exact row evaluation.
"""
import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

from lap_planner.contours.loading import load_contour  # noqa: E402
from lap_planner.optimizer.options import PlanOptions  # noqa: E402
from lap_planner.optimizer.results import PlanResult  # noqa: E402
from lap_planner.optimizer.time_optimal.grid import PathGrid  # noqa: E402
from lap_planner.optimizer.time_optimal.plan import finish, solve_on_grid  # noqa: E402
from lap_planner.optimizer.time_optimal.problem import (  # noqa: E402
    B_MIN, G_MAX, SMOOTH, _feed, cycle_time, equalities, path_jerk, score, split)
from lap_planner.optimizer.time_optimal import problem  # noqa: E402
from lap_planner.paths import config_dir  # noqa: E402
from lap_planner.robots import load_robot  # noqa: E402
from support.casadi_model import DATA, point_function  # noqa: E402

SPEED_EPS = 1e-12         # (m/s)^2 under the sqrt of b: finite derivatives at rest


def _dm(matrix):
    csc = sp.csc_matrix(matrix)
    csc.sort_indices()
    return ca.DM(ca.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(),
                             csc.indices.tolist()), csc.data)


def row_function(robot):
    """SX function of one row: ``(z = [phi, p, r, b, a, f], u)`` -> normalised forces ``g``
    (6,), ``u`` (DATA,) the row's unit-speed motion (``point_data`` of the grid's samples):
    the chain rule to the row's motion at ``sigma_dot = sqrt(b)``, then Eq. 16 and Eq. 26."""
    z, u = ca.SX.sym('z', 6), ca.SX.sym('u', DATA)
    phi, p, r, b, a, f = (z[i] for i in range(6))
    v = ca.sqrt(ca.fmax(b, 0.0) + SPEED_EPS)
    data = ca.vertcat(u[0:3], u[3:6] * v, u[6:9] * b + u[3:6] * a, u[9:18], u[18:21] * v,
                      u[21:24] * b + u[18:21] * a, u[24:27])
    tau, q_dot = point_function(robot)(ca.vertcat(phi, p * v, r * b + p * a, f), data)
    cfg = robot.config
    c = ca.DM(np.broadcast_to(np.asarray(cfg.speed_coefficient, float), (6,)))
    limit = ca.DM(np.broadcast_to(np.asarray(cfg.force_limit, float), (6,)))
    g = (tau + c * q_dot) / limit
    return ca.Function('row', [z, u], [g])


def unit_data(grid):
    """``(DATA, R)``: every row's unit-speed motion (P3's samples at ``sigma = t``)."""
    u = grid.samples
    R = len(grid.row_s)
    return np.concatenate([u.P, u.P_dot, u.P_ddot, u.R0.reshape(R, 9), u.omega0, u.alpha0,
                           u.u_t], axis=1).T


class Peer:
    """P3's discretised problem as one CasADi NLP over the scaled grid vector ``x / scale``."""

    def __init__(self, grid, jerk, phi0, phi_end, scale, price=SMOOTH):
        n, ds = grid.n, grid.ds
        assert grid.rest == (True, True), 'a whole program: at rest at both ends'
        self.grid, self.jerk, self.n, self.scale = grid, jerk, n, np.asarray(scale, float)
        Z = ca.MX.sym('z', 5 * n)
        X = Z * ca.DM(self.scale)
        rows = ca.vertcat(*[ca.mtimes(_dm(grid.maps[k]), X).T
                            for k in ('phi', 'p', 'r', 'b', 'a')], ca.DM(grid.row_f).T)
        R = len(grid.row_s)
        g = row_function(grid.robot).map(R, 'serial')(rows, ca.DM(unit_data(grid)))
        Ae, be = equalities(grid, phi0, phi_end, False)
        Af, bf = _feed(grid, sp.identity(5 * n, format='csr'))
        lo, hi = grid.band
        Mp = grid.maps['phi'][:len(lo)]
        b, a = X[3 * n:4 * n], X[4 * n:5 * n]
        jerk_rows, lim = self._jerk(b, a)
        cons = [(ca.mtimes(_dm(Ae), X), be, be), (ca.mtimes(_dm(Af), X), -np.inf, bf),
                (ca.mtimes(_dm(Mp), X), lo, hi), (jerk_rows / lim, -1.0, 1.0),
                (ca.vec(g), -G_MAX, G_MAX)]
        self.lbg = np.concatenate([np.broadcast_to(lo_, c.shape[0]) for c, lo_, _ in cons])
        self.ubg = np.concatenate([np.broadcast_to(hi_, c.shape[0]) for c, _, hi_ in cons])
        lbx, ubx = np.full(5 * n, -np.inf), np.full(5 * n, np.inf)
        lbx[3 * n + 1:4 * n - 1] = B_MIN
        for c in (3 * n, 4 * n - 1, 4 * n, 5 * n - 1):      # at rest at both ends
            lbx[c] = ubx[c] = 0.0
        self.lbz, self.ubz = lbx / self.scale, ubx / self.scale
        r = X[2 * n:3 * n]
        J = self._time(b) * (1.0 + price * ca.sumsqr(r) / n)
        self.nlp = {'x': Z, 'f': J, 'g': ca.vertcat(*[c for c, _, _ in cons])}
        self.nx, self.ng = 5 * n, len(self.lbg)

    def _jerk(self, b, a):
        """The exact path-speed jerk rows ``da sqrt(b_j)`` at both ends of every segment and
        their bounds ``J ds`` (end segments: ``a sqrt(b)``, bound ``3 J ds``)."""
        n, ds = self.n, self.grid.ds
        sb = ca.sqrt(b[1:n - 1] + SPEED_EPS)             # inside: b >= B_MIN
        da = a[2:n - 1] - a[1:n - 2]                       # the interior segments 1 .. n - 3
        rows = ca.vertcat(da * sb[0:n - 3], da * sb[1:n - 2], a[1] * sb[0], a[n - 2] * sb[-1])
        lim = np.r_[self.jerk * ds[1:-1], self.jerk * ds[1:-1], 3 * self.jerk * ds[0],
                    3 * self.jerk * ds[-1]]
        return rows, ca.DM(lim)

    def _time(self, b):
        """P3's objective ``T(b)`` (``problem.cycle_time``) in CasADi."""
        n, ds = self.n, self.grid.ds
        sb = ca.sqrt(b[1:n - 1])
        return (ca.sum1(2.0 * ca.DM(ds[1:-1]) / (sb[0:n - 3] + sb[1:n - 2]))
                + 3.0 * ds[0] / sb[0] + 3.0 * ds[-1] / sb[-1])

    def solve(self, x0, max_iter=3000, warm=False):
        """IPOPT from ``x0`` (the grid vector): ``dict(x, T, status, iterations, seconds)``."""
        opts = {'ipopt.print_level': 0, 'print_time': False, 'ipopt.max_iter': max_iter,
                'ipopt.linear_solver': 'mumps', 'ipopt.tol': 1e-9,
                'ipopt.hessian_approximation': 'exact'}
        if warm:               # near an optimum: a small barrier, the start kept
            opts.update({'ipopt.mu_init': 1e-6, 'ipopt.bound_push': 1e-9,
                         'ipopt.bound_frac': 1e-9})
        solver = ca.nlpsol('p3peer', 'ipopt', self.nlp, opts)
        start = time.perf_counter()
        out = solver(x0=np.clip(x0 / self.scale, self.lbz, self.ubz), lbx=self.lbz,
                     ubx=self.ubz, lbg=self.lbg, ubg=self.ubg)
        seconds = time.perf_counter() - start
        stats = solver.stats()
        x = np.asarray(out['x']).ravel() * self.scale
        T = cycle_time(self.grid.ds, split(x, self.n)['b'], self.grid.rest)[0]
        return dict(x=x, T=T, objective=float(out['f']), status=stats['return_status'],
                    iterations=int(stats['iter_count']), seconds=seconds)


def variable_scale(grid, x):
    """Per-block magnitudes of a grid vector (the peer's variable scaling)."""
    out = np.empty(5 * grid.n)
    for i in range(5):
        block = x[i * grid.n:(i + 1) * grid.n]
        out[i * grid.n:(i + 1) * grid.n] = max(float(np.max(np.abs(block))), 1e-3)
    return out


def row_violation(grid, x, jerk, phi0, phi_end):
    """The largest violation of any row of the problem at ``x``: the linear rows in their
    own units, the jerk and force rows relative to their bounds (P3's exact evaluation)."""
    n = grid.n
    Ae, be = equalities(grid, phi0, phi_end, False)
    Af, bf = _feed(grid, sp.identity(5 * n, format='csr'))
    lo, hi = grid.band
    phi = (grid.maps['phi'][:len(lo)] @ x)
    it = score(grid, x, None, jerk)
    b = split(x, n)['b'][1:-1]
    return max(float(np.abs(Ae @ x - be).max()), float((Af @ x - bf).max()),
               float((lo - phi).max()), float((phi - hi).max()), float((B_MIN - b).max()),
               float(np.max(path_jerk(grid, x) / jerk - 1.0)),
               float(np.abs(it.g).max() - G_MAX))


def slow_start(grid, contour, jerk, phi0, phi_end):
    """A feasible slow profile made without P3: the reference phi and the time law's speed
    at the points, projected (weighted least squares) onto the segment laws and boundary
    rows, then the speed scaled by ``lam^2`` (``b`` and ``a``: the laws are homogeneous in
    them) with ``lam`` halved until every row holds. Returns ``(x, lam)``."""
    n = grid.n
    law = contour.time_law
    _, sd, sdd = law.sigma(law.time_at(grid.s), order=2)
    target = np.r_[grid.reference, grid.reference_p, grid.reference_r, sd ** 2, sdd]
    w = 1.0 / variable_scale(grid, target) ** 2
    Ae, be = equalities(grid, phi0, phi_end, False)
    K = sp.bmat([[sp.diags(w), Ae.T], [Ae, None]], format='csc')
    x = spla.spsolve(K, np.r_[w * target, be])[:5 * n]
    speed = slice(3 * n, 5 * n)
    lam = 1.0
    for _ in range(30):
        trial = x.copy()
        trial[speed] *= lam ** 2
        if row_violation(grid, trial, jerk, phi0, phi_end) <= 1e-9:
            return trial, lam
        lam *= 0.5
    raise RuntimeError('no feasible slow profile: the rows fail at rest')


def verified(grid, x, options):
    """lap_planner's own verdict on a grid vector: ``(cycle s, passed, max excess share)``
    (the plan built from ``x`` as P3 builds its own, checked at ``verify_rate``)."""
    result = PlanResult(options=options, robot=grid.robot.config.name, iterations=[])
    it = score(grid, x, None, grid.contour.settings.max_jerk)
    result = finish(grid.robot, grid, it, result, False, time.perf_counter(), None)
    return result.cycle_time_s, result.verification.passed, result.verification.dense.fraction


def p3_answer(grid, contour, opts, price):
    """P3's own answer on ``grid`` (``solve_on_grid``, the plan's path), with its smoothness
    price ``price`` (``problem.SMOOTH`` for the run): ``(iterate, dict)``."""
    saved, problem.SMOOTH = problem.SMOOTH, price
    try:
        t0 = time.process_time()
        ours, converged, fixed = solve_on_grid(grid, contour, opts, False, None, None)
        cpu = time.process_time() - t0
    finally:
        problem.SMOOTH = saved
    return ours, {'T': ours.time, 'converged': bool(converged), 'phi_fixed': bool(fixed),
                  'cpu_s': cpu, 'price': price}


def checked(grid, x, opts, phi0, phi_end):
    """The rows and lap_planner's verdict on a grid vector, for the report."""
    jerk = grid.contour.settings.max_jerk
    cycle, passed, excess = verified(grid, x, opts)
    r = split(x, grid.n)['r']
    return {'violation': row_violation(grid, x, jerk, phi0, phi_end), 'cycle_s': cycle,
            'verified': bool(passed), 'excess': float(excess),
            'max_r': float(np.abs(r).max()), 'mean_r2': float(np.mean(r * r))}


def compare(job, force, segments, starts=('slow', 'p3'), max_iter=3000, price=True,
            robot_file=None):
    """P3 and IPOPT on one grid; returns a dict of the case and the answers. ``price``:
    both with P3's smoothness price on ``r`` (else both without it)."""
    robot = load_robot(str(robot_file or config_dir() / 'stewart.yaml'))
    contour = load_contour(job, robot=robot)
    opts = PlanOptions(problem='p3', force=force, segments=segments)
    grid = PathGrid(robot, contour, segments, force)
    jerk, weight = contour.settings.max_jerk, SMOOTH if price else 0.0
    ours, p3 = p3_answer(grid, contour, opts, weight)
    phi0 = grid.reference[0]
    closed = contour.is_closed(robot.config.tool_length)
    phi_end = phi0 + grid.reference[-1] - grid.reference[0] if closed else None
    p3.update(checked(grid, ours.x, opts, phi0, phi_end))
    out = {'job': str(job), 'force': force, 'segments': segments, 'points': grid.n,
           'rows': len(grid.row_s), 'price': weight, 'p3': p3, 'ipopt': {}}
    x_slow, lam = slow_start(grid, contour, jerk, phi0, phi_end)
    starts_x = {'slow': (x_slow, False), 'p3': (ours.x, True)}
    for name in starts:
        x0, warm = starts_x[name]
        peer = Peer(grid, jerk, phi0, phi_end, variable_scale(grid, x0), weight)
        t0 = time.process_time()
        res = peer.solve(x0, max_iter, warm)
        res['cpu_s'] = time.process_time() - t0
        res['T_start'] = cycle_time(grid.ds, split(x0, grid.n)['b'], grid.rest)[0]
        res.update(checked(grid, res['x'], opts, phi0, phi_end))
        if name == 'slow':
            res['lam'] = lam
        out['ipopt'][name] = res
    return out


def machine():
    """The CPU's model name and the core count (for the record)."""
    try:
        name = next(line.split(':', 1)[1].strip() for line in open('/proc/cpuinfo')
                    if line.startswith('model name'))
    except (OSError, StopIteration):
        name = platform.machine()
    return f'{name}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}'


def report(out):
    p3 = out['p3']
    print(f"{out['job']}, {out['force']:g} N, {out['segments']} steps: {out['points']} points, "
          f"{out['rows']} rows; smoothness price {out['price']:g}; machine {machine()}")
    print(f"P3: T(b) = {p3['T']:.6f} s (converged {p3['converged']}, phi "
          f"{'reference' if p3['phi_fixed'] else 'planned'}, {p3['cpu_s']:.1f} CPU s), "
          f"executed {p3['cycle_s']:.6f} s, verified {p3['verified']} "
          f"({100 * p3['excess']:.3f} %), worst row {p3['violation']:+.2e}, "
          f"max |r| {p3['max_r']:.3g} rad/m^2")
    for name, r in out['ipopt'].items():
        gap = 100.0 * (p3['T'] - r['T']) / r['T']
        print(f"IPOPT from {name} (T {r['T_start']:.4f} s): {r['status']}, {r['iterations']} "
              f"iterations, {r['cpu_s']:.1f} CPU s, T(b) = {r['T']:.6f} s, executed "
              f"{r['cycle_s']:.6f} s, verified {r['verified']} ({100 * r['excess']:.3f} %), "
              f"worst row {r['violation']:+.2e}, max |r| {r['max_r']:.3g} rad/m^2; "
              f"P3 - IPOPT = {gap:+.3f} %")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--job', default='config/jobs/corners_fast.yaml')
    p.add_argument('--force', type=float, default=200.0)
    p.add_argument('--segments', type=int, default=30)
    p.add_argument('--dynamic', type=float, default=10.0, metavar='SCALE',
                   help='feeds and Cartesian limits times SCALE (bench_p3.dynamic_job; 0: '
                        'the job as it is)')
    p.add_argument('--starts', default='slow,p3', help='IPOPT starts: slow and/or p3')
    p.add_argument('--max-iter', type=int, default=3000, help="IPOPT's iteration limit")
    p.add_argument('--no-price', action='store_true',
                   help="both without P3's smoothness price on r (the time alone)")
    p.add_argument('--json', default='', help='write the result as JSON here too')
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        job = args.job
        if args.dynamic:
            from bench_p3 import dynamic_job
            job = dynamic_job(job, args.dynamic, tmp)
        out = compare(job, args.force, args.segments, args.starts.split(','), args.max_iter,
                      not args.no_price)
    report(out)
    if args.json:
        for r in out['ipopt'].values():
            r['x'] = r['x'].tolist()
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == '__main__':
    main()
