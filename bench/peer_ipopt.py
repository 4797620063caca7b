"""Peer benchmark (issue 11): the planner against CasADi + IPOPT on the same discretised problem.

    PYTHONPATH=test taskset -c 1 .venv/bin/python bench/peer_ipopt.py [--segments 50,100,200,400]
        [--others 200] [--cases stewart:p2:200,hexaglide:p2:200] [--repeats 3] [--profile]
        [--json FILE]

The peer is what a robotics engineer without ``lap_planner`` would write: a direct-collocation
NLP of the paper's P2 (the largest constant cutting force; P1: the largest mean force) in
CasADi, solved by IPOPT (MUMPS, exact Hessian by AD, or ``limited-memory``). It is the same
discretised problem as our default method:

- the cubic scheme: ``phi, phi_dot, phi_ddot`` on the grid linked by the difference equations
  (``optimizer.discretisation.recursion_constraints``), values between grid points from
  ``formulations.collocation_maps``;
- the actuator force-speed bounds (Eq. 26) at every grid point and segment midpoint (P1: at a
  midpoint with the force of either end), with ``tau`` from Eq. 16 written in CasADi
  (``test/support/casadi_model.py``, tested against ``dynamics.actuator_forces``);
- the same phi band (``constraints.phi_bounds`` and the optimizer's band margin,
  ``map._band``), the same boundary conditions (``phi_0``, ``phi_dot_0 = phi_dot_m =
  phi_ddot_m = 0``, ``phi_m`` = the reference's winding on the closed circle) and the same
  initial trajectory (``discretisation.initial_trajectory``, ``f = 0``).

The peer's plan is verified like ours (``lap_planner.verification`` at 1 kHz). Our plans
run in the same process, first and repeat, untouched; their split comes from one more plan
of each kind under cProfile (the cumulative time of the optimizer's functions; nothing is
patched) and from the plan's solve log: setup (workspace check, phi band, initial guess),
parameter update (the LP/QP's values from the linearisation: the direct sparse problems' or
cvxpy's Parameters), LP/QP solves (the problem data handed to the solver, for cvxpy its
problem-data round trip, and the solver's own time), model evaluations (linearisation,
exact scoring) and verification, and the profiled plan's total. Absolute times on the shared
2-core VM are noisy; compare the ratios of one run.
"""
import argparse
import cProfile
import io
import json
import os
import pstats
import time
from pathlib import Path

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from lap_planner.contours.loading import load_contour  # noqa: E402
from lap_planner.dynamics import actuator_forces  # noqa: E402
from lap_planner.optimizer import PlanOptions, plan  # noqa: E402
from lap_planner.optimizer.context import PlanContext  # noqa: E402
from lap_planner.optimizer.discretisation import initial_trajectory, interpolate  # noqa
from lap_planner.optimizer.collocation import collocation_maps  # noqa: E402
from lap_planner.paths import config_dir  # noqa: E402
from lap_planner.robots import load_robot  # noqa: E402
from support import casadi_model  # noqa: E402
from lap_planner.verification import dense_check, verify  # noqa: E402


def _dm(matrix):
    """A scipy sparse matrix as a CasADi sparse DM (compressed columns, as CasADi stores)."""
    csc = sp.csc_matrix(matrix)
    csc.sort_indices()
    return ca.DM(ca.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(),
                             csc.indices.tolist()), csc.data)


def difference_rows(n, h):
    """The cubic scheme's difference equations (``recursion_constraints``) as a sparse
    ``(2 (n - 1), 3 n)`` matrix on ``z = [phi; phi_dot; phi_ddot]``: rows ``= 0``."""
    eye = sp.identity(n - 1, format='csr')
    zero = sp.csr_matrix((n - 1, 1))
    nxt = sp.hstack([zero, eye])          # x_{j+1}
    cur = sp.hstack([eye, zero])          # x_j
    Z = sp.csr_matrix((n - 1, n))
    vel = sp.hstack([Z, nxt - cur, -(h / 2) * (cur + nxt)])
    pos = sp.hstack([nxt - cur, -h * cur, -(h * h / 6) * (2 * cur + nxt)])
    return sp.vstack([vel, pos], format='csr')


