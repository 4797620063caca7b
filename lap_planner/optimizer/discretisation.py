r"""Time grids, difference equations and interpolation of the redundant rotation.

Two schemes link ``phi``, ``phi_dot``, ``phi_ddot`` on ``m + 1`` grid points, step ``h``:

``euler`` (the paper, Eq. 28-31)
    ``phi_{j+1} = phi_j + h phi_dot_j``, ``phi_dot_{j+1} = phi_dot_j + h phi_ddot_j``.

``cubic`` (the project's default)
    ``phi_ddot`` is piecewise linear between grid points and integrated exactly:

    .. math::
        \dot\varphi_{j+1} = \dot\varphi_j + \tfrac{h}{2}(\ddot\varphi_j + \ddot\varphi_{j+1}),
        \quad
        \varphi_{j+1} = \varphi_j + h\dot\varphi_j + \tfrac{h^2}{6}(2\ddot\varphi_j
        + \ddot\varphi_{j+1})

    so the grid values are samples of one C2 piecewise-cubic ``phi(t)``: the trajectory the
    verification and the controllers see is the one the optimizer planned.

Boundary conditions (the paper's): ``phi_0`` given, ``phi_dot_0 = 0``, ``phi_dot_m = 0``,
``phi_ddot_m = 0``.
"""
import cvxpy as cp
import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from .cancellation import PlanCancelled, run_cancellable, stop_when
from .solverwrapper import CLARABEL_SOLVER

SCHEMES = ('euler', 'cubic')


def difference_matrices(m, h, scheme):
    """Sparse-free dense helpers: ``(Ap, Av)`` with ``phi = phi0 + Ap @ phi_ddot`` and
    ``phi_dot = Av @ phi_ddot`` for ``phi_dot_0 = 0`` (the condensed form, Eq. 33), each
    ``(m + 1, m + 1)``."""
    n = m + 1
    Av = np.zeros((n, n))
    Ap = np.zeros((n, n))
    for j in range(1, n):
        Av[j] = Av[j - 1]
        Ap[j] = Ap[j - 1] + h * Av[j - 1]
        if scheme == 'euler':
            Av[j, j - 1] += h
        else:
            Av[j, j - 1] += h / 2
            Av[j, j] += h / 2
            Ap[j, j - 1] += h * h / 3
            Ap[j, j] += h * h / 6
    return Ap, Av


def recursion_constraints(phi, phi_dot, phi_ddot, h, scheme):
    """The difference equations as cvxpy constraints on variables of length ``m + 1``."""
    if scheme == 'euler':
        return [phi[1:] == phi[:-1] + h * phi_dot[:-1],
                phi_dot[1:] == phi_dot[:-1] + h * phi_ddot[:-1]]
    return [phi_dot[1:] == phi_dot[:-1] + (h / 2) * (phi_ddot[:-1] + phi_ddot[1:]),
            phi[1:] == phi[:-1] + h * phi_dot[:-1]
            + (h * h / 6) * (2 * phi_ddot[:-1] + phi_ddot[1:])]


def interpolate(t, phi, phi_dot, scheme):
    """C2 ``phi(t)`` through the grid values: a callable ``(t_dense, nu) -> d^nu phi``.

    ``cubic``: the exact piecewise cubic of the scheme; ``euler``: a clamped cubic spline
    through ``phi`` (the Euler derivatives are only first-order consistent with ``phi``).
    """
    if scheme == 'cubic':
        spline = CubicHermiteSpline(t, phi, phi_dot)
    else:
        spline = CubicSpline(t, phi, bc_type=((1, phi_dot[0]), (1, phi_dot[-1])))
    return lambda tt, nu=0: spline(tt, nu)


def initial_trajectory(reference, lower, upper, h, scheme, phi0, margin=0.05, phi_end=None,
                       phi_dot0=0.0, phi_ddot0=None, phi_dot_end=0.0, phi_ddot_end=0.0,
                       cancel=None):
    """The initial guess: the discrete trajectory closest to ``reference`` that satisfies the
    difference equations and boundary conditions and stays inside the phi band (shrunk by
    ``margin`` of its width, except where a given ``phi0`` / ``phi_end`` lies nearer the
    edge), ending at ``phi_end`` if given. The rate conditions (``phi_dot0`` ...) are fixed
    where given, free where ``None``. A small QP; the paper's Appendix B is lost (docs/method.md
    §8). ``cancel()`` is answered during its compilation and solve (:mod:`.cancellation`).

    Returns ``(phi, phi_dot, phi_ddot)`` or raises ``ValueError`` if no such trajectory.
    """
    n = len(reference)
    phi, phid, phidd = cp.Variable(n), cp.Variable(n), cp.Variable(n)
    width = upper - lower
    lo, hi = lower + margin * width, upper - margin * width
    lo[0], hi[0] = min(lo[0], phi0), max(hi[0], phi0)
    if phi_end is not None:
        lo[-1], hi[-1] = min(lo[-1], phi_end), max(hi[-1], phi_end)
    cons = recursion_constraints(phi, phid, phidd, h, scheme) + [phi[0] == phi0]
    for expr, value in ((phid[0], phi_dot0), (phid[-1], phi_dot_end),
                        (phidd[-1], phi_ddot_end), (phidd[0], phi_ddot0)):
        if value is not None:
            cons.append(expr == value)
    cons += [phi >= lo, phi <= hi]
    if phi_end is not None:
        cons.append(phi[-1] == phi_end)
    scale = max(1.0, float(np.max(np.abs(reference))))
    objective = cp.sum_squares(phi - reference) / scale**2 + 1e-8 * h * cp.sum_squares(phidd)
    problem = cp.Problem(cp.Minimize(objective), cons)
    cancel = cancel or (lambda: False)
    with stop_when(cancel):
        # compiled in a worker thread (cancellable), solved here (Clarabel's callback)
        data = run_cancellable(lambda: problem.get_problem_data(CLARABEL_SOLVER,
                                                                canon_backend='COO'), cancel)
        del data
        try:
            problem.solve(solver=CLARABEL_SOLVER, canon_backend='COO')
        except cp.error.SolverError as exc:
            if cancel():          # stopped by the callback: not a solver failure
                raise PlanCancelled('planning cancelled') from exc
            raise ValueError(f'no smooth trajectory inside the phi band ({exc})') from exc
    if cancel():
        raise PlanCancelled('planning cancelled')
    if problem.status not in ('optimal', 'optimal_inaccurate'):
        raise ValueError(f'no smooth trajectory inside the phi band ({problem.status})')
    return phi.value, phid.value, phidd.value


def midpoint_values(phi, phi_dot, phi_ddot, h):
    """``phi, phi_dot, phi_ddot`` at the segment midpoints of the ``cubic`` scheme, exactly.

    Works on numpy arrays and on cvxpy expressions alike (it is linear in the grid values).
    """
    a, b = phi_ddot[:-1], phi_ddot[1:]
    return (phi[:-1] + (h / 2) * phi_dot[:-1] + (h * h / 8) * a + (h * h / 48) * (b - a),
            phi_dot[:-1] + (h / 2) * a + (h / 8) * (b - a),
            (a + b) / 2)
