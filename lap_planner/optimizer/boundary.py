"""Boundary conditions of a plan: the state of ``phi`` at the start and at the end.

The paper's (and a closed contour's) conditions are the default: ``phi(0)`` from the
reference (or ``PlanOptions.phi0``), at rest at both ends (``phi_dot = 0``, and
``phi_ddot = 0`` at the end), ``phi(T)`` fixed only on a closed contour. A window of a long
program instead starts where the previous window left off (``phi, phi_dot, phi_ddot``
given) and ends free.
"""
import math
from dataclasses import dataclass, fields

from ..errors import ConfigError

# the LP/QP's structure for one boundary value: 'free' (no constraint), 'zero' (== 0, a
# constant: bit-identical to the original problems) or 'given' (== a Parameter)
FREE, ZERO, GIVEN = 'free', 'zero', 'given'
# the values the problems constrain, in their order (phi0 is always given, phi_end is
# 'closed' in the problems)
RATES = ('phi_dot0', 'phi_ddot0', 'phi_dot_end', 'phi_ddot_end')


@dataclass(frozen=True)
class Boundary:
    """Start and end state of ``phi`` (rad, rad/s, rad/s^2); ``None`` leaves a value free.

    ``phi0 = None``: the reference's ``phi(0)`` or ``PlanOptions.phi0``; ``phi_end = None``:
    ``phi(T)`` is fixed only on a closed contour (where the reference winds). The defaults
    are the paper's conditions and reproduce the plans made without a ``Boundary``.
    """

    phi0: float = None
    phi_dot0: float = 0.0
    phi_ddot0: float = None
    phi_end: float = None
    phi_dot_end: float = 0.0
    phi_ddot_end: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ConfigError(f'boundary.{f.name}',
                                  f'must be a finite number or null, got {value!r}')
            object.__setattr__(self, f.name, float(value))

    def modes(self):
        """``{name: 'free' | 'zero' | 'given'}`` of the rate conditions (see ``RATES``)."""
        out = {}
        for name in RATES:
            value = getattr(self, name)
            out[name] = FREE if value is None else (ZERO if value == 0.0 else GIVEN)
        return out

    def values(self):
        """``{name: value}`` of the rate conditions that are given (not free, not zero)."""
        return {k: getattr(self, k) for k, mode in self.modes().items() if mode == GIVEN}


DEFAULT_MODES = Boundary().modes()
