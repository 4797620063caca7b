"""The data of a plan: iterates (:class:`State`), exact evaluations (:class:`Exact`), the
iteration log (:class:`Iteration`) and the result (:class:`PlanResult`)."""
from dataclasses import dataclass, field, replace

import numpy as np

from ..constraints.actuator_forces import normalised_excess
from .options import PlanOptions


@dataclass
class State:
    phi: np.ndarray
    phi_dot: np.ndarray
    phi_ddot: np.ndarray
    f: np.ndarray


@dataclass
class Iteration:
    """One MAP iteration, as reported to the user."""

    index: int
    stage: str            # p1 | p2_force | p2_distribution | margin | phase1 | bisection
    objective: float      # the stage's objective at the new iterate (exact)
    step: float           # max |delta phi_ddot|, rad/s^2
    max_violation_N: float
    accepted: bool
    trust_radius: float
    seconds: float
    force: float = float('nan')   # the (constant or minimum) cutting force, N

    def as_dict(self):
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in self.__dict__.items()}


@dataclass
class Exact:
    """The exact (nonlinear) evaluation of a trajectory on the grid."""

    tau: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    f_max: np.ndarray       # pointwise maximum cutting force, N (-inf: infeasible at f = 0)
    violation: np.ndarray   # (N, 6) normalised excess over the bounds
    R: np.ndarray
    tau0: np.ndarray        # tau at f = 0; tau = tau0 + a1 f (Eq. 25: affine in f)
    a1: np.ndarray

    def with_force(self, f):
        """The same trajectory evaluated with another cutting force ``f`` (N,)."""
        tau = self.tau0 + self.a1 * np.asarray(f)[:, None]
        viol = normalised_excess(tau, self.lower, self.upper)
        return replace(self, tau=tau, violation=viol)


@dataclass(kw_only=True)
class GridSeries:
    """A plan's series on its grid, shared by :class:`PlanResult` and the windowed plans'
    ``WindowResult``: time (s), phi and its derivatives (rad, rad/s, rad/s^2), the cutting
    force (N) (all ``(n,)``), the actuator forces, positions and speeds with their
    speed-dependent bounds (``(n, 6)``, Eq. 16 and 26) and the phi band (``(n,)``)."""

    t: np.ndarray = None
    phi: np.ndarray = None
    phi_dot: np.ndarray = None
    phi_ddot: np.ndarray = None
    f: np.ndarray = None
    tau: np.ndarray = None
    q: np.ndarray = None
    q_dot: np.ndarray = None
    tau_lower: np.ndarray = None
    tau_upper: np.ndarray = None
    phi_lower: np.ndarray = None
    phi_upper: np.ndarray = None


@dataclass
class PlanResult(GridSeries):
    """A plan and everything known about it. ``success`` only if converged and verified."""

    options: PlanOptions
    robot: str
    converged: bool = False
    iterations: list = field(default_factory=list)
    initial: dict = None
    f_const: float = None
    margin: float = None
    verification: object = None
    work: dict = None
    solve_time_s: float = 0.0
    error: str = ''
    explanation: dict = None
    interpolant: object = None
    refined_points: int = 0       # collocation points added by verification-driven refinement
    force_profile: object = None  # the given force f(t) of the margin problem
    cutting: np.ndarray = None    # (n,) bool: the grid points that cut (None: all)
    cutting_mask: object = None   # the contour's cutting_mask(t), None: all cutting
    cancelled: bool = False       # ended by the caller's cancel()
    contour: object = None        # P3: the program as timed by the plan (None: the given one)
    cycle_time_s: float = None    # P3: the planned cycle time
    # what the plan did (not in the JSON; benchmarks count and time from these): one dict
    # per LP/QP solve (stage, backend, status, seconds, solver_s: the solver's own, its
    # ipm_iterations: interior-point or simplex, curvature_s), one
    # per screened Clarabel solve (status, first, rows, rounds, reused), and the model's
    # exact evaluations and linearisations ({'exact': n, 'linearise': n})
    solves: list = field(default_factory=list)
    screens: list = field(default_factory=list)
    evaluations: dict = field(default_factory=dict)

    @property
    def success(self):
        return (self.converged and not self.error and self.verification is not None
                and self.verification.passed)

    def _cutting_f(self):
        """The grid force on the cutting points."""
        return self.f if self.cutting is None else self.f[self.cutting]

    @property
    def f_min(self):
        return None if self.f is None else float(np.min(self._cutting_f()))

    @property
    def f_max(self):
        return None if self.f is None else float(np.max(self._cutting_f()))

    @property
    def objective(self):
        if self.f is None:
            return None
        if self.options.problem == 'p1':
            return float(np.mean(self._cutting_f()))
        if self.options.problem == 'p2':
            return self.f_const
        if self.options.problem == 'p3':
            return self.cycle_time_s
        return self.margin

    @property
    def max_violation_N(self):
        return None if self.verification is None else self.verification.dense.newtons

    def summary(self):
        """The JSON summary (scalars) shared by the CLI and the node."""
        v = self.verification
        return {
            'problem': self.options.problem, 'method': self.options.method,
            'robot': self.robot, 'success': self.success, 'converged': self.converged,
            'iterations': len(self.iterations), 'segments': self.options.segments,
            'f_min': self.f_min, 'f_max': self.f_max, 'f_const': self.f_const,
            'margin': self.margin, 'objective': self.objective,
            'max_violation_N': self.max_violation_N,
            'max_violation_fraction': None if v is None else v.dense.fraction,
            'grid_violation_N': None if v is None else v.grid.newtons,
            'solve_time_s': self.solve_time_s, 'work': self.work, 'error': self.error,
            'refined_points': self.refined_points,
            'explanation': self.explanation,
        } | ({} if self.cycle_time_s is None else {'cycle_time_s': self.cycle_time_s})

    def to_json(self):
        """Summary plus the grid time series and the iteration log."""
        out = self.summary()
        out['progress'] = [it.as_dict() for it in self.iterations]
        if self.initial is not None:
            out['initial_phi'] = np.asarray(self.initial['phi']).tolist()
            out['initial_f_max'] = np.where(np.isfinite(self.initial['f_max']),
                                            self.initial['f_max'], -1.0).tolist()
        if self.t is not None:
            for key in ('t', 'phi', 'phi_dot', 'phi_ddot', 'f', 'tau', 'phi_lower', 'phi_upper',
                        'tau_lower', 'tau_upper'):
                out[key] = np.asarray(getattr(self, key)).tolist()
        return out

    def sample(self, t):
        """The planned motion at times ``t`` (any rate): phi and its derivatives, f."""
        phi = self.interpolant(t, 0)
        if self.force_profile is not None:
            f = self.force_profile(t)
        else:
            f = np.interp(t, self.t, self.f)
            if self.cutting_mask is not None:
                f = np.where(np.asarray(self.cutting_mask(t), dtype=bool), f, 0.0)
        return phi, self.interpolant(t, 1), self.interpolant(t, 2), f
