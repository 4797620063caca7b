"""The MAP loop of one stage: linearise at the iterate, solve the LP/QP inside a trust region
on ``phi_ddot``, evaluate the candidate exactly and accept or reject it by the ratio of the
actual to the predicted gain in merit.

The first step is unlimited, as in the paper's Algorithms 1-2; the paper's method is kept
otherwise as published (the LP's own force, no backtracking), while the default method
projects a candidate's force onto the largest its trajectory allows (:mod:`.evaluation`),
prices the LP step (``PlanOptions.step_penalty``) and, before it shrinks the radius after a
rejected step, tries cheaper repairs of that step (:class:`.settings.Rules`): a second-order
correction of a fixed-force step whose only fault is the curvature of the bounds it is
pinned to (one small linear solve) and fractions of the step (one exact evaluation each).
Both are cheaper than another LP/QP.
"""
import functools
import time

import numpy as np

from ..constraints.actuator_forces import linearised_rows, normalised_force
from . import curvature
from .discretisation import difference_matrices
from .evaluation import VIOLATION_TOL, newtons
from .results import State
from .solverwrapper import solve


def iterate(ctx, ev, stage, state, f_fixed=None, trust_start=None, phi0=None):
    """The MAP loop of ``stage`` (:mod:`.stages`) from ``state``, on the plan ``ctx`` with its
    evaluator ``ev``; ``phi0`` overrides the context's start (diagnosis). Returns
    ``(state, converged, status)``."""
    opts = ctx.options
    paper = opts.method == 'paper'
    rule = ctx.settings.rules
    lp = ctx.problem(stage)
    backend = opts.qp_solver if stage.quadratic else opts.lp_backend
    rho = opts.trust_region if trust_start is None else min(opts.trust_region, trust_start)
    if f_fixed is not None:
        state = State(state.phi, state.phi_dot, state.phi_ddot, np.asarray(f_fixed, float))
    state, merit, value, ex = ev.merit(stage, state, project=not paper)
    # the gains in merit and lengths of the accepted steps; in an LP (its result is the
    # force) a step cut back by the line search is no sign of convergence (nan)
    gains, steps = [], []
    crawled = False     # a step was cut back or hit the radius (curvature: second order)
    for _ in range(opts.max_iterations):
        ctx.check_cancel()
        lin = _load(ctx, ev, lp, state, f_fixed is not None, rho, value,
                    ctx.phi0 if phi0 is None else phi0)
        started = time.perf_counter()
        hessian = _second_order(ctx, ev, lp, stage, state, lin, f_fixed, crawled,
                                not paper and backend == 'clarabel')
        res = _solve(ctx, lp, stage, backend, state,
                     time.perf_counter() - started if hessian is not None else 0.0)
        if not res.ok:
            ctx.record(stage=stage.name, objective=value, step=0.0, accepted=False,
                       max_violation_N=newtons(ex), trust_radius=rho)
            return state, False, res.status
        phi, phid, phidd, f = lp.solution()
        step = float(np.max(np.abs(phidd - state.phi_ddot)))
        predicted = lp.objective_value()
        gain = (predicted if stage.maximise else -predicted) - merit
        if hessian is not None:     # the model's own curvature term (min form)
            gain -= curvature.quadratic(hessian, lp, state)
        direction = State(phi, phid, phidd, f if f is not None else state.f)
        repair = None
        if not paper and rule.correction and f_fixed is not None and stage.penalised:
            repair = functools.partial(_corrected, ctx, ev, stage, lin)
        accepted, alpha, ratio, cand = _try_step(
            ev, stage, state, direction, merit, gain, step, opts.tolerance,
            (1.0,) if paper else (1.0,) + tuple(rule.fractions), not paper, repair)
        taken = alpha * step
        crawled = crawled or not accepted or alpha < 1.0 or step >= 0.99 * rho
        if accepted:
            full = alpha == 1.0 or (stage.quadratic and rule.qp_partial)
            gains.append(cand[1] - merit if full else np.nan)
            steps.append(taken if full else np.nan)
            state, merit, value, ex = cand
            rho = _grown(rho, alpha, ratio, step, taken)
        else:
            rho = 0.25 * taken
        ctx.record(stage=stage.name, objective=value, step=taken, accepted=accepted,
                   max_violation_N=newtons(ex), trust_radius=rho, force=ctx.min_force(state.f))
        flat = _flat(rule, stage, gain, merit, gains, steps,
                     not paper and ex.violation.max() <= VIOLATION_TOL)
        if (accepted and taken <= opts.tolerance) or flat or rho <= opts.tolerance:
            return state, True, res.status
    return state, False, 'max_iterations'


