"""Placement: the fixture transform that puts a workpiece-frame program on the machine.

A workpiece point ``p`` is at ``R p + t`` in the machine's base frame. The programs' tool
axis ``a`` points from the tip to the spindle (CAM convention); the planner's ``w`` points
from the platform centre towards the tip, so ``w = -R a``. On the Stewart platform and the
Hexaglide the tool points up (home ``w = +Z``): a program cut from above (``a = +Z``) is
placed with the workpiece turned over (``R = Rx(180 deg)``).

In a job file::

    placement:
      translation: [0.0, 0.0, 0.25]      # m
      rotation: {rpy_deg: [180, 0, 0]}   # R = Rz(yaw) Ry(pitch) Rx(roll), fixed axes
      # or {axis: [1, 0, 0], angle_deg: 180}, or {matrix: [[...], [...], [...]]}

``placement: auto`` (:func:`auto_placement`) turns the workpiece's ``+Z`` onto the robot's
home axis and centres the program's bounding box on the home tool tip; ``lap-planner place``
prints that placement and whether every point is reachable.
"""
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..geometry import axis_angle
from ..robots.base import platform_orientation
from .toolpath import Toolpath

PHI_SCAN = 24            # rotations about w tried per point by the reachability check
_CHUNK = 4096            # points per batch of the check (bounds memory)


@dataclass
class Placement:
    """``rotation`` (3, 3) and ``translation`` (3,) m: workpiece frame -> machine frame."""

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        self.rotation = np.asarray(self.rotation, dtype=float).reshape(3, 3)
        self.translation = np.asarray(self.translation, dtype=float).reshape(3)
        R = self.rotation
        if not (np.all(np.isfinite(R)) and np.allclose(R.T @ R, np.eye(3), atol=1e-6)
                and np.linalg.det(R) > 0):
            raise ConfigError('placement.rotation', 'must be a proper rotation matrix')
        if not np.all(np.isfinite(self.translation)):
            raise ConfigError('placement.translation', 'must be finite')

    def as_dict(self):
        """The placement as job-file YAML data (``rpy_deg`` and, exactly, ``matrix``)."""
        rpy = Rotation.from_matrix(self.rotation).as_euler('xyz', degrees=True)
        return {'translation': [round(float(x), 9) for x in self.translation],
                'rotation': {'rpy_deg': [round(float(x), 9) + 0.0 for x in rpy]}}

    def to_yaml(self):
        d = self.as_dict()
        t = ', '.join(f'{x:.6f}' for x in d['translation'])
        rpy = ', '.join(f'{x:.9g}' for x in d['rotation']['rpy_deg'])
        return ('placement:\n'
                f'  translation: [{t}]   # m\n'
                f'  rotation: {{rpy_deg: [{rpy}]}}   # Rz(yaw) Ry(pitch) Rx(roll), fixed axes\n')


def _vector(value, field_name, n=3):
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field_name, f'must be a list of {n} numbers') from None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ConfigError(field_name, f'must be a list of {n} finite numbers')
    return a


def parse_rotation(data, field_name='placement.rotation'):
    """A rotation matrix from ``{rpy_deg}``, ``{axis, angle_deg}`` or ``{matrix}``."""
    if data is None or data == 'identity':
        return np.eye(3)
    if not isinstance(data, dict) or len(data) == 0:
        raise ConfigError(field_name, 'must be a mapping with rpy_deg, axis + angle_deg, or '
                          'matrix')
    keys = set(data)
    if keys == {'rpy_deg'}:
        rpy = _vector(data['rpy_deg'], f'{field_name}.rpy_deg')
        return Rotation.from_euler('xyz', rpy, degrees=True).as_matrix()
    if keys == {'axis', 'angle_deg'}:
        axis = _vector(data['axis'], f'{field_name}.axis')
        n = np.linalg.norm(axis)
        if n < 1e-9:
            raise ConfigError(f'{field_name}.axis', 'must not be zero')
        angle = data['angle_deg']
        if isinstance(angle, bool) or not isinstance(angle, (int, float)) or \
                not np.isfinite(angle):
            raise ConfigError(f'{field_name}.angle_deg', 'must be a finite number')
        return axis_angle(axis / n, np.radians(angle))
    if keys == {'matrix'}:
        try:
            m = np.asarray(data['matrix'], dtype=float)
        except (TypeError, ValueError):
            m = None
        if m is None or m.shape != (3, 3):
            raise ConfigError(f'{field_name}.matrix', 'must be 3 rows of 3 numbers')
        return m
    raise ConfigError(field_name, f'unknown keys {sorted(keys)}: use rpy_deg, axis + '
                      'angle_deg, or matrix')