class Peer:
    """The direct-collocation NLP of P1/P2 on the planner's own discretisation."""

    def __init__(self, robot, contour, m, problem='p2', hessian='exact', expand=False,
                 implicit=False, point=None):
        start = time.perf_counter()
        cfg = robot.config
        self.robot, self.contour, self.m, self.problem = robot, contour, m, problem
        # the planner's own context: grid, reference, phi band (with the optimizer's margin),
        # boundary values and the collocation points (grid, then midpoints)
        ctx = PlanContext(robot, contour, PlanOptions(problem=problem, segments=m))
        ctx.release()
        self.samples = ctx.samples
        n, h = self.n, self.h = ctx.n, ctx.h
        reference, self.bounds = ctx.reference, ctx.bounds
        self.phi0, self.phi_end = ctx.phi0, ctx.phi_end
        lower, upper = ctx.band
        points = ctx.points
        bc = ctx.boundary
        p1 = problem == 'p1'
        Mp, Mv, Ma, Mf = collocation_maps(n, h, True, p1)
        rows = Mp.shape[0]
        n_points = len(points)
        row_points = np.concatenate([np.arange(n_points), np.arange(n, n_points)])[:rows]
        self.row_samples = points.take(row_points)
        self.maps = (Mp, Mv, Ma, Mf)
        data = ca.DM(casadi_model.point_data(points)[:, row_points])
        self.phi_init = initial_trajectory(
            reference, self.bounds.lower, self.bounds.upper, h, 'cubic', self.phi0,
            phi_end=self.phi_end, phi_dot0=bc.phi_dot0, phi_ddot0=bc.phi_ddot0,
            phi_dot_end=bc.phi_dot_end, phi_ddot_end=bc.phi_ddot_end)
        nf = n if p1 else 1
        x = ca.MX.sym('x', 3 * n + nf)
        z, f = x[:3 * n], x[3 * n:]
        f_rows = ca.mtimes(_dm(Mf), f) if p1 else ca.repmat(f, rows, 1)
        X = ca.horzcat(ca.mtimes(_dm(Mp), z), ca.mtimes(_dm(Mv), z), ca.mtimes(_dm(Ma), z),
                       f_rows).T                                      # (4, rows)
        F = ca.DM(np.asarray(cfg.force_limit, float))
        c = ca.DM(np.asarray(cfg.speed_coefficient, float))
        g, lbg, ubg = [], [], []

        def add(expr, lo, hi):
            g.append(expr)
            lbg.append(np.broadcast_to(lo, expr.shape[0]))
            ubg.append(np.broadcast_to(hi, expr.shape[0]))

        add(ca.mtimes(_dm(difference_rows(n, h)), z), 0.0, 0.0)
        assert (bc.phi_dot0, bc.phi_dot_end, bc.phi_ddot_end, bc.phi_ddot0) == (0, 0, 0, None)
        ends = [(0, self.phi0), (n, 0.0), (2 * n - 1, 0.0), (3 * n - 1, 0.0)]
        if self.phi_end is not None:
            ends.append((n - 1, self.phi_end))
        add(ca.vertcat(*[z[i] for i, _ in ends]), [v for _, v in ends], [v for _, v in ends])
        add(ca.mtimes(_dm(Mp[:n_points]), z), lower, upper)
        point = point or casadi_model.point_function(robot, implicit=implicit)
        if implicit:
            tau_var = ca.MX.sym('tau', 6, rows)
            x = ca.vertcat(x, ca.vec(tau_var))
            res, q_dot = point.map(rows, 'serial')(X, data, tau_var)
            add(ca.vec(res), 0.0, 0.0)
            tau = tau_var
        else:
            tau, q_dot = point.map(rows, 'serial')(X, data)
        gn = (tau + ca.repmat(c, 1, rows) * q_dot) / ca.repmat(F, 1, rows)    # Eq. 26 / 38
        add(ca.vec(gn), -1.0, 1.0)
        objective = -ca.sum1(f) / nf
        self.nx = x.shape[0]
        self.lbx = np.r_[np.full(3 * n, -np.inf), np.zeros(nf),
                         np.full(self.nx - 3 * n - nf, -np.inf)]
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.ng = len(self.lbg)
        opts = {'ipopt.print_level': 0, 'print_time': False, 'expand': expand,
                'ipopt.hessian_approximation': hessian, 'ipopt.max_iter': 500,
                'ipopt.linear_solver': 'mumps'}
        self.solver = ca.nlpsol('peer', 'ipopt', {'x': x, 'f': objective,
                                                  'g': ca.vertcat(*g)}, opts)
        x0 = np.r_[np.concatenate(self.phi_init), np.zeros(nf)]
        if implicit:
            zz = np.concatenate(self.phi_init)
            r_phi, r_v, r_a = Mp @ zz, Mv @ zz, Ma @ zz
            tau0 = actuator_forces(robot, points.take(row_points), r_phi, r_v, r_a, 0.0)
            x0 = np.r_[x0, tau0.ravel()]
        self.x0 = x0
        self.build_s = time.perf_counter() - start

    def solve(self):
        start = time.perf_counter()
        sol = self.solver(x0=self.x0, lbx=self.lbx, lbg=self.lbg, ubg=self.ubg)
        self.solve_s = time.perf_counter() - start
        self.stats = self.solver.stats()
        x = np.asarray(sol['x']).ravel()
        n = self.n
        self.phi, self.phi_dot, self.phi_ddot = x[:n], x[n:2 * n], x[2 * n:3 * n]
        f = x[3 * n:3 * n + (n if self.problem == 'p1' else 1)]
        self.f = np.broadcast_to(f, (n,)).copy()
        return self

    @property
    def iterations(self):
        return int(self.stats['iter_count'])

    @property
    def success(self):
        return bool(self.stats['success'])

    def model_share(self):
        """Share of the solve spent in CasADi's evaluations of the NLP functions and their
        derivatives (IPOPT's own time is the rest: MUMPS and the interior-point logic)."""
        t = sum(v for k, v in self.stats.items() if k.startswith('t_wall_nlp_'))
        return t / max(self.stats.get('t_wall_total', self.solve_s), 1e-12)

    def verify(self):
        """The project's verification (grid and 1 kHz) of the peer's plan."""
        robot, s = self.robot, self.samples
        interp = interpolate(s.t, self.phi, self.phi_dot, 'cubic')
        dense = dense_check(robot, self.contour, 1000.0, interp,
                            lambda t: np.interp(t, s.t, self.f))
        motion = robot.motion(s, self.phi, self.phi_dot, self.phi_ddot)
        tau = actuator_forces(robot, s, self.phi, self.phi_dot, self.phi_ddot, self.f,
                              motion=motion)
        return verify(robot, dense, s.t, tau, motion.q_dot)

    def objective(self):
        return float(np.mean(self.f)) if self.problem == 'p1' else float(self.f[0])


