"""The core pass of a windowed plan takes its phi band from the overlapping pass (the scan is
pointwise and a core's grid points are its overlapping window's): no second scan, the same
band as a scan of its own."""
import numpy as np
import pytest

from lap_planner.optimizer import PlanOptions
from lap_planner.optimizer.setup_cache import SETUP_CACHE, workspace_band
from lap_planner.optimizer.window_types import WindowContour, reference_branch
from lap_planner.optimizer.windows import plan_program

from test_windows import STEP, WINDOW, smooth_contour

pytestmark = pytest.mark.slow


def test_the_core_pass_takes_its_band_from_the_overlapping_pass(robots):
    robot = robots['stewart']
    contour = smooth_contour()
    opts = PlanOptions(problem='p2', window_segments=int(round(WINDOW / STEP)), window=WINDOW)
    SETUP_CACHE.clear()
    try:
        result = plan_program(robot, contour, opts, workers=1)
        misses = SETUP_CACHE.misses
    finally:
        SETUP_CACHE.clear()
    assert result.success, result.error
    # one scan per overlapping window, none for the cores
    assert misses == len(result.first_pass) == len(result.windows) == 3
    home = robot.home_rotation()
    for w in result.windows:
        branch = float(reference_branch(contour, np.array([w.t0]), home)[0])
        core = WindowContour(contour, w.t0, w.t1 - w.t0, branch)
        samples = core.grid(len(w.t) - 1, robot.config.tool_length)
        reference = core.reference_phi(samples.t, home)[0]
        _, own = workspace_band(robot, samples, reference, cache=None)
        np.testing.assert_allclose(w.phi_lower, own.lower, rtol=0, atol=1e-12)
        np.testing.assert_allclose(w.phi_upper, own.upper, rtol=0, atol=1e-12)
