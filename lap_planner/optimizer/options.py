"""Options of a planning run: one typed object, validated with field names (they come from
users, over the CLI and over DDS).

Each field of :class:`PlanOptions` carries its metadata (:class:`Spec`: type, range, allowed
values, unit, help). The CLI's ``plan`` flags (:func:`add_arguments`, :func:`from_arguments`)
and the node's parameters and descriptors (``lap_planner.ros.node``) are generated from it,
so the two front ends cannot drift, and :meth:`PlanOptions.validate` checks the same table.
"""
import argparse
import math
import re
from dataclasses import asdict, dataclass, field, fields

from ..contours.base import MAX_FORCE
from ..errors import ConfigError
from .backends import BACKENDS

PROBLEMS = ('p1', 'p2', 'margin', 'p3')
METHODS = ('default', 'paper')
P2_SEARCHES = ('direct', 'bisection')
SOLVERS = tuple(sorted(BACKENDS))
MAX_SEGMENTS = 20000
MAX_ITERATIONS = 10000
MAX_TEXT = 256                      # characters of a free-text option (an address)
# a Dask scheduler: tcp:// or tls:// (or inproc://), a host name or address, a port
SCHEDULER = r'(tcp|tls|inproc)://[A-Za-z0-9.\-_\[\]:%/]+'
GIVEN_FORCE_PROBLEMS = ('margin', 'p3')   # the problems that take ``force`` (the others find it)
# a trust radius below this many convergence tolerances stops the MAP loop before it moves
# (the loop converges when a step is below the tolerance)
TRUST_PER_TOLERANCE = 10.0
# the bisection halves its bracket from force_step down to force_tolerance: at most this
# many halvings (each a whole QP loop; 2**20: from 50 N to 5e-5 N)
MAX_BISECTION_HALVINGS = 20


@dataclass(frozen=True)
class Spec:
    """What one option accepts. ``kind``: int | float | str; ``optional``: None means
    "automatic" (the help says what that is); ``lo``/``hi``: inclusive bounds unless
    ``lo_open``; ``choices``: the allowed strings (or ``pattern``: a regular expression a
    free string must match, ``pattern_help`` saying what in words); ``allow_inf``: +inf is
    a legal value."""

    kind: type
    help: str
    unit: str = ''
    lo: float = None
    hi: float = None
    lo_open: bool = False
    choices: tuple = None
    optional: bool = False
    allow_inf: bool = False
    pattern: str = None
    pattern_help: str = None

    def describe(self, unset=True):
        """The allowed values in words (descriptor constraints, refusals, --help)."""
        if self.pattern:
            text = self.pattern_help
        elif self.choices:
            text = 'one of ' + ', '.join(self.choices)
        elif self.lo is not None or self.hi is not None:
            left = '(' if self.lo_open else '['
            hi = 'inf' if self.allow_inf else f'{self.hi:g}'
            text = f'{"an integer" if self.kind is int else "a number"} in {left}{self.lo:g}, ' \
                   f'{hi}]'
        else:
            text = 'an integer' if self.kind is int else 'a number'
        return text + (' (or unset: automatic)' if self.optional and unset else '')

    def check(self, name, value):
        """Refuse ``value`` with a ConfigError naming ``name`` unless it is allowed."""
        if value is None:
            if self.optional:
                return
            raise ConfigError(name, f'must be {self.describe()}, got None')
        if self.kind is str and self.pattern:
            ok = (isinstance(value, str) and len(value) <= MAX_TEXT
                  and re.fullmatch(self.pattern, value) is not None)
        elif self.kind is str:
            ok = isinstance(value, str) and value in self.choices
        elif self.kind is int:
            ok = (isinstance(value, int) and not isinstance(value, bool)
                  and self.lo <= value <= self.hi)
        else:
            ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
                  and not math.isnan(value)
                  and (math.isfinite(value) or (self.allow_inf and value == math.inf)))
            if ok and self.lo is not None:
                ok = value > self.lo if self.lo_open else value >= self.lo
            if ok and self.hi is not None and math.isfinite(value):
                ok = value <= self.hi
        if not ok:
            raise ConfigError(name, f'must be {self.describe()}, got {_short(value)}')


