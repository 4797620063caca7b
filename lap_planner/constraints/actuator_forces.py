r"""Actuator force-speed limits (Eq. 26).

.. math::  -F_{max} - c\,\dot q \;\le\; \tau \;\le\; F_{max} - c\,\dot q

``F_max`` is ``actuators.force_limit`` (N) and ``c`` the ``speed_coefficient`` (N s/m).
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
