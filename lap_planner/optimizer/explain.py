"""Why a problem is infeasible, in the user's terms: which actuator, when, which bound, by how
much, and whether a smaller force or another ``phi(0)`` would help."""
import numpy as np

from .evaluation import newtons
from .iteration import iterate
from .results import State
from .stages import PHASE1


def _worst(ctx, ex):
    excess = ex.violation * (ex.upper - ex.lower)
    j, k = np.unravel_index(int(np.argmax(excess)), excess.shape)
    side = 'upper' if ex.tau[j, k] > ex.upper[j, k] else 'lower'
    return j, k, side, float(excess[j, k])


def _residual(ctx, ev, state, f, phi0=None):
    """The smallest force-bound excess (N) the feasibility phase reaches from ``state`` at
    the force ``f`` (starting at ``phi0``, default the plan's)."""
    trial, _, _ = iterate(ctx, ev, PHASE1, state, f_fixed=f, phi0=phi0)
    ex = ev.exact(State(trial.phi, trial.phi_dot, trial.phi_ddot, f))
    return newtons(ex), trial


def explain(ctx, ev, state, f, ex):
    """A dict with ``message`` (one paragraph) and the facts behind it."""
    t = ctx.points.t
    j, k, side, excess = _worst(ctx, ex)
    g = ctx.grid_point(j)      # the grid point at or just before a sub-point
    limit = ctx.robot.config.force_limit[k]
    facts = {'constraint': 'actuator_force', 'actuator': int(k) + 1, 't': float(t[j]),
             'bound': side, 'excess_N': excess, 'force_limit_N': float(limit),
             'tau_N': float(ex.tau[j, k]),
             'bound_N': float((ex.upper if side == 'upper' else ex.lower)[j, k]),
             'cutting_force_N': float(np.max(f))}
    band = ctx.bounds
    facts['phi_band_at_t'] = [float(band.lower[g]), float(band.upper[g])]
    zero = np.zeros(ctx.n)
    at_zero = excess if not np.any(f) else _residual(ctx, ev, state, zero)[0]
    facts['feasible_at_zero_force'] = bool(at_zero <= 1e-6)
    phi0_help = None
    if not facts['feasible_at_zero_force'] or np.any(f):
        lo, hi = band.lower[0], band.upper[0]
        best = at_zero if not np.any(f) else excess
        for frac in (0.25, 0.5, 0.75):
            candidate = lo + frac * (hi - lo)
            shift = candidate - ctx.phi0
            res, _ = _residual(ctx, ev, State(state.phi + shift, state.phi_dot,
                                              state.phi_ddot, f), f, phi0=candidate)
            if res < 0.5 * best and res < excess:
                best, phi0_help = res, float(candidate)
    facts['phi0_suggestion'] = phi0_help
    words = (f'actuator {k + 1} needs {abs(facts["tau_N"]):.1f} N at t = {t[j]:.3f} s, '
             f'{excess:.1f} N beyond its {side} bound of {facts["bound_N"]:.1f} N '
             f'(limit {limit:g} N, speed-dependent) for every phi the optimizer found within '
             f'the band [{band.lower[g]:.3f}, {band.upper[g]:.3f}] rad')
    if np.any(f):
        words += (f', with a cutting force of {np.max(f):.1f} N; '
                  + ('a smaller force would help (the contour is feasible without cutting)'
                     if facts['feasible_at_zero_force'] else
                     'even without cutting the drives cannot follow the contour, so a smaller '
                     'force will not help'))
    else:
        words += '; even without cutting the drives cannot follow the contour (too weak for '\
                 'the platform, its gravity load and the contour\'s accelerations)'
    if phi0_help is not None:
        words += f'; starting from phi(0) = {phi0_help:.3f} rad reduces the excess'
    facts['message'] = words
    return facts