def _short(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


def _opt(default, spec):
    return field(default=default, metadata={'spec': spec})


@dataclass
class PlanOptions:
    """What to plan and how (see each field's :class:`Spec` for its range and meaning).

    ``problem``: ``p1`` (maximise the cutting force along the contour), ``p2`` (largest
    constant force, then the actuator forces nearest their mid-bounds), ``margin`` (given
    force; maximise the smallest normalised actuator-force margin). ``method``: ``paper``
    (the paper's Algorithms 1-2: explicit Euler, condensed LP/QP, frozen speed bounds, P2 by
    bisection) or ``default`` (exact piecewise-cubic scheme, sparse LP/QP, linearised speed
    bounds, trust region, P2 by a direct LP).
    """

    problem: str = _opt('p2', Spec(str, 'p1 (max cutting force), p2 (max constant force, '
                                   'then mid-bound actuator forces), margin (given force, '
                                   'max force margin) or p3 (given force, min cycle time '
                                   'of a part program)', choices=PROBLEMS))
    method: str = _opt('default', Spec(str, "default or paper (the paper's Algorithms 1 and "
                                       "2)", choices=METHODS))
    segments: int = _opt(200, Spec(int, 'time segments m of the optimisation grid of a '
                                   'one-piece plan (a windowed plan: window_segments)',
                                   lo=4, hi=MAX_SEGMENTS))
    tolerance: float = _opt(1e-4, Spec(float, "convergence tolerance on max |delta phi_ddot| "
                                       "(the paper's epsilon)", 'rad/s^2', lo=1e-12, hi=1.0))
    max_iterations: int = _opt(50, Spec(int, 'iterations per MAP loop', lo=1,
                                        hi=MAX_ITERATIONS))
    force: float = _opt(None, Spec(float, "given cutting force of problems margin and p3 "
                                   "(p3: required, > 0); unset: the contour's force profile",
                                   'N', lo=0.0, hi=MAX_FORCE,
                                   optional=True))
    force_rate: float = _opt(None, Spec(float, 'bound on |d tau/dt| (margin, p2 '
                                        'distribution); unset: none', 'N/s', lo=0.0, hi=1e9,
                                        lo_open=True, optional=True))
    phi0: float = _opt(None, Spec(float, "phi(0); unset: the contour's reference", 'rad',
                                  lo=-100.0, hi=100.0, optional=True))
    p2_search: str = _opt(None, Spec(str, 'how P2 finds its force; unset: bisection for '
                                     'method paper, direct otherwise', choices=P2_SEARCHES,
                                     optional=True))
    force_step: float = _opt(50.0, Spec(float, "the bisection's initial step", 'N', lo=0.0,
                                        hi=1e6, lo_open=True))
    force_tolerance: float = _opt(0.01, Spec(float, "the bisection's bracket", 'N', lo=1e-9,
                                             hi=1e3))
    verify_rate: float = _opt(1000.0, Spec(float, 'rate of the dense nonlinear verification',
                                           'Hz', lo=1.0, hi=1e5))
    max_violation_fraction: float = _opt(0.005, Spec(
        float, 'largest verified force violation accepted, as a fraction of the force range',
        lo=0.0, hi=1.0, lo_open=True))
    lp_solver: str = _opt(None, Spec(str, 'LP solver; unset: clarabel (method default), '
                                     'highs (paper)', choices=SOLVERS, optional=True))
    qp_solver: str = _opt('clarabel', Spec(str, 'QP solver', choices=SOLVERS))
    trust_region: float = _opt(math.inf, Spec(float, 'initial trust radius of the default '
                                              'method (inf: none)', 'rad/s^2', lo=0.0,
                                              hi=1e9, lo_open=True, allow_inf=True))
    step_penalty: float = _opt(1e-3, Spec(float, 'price of mean |delta phi_ddot| in the LPs, '
                                          'relative', lo=0.0, hi=1e3))
    workers: int = _opt(None, Spec(int, 'worker processes of a long program; unset: all '
                                   'cores', lo=1, hi=1024, optional=True))
    window: float = _opt(None, Spec(float, 'planning window of a long program; unset: '
                                    'automatic', 's', lo=0.0, hi=14400.0, lo_open=True,
                                    optional=True))
    window_segments: int = _opt(100, Spec(int, 'time segments of one window (core) of a '
                                          'windowed plan: its grid', lo=4, hi=MAX_SEGMENTS))
    window_threshold: float = _opt(60.0, Spec(float, 'contours longer than this are planned '
                                              'in windows', 's', lo=0.0, hi=1e6))
    scheduler: str = _opt(None, Spec(str, 'Dask scheduler the windows of a long program '
                                     'are sent to, e.g. tcp://HOST:8786; unset: worker '
                                     'processes on this machine', pattern=SCHEDULER,
                                     pattern_help='a Dask scheduler address '
                                     'tcp://HOST:PORT', optional=True))

    def __post_init__(self):
        self.validate()

    def validate(self):
        """Every field against its :class:`Spec`, then the bounds between fields (a plan
        they allow would be meaningless or endless); a ConfigError names the first bad
        field."""
        for name, spec in specs().items():
            spec.check(name, getattr(self, name))
        if self.trust_region < TRUST_PER_TOLERANCE * self.tolerance:
            raise ConfigError('trust_region', f'must be at least {TRUST_PER_TOLERANCE:g} '
                              f'times the tolerance ({self.tolerance:g} rad/s^2), got '
                              f'{self.trust_region:g}: the loop converges on a step below '
                              'the tolerance, so a smaller radius ends it before it moves')
        halvings = math.log2(self.force_step / self.force_tolerance)
        if halvings > MAX_BISECTION_HALVINGS:
            raise ConfigError('force_tolerance', f'the bisection would halve its bracket '
                              f'{math.ceil(halvings)} times (force_step {self.force_step:g} '
                              f'N to force_tolerance {self.force_tolerance:g} N; at most '
                              f'{MAX_BISECTION_HALVINGS}, each a QP loop): raise '
                              'force_tolerance or lower force_step')
        if self.problem == 'p3' and not (self.force or 0.0) > 0.0:
            raise ConfigError('force', f'problem p3 needs a cutting force > 0 N, got '
                              f'{self.force!r}')

    def unused(self):
        """``{field: why}`` of set options this plan does not use (the CLI refuses them;
        the node reports them)."""
        out = {}
        if self.force is not None and self.problem not in GIVEN_FORCE_PROBLEMS:
            out['force'] = (f'problem {self.problem} finds its own cutting force; a given force '
                            f'is taken by {", ".join(GIVEN_FORCE_PROBLEMS)}')
        return out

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


def specs():
    """``{name: Spec}`` of every option, in declaration order."""
    return {f.name: f.metadata['spec'] for f in fields(PlanOptions)}


def defaults():
    """``{name: default}`` of every option."""
    return {f.name: f.default for f in fields(PlanOptions)}


# -- the CLI's flags -----------------------------------------------------------------------

def _argument_type(name, spec):
    def parse(text):
        # not a number: ValueError, so argparse says "invalid int value: 'x'"
        value = text if spec.kind is str else int(text, 10) if spec.kind is int else \
            float(text)
        try:
            spec.check(name, value)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(exc.problem) from None
        return value
    parse.__name__ = spec.kind.__name__
    return parse


def add_arguments(parser):
    """Add one ``--flag`` per option to an argparse parser (default: unset, so the options'
    own defaults apply); :func:`from_arguments` turns the parsed namespace into options."""
    for name, spec in specs().items():
        flag = '--' + name.replace('_', '-')
        default = defaults()[name]
        shown = 'unset' if default is None else ('inf' if default == math.inf else default)
        text = f'{spec.help}' + (f', {spec.unit}' if spec.unit else '') + \
            f'; {spec.describe(unset=False)} (default: {shown})'
        if spec.kind is str and spec.choices:
            parser.add_argument(flag, dest=name, choices=spec.choices, default=None,
                                help=text)
        else:
            parser.add_argument(flag, dest=name, type=_argument_type(name, spec),
                                default=None, help=text, metavar=name.upper())


def from_arguments(args):
    """:class:`PlanOptions` from an argparse namespace built by :func:`add_arguments`."""
    return PlanOptions(**{name: getattr(args, name) for name in specs()
                          if getattr(args, name, None) is not None})
