import copy
import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
ROBOT_FILES = {'stewart': CONFIG / 'stewart.yaml', 'hexaglide': CONFIG / 'hexaglide.yaml'}
CIRCLE = CONFIG / 'contours' / 'paper_circle.yaml'

os.environ.setdefault('OMP_NUM_THREADS', '1')


@pytest.fixture(scope='session')
def robots():
    from lap_planner.robots import load_robot
    return {k: load_robot(v) for k, v in ROBOT_FILES.items()}


@pytest.fixture(scope='session', params=sorted(ROBOT_FILES))
def robot(request, robots):
    return robots[request.param]


@pytest.fixture(scope='session')
def circle():
    from lap_planner.contours import load_contour
    return load_contour(CIRCLE)


def wobble(contour, t, amplitude=0.3, rate=1.3, offset=0.05):
    """A smooth phi(t) near the contour's reference, with exact derivatives."""
    p, pd, pdd = contour.reference_phi(t)
    return (p + offset + amplitude * np.sin(rate * t), pd + amplitude * rate * np.cos(rate * t),
            pdd - amplitude * rate**2 * np.sin(rate * t))


def edited(data, path, value):
    """A deep copy of ``data`` with the dotted ``path`` set to ``value`` (``KeyError``:
    the key removed): one bad value at a time in an otherwise valid file."""
    d = copy.deepcopy(data)
    node = d
    keys = path.split('.')
    for k in keys[:-1]:
        node = node[k]
    if value is KeyError:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return d
