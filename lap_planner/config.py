"""Robot configuration files: loading and validation.

A configuration is a YAML mapping in SI units (metres, kilograms, seconds, radians, newtons);
the keys are documented in the README. Every problem is reported as a :class:`ConfigError`
naming the field, so a user can fix the file without reading code.
"""
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import inputs
from .errors import ConfigError

ROBOT_TYPES = ('stewart', 'hexaglide')
GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class Body:
    """Mass data of one rigid body; ``offset`` and ``inertia`` may differ per leg."""

    mass: float
    offset: np.ndarray      # (6,) for links, scalar array for the spindle
    inertia: np.ndarray     # (3, 3) body frame, or (6, 3, 3) per leg


@dataclass(frozen=True)
class RobotConfig:
    """A validated robot description (see README, 'Robot configuration')."""

    type: str
    base_joints: np.ndarray          # (6, 3) m; rail points B0_i for the Hexaglide
    platform_joints: np.ndarray      # (6, 3) m, platform frame UVW
    platform: Body
    spindle: Body
    spindle_speed: float             # rad/s, rotor spin relative to the platform
    tool_length: float               # l_t, m from P to the tool tip
    tool_radius: float               # r_t, m
    k_r: float                       # radial/tangential cutting force ratio
    link1: Body
    link2: Body
    force_limit: np.ndarray          # (6,) N
    speed_coefficient: np.ndarray    # (6,) N s/m
    stroke: np.ndarray               # (2,) m: leg length (Stewart) or slider travel (Hexaglide)
    base_max_angle: float            # rad
    platform_max_angle: float        # rad
    min_link_distance: float         # m
    max_condition: float             # singularity margin on cond(J_p)
    base_joint_axes: np.ndarray      # (6, 3) unit neutral axes of the base joints, fixed frame
    platform_joint_axes: np.ndarray  # (6, 3) unit neutral axes of the platform joints, UVW
    home_position: np.ndarray        # (3,) platform centre P at home, m
    home_axis: np.ndarray            # (3,) unit spindle axis at home
    rail_directions: np.ndarray = None   # (6, 3) unit (Hexaglide)
    rod_lengths: np.ndarray = None       # (6,) m (Hexaglide)
    assembly_mode: np.ndarray = None     # (6,) +1 / -1 (Hexaglide)
    name: str = ''
    source: dict = field(default_factory=dict, repr=False, compare=False)


def _get(data, key, where):
    if not isinstance(data, dict):
        raise ConfigError(where or 'robot', 'must be a mapping')
    if key not in data:
        raise ConfigError(f'{where}.{key}' if where else key, 'is missing')
    return data[key]