def parse_placement(data, field_name='placement'):
    """A :class:`Placement` from job-file data (``None``/``'identity'``: the identity);
    ``'auto'`` is returned as the string, resolved later by :func:`auto_placement`."""
    if data is None or data == 'identity':
        return Placement()
    if data == 'auto':
        return 'auto'
    if not isinstance(data, dict):
        raise ConfigError(field_name, 'must be auto, identity, or a mapping with translation '
                          'and rotation')
    unknown = set(data) - {'translation', 'rotation'}
    if unknown:
        raise ConfigError(field_name, f'unknown keys {sorted(unknown)}')
    t = _vector(data.get('translation', [0, 0, 0]), f'{field_name}.translation')
    R = parse_rotation(data.get('rotation'), f'{field_name}.rotation')
    return Placement(R, t)


def place(toolpath, placement):
    """The machine-frame :class:`Toolpath`: points ``R p + t``, axes ``w = -R a``."""
    if toolpath.frame != 'workpiece':
        raise ConfigError('program', f'{toolpath.source}: is already in the machine frame')
    R, t = placement.rotation, placement.translation
    return Toolpath(points=toolpath.points @ R.T + t, axes=-(toolpath.axes @ R.T),
                    feed=toolpath.feed, block_time=toolpath.block_time, kind=toolpath.kind,
                    cutting=toolpath.cutting, line=toolpath.line, source=toolpath.source,
                    frame='machine', notes=list(toolpath.notes), dwell=toolpath.dwell,
                    dwell_cutting=toolpath.dwell_cutting, spindle_speed=toolpath.spindle_speed,
                    spindle_direction=toolpath.spindle_direction, tool=toolpath.tool)


def _rotation_between(a, b, fallback_axis):
    """The smallest rotation taking unit ``a`` to unit ``b``; by 180 degrees about
    ``fallback_axis`` (made normal to ``a``) when they are opposite."""
    k = np.cross(a, b)
    s, c = np.linalg.norm(k), float(a @ b)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        f = fallback_axis - (fallback_axis @ a) * a
        if np.linalg.norm(f) < 1e-9:
            f = np.eye(3)[np.argmin(np.abs(a))]
            f = f - (f @ a) * a
        return axis_angle(f / np.linalg.norm(f), np.pi)
    return axis_angle(k / s, np.arctan2(s, c))


def home_tool_tip(robot):
    cfg = robot.config
    return cfg.home_position + cfg.tool_length * cfg.home_axis


def auto_placement(toolpath, robot):
    """The placement that turns the workpiece's ``+Z`` (the CAM's tool axis of a part cut
    from above) onto the robot's home axis (``w = -R a``: a half turn about the workpiece
    X axis when the home axis is ``+Z``) and centres the bounding box of the tool-tip
    points on the robot's home tool tip."""
    R = _rotation_between(np.array([0.0, 0.0, 1.0]), -robot.config.home_axis,
                          np.array([1.0, 0.0, 0.0]))
    rotated = toolpath.points @ R.T
    centre = (rotated.min(axis=0) + rotated.max(axis=0)) / 2
    return Placement(R, home_tool_tip(robot) - centre)


def _frames(w):
    """A platform orientation per axis (N, 3, 3) with third column ``w``: the smallest
    rotation from ``+Z`` (the reference the scan over ``phi`` turns about ``w``)."""
    z = np.array([0.0, 0.0, 1.0])
    k = np.cross(z, w)
    s = np.linalg.norm(k, axis=1)
    c = w[:, 2]
    out = np.empty((len(w), 3, 3))
    small = s < 1e-12
    big = ~small
    if np.any(big):
        out[big] = axis_angle(k[big] / s[big, None], np.arctan2(s[big], c[big]))
    out[small] = np.where(c[small, None, None] > 0, np.eye(3), np.diag([1.0, -1.0, -1.0]))
    return out


def reachability(toolpath, robot, phi_scan=PHI_SCAN):
    """Which points of a machine-frame toolpath the robot reaches (:func:`reachable_poses`
    of its tool tips and axes)."""
    if toolpath.frame != 'machine':
        raise ConfigError('program', 'reachability needs a machine-frame toolpath (placed)')
    return reachable_poses(robot, toolpath.points, toolpath.axes, phi_scan)


