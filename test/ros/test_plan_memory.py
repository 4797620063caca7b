"""What a finished plan leaves in the node's process. The node's resident set stays within
``memory_budget_mb`` plus its base only if nothing outlives a plan but what the budget
accounts for: the problem pool (shrunk to the budget before each plan) and the executable
plan (withdrawn by the next request). Measured in this process with ``tracemalloc`` (NumPy
reports its array buffers to it), on the workflow the node runs."""
import gc
import tracemalloc

import pytest

from support.paths import CONFIG, ROBOT_FILES
from test_plan_workflow import _request, _workflow

from lap_planner.optimizer.pool import POOL
from lap_planner.optimizer.setup_cache import SETUP_CACHE
from lap_planner.ros.parameters import load_robot_file

LEFT_BEHIND_MB = 1.0          # a plan at m = 400 held 4 MB per grid size before


def _forget(flow):
    """What the budget accounts for, dropped: the executable plan, the pool, the set-up
    cache."""
    flow.withdraw()
    POOL.clear()
    SETUP_CACHE.clear()
    gc.collect()


@pytest.mark.slow
def test_a_withdrawn_plan_leaves_no_arrays_behind(tmp_path):
    robot = load_robot_file(str(ROBOT_FILES['stewart']), [CONFIG])
    flow, _, _ = _workflow()
    # first: imports and first-use state of every code path
    assert flow.request(lambda: _request(robot, tmp_path, record=False))['success']
    _forget(flow)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for m in (300, 400):
            report = flow.request(lambda: _request(robot, tmp_path, record=False, segments=m))
            assert report['success'], report
        _forget(flow)
        left = (tracemalloc.get_traced_memory()[0] - before) / 2 ** 20
    finally:
        tracemalloc.stop()
    assert left < LEFT_BEHIND_MB, f'{left:.1f} MB outlived two withdrawn plans'