def _array(value, name, shape=None):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(name, 'must be numeric') from None
    if shape is not None and arr.shape != shape:
        raise ConfigError(name, f'must have shape {shape}, got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, 'must be finite (no NaN or inf)')
    return arr


def _positive(value, name, allow_zero=False):
    arr = _array(value, name)
    if arr.ndim != 0:
        raise ConfigError(name, 'must be a single number')
    if arr < 0 or (arr == 0 and not allow_zero):
        raise ConfigError(name, 'must be ' + ('non-negative' if allow_zero else 'positive'))
    return float(arr)


def _per_leg(value, name, allow_zero=False):
    arr = _array(value, name)
    if arr.ndim == 0:
        arr = np.full(6, float(arr))
    if arr.shape != (6,):
        raise ConfigError(name, f'must be one number or six, got shape {arr.shape}')
    if np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        raise ConfigError(name, 'must be ' + ('non-negative' if allow_zero else 'positive'))
    return arr


def unit_vectors(value, name, shape):
    """Validate and return unit vectors; zero or non-unit vectors are refused."""
    arr = _array(value, name, shape)
    lengths = np.linalg.norm(arr, axis=-1)
    if np.any(lengths < 1e-9):
        raise ConfigError(name, 'contains a zero vector')
    if np.any(np.abs(lengths - 1.0) > 1e-3):
        raise ConfigError(name, f'must be unit vectors (lengths {np.round(lengths, 4).tolist()})')
    return arr / lengths[..., None]


def inertia_matrix(value, name, axisymmetric=False):
    """A 3x3 inertia from a 3-list (principal moments) or a 3x3 list; must be physical."""
    arr = _array(value, name)
    if arr.shape == (3,):
        arr = np.diag(arr)
    if arr.shape != (3, 3):
        raise ConfigError(name, f'must be 3 principal moments or a 3x3 matrix, got {arr.shape}')
    if not np.allclose(arr, arr.T, atol=1e-12, rtol=1e-9):
        raise ConfigError(name, 'must be symmetric')
    eig = np.linalg.eigvalsh(arr)
    if np.any(eig < -1e-12):
        raise ConfigError(name, 'must be positive semi-definite (a moment is negative)')
    pairs = eig[[0, 0, 1]] + eig[[1, 2, 2]]
    if np.any(np.diag(arr) > 0) and np.any(pairs < eig[[2, 1, 0]] - 1e-9):
        raise ConfigError(name, 'violates the triangle inequality of principal moments')
    if axisymmetric and (abs(arr[0, 0] - arr[1, 1]) > 1e-9 * max(arr[0, 0], 1e-30)
                         or np.any(np.abs(arr[[0, 0, 1], [1, 2, 2]]) > 1e-12)):
        raise ConfigError(name, 'must be axisymmetric about the link axis (diag(I, I, I_axial))')
    return arr


def _body(data, name, offset_per_leg, axisymmetric):
    block = _get(data, name, '')
    if not isinstance(block, dict):
        raise ConfigError(name, 'must be a mapping with mass, offset, inertia')
    mass = _positive(_get(block, 'mass', name), f'{name}.mass')
    if offset_per_leg:
        offset = _per_leg(block.get('offset', 0.0), f'{name}.offset', allow_zero=True)
        raw = block.get('inertia', [0.0, 0.0, 0.0])
        arr = _array(raw, f'{name}.inertia')
        items = list(arr) if arr.ndim == 2 and arr.shape[0] == 6 else [arr] * 6
        inertia = np.stack([inertia_matrix(v, f'{name}.inertia', axisymmetric) for v in items])
    else:
        offset = np.asarray(_positive(block.get('offset', 0.0), f'{name}.offset', True))
        inertia = inertia_matrix(_get(block, 'inertia', name), f'{name}.inertia')
    return Body(mass=mass, offset=offset, inertia=inertia)


def parse_robot(data, name=''):
    """Validate a configuration mapping and return a :class:`RobotConfig`.

    Geometric validity of the home pose (reachable, not singular) is checked by
    :func:`lap_planner.robots.make_robot`, which needs the kinematics.
    """
    if not isinstance(data, dict):
        raise ConfigError('robot', 'file must contain a YAML mapping')
    kind = _get(data, 'type', '')
    if kind not in ROBOT_TYPES:
        raise ConfigError('type', f'must be one of {", ".join(ROBOT_TYPES)}, got {kind!r}')
    base = _array(_get(data, 'base_joints', ''), 'base_joints', (6, 3))
    plat = _array(_get(data, 'platform_joints', ''), 'platform_joints', (6, 3))
    platform = _body(data, 'platform', False, False)
    spindle = _body(data, 'spindle', False, False)
    spin = _array(_get(_get(data, 'spindle', ''), 'speed_rpm', 'spindle'), 'spindle.speed_rpm')
    if spin.ndim != 0:
        raise ConfigError('spindle.speed_rpm', 'must be a single number')
    tool = _get(data, 'tool', '')
    act = _get(data, 'actuators', '')
    limits = _get(data, 'joint_limits', '')
    stroke = _array(_get(act, 'stroke', 'actuators'), 'actuators.stroke', (2,))
    if not stroke[0] < stroke[1]:
        raise ConfigError('actuators.stroke', 'must be [minimum, maximum] with minimum < maximum')
    angles = {}
    for key in ('base_max_angle', 'platform_max_angle'):
        angles[key] = _positive(_get(limits, key, 'joint_limits'), f'joint_limits.{key}')
        if angles[key] >= np.pi:
            raise ConfigError(f'joint_limits.{key}', 'must be in radians, below pi')
    home = data.get('home', {'position': [0.0, 0.0, 0.15], 'axis': [0.0, 0.0, 1.0]})
    if not isinstance(home, dict):
        raise ConfigError('home', 'must be a mapping with position and axis')
    extra = {}
    if kind == 'hexaglide':
        extra['rail_directions'] = unit_vectors(_get(data, 'rail_directions', ''),
                                                'rail_directions', (6, 3))
        extra['rod_lengths'] = _per_leg(_get(data, 'rod_lengths', ''), 'rod_lengths')
        mode = _array(data.get('assembly_mode', [1] * 6), 'assembly_mode', (6,))
        if not np.all(np.isin(mode, (-1.0, 1.0))):
            raise ConfigError('assembly_mode', 'must be six values of +1 or -1')
        extra['assembly_mode'] = mode
    if stroke[0] <= 0 and kind == 'stewart':
        raise ConfigError('actuators.stroke', 'leg lengths must be positive')
    singular = data.get('singularity', {})
    if not isinstance(singular, dict):
        raise ConfigError('singularity', 'must be a mapping with max_condition')
    max_cond = _positive(singular.get('max_condition', 100.0), 'singularity.max_condition')
    if max_cond <= 1:
        raise ConfigError('singularity.max_condition', 'must be greater than 1')
    axisym = kind == 'stewart'
    axes = {}
    for key, default in (('base_joint_axes', 'base'), ('platform_joint_axes', 'platform')):
        raw = limits.get(key) if isinstance(limits, dict) else None
        axes[key] = (np.tile([0.0, 0.0, 1.0], (6, 1)) if raw is None
                     else unit_vectors(raw, f'joint_limits.{key}', (6, 3)))
    return RobotConfig(
        type=kind, base_joints=base, platform_joints=plat, platform=platform, spindle=spindle,
        spindle_speed=float(spin) * 2.0 * np.pi / 60.0,
        tool_length=_positive(_get(tool, 'length', 'tool'), 'tool.length', True),
        tool_radius=_positive(_get(tool, 'radius', 'tool'), 'tool.radius', True),
        k_r=float(_array(_get(tool, 'k_r', 'tool'), 'tool.k_r')),
        link1=_body(data, 'link1', True, axisym), link2=_body(data, 'link2', True, axisym),
        force_limit=_per_leg(_get(act, 'force_limit', 'actuators'), 'actuators.force_limit'),
        speed_coefficient=_per_leg(_get(act, 'speed_coefficient', 'actuators'),
                                   'actuators.speed_coefficient', allow_zero=True),
        stroke=stroke, base_max_angle=angles['base_max_angle'],
        platform_max_angle=angles['platform_max_angle'],
        min_link_distance=_positive(_get(limits, 'min_link_distance', 'joint_limits'),
                                    'joint_limits.min_link_distance', True),
        max_condition=max_cond, **axes,
        home_position=_array(_get(home, 'position', 'home'), 'home.position', (3,)),
        home_axis=unit_vectors(_get(home, 'axis', 'home'), 'home.axis', (3,)),
        name=name or str(data.get('name', kind)), source=data, **extra)


def read_yaml(path, field_name, max_bytes=None, roots=None):
    """Read a bounded YAML file (:mod:`lap_planner.inputs`); every problem a ConfigError."""
    return inputs.read_yaml(path, field_name, max_bytes or inputs.MAX_CONFIG_BYTES, roots)


def load_robot_config(path, roots=None):
    """Load and validate a robot configuration file (geometry checked by ``make_robot``);
    with ``roots``, only from inside those directories."""
    return parse_robot(read_yaml(path, 'robot_config', roots=roots), name=Path(path).stem)
