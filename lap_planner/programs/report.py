"""What a program plan adds to the plan's JSON: the time law's report, series along the
program for the plots (executed vs programmed feed, tool tip, actuator-force margin), and a
per-move table of the plan (cutting force and margin per block)."""
import numpy as np

MAX_SERIES_POINTS = 4000     # samples of the plotted series (the JSON stays small)


def force_margin(tau, lower, upper):
    """Smallest normalised actuator-force margin per instant: ``min_i min(tau_i - lo_i,
    hi_i - tau_i) / (hi_i - lo_i)`` (0 on a bound, 0.5 in the middle, < 0 beyond)."""
    tau, lower, upper = (np.asarray(x, dtype=float) for x in (tau, lower, upper))
    span = np.maximum(upper - lower, 1e-12)
    return np.min(np.minimum(tau - lower, upper - tau) / span, axis=1)


def program_plan_report(contour, result, max_points=MAX_SERIES_POINTS):
    """``contour.report()`` plus ``series`` (``t``, ``feed``, ``programmed_feed``,
    ``cutting``, ``tip``, ``margin``, ``f``) and, per move, ``f_min_N``, ``f_max_N`` and
    ``margin_min`` of the plan (from the grid points inside the move; a move between grid
    points takes the values interpolated at its middle)."""
    law = contour.time_law
    out = contour.report(moves=True)
    n = int(min(max_points, max(2, np.ceil(law.duration * 200.0))))
    t = np.linspace(0.0, law.duration, n)
    m = law.evaluate(t)
    series = {'t': t, 'feed': np.linalg.norm(m['tip_dot'], axis=1),
              'programmed_feed': law.programmed_feed[m['move']],
              'cutting': law.cutting[m['move']], 'tip': m['tip'], 'line': law.line[m['move']]}
    if result is not None and result.t is not None and result.tau is not None:
        grid_t = np.asarray(result.t)
        margin = force_margin(result.tau, result.tau_lower, result.tau_upper)
        f = np.asarray(result.f, dtype=float)
        series['margin'] = np.interp(t, grid_t, margin)
        profile = getattr(result, 'force_profile', None)   # the step at cut/rapid switches
        series['f'] = (np.asarray(profile(t), dtype=float) if profile is not None
                       else np.interp(t, grid_t, f))
        moves = len(law.kind)
        move = contour.move_at(grid_t)
        f_min, f_max, m_min = (np.full(moves, np.inf), np.full(moves, -np.inf),
                               np.full(moves, np.inf))
        np.minimum.at(f_min, move, f)
        np.maximum.at(f_max, move, f)
        np.minimum.at(m_min, move, margin)
        empty = ~np.isfinite(f_min)
        table = out['per_move']
        mid = np.asarray(table['start_s']) + 0.5 * np.asarray(table['executed_s'])
        f_mid, m_mid = np.interp(mid, grid_t, f), np.interp(mid, grid_t, margin)
        table['f_min_N'] = np.where(empty, f_mid, f_min).tolist()
        table['f_max_N'] = np.where(empty, f_mid, f_max).tolist()
        table['margin_min'] = np.where(empty, m_mid, m_min).tolist()
        table['grid_points'] = np.bincount(move, minlength=moves).tolist()
        cut = np.asarray(table['cutting'], dtype=bool)
        if np.any(cut):
            worst = int(np.flatnonzero(cut)[np.argmin(np.asarray(table['margin_min'])[cut])])
            out['weakest_move'] = {'line': int(table['line'][worst]),
                                   'margin': float(table['margin_min'][worst]),
                                   'start_s': float(table['start_s'][worst])}
    out['series'] = {k: np.asarray(v).tolist() for k, v in series.items()}
    return out
