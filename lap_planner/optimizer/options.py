"""Options of a planning run, validated with field names (they come from users)."""
import math
from dataclasses import asdict, dataclass, fields

from ..errors import ConfigError
from .solverwrapper import BACKENDS

PROBLEMS = ('p1', 'p2', 'margin')
METHODS = ('default', 'paper')


@dataclass
class PlanOptions:
    """What to plan and how.

    ``problem``: ``p1`` (maximise the cutting force along the contour), ``p2`` (largest
    constant force, then the actuator forces nearest their mid-bounds), ``margin`` (given
    force; maximise the smallest normalised actuator-force margin). ``method``: ``paper``
    (the paper's Algorithms 1-2: explicit Euler, condensed LP/QP, frozen speed bounds, P2 by
    bisection) or ``default`` (exact piecewise-cubic scheme, sparse LP/QP, linearised speed
    bounds, trust region, P2 by a direct LP).
    """

    problem: str = 'p2'
    method: str = 'default'
    segments: int = 200
    tolerance: float = 1e-4          # rad/s^2, on max |delta phi_ddot| (the paper's epsilon)
    max_iterations: int = 50
    force: float = None              # N, the given force of 'margin' (else the contour's)
    force_rate: float = None         # N/s, bound on |d tau/dt| (margin, p2 distribution)
    phi0: float = None               # rad, phi(0); default: the contour's reference
    p2_search: str = None            # 'direct' | 'bisection'; default by method
    force_step: float = 50.0         # N, the bisection's initial step
    force_tolerance: float = 0.01    # N, the bisection's bracket
    verify_rate: float = 1000.0      # Hz, the dense verification grid
    max_violation_fraction: float = 0.005
    lp_solver: str = None            # default: 'clarabel' (default method), 'highs' (paper)
    qp_solver: str = 'clarabel'
    trust_region: float = math.inf   # rad/s^2, the initial trust radius (default method)
    step_penalty: float = 1e-3       # price of mean |delta phi_ddot| in the LPs, relative

    def __post_init__(self):
        self.validate()

    def validate(self):
        def need(ok, field, problem):
            if not ok:
                raise ConfigError(field, problem)

        need(self.problem in PROBLEMS, 'problem', f'must be one of {", ".join(PROBLEMS)}, '
             f'got {self.problem!r}')
        need(self.method in METHODS, 'method', f'must be one of {", ".join(METHODS)}, got '
             f'{self.method!r}')
        need(isinstance(self.segments, int) and 4 <= self.segments <= 20000, 'segments',
             f'must be an integer in [4, 20000], got {self.segments!r}')
        need(isinstance(self.max_iterations, int) and self.max_iterations >= 1,
             'max_iterations', 'must be a positive integer')
        for name in ('tolerance', 'force_step', 'force_tolerance', 'verify_rate',
                     'max_violation_fraction', 'trust_region'):
            value = getattr(self, name)
            need(isinstance(value, (int, float)) and value > 0 and not math.isnan(value), name,
                 f'must be a positive number, got {value!r}')
        for name in ('force', 'force_rate', 'phi0'):
            value = getattr(self, name)
            need(value is None or (isinstance(value, (int, float)) and math.isfinite(value)),
                 name, f'must be a finite number, got {value!r}')
        need(isinstance(self.step_penalty, (int, float)) and math.isfinite(self.step_penalty)
             and self.step_penalty >= 0, 'step_penalty',
             f'must be a non-negative number, got {self.step_penalty!r}')
        need(self.force is None or self.force >= 0, 'force', 'must be non-negative')
        need(self.force_rate is None or self.force_rate > 0, 'force_rate', 'must be positive')
        need(self.p2_search in (None, 'direct', 'bisection'), 'p2_search',
             f'must be direct or bisection, got {self.p2_search!r}')
        need(self.lp_solver is None or self.lp_solver in BACKENDS, 'lp_solver',
             f'must be one of {sorted(BACKENDS)}')
        need(self.qp_solver in BACKENDS, 'qp_solver', f'must be one of {sorted(BACKENDS)}')

    @property
    def scheme(self):
        return 'euler' if self.method == 'paper' else 'cubic'

    @property
    def lp_backend(self):
        """The LP solver: interior point (Clarabel) for the default method, whose cost per
        solve grew like m^1.1-1.3 on these LPs (HiGHS's simplex like m^1.5: 0.09 -> 0.67 s
        from m = 200 to 800, measured); HiGHS for the paper's method."""
        if self.lp_solver is not None:
            return self.lp_solver
        return 'highs' if self.method == 'paper' else 'clarabel'

    @property
    def search(self):
        return self.p2_search or ('bisection' if self.method == 'paper' else 'direct')

    def as_dict(self):
        out = asdict(self)
        out['trust_region'] = None if math.isinf(self.trust_region) else self.trust_region
        return out

    @classmethod
    def names(cls):
        return [f.name for f in fields(cls)]
