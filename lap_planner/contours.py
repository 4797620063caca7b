"""Contours: the prescribed motion of the platform along a machining path.

A contour gives, at any time ``t``, the platform centre ``P`` and its derivatives, a reference
orientation ``R0 = [u|v|w]`` (``w`` the spindle axis) with angular velocity ``omega0`` and
acceleration ``alpha0``, and the cutting direction ``u_t`` (docs/method.md §2, §4). The redundant
rotation ``phi`` about ``w`` is measured from ``R0``.
"""
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import make_interp_spline

from . import inputs
from .config import MAX_LENGTH, _array, _length, _shown, known_keys, read_yaml
from .errors import ConfigError
from .geometry import dot, skew

REFERENCES = ('tool_tip', 'platform')
MAX_CONTOUR_POINTS = 100_000      # cutter-location points (building the splines: ~3 s)
MAX_DURATION = 3600.0             # s, a contour's duration (the 1 kHz verification grid)
MIN_TIME_STEP = 1e-6              # s between consecutive cutter-location points
MAX_FORCE = 1e8                   # N, a given cutting force
CSV_COLUMNS = ('t', 'x', 'y', 'z', 'wx', 'wy', 'wz')
CIRCLE_KEYS = ('type', 'reference', 'radius', 'centre', 'duration', 'tilt_angle', 'force')
CUTTER_LOCATION_KEYS = ('type', 'reference', 't', 'positions', 'axes', 'force')


@dataclass
class MotionSamples:
    """The given motion on a time grid; all arrays have the grid as leading axis ``N``."""

    t: np.ndarray          # (N,) s
    P: np.ndarray          # (N, 3) platform centre, m
    P_dot: np.ndarray      # (N, 3)
    P_ddot: np.ndarray     # (N, 3)
    R0: np.ndarray         # (N, 3, 3) reference orientation, columns u, v, w
    omega0: np.ndarray     # (N, 3) rad/s, fixed frame
    alpha0: np.ndarray     # (N, 3) rad/s^2
    u_t: np.ndarray        # (N, 3) unit cutting direction (against the feed, normal to w)

    @property
    def w(self):
        return self.R0[..., :, 2]

    def __len__(self):
        return len(self.t)

    def take(self, index):
        """The samples at ``index`` (any numpy index), as a new MotionSamples."""
        return MotionSamples(*(getattr(self, k)[index] for k in self.__dataclass_fields__))

    @staticmethod
    def concatenate(parts):
        return MotionSamples(*(np.concatenate([getattr(p, k) for p in parts])
                               for k in MotionSamples.__dataclass_fields__))


def cutting_direction(tip_tangent, w, fallback=None):
    """``u_t``: unit tangent of the tool-tip path against the feed, projected normal to ``w``.

    Where the tangent vanishes (a dwell) the nearest defined direction on the grid is used,
    or ``fallback`` (N, 3) where none on the grid is defined.
    """
    tangent = tip_tangent - dot(tip_tangent, w)[..., None] * w
    length = np.linalg.norm(tangent, axis=-1)
    ok = length > 1e-12
    if not np.any(ok):
        if fallback is not None:
            return fallback
        raise ConfigError('contour', 'the tool tip does not move: no cutting direction')
    idx = np.arange(len(length))
    valid = idx[ok]
    right = valid[np.searchsorted(valid, idx).clip(0, len(valid) - 1)]
    left = valid[(np.searchsorted(valid, idx) - 1).clip(0, len(valid) - 1)]
    nearest = np.where(np.abs(idx - left) <= np.abs(right - idx), left, right)
    return -tangent[nearest] / length[nearest, None]


