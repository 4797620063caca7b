"""How the optimizer works, beyond what a user asks of a plan (:class:`.options.PlanOptions`):
the row screening of the direct LP/QPs, Clarabel's settings, the rules of the MAP loop and the
experiments. One frozen :class:`OptimizerSettings` per plan, carried by the plan's context
(``plan(..., settings=...)``), so that plans with different settings can run side by side in
one process; :data:`DEFAULT` is what every plan uses unless told otherwise. Nothing here
changes a plan's answer except the rules and the experiments (benchmarks and tests compare
them; docs/performance.md)."""
from dataclasses import dataclass, field

from ..errors import ConfigError

LINE_SEARCH = 0.25  # the fraction of a rejected step tried before the radius shrinks (LEGACY)


@dataclass(frozen=True)
class Screening:
    """Row screening of the direct problems on Clarabel: a solve keeps every row but the phi
    band's and the force bounds', and of those only the ``keep`` share (``keep_per_point``
    for P1, which has a bound active at every point) with the least slack at a point near
    the answer: the problem's previous solution in this plan, or at its first solve the
    iterate the MAP loop linearised at (``guess``). It checks every row at the answer and
    re-solves with the violated ones added (at most ``rounds`` times, then whole); the
    reduced problem is a relaxation, so an answer that meets every row is the full
    problem's optimum. A screened solve keeps its rows and solver for the problem's next
    solve while they hold the ``reuse`` share of the newly nearest rows (0: a new screen
    every time). Problems with fewer than ``min_rows`` force rows are solved whole."""

    enabled: bool = True
    guess: bool = True
    keep: float = 0.2
    keep_per_point: float = 0.3
    min_rows: int = 500
    rounds: int = 3
    tolerance: float = 1e-7     # a row is violated beyond this (normalised rows are O(1))
    reuse: float = 0.5


@dataclass(frozen=True)
class SolverSettings:
    """What :func:`.solverwrapper.solve` does beyond the problem: screening, Clarabel
    settings (``(name, value)`` pairs) set on every Clarabel solve, and a ``listener``: a
    callable given a :class:`.solverwrapper.SolverEvent` for every Clarabel set-up, update
    and solve and every HiGHS / OSQP solve of a direct problem (what benchmarks observe; it
    never changes a plan; None: no events)."""

    screening: Screening = field(default_factory=Screening)
    clarabel: tuple = ()
    listener: object = None

    def __post_init__(self):
        if self.listener is not None and not callable(self.listener):
            raise ConfigError('settings.solver.listener', 'must be callable or None, got '
                              f'{type(self.listener).__name__}')


@dataclass(frozen=True)
class Formulation:
    """How the default method's LP/QPs are built: ``direct`` (scipy.sparse data on the
    solvers' own APIs, :mod:`.sparse_problems`) or, false, the same problems as cvxpy
    formulations (:mod:`.formulations`, the reference they are tested against);
    ``g_variables``: P2's distribution QP uncondensed, its normalised forces as variables
    (direct only). Both give the same plans within the solvers' tolerance (benchmarks
    compare them)."""

    direct: bool = True
    g_variables: bool = False

    def __post_init__(self):
        for name in ('direct', 'g_variables'):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f'formulation.{name}', 'must be a bool, got '
                                  f'{type(getattr(self, name)).__name__}')


@dataclass(frozen=True)
class Rules:
    """How the default method's MAP loops step and stop (the paper's method ignores them).

    ``fractions``: the fractions of a rejected step tried in turn (one exact evaluation
    each) before the radius shrinks. ``correction``: a rejected fixed-force step that broke
    the force bounds is first corrected back onto them (the classic second-order correction
    against the Maratos effect of the exact-penalty merit). ``extrapolate``: a stage at a
    feasible iterate also stops when the gains of its last two accepted steps shrink
    geometrically and the tail of that series is below the stage's ``flat``: in an LP two
    full steps, the gains at a rate of at most ``tail_rate`` and the step lengths at most
    ``step_rate``; in the QP any two, at ``qp_tail_rate``, or only full ones with
    ``qp_partial`` false. ``qp_trust_start``: the first radius of P2's distribution QP
    (rad/s^2).
    """

    fractions: tuple = (LINE_SEARCH,)
    correction: bool = False
    extrapolate: bool = False
    tail_rate: float = 0.1
    step_rate: float = 0.5
    qp_tail_rate: float = 0.5
    qp_partial: bool = True
    qp_trust_start: float = 0.5


LEGACY = Rules()
"""Plain trust-region steps: one line-search fraction, no correction, no extrapolated stop
(an experiment's baseline: more LP/QPs per plan)."""
FEWER = Rules(fractions=(0.5, LINE_SEARCH), correction=True, extrapolate=True)
"""The default rules."""


@dataclass(frozen=True)
class Curvature:
    """The second-order experiment (:mod:`.curvature`): the force LPs take the Lagrangian
    curvature of the previous solve as their P (``enabled``), only once a stage crawls
    (``gated``), and the distribution QP its exact Hessian too (``distribution``). Off by
    default: faster on the Hexaglide, slower on the Stewart platform (docs/performance.md)."""

    enabled: bool = False
    distribution: bool = False
    gated: bool = False

    def __post_init__(self):
        for name in ('enabled', 'distribution', 'gated'):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f'curvature.{name}', 'must be a bool, got '
                                  f'{type(getattr(self, name)).__name__}')


@dataclass(frozen=True)
class OptimizerSettings:
    """Everything of :mod:`lap_planner.optimizer` that is not a user's option: the solver
    settings, the MAP loop's rules, the curvature experiment and how the LP/QPs are built."""

    solver: SolverSettings = field(default_factory=SolverSettings)
    rules: Rules = FEWER
    curvature: Curvature = field(default_factory=Curvature)
    formulation: Formulation = field(default_factory=Formulation)

    def __post_init__(self):
        for name, kind in (('solver', SolverSettings), ('rules', Rules),
                           ('curvature', Curvature), ('formulation', Formulation)):
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(f'settings.{name}', f'must be a {kind.__name__}, got '
                                  f'{type(getattr(self, name)).__name__}')


DEFAULT = OptimizerSettings()