def _second_order(ctx, ev, lp, stage, state, lin, f_fixed, crawled, allowed):
    """The curvature experiment's term of this iteration's LP/QP (None: first order;
    ``allowed``: the default method on Clarabel), and the problem's term cleared where it
    does not apply (a pooled problem may carry one from an earlier plan)."""
    bent = ctx.settings.curvature
    second = (allowed and curvature.applies(bent, stage, f_fixed)
              and (crawled or not bent.gated))
    hessian = curvature.load(ctx, ev, lp, state, lin) if second else None
    if allowed and curvature.applies_distribution(bent, stage):
        hessian = curvature.load_distribution(ctx, ev, lp, state, lin)
    if not second and getattr(lp, 'curvature', None) is not None:
        lp.curvature = None
    return hessian


def _solve(ctx, lp, stage, backend, state, curvature_s):
    """Solve the loaded LP/QP (screened at the iterate) and note the solve in the plan."""
    res = solve(lp.problem, backend, cancel=ctx.cancel if ctx.cancel_given else None,
                guess=_guess(lp, state), settings=ctx.settings.solver, log=ctx.screens)
    stats = lp.problem.solver_stats
    ctx.solves.append(dict(
        stage=stage.name, backend=backend, status=res.status, seconds=res.seconds,
        solver_s=float(getattr(stats, 'solve_time', 0.0) or 0.0),
        ipm_iterations=int(getattr(stats, 'num_iters', 0) or 0), curvature_s=curvature_s))
    return res


def _flat(rule, stage, gain, merit, gains, steps, extrapolate):
    """The stage's stop on a flat merit: this step's gain below ``stage.flat``, or (the
    default method's rules, at a feasible iterate) the geometric tail of the last gains."""
    limit = stage.flat * (1 + abs(merit))
    if gain <= limit:
        return True
    if not (extrapolate and rule.extrapolate):
        return False
    if stage.quadratic:
        return _tail_flat(gains, limit, rule.qp_tail_rate)
    # an LP's steps must shrink too: a radius-bound crawl has small gains but is no
    # converging series
    return _tail_flat(gains, limit, rule.tail_rate) and _tail_flat(steps, np.inf, rule.step_rate)


def _tail_flat(gains, limit, rate):
    """True when the last two gains shrink at a rate ``r <= rate`` and the rest of that
    geometric series, ``g r / (1 - r)``, is below ``limit`` (nan: no series)."""
    if len(gains) < 2 or not (gains[-2] > 0 and gains[-1] >= 0):
        return False
    r = gains[-1] / gains[-2]
    return r <= rate and gains[-1] * r / (1 - r) <= limit


def _load(ctx, ev, lp, state, fixed_force, rho, value, phi0):
    """Linearise at ``state`` and load the LP/QP's Parameters for one iteration; returns the
    linearisation at the LP/QP's rows."""
    coll = ev.collocation(state)
    rows = lp.row_points
    lin = ev.linearise(coll).take(rows)
    cfg = ctx.robot.config
    lower, upper = ctx.band
    lp.set(lin, cfg.force_limit, cfg.speed_coefficient, lower, upper, phi0, coll[0][rows],
           coll[1][rows], f_fixed=coll[3][rows] if fixed_force else None,
           phi_ddot_ref=state.phi_ddot, rho=min(rho, 1e6),
           frozen_speed=ctx.options.method == 'paper', phi_end=ctx.phi_end,
           boundary_values=ctx.boundary.values(), cutting=ctx.cutting)
    if 'step_weight' in lp.params:
        scale = max(1.0, abs(value)) if lp.stage.chooses_force else 1.0
        lp.params['step_weight'].value = ctx.options.step_penalty * scale
    return lin


def _guess(lp, state):
    """The iterate in the LP/QP's columns, made only if the solver asks (a direct problem's
    first solve in a plan screens its rows at it: :func:`.solverwrapper.solve`)."""
    point = getattr(lp, 'point', None)
    if point is None:
        return None
    return functools.partial(point, state.phi, state.phi_dot, state.phi_ddot, state.f,
                             ref=state.phi_ddot)


def _try_step(ev, stage, state, direction, merit, gain, step, tolerance, fractions,
              project=True, repair=None):
    """The ratio test on the full step, on its repair (``repair(state, candidate)``: a
    corrected candidate or None) and on the ``fractions`` of it, in turn, until one passes.
    Returns ``(accepted, alpha, ratio, (state, merit, value, exact))`` of the one that
    passed, else of the last one tried."""
    def test(cand, alpha):
        actual = cand[1] - merit
        if gain > 1e-12 * (1 + abs(merit)):
            ratio = actual / (alpha * gain)
        else:
            ratio = 1.0 if actual >= 0 else -1.0
        return ratio >= 0.1 or (actual >= 0 and step <= tolerance), ratio

    for alpha in fractions:
        cand = ev.merit(stage, _towards(state, direction, alpha), project=project)
        accepted, ratio = test(cand, alpha)
        if accepted:
            break
        if alpha == 1.0 and repair is not None and cand[3].violation.max() > VIOLATION_TOL:
            fixed = repair(state, cand)
            if fixed is not None:
                ok, fixed_ratio = test(fixed, 1.0)
                if ok:
                    return ok, 1.0, fixed_ratio, fixed
    return accepted, alpha, ratio, cand