# the split of our plan time: (file, function[, calling file]) whose cumulative time in a
# profiled plan goes to each category
SPLIT = {
    'setup': [('optimizer/setup_cache.py', 'workspace_band'),   # workspace + band, cached
              ('optimizer/discretisation.py', 'initial_trajectory'),
              ('optimizer/context.py', '_band')],
    # the default method's direct problems; the paper's (cvxpy) ones
    'parameter update': [('optimizer/sparse_problems.py', 'set'),
                         ('optimizer/formulations.py', 'set')],
    'solves': [('optimizer/solverwrapper.py', 'solve')],
    'model': [('optimizer/evaluation.py', 'linearise'), ('optimizer/evaluation.py', 'exact')],
    # the dense check (1 kHz model and kinematics, with its work integral), the verdict and
    # the grid's work integral
    'verification': [('optimizer/evaluation.py', 'dense'), ('lap_planner/verification.py',
                                                            'verify', 'optimizer/map.py'),
                     ('optimizer/evaluation.py', 'work_done', 'optimizer/map.py')],
}


def split_of(robot, contour, opts):
    """Our plan's time by category (:data:`SPLIT`), from one plan under cProfile, with its
    solve log's solver time and count: ``(seconds by category, LP/QPs)``."""
    prof = cProfile.Profile()
    start = time.perf_counter()
    prof.enable()
    res = plan(robot, contour, opts)
    prof.disable()
    total = time.perf_counter() - start
    stats = pstats.Stats(prof).stats
    sec = {}
    for category, targets in SPLIT.items():
        for target in targets:
            path, name, caller = (target + (None,))[:3]
            for (file, _, func), (_, _, _, cum, callers) in stats.items():
                if func != name or not file.endswith(path):
                    continue
                if caller is not None:
                    cum = sum(c[3] for (f, _, _), c in callers.items() if f.endswith(caller))
                sec[category] = sec.get(category, 0.0) + cum
    sec['solver own'] = sum(s['solver_s'] for s in res.solves)
    sec['other'] = total - sum(v for k, v in sec.items() if k != 'solver own')
    sec['profiled total'] = total
    return sec, len(res.solves)