class Contour:
    """Base class: subclasses implement :meth:`sample`."""

    duration = 0.0
    force_profile = None    # optional callable f(t) in N, set by the contour file

    def sample(self, t, tool_length):
        raise NotImplementedError

    def reference_phi(self, t, home=None):
        r"""A natural trajectory of ``phi``: ``(phi, phi_dot, phi_ddot)``, each (N,).

        The rotation about the spindle axis that keeps the platform closest to its home
        orientation ``home`` (3x3, default the fixed frame): with ``M = H^T R0``,
        ``trace(M Rot(e_z, phi)) = a cos(phi) + b sin(phi) + M_33`` is largest, so the
        rotation angle to ``H`` smallest, at

        .. math::  \varphi = \operatorname{atan2}(b, a), \quad a = M_{11} + M_{22},
                   \quad b = M_{12} - M_{21}

        with exact derivatives from ``omega0, alpha0``; the branch follows the contour
        continuously from ``(-pi, pi]`` at ``t = 0``. It depends on the axis alone, so where
        the axis returns, the platform's pose returns (see :meth:`is_closed`).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        H = np.eye(3) if home is None else np.asarray(home, dtype=float)
        raw, pd, pdd = self._home_angle(t, H)
        fine_t = np.linspace(0.0, self.duration, 2001)
        key = H.tobytes()
        cache = self.__dict__.setdefault('_reference_branch', {})
        if key not in cache:
            cache[key] = np.unwrap(self._home_angle(fine_t, H)[0])
        branch = np.interp(t, fine_t, cache[key])
        return raw + 2.0 * np.pi * np.round((branch - raw) / (2.0 * np.pi)), pd, pdd

    def _home_angle(self, t, H):
        """``atan2(b, a)`` of :meth:`reference_phi` and its first two time derivatives."""
        s = self.sample(t, 0.0)
        W, A = skew(s.omega0), skew(s.alpha0)
        M = H.T @ s.R0
        Md = H.T @ (W @ s.R0)                         # R0_dot = [omega0]x R0
        Mdd = H.T @ ((A + W @ W) @ s.R0)
        a, ad, add = (X[:, 0, 0] + X[:, 1, 1] for X in (M, Md, Mdd))
        b, bd, bdd = (X[:, 0, 1] - X[:, 1, 0] for X in (M, Md, Mdd))
        r2 = a * a + b * b
        num = a * bd - b * ad
        phi_dot = num / r2
        phi_ddot = ((a * bdd - b * add) * r2 - num * 2.0 * (a * ad + b * bd)) / r2**2
        return np.arctan2(b, a), phi_dot, phi_ddot

    def grid(self, segments, tool_length):
        """Samples on ``segments`` equal steps of ``[0, duration]`` (``segments + 1`` points)."""
        return self.sample(np.linspace(0.0, self.duration, segments + 1), tool_length)

    def is_closed(self, tool_length, tol=1e-6):
        """Whether the platform can return to its start pose at rest (energy closure
        applies): the same position and spindle axis at both ends, at rest. The rotation
        about the axis is the planner's: it ends where the reference ``phi`` returns the
        platform to its start orientation."""
        ends = self.sample(np.array([0.0, self.duration]), tool_length)
        return bool(np.allclose(ends.P[0], ends.P[1], atol=tol)
                    and np.allclose(ends.R0[0, :, 2], ends.R0[1, :, 2], atol=tol)
                    and np.allclose(ends.P_dot, 0.0, atol=tol)
                    and np.allclose(ends.omega0, 0.0, atol=tol))


def _quintic_blend(s):
    """``pi (1.2 s^3 - 1.6 s^4 + 0.6 s^5)`` and its first two derivatives."""
    return (np.pi * (1.2 * s**3 - 1.6 * s**4 + 0.6 * s**5),
            np.pi * (3.6 * s**2 - 6.4 * s**3 + 3.0 * s**4),
            np.pi * (7.2 * s - 19.2 * s**2 + 12.0 * s**3))


class PaperCircle(Contour):
    """The paper's example (docs/method.md §7): ``P`` on a circle, ``R0 = Rot(k, theta) R_tilt``.

    The paper's tilt matrix ``[[0.832, 0, 0.555], [0, 1, 0], [-0.555, 0, 0.832]]`` is not
    quite orthogonal; the exact rotation about Y by ``atan2(0.555, 0.832)`` is used.
    """

    reference = 'platform'

    def __init__(self, radius=0.10, centre=(0.0, 0.0, 0.15), duration=10.0,
                 tilt_angle=float(np.arctan2(0.555, 0.832)), force=None):
        self.radius = float(radius)
        self.centre = np.asarray(centre, dtype=float)
        self.duration = float(duration)
        self.tilt_angle = float(tilt_angle)
        c, s = np.cos(self.tilt_angle), np.sin(self.tilt_angle)
        self.tilt = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        self.force_profile = force

    def theta(self, t):
        """``theta, theta_dot, theta_ddot`` at ``t`` (time scaled to ``duration``/10 s)."""
        scale = 10.0 / self.duration
        tau = np.clip(np.asarray(t, dtype=float) * scale, 0.0, 10.0)
        head = _quintic_blend(np.clip(tau, 0.0, 1.0))
        tail = _quintic_blend(np.clip(10.0 - tau, 0.0, 1.0))
        mid = tau < 9.0
        th = np.where(tau < 1.0, head[0], np.where(mid, 0.2 * np.pi * tau, 2 * np.pi - tail[0]))
        thd = np.where(tau < 1.0, head[1], np.where(mid, 0.2 * np.pi, tail[1]))
        thdd = np.where(tau < 1.0, head[2], np.where(mid, 0.0, -tail[2]))
        return th, thd * scale, thdd * scale**2

    def reference_phi(self, t, home=None):
        """``phi = -theta(t)``: the platform wobbles instead of winding up its legs (§7; the
        paper's choice, kept whatever ``home``)."""
        th, thd, thdd = self.theta(t)
        return -th, -thd, -thdd

    def sample(self, t, tool_length):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        th, thd, thdd = self.theta(t)
        c, s = np.cos(th), np.sin(th)
        zero = np.zeros_like(th)
        radial = np.stack([c, s, zero], axis=-1)
        tangent = np.stack([-s, c, zero], axis=-1)
        k = np.array([0.0, 0.0, 1.0])
        rz = np.zeros(th.shape + (3, 3))
        rz[..., 0, 0], rz[..., 0, 1], rz[..., 1, 0], rz[..., 1, 1] = c, -s, s, c
        rz[..., 2, 2] = 1.0
        R0 = rz @ self.tilt
        w = R0[..., :, 2]
        tip_tangent = self.radius * tangent + tool_length * np.cross(k, w)
        return MotionSamples(
            t=t, P=self.centre + self.radius * radial,
            P_dot=self.radius * thd[:, None] * tangent,
            P_ddot=self.radius * (thdd[:, None] * tangent - thd[:, None] ** 2 * radial),
            R0=R0, omega0=thd[:, None] * k, alpha0=thdd[:, None] * k,
            u_t=cutting_direction(tip_tangent, w))


class CutterLocationContour(Contour):
    """Time-stamped cutter-location data, interpolated rest-to-rest by quintic splines.

    Positions and axis vectors are interpolated by quintic B-splines (C4) whose first and
    second derivatives vanish at both ends, so the machine starts and stops at rest. The
    reference frame ``R0`` is the rotation-minimising (parallel-transport) frame of ``w``:
    ``omega0 = w x w_dot`` exactly, so ``phi`` is the platform's twist about the spindle axis.
    """

    def __init__(self, t, positions, axes, reference='tool_tip', force=None):
        t = _array(t, 'contour.t')
        if t.ndim != 1 or len(t) < 6:
            raise ConfigError('contour.t', 'must be a list of at least 6 times (a '
                              'rest-to-rest quintic)')
        if len(t) > MAX_CONTOUR_POINTS:
            raise ConfigError('contour.t', f'{len(t)} points, more than the limit of '
                              f'{MAX_CONTOUR_POINTS}')
        if np.any(np.diff(t) <= 0):
            bad = int(np.argmax(np.diff(t) <= 0)) + 1
            raise ConfigError('contour.t', f'times must increase strictly (point {bad}: '
                              f'{t[bad]} s after {t[bad - 1]} s)')
        if np.any(np.diff(t) < MIN_TIME_STEP):
            bad = int(np.argmax(np.diff(t) < MIN_TIME_STEP)) + 1
            raise ConfigError('contour.t', f'points {bad - 1} and {bad} are less than '
                              f'{MIN_TIME_STEP:g} s apart')
        if not t[-1] - t[0] <= MAX_DURATION or abs(t[0]) > 1e9:
            raise ConfigError('contour.t', f'must span at most {MAX_DURATION:g} s from a start '
                              f'within 1e9 s (got {t[0]:g} .. {t[-1]:g} s)')
        n = len(t)
        positions = _length(positions, 'contour.positions', (n, 3))
        axes = _array(axes, 'contour.axes', (n, 3))
        lengths = np.linalg.norm(axes, axis=1)
        if np.any(lengths < 1e-9):
            raise ConfigError('contour.axes', f'axis of point {int(np.argmin(lengths))} is zero')
        if np.any(np.abs(lengths - 1.0) > 1e-3):
            bad = int(np.argmax(np.abs(lengths - 1.0)))
            raise ConfigError('contour.axes', f'axis of point {bad} is not a unit vector '
                              f'(length {lengths[bad]:.6g})')
        axes = axes / lengths[:, None]
        if np.any(np.einsum('ij,ij->i', axes[1:], axes[:-1]) <= 0.0):
            raise ConfigError('contour.axes', 'axis turns by 90 degrees or more between points')
        if not isinstance(reference, str) or reference not in REFERENCES:
            raise ConfigError('contour.reference', f'must be one of {", ".join(REFERENCES)}, '
                              f'got {_shown(reference)}')
        self.reference = reference
        self.t0 = float(t[0])
        self.duration = float(t[-1] - t[0])
        self.times = t - t[0]
        bc = ([(1, np.zeros(3)), (2, np.zeros(3))], [(1, np.zeros(3)), (2, np.zeros(3))])
        self._position = make_interp_spline(self.times, positions, k=5, bc_type=bc)
        self._axis = make_interp_spline(self.times, axes, k=5, bc_type=bc)
        self.positions = positions
        self.axes = axes
        self.force_profile = force
        self._transport = self._integrate_frame()
        self._fine_t = np.linspace(0.0, self.duration, 2001)
        self._fine_u_t = {}        # tool length -> u_t on the fine grid (the dwell fallback)

    def _axis_derivatives(self, t):
        a, ad, add = (self._axis(t, nu) for nu in range(3))
        n = np.linalg.norm(a, axis=-1)[:, None]
        w = a / n
        nd = dot(w, ad)[:, None]
        wd = (ad - nd * w) / n
        ndd = dot(wd, ad)[:, None] + dot(w, add)[:, None]
        wdd = (add - ndd * w - 2.0 * nd * wd) / n
        return w, wd, wdd

    def _integrate_frame(self):
        w0 = self._axis_derivatives(np.array([0.0]))[0][0]
        seed = np.eye(3)[np.argmin(np.abs(w0))]
        u0 = seed - w0 * (seed @ w0)
        u0 /= np.linalg.norm(u0)

        def rate(t, u):
            w, wd, _ = self._axis_derivatives(np.array([t]))
            return np.cross(np.cross(w[0], wd[0]), u)

        sol = solve_ivp(rate, (0.0, self.duration), u0, method='DOP853', rtol=1e-12,
                        atol=1e-13, dense_output=True)
        return sol.sol

    def sample(self, t, tool_length):
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        key = 0.0 if self.reference == 'tool_tip' else float(tool_length)
        if key not in self._fine_u_t:
            self._fine_u_t[key] = self._sample(self._fine_t, tool_length, None).u_t
        fallback = self._fine_u_t[key][np.searchsorted(self._fine_t, t).clip(0, 2000)]
        return self._sample(t, tool_length, fallback)

    def _sample(self, t, tool_length, fallback):
        """Samples at ``t``; the cutting direction is taken just inside the ends, where the
        rest-to-rest spline's velocity vanishes but its direction has a limit."""
        w, wd, wdd = self._axis_derivatives(t)
        u = self._transport(t).T
        u = u - dot(u, w)[:, None] * w
        u /= np.linalg.norm(u, axis=-1)[:, None]
        R0 = np.stack([u, np.cross(w, u), w], axis=-1)
        x, xd, xdd = (self._position(t, nu) for nu in range(3))
        inner = np.clip(t, 1e-3 * self.duration, 0.999 * self.duration)
        tip_d = self._position(inner, 1)
        if self.reference == 'tool_tip':
            P, Pd, Pdd = x - tool_length * w, xd - tool_length * wd, xdd - tool_length * wdd
        else:
            P, Pd, Pdd = x, xd, xdd
            tip_d = tip_d + tool_length * self._axis_derivatives(inner)[1]
        return MotionSamples(t=t, P=P, P_dot=Pd, P_ddot=Pdd, R0=R0, omega0=np.cross(w, wd),
                             alpha0=np.cross(w, wdd),
                             u_t=cutting_direction(tip_d, w, fallback))


def _force_profile(value, times):
    if value is None:
        return None
    arr = _array(value, 'contour.force')
    if np.any(arr > MAX_FORCE):
        raise ConfigError('contour.force', f'must be at most {MAX_FORCE:g} N')
    if arr.ndim == 0:
        if arr < 0:
            raise ConfigError('contour.force', 'must be non-negative')
        const = float(arr)
        return lambda t: np.full(np.shape(t), const)
    if times is None or arr.shape != np.shape(times):
        raise ConfigError('contour.force', 'must be one number or one per contour point')
    if np.any(arr < 0):
        raise ConfigError('contour.force', 'must be non-negative')
    return lambda t: np.interp(t, times, arr)


def parse_contour(data):
    """Build a contour from a mapping (the YAML contour file format, see README)."""
    if not isinstance(data, dict):
        raise ConfigError('contour', 'must be a mapping')
    kind = data.get('type', 'cutter_location')
    if kind == 'paper_circle':
        known_keys(data, 'contour', CIRCLE_KEYS)
        args = {}
        for key, top, unit in (('radius', MAX_LENGTH, 'm'), ('duration', MAX_DURATION, 's')):
            if key in data:
                val = _array(data[key], f'contour.{key}')
                if val.ndim != 0 or not 0 < val <= top:
                    raise ConfigError(f'contour.{key}', f'must be a number in (0, {top:g}] '
                                      f'{unit}')
                args[key] = float(val)
        if 'centre' in data:
            args['centre'] = _length(data['centre'], 'contour.centre', (3,))
        if 'tilt_angle' in data:
            tilt = _array(data['tilt_angle'], 'contour.tilt_angle')
            if tilt.ndim != 0 or not abs(tilt) < np.pi / 2:
                raise ConfigError('contour.tilt_angle', 'must be one angle in (-pi/2, pi/2) '
                                  'rad')
            args['tilt_angle'] = float(tilt)
        if data.get('reference', 'platform') != 'platform':
            raise ConfigError('contour.reference', 'the paper circle is traced by the platform')
        contour = PaperCircle(**args)
        contour.force_profile = _force_profile(data.get('force'), None)
        return contour
    if kind != 'cutter_location':
        raise ConfigError('contour.type', 'must be paper_circle or cutter_location, got '
                          f'{_shown(kind)}')
    known_keys(data, 'contour', CUTTER_LOCATION_KEYS)
    for key in ('t', 'positions', 'axes'):
        if key not in data:
            raise ConfigError(f'contour.{key}', 'is missing')
    contour = CutterLocationContour(data['t'], data['positions'], data['axes'],
                                    data.get('reference', 'tool_tip'))
    contour.force_profile = _force_profile(data.get('force'), contour.times)
    return contour


def load_contour(path, reference=None, roots=None, robot=None):
    """Load a contour file: YAML (see README) or CSV with columns ``t,x,y,z,wx,wy,wz[,force]``;
    part programs (.apt/.cls/.ngc/.nc/.gcode/.tap ...) and YAML job files (a ``program:``
    key) go to :func:`lap_planner.programs.contour.load_program` (``robot``: the model a
    job's ``placement: auto`` is resolved on).

    ``reference`` (``tool_tip`` | ``platform``) overrides the file's own statement; with
    ``roots``, only files inside those directories are read (:mod:`lap_planner.inputs`).
    """
    from .programs import contour as programs
    path = Path(path)
    if programs.is_program_file(path):
        return programs.load_program(path, reference, roots, robot)
    if path.suffix.lower() == '.csv':
        text = inputs.read_text(path, 'contour', inputs.MAX_CSV_CONTOUR_BYTES, roots)
        data = dict(parse_csv(text, path), reference=reference or 'tool_tip')
    else:
        data = read_yaml(path, 'contour', inputs.MAX_YAML_CONTOUR_BYTES, roots)
        if isinstance(data, dict) and 'program' in data:          # a job file
            from .programs.job import parse_job
            base = inputs.resolve_inside(path, roots, 'contour').parent
            return programs.job_contour(parse_job(data, base, str(path), roots), reference,
                                        roots, robot)
        if reference is not None and isinstance(data, dict):
            data = dict(data, reference=reference)
    return parse_contour(data)


def parse_csv(text, path='input'):
    """A cutter-location mapping from CSV text: a header naming at least the columns
    ``t,x,y,z,wx,wy,wz`` (any order; ``force`` optional; ``#`` starts a comment line), then
    one row of numbers per point (at most MAX_CONTOUR_POINTS)."""
    newlines = text.count('\n')
    if newlines > 2 * MAX_CONTOUR_POINTS + 100:       # refused before splitting (~1 s saved)
        raise ConfigError('contour', f'CSV {path} has {newlines} lines; a contour has at most '
                          f'{MAX_CONTOUR_POINTS} rows')
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith('#')]
    if not lines:
        raise ConfigError('contour', f'CSV {path} is empty (expected a header '
                          f'{",".join(CSV_COLUMNS)} and rows)')
    names = [n.strip() for n in lines[0].split(',')]
    missing = [n for n in CSV_COLUMNS if n not in names]
    if missing:
        raise ConfigError('contour', f'CSV {path} lacks columns {", ".join(missing)} in its '
                          'header line')
    if len(set(names)) != len(names):
        raise ConfigError('contour', f'CSV {path} names a column twice in its header')
    rows = len(lines) - 1
    if rows < 6 or rows > MAX_CONTOUR_POINTS:
        raise ConfigError('contour', f'CSV {path} has {rows} rows; a contour needs 6 to '
                          f'{MAX_CONTOUR_POINTS}')
    try:
        table = np.loadtxt(io.StringIO('\n'.join(lines[1:])), delimiter=',', ndmin=2,
                           dtype=float)
    except ValueError as exc:
        first = str(exc).splitlines()[0] if str(exc) else 'not numbers'
        raise ConfigError('contour', f'CSV {path}: {first}') from None
    if table.shape != (rows, len(names)):
        raise ConfigError('contour', f'CSV {path}: every row must have {len(names)} values')
    col = {n: table[:, i] for i, n in enumerate(names)}
    data = {'type': 'cutter_location', 't': col['t'],
            'positions': np.stack([col[c] for c in 'xyz'], axis=1),
            'axes': np.stack([col[c] for c in ('wx', 'wy', 'wz')], axis=1)}
    if 'force' in col:
        data['force'] = col['force']
    return data
