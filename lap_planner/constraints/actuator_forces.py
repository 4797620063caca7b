r"""Actuator force-speed limits (Eq. 26), the one owner of that equation.

.. math::  -F_{max} - c\,\dot q \;\le\; \tau \;\le\; F_{max} - c\,\dot q

``F_max`` is ``actuators.force_limit`` (N) and ``c`` the ``speed_coefficient`` (N s/m). In
normalised form ``g = (tau + c q_dot) / F_max in [-1, 1]`` (:func:`normalised_force`); the
LP/QPs use its linearisation (:func:`linearised_rows`), the merit and the verification its
exact value and excess, so all three see the same constraint.
"""
import numpy as np


def force_bounds(config, q_dot):
    """Lower and upper actuator-force bounds, each ``(N, 6)`` for ``q_dot`` ``(N, 6)`` (m/s)."""
    shift = config.speed_coefficient * np.real(q_dot)
    return -config.force_limit - shift, config.force_limit - shift


def pointwise_max_force(tau_without_cut, dtau_df, lower, upper):
    """Largest cutting force ``f >= 0`` that each point allows on its own, ``(N,)`` N.

    ``tau = tau_without_cut + dtau_df f`` must lie in ``[lower, upper]``; a point whose
    bounds fail already at ``f = 0`` gets ``-inf``.
    """
    with np.errstate(divide='ignore', invalid='ignore'):
        up = np.where(dtau_df > 0, (upper - tau_without_cut) / dtau_df, np.inf)
        lo = np.where(dtau_df < 0, (lower - tau_without_cut) / dtau_df, np.inf)
    fmax = np.minimum(up, lo).min(axis=1)
    ok = np.all((tau_without_cut >= lower) & (tau_without_cut <= upper), axis=1)
    return np.where(ok, fmax, -np.inf)


def bound_excess(tau, lower, upper):
    """Excess over the nearer violated bound, N, ``(N, 6)``: 0 where ``tau`` is inside."""
    return np.maximum(np.maximum(tau - upper, lower - tau), 0.0)


def normalised_excess(tau, lower, upper):
    """:func:`bound_excess` over the bound range, ``(N, 6)``: 0 inside, 0.01 = 1 % outside."""
    return bound_excess(tau, lower, upper) / (upper - lower)


def normalised_margin(tau, lower, upper):
    """Distance to the nearer bound over the bound range, ``(N, 6)``: 0.5 at mid, < 0 outside."""
    return np.minimum(tau - lower, upper - tau) / (upper - lower)


def normalised_force(config, tau, q_dot):
    """``g = (tau + c q_dot) / F_max`` (N, 6): Eq. 26 holds where ``|g| <= 1``."""
    return (tau + config.speed_coefficient * q_dot) / config.force_limit


def linearised_rows(lin, force_limit, speed_coefficient, phi, phi_dot, f_fixed=None,
                    frozen_speed=False):
    """Coefficients of ``g`` linearised about an iterate (Eq. 32 in Eq. 26), each (R, 6):
    ``g ~ B phi_ddot + C phi_dot + D phi + E f + K`` at the rows of ``lin``
    (:class:`~lap_planner.dynamics.Linearisation`), where the iterate is ``phi, phi_dot``
    (R,). ``q_dot`` is linearised with the iterate, or frozen at it (``frozen_speed``, the
    paper's Eq. 37); a fixed force ``f_fixed`` (R,) is folded into ``K``.

    Returns ``(rows, K_tau)``: ``rows`` the dict ``B, C, D, E, K`` of ``g``, ``K_tau`` the
    constant of ``tau`` itself (with ``f_fixed``; for force-rate rows).
    """
    c, F = np.asarray(speed_coefficient, float), np.asarray(force_limit, float)
    if frozen_speed:
        qd_v = qd_p = np.zeros_like(lin.q_dot)
    else:
        qd_v, qd_p = lin.q_dot_dphi_dot, lin.q_dot_dphi
    q0 = lin.q_dot - qd_v * phi_dot[:, None] - qd_p * phi[:, None]
    K = lin.K if f_fixed is None else lin.K + lin.E * np.asarray(f_fixed)[:, None]
    rows = {'B': lin.B / F, 'C': (lin.C + c * qd_v) / F, 'D': (lin.D + c * qd_p) / F,
            'E': lin.E / F, 'K': (K + c * q0) / F}
    return rows, K