def ours(robot, contour, m, problem, repeats):
    """Our plan: the first of this grid size in the process, then ``repeats`` repeats (the
    compiled LP/QPs reused, what a running node sees); the fastest repeat is reported, and
    the split of one more repeat (:func:`split_of`)."""
    opts = PlanOptions(problem=problem, segments=m)
    runs = []
    for _ in range(1 + repeats):
        start = time.perf_counter()
        res = plan(robot, contour, opts)
        runs.append((time.perf_counter() - start, res))
    best = min(runs[1:], key=lambda r: r[0]) if repeats else runs[0]
    return runs[0], best, split_of(robot, contour, opts)


def profile_repeat(robot, contour, m, problem, top=25):
    """cProfile of one repeat plan (after a first plan of the same size)."""
    opts = PlanOptions(problem=problem, segments=m)
    plan(robot, contour, opts)
    prof = cProfile.Profile()
    prof.enable()
    plan(robot, contour, opts)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats('tottime').print_stats(top)
    out2 = io.StringIO()
    pstats.Stats(prof, stream=out2).sort_stats('cumulative').print_stats(top + 15)
    return out.getvalue(), out2.getvalue()


def peer_row(robot, contour, m, problem, hessian, point):
    peer = Peer(robot, contour, m, problem, hessian=hessian, point=point).solve()
    return peer, peer.verify()


def compiled_models(robots, contour, jit):
    """One CasADi point function per robot, shared by every NLP of that robot (CasADi keeps
    the derivatives it derives from it). With ``jit`` they and their derivatives are compiled
    to C once per robot, here, by solving a small NLP of each kind (the compile time is
    reported separately: it does not depend on the grid size)."""
    out, seconds = {}, {}
    for name, robot in robots.items():
        start = time.perf_counter()
        point = casadi_model.point_function(robot, jit=jit)
        for hessian in ('exact', 'limited-memory'):
            Peer(robot, contour, 40, 'p2', hessian=hessian, point=point).solve()
        out[name], seconds[name] = point, time.perf_counter() - start
    return out, seconds


def _arguments():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--segments', default='50,100,200,400', help='Stewart P2 grid sizes')
    ap.add_argument('--others', default='200',
                    help='grid sizes for Hexaglide P2 and P1 of both robots')
    ap.add_argument('--cases', default='',
                    help='robot:problem:m, comma-separated, instead of --segments / --others')
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--profile', action='store_true',
                    help='also print a cProfile of a Stewart P2 m = 200 repeat plan')
    ap.add_argument('--json', default='', help='write every row as JSON here too')
    ap.add_argument('--vm', action='store_true',
                    help="run the CasADi model in CasADi's virtual machine instead of "
                         'compiling it to C (jit, gcc -O1; the default)')
    args = ap.parse_args()
    cases = [('stewart', 'p2', int(m)) for m in args.segments.split(',') if m]
    for m in (int(x) for x in args.others.split(',') if x):
        cases += [('hexaglide', 'p2', m), ('stewart', 'p1', m), ('hexaglide', 'p1', m)]
    if args.cases:
        cases = [(r, p, int(m)) for r, p, m in (c.split(':') for c in args.cases.split(','))]
    return args, cases


def _peer_json(peer, check):
    return {'iterations': peer.iterations, 'build_s': peer.build_s, 'solve_s': peer.solve_s,
            'f': peer.objective(), 'success': peer.success, 'model_share': peer.model_share(),
            'dense_violation_fraction': check.dense.fraction, 'verified': check.passed}


