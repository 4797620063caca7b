import os

import pytest

from support.paths import CIRCLE, JOBS, ROBOT_FILES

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
    from lap_planner.contours.loading import load_contour
    return load_contour(CIRCLE)


@pytest.fixture(scope='session')
def corners_fast(robots):
    """The shipped job corners_fast on the Stewart platform: a plunge, two triangles of cuts
    with sharp corners; ``(robot, contour)``."""
    from lap_planner.contours.loading import load_contour
    robot = robots['stewart']
    return robot, load_contour(str(JOBS / 'corners_fast.yaml'), robot=robot)