def reachable_poses(robot, tip, w, phi_scan=PHI_SCAN):
    """Which tool tips ``tip`` (N, 3) with tool axes ``w`` (N, 3) (machine frame) the robot
    reaches at some rotation ``phi`` about the tool axis (every kinematic limit held: reach,
    stroke, joints, link distance, singularity). ``phi`` is tried at ``phi_scan`` values,
    nearest the home-like frame first (0, +-15 deg, ...), each only on the points not yet
    reached, so points inside the workspace cost about one evaluation each. Returns
    ``(ok (N,) bool, limit (N,) str)``: where a point fails, the limit violated at the
    ``phi`` that came closest."""
    from ..constraints.kinematic_limits import LIMITS, kinematic_margins
    w = np.asarray(w, dtype=float)
    P = np.asarray(tip, dtype=float) - robot.config.tool_length * w
    k = np.arange(phi_scan)
    phis = 2 * np.pi / phi_scan * np.where(k % 2, (k + 1) // 2, -(k // 2))
    ok = np.zeros(len(P), dtype=bool)
    best = np.full(len(P), -np.inf)
    limit = np.full(len(P), '', dtype=object)
    names = np.array(LIMITS, dtype=object)
    for i in range(0, len(P), _CHUNK):
        idx = np.arange(i, min(i + _CHUNK, len(P)))
        R0 = _frames(w[idx])
        for phi in phis:
            todo = ~ok[idx]
            if not todo.any():
                break
            sel = idx[todo]
            margins = kinematic_margins(robot, P[sel], platform_orientation(R0[todo], phi))
            stack = np.stack([margins[n] for n in LIMITS])             # (L, n)
            good = np.all(stack > 0, axis=0)
            ok[sel] = good
            worst = stack.min(axis=0)
            closer = ~good & (worst > best[sel])
            best[sel[closer]] = worst[closer]
            limit[sel[closer]] = names[np.argmax(stack[:, closer] <= 0, axis=0)]
    limit[ok] = ''
    return ok, limit


def placement_report(toolpath, robot, placement=None):
    """``(placement, report dict)`` for a workpiece-frame toolpath: ``placement`` (default:
    :func:`auto_placement`), the program's size, and its reachability on ``robot``."""
    placement = auto_placement(toolpath, robot) if placement is None else placement
    placed = place(toolpath, placement)
    ok, limit = reachability(placed, robot)
    lo, hi = toolpath.points.min(axis=0), toolpath.points.max(axis=0)
    report = {'points': int(len(ok)), 'reachable': int(ok.sum()),
              'size_m': (hi - lo).tolist(), 'home_tool_tip_m': home_tool_tip(robot).tolist()}
    if not ok.all():
        bad = np.flatnonzero(~ok)
        moves = np.clip(bad - 1, 0, toolpath.moves - 1)
        report['first_unreachable'] = {'point': int(bad[0]),
                                       'line': int(toolpath.line[moves[0]]),
                                       'limit': str(limit[bad[0]]),
                                       'machine_position_m': placed.points[bad[0]].tolist()}
        names, counts = np.unique(limit[bad].astype(str), return_counts=True)
        report['unreachable_by_limit'] = {str(k): int(v) for k, v in zip(names, counts)}
    return placement, report


def format_place(report):
    """The human-readable ``lap-planner place`` output: the YAML snippet and the check."""
    which = ("the job's placement" if report.get('placement_source') == 'job'
             else 'automatic placement')
    lines = [f"# {report['program']} on {report['robot']}, {which}: program size "
             + ' x '.join(f'{1e3 * s:.1f}' for s in report['size_m']) + ' mm; '
             f"{report['reachable']} of {report['points']} points reachable",
             report['yaml'].rstrip()]
    bad = report.get('first_unreachable')
    if bad:
        lines.append(f"# first unreachable point: line {bad['line']} ({bad['limit']}); by "
                     'limit: ' + ', '.join(f'{k} {v}' for k, v in
                                           report['unreachable_by_limit'].items()))
    return '\n'.join(lines)


def load_placement(value, roots=None, field_name='--placement'):
    """A placement named on the command line: ``auto``, ``identity``, or a YAML file with a
    ``placement:`` mapping (what ``lap-planner place`` prints) or the mapping itself."""
    from .. import inputs
    if value in ('auto', 'identity'):
        return parse_placement(value, field_name)
    p = inputs.resolve_inside(value, roots, field_name)
    data = inputs.read_yaml(p, field_name, inputs.MAX_CONFIG_BYTES, roots)
    if isinstance(data, dict) and set(data) == {'placement'}:
        data = data['placement']
    if data in ('auto', 'identity'):
        return parse_placement(data, field_name)
    if not isinstance(data, dict):
        raise ConfigError(field_name, f'{value}: must hold a placement mapping (translation, '
                          'rotation), as lap-planner place prints it')
    return parse_placement(data, field_name)
