"""The MAP loop of one stage: linearise at the iterate, solve the LP/QP inside a trust region
on ``phi_ddot``, evaluate the candidate exactly and accept or reject it by the ratio of the
actual to the predicted gain in merit.

The first step is unlimited, as in the paper's Algorithms 1-2; the paper's method is kept
otherwise as published (the LP's own force, no backtracking), while the default method
projects a candidate's force onto the largest its trajectory allows (:mod:`.evaluation`),
prices the LP step (``PlanOptions.step_penalty``) and backtracks once along a rejected step
(``LINE_SEARCH``: one exact evaluation, cheaper than another solve) before it shrinks the
radius.
"""
import numpy as np

from .evaluation import newtons
from .results import State
from .solverwrapper import solve

LINE_SEARCH = 0.25  # the fraction of a rejected step tried before the radius shrinks


def iterate(ctx, ev, stage, state, f_fixed=None, trust_start=None, phi0=None):
    """The MAP loop of ``stage`` (:mod:`.stages`) from ``state``, on the plan ``ctx`` with its
    evaluator ``ev``; ``phi0`` overrides the context's start (diagnosis). Returns
    ``(state, converged, status)``."""
    opts = ctx.options
    paper = opts.method == 'paper'
    lp = ctx.problem(stage)
    backend = opts.qp_solver if stage.quadratic else opts.lp_backend
    rho = opts.trust_region if trust_start is None else min(opts.trust_region, trust_start)
    if f_fixed is not None:
        state = State(state.phi, state.phi_dot, state.phi_ddot, np.asarray(f_fixed, float))
    state, merit, value, ex = ev.merit(stage, state, project=not paper)
    for _ in range(opts.max_iterations):
        ctx.check_cancel()
        _load(ctx, ev, lp, state, f_fixed is not None, rho, value,
              ctx.phi0 if phi0 is None else phi0)
        res = solve(lp.problem, backend, cancel=ctx.cancel if ctx.cancel_given else None)
        if not res.ok:
            ctx.record(stage=stage.name, objective=value, step=0.0, accepted=False,
                       max_violation_N=newtons(ex), trust_radius=rho)
            return state, False, res.status
        phi, phid, phidd, f = lp.solution()
        step = float(np.max(np.abs(phidd - state.phi_ddot)))
        predicted = lp.objective_value()
        gain = (predicted if stage.maximise else -predicted) - merit
        direction = State(phi, phid, phidd, f if f is not None else state.f)
        accepted, alpha, ratio, cand = _try_step(ev, stage, state, direction, merit, gain, step,
                                                 opts.tolerance, paper)
        taken = alpha * step
        if accepted:
            state, merit, value, ex = cand
            rho = _grown(rho, alpha, ratio, step, taken)
        else:
            rho = 0.25 * taken
        ctx.record(stage=stage.name, objective=value, step=taken, accepted=accepted,
                   max_violation_N=newtons(ex), trust_radius=rho, force=ctx.min_force(state.f))
        flat = gain <= stage.flat * (1 + abs(merit))
        if (accepted and taken <= opts.tolerance) or flat or rho <= opts.tolerance:
            return state, True, res.status
    return state, False, 'max_iterations'


def _load(ctx, ev, lp, state, fixed_force, rho, value, phi0):
    """Linearise at ``state`` and load the LP/QP's Parameters for one iteration."""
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


def _try_step(ev, stage, state, direction, merit, gain, step, tolerance, paper):
    """The ratio test on the full step and, for the default method, on ``LINE_SEARCH`` of
    it. Returns ``(accepted, alpha, ratio, (state, merit, value, exact))``."""
    for alpha in (1.0,) if paper else (1.0, LINE_SEARCH):
        cand = ev.merit(stage, _towards(state, direction, alpha), project=not paper)
        actual = cand[1] - merit
        if gain > 1e-12 * (1 + abs(merit)):
            ratio = actual / (alpha * gain)
        else:
            ratio = 1.0 if actual >= 0 else -1.0
        accepted = ratio >= 0.1 or (actual >= 0 and step <= tolerance)
        if accepted:
            break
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