def _grown(rho, alpha, ratio, step, taken):
    """The trust radius after an accepted step."""
    if alpha < 1.0:
        return taken
    if ratio > 0.75 and np.isfinite(rho):
        # the model held over the whole step: grow fast while it keeps holding
        return max(rho, (4.0 if ratio > 0.9 and step >= 0.9 * rho else 2.0) * step)
    return rho


def _towards(state, target, alpha):
    """The point ``alpha`` of the way from ``state`` to ``target`` (all constraints of the
    LP/QP but the force bounds are linear, so it satisfies them too)."""
    if alpha == 1.0:
        return target
    mix = (lambda a, b: a + alpha * (b - a))
    return State(mix(state.phi, target.phi), mix(state.phi_dot, target.phi_dot),
                 mix(state.phi_ddot, target.phi_ddot), mix(state.f, target.f))


# -- second-order correction -----------------------------------------------------------------

NEAR_BOUND = 1e-5   # |g| this close to 1 counts as pinned to the bound


def _condensed(ctx):
    """``T = [Ap; Av; I]`` (3n, n): a change of ``phi_ddot`` as a change of the grid values
    ``z = [phi; phi_dot; phi_ddot]`` at fixed ``phi_0``, ``phi_dot_0`` (Eq. 33), and the rows
    that keep the end state (``phi``, ``phi_dot``, ``phi_ddot`` at the end, ``phi_ddot_0``).
    Made once per plan and kept on its context ``ctx`` only: dense, 3 n^2 doubles (290 MB at
    m = 3500), so a process that plans many grid sizes must not keep one per size."""
    kept = ctx.condensed_maps
    if kept is None:
        n = ctx.n
        Ap, Av = difference_matrices(n - 1, ctx.h, ctx.options.scheme)
        T = np.vstack([Ap, Av, np.eye(n)])
        T.setflags(write=False)
        ends = np.vstack([Ap[-1], Av[-1], np.eye(n)[[0, n - 1]]])
        ends.setflags(write=False)
        kept = ctx.condensed_maps = (T, ends)
    return kept


def _corrected(ctx, ev, stage, lin, state, cand, rounds=3):
    """The candidate ``cand`` of a fixed-force stage moved back onto the force bounds it
    breaks: the smallest change of ``phi_ddot`` that brings every row at or beyond a bound
    (exactly, ``|g| >= 1 - NEAR_BOUND``) to ``(1 - 2 NEAR_BOUND)`` of it by the
    linearisation ``lin`` the LP/QP was built on (at ``state``), keeping the start and end
    state; repeated from the corrected point with the rows it pins (``rounds``). Scored
    exactly; None where it leaves the phi band or the problem has rows the correction does
    not keep (force rate)."""
    if ctx.options.force_rate is not None or not ctx.midpoints:
        return None
    n = ctx.n
    T, ends = _condensed(ctx)
    Mp, Mv, Ma, _ = ctx.point_maps
    R = Mp.shape[0]
    if len(lin.B) != R:
        return None
    coll = ev.collocation(state)
    cfg = ctx.robot.config
    col, _ = linearised_rows(lin, cfg.force_limit, cfg.speed_coefficient, coll[0], coll[1],
                             frozen_speed=ctx.options.method == 'paper')
    lower, upper = ctx.band
    P = len(lower)
    pinned = np.zeros((R, 6), bool)
    best = None
    for _ in range(rounds):
        s, ex = cand[0], cand[3]
        g = normalised_force(ctx.robot.config, ex.tau, ex.q_dot)       # (points, 6) exact
        if g.shape[0] != R:
            return None
        pinned |= np.abs(g) >= 1.0 - NEAR_BOUND
        rows, act = np.nonzero(pinned)
        if len(rows) == 0 or len(rows) > n // 2:
            return best
        # d g_rk / d phi_ddot at the LP/QP's linearisation, for the pinned rows only
        grad = (col['B'][rows, act][:, None] * (Ma[rows] @ T)
                + col['C'][rows, act][:, None] * (Mv[rows] @ T)
                + col['D'][rows, act][:, None] * (Mp[rows] @ T))
        target = np.sign(g[rows, act]) * (1.0 - 2 * NEAR_BOUND) - g[rows, act]
        A = np.vstack([ends, grad])
        b = np.concatenate([np.zeros(len(ends)), target])
        x = A.T @ np.linalg.lstsq(A @ A.T, b, rcond=None)[0]
        dz = T @ x
        fixed = State(s.phi + dz[:n], s.phi_dot + dz[n:2 * n], s.phi_ddot + x, s.f)
        phi_points = Mp @ np.concatenate([fixed.phi, fixed.phi_dot, fixed.phi_ddot])
        if np.any(phi_points[:P] < lower) or np.any(phi_points[:P] > upper):
            return best
        cand = ev.merit(stage, fixed, project=False)
        if best is None or cand[1] > best[1]:
            best = cand
        if cand[3].violation.max() <= VIOLATION_TOL:
            break
    return best