def _row(robot, contour, name, problem, m, point, repeats):
    """One table row (printed) and its JSON: the peer with the exact Hessian and l-BFGS, ours
    first and repeat."""
    exact, v_exact = peer_row(robot, contour, m, problem, 'exact', point)
    lbfgs, v_lbfgs = peer_row(robot, contour, m, problem, 'limited-memory', point)
    (t_first, _), (t_rep, r_rep), (split, lp_qps) = ours(robot, contour, m, problem, repeats)
    f_ours = float(np.mean(r_rep.f)) if problem == 'p1' else float(r_rep.f_const)
    gap = 100.0 * (f_ours - exact.objective()) / exact.objective()
    print(f'| {name} | {problem} | {m} | {exact.iterations} | {exact.build_s:.2f} | '
          f'{exact.solve_s:.2f} | {exact.objective():.3f} | '
          f'{"ok" if v_exact.passed else "FAILED"} {100 * v_exact.dense.fraction:.3f} % | '
          f'{lbfgs.iterations} | {lbfgs.solve_s:.2f} | {lbfgs.objective():.3f} | '
          f'{t_first:.2f} | {t_rep:.2f} | {f_ours:.3f} | '
          f'{"ok" if r_rep.success else "FAILED"} '
          f'{100 * r_rep.verification.dense.fraction:.3f} % | '
          f'{exact.solve_s / t_rep:.1f} | {lbfgs.solve_s / t_rep:.1f} | {gap:+.3f} |',
          flush=True)
    return {'robot': name, 'problem': problem, 'm': m,
            'ipopt': _peer_json(exact, v_exact) | {'nx': exact.nx, 'ng': exact.ng},
            'ipopt_lbfgs': _peer_json(lbfgs, v_lbfgs),
            'ours': {'first_s': t_first, 'repeat_s': t_rep, 'f': f_ours,
                     'iterations': len(r_rep.iterations), 'verified': r_rep.success,
                     'dense_violation_fraction': r_rep.verification.dense.fraction,
                     'repeat_split': split, 'solves': lp_qps}}


def _print_split(out):
    print()
    print('Our repeat plan\'s time split, from one more repeat under cProfile (s; "solves" '
          'includes handing the data to the solver, "solver own" is the solver\'s reported '
          'time inside it):')
    print()
    keys = ['setup', 'parameter update', 'solves', 'solver own', 'model', 'verification',
            'other', 'profiled total']
    print('| robot | problem | m | LP/QPs | ' + ' | '.join(keys) + ' |')
    print('|' + '---|' * (len(keys) + 4))
    for row in out:
        o = row['ours']
        print(f'| {row["robot"]} | {row["problem"]} | {row["m"]} | {o["solves"]} | '
              + ' | '.join(f'{o["repeat_split"].get(k, 0.0):.3f}' for k in keys) + ' |')
    print()
    print('IPOPT: share of the solve in CasADi function/derivative evaluations (exact Hessian '
          '/ limited-memory):', ', '.join(
              f'{r["robot"]} {r["problem"]} m={r["m"]}: {100 * r["ipopt"]["model_share"]:.0f} '
              f'/ {100 * r["ipopt_lbfgs"]["model_share"]:.0f} %' for r in out))


def main():
    args, cases = _arguments()
    contour = load_contour(config_dir() / 'contours' / 'paper_circle.yaml')
    robots = {k: load_robot(config_dir() / f'{k}.yaml') for k in ('stewart', 'hexaglide')}
    used = {name for name, _, _ in cases}
    points, compile_s = compiled_models({k: v for k, v in robots.items() if k in used}, contour,
                                        jit=not args.vm)
    print('CasADi model ' + ('in the virtual machine' if args.vm else 'compiled to C (jit)')
          + ', preparation per robot (s): '
          + ', '.join(f'{k} {v:.1f}' for k, v in compile_s.items()), flush=True)
    print()
    print('| robot | problem | m | IPOPT it. | build s | solve s | f [N] | verified | '
          'l-BFGS it. | l-BFGS s | l-BFGS f [N] | ours first s | ours repeat s | ours f [N] '
          '| ours verified | default / repeat | l-BFGS / repeat | Δf % |')
    print('|' + '---|' * 18)
    out = [{'jit': not args.vm, 'compile_s': compile_s[name]}
           | _row(robots[name], contour, name, problem, m, points[name], args.repeats)
           for name, problem, m in cases]
    _print_split(out)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    if args.profile:
        by_tot, by_cum = profile_repeat(robots['stewart'], contour, 200, 'p2')
        print('\ncProfile, Stewart P2 m = 200, repeat plan, by own time:\n')
        print(by_tot)
        print('\nby cumulative time:\n')
        print(by_cum)


if __name__ == '__main__':
    main()
