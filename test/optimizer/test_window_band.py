"""A windowed plan scans the phi band of every program grid point once (the band pass, core by
core: the scan is pointwise), and every window of both passes takes its part: the same band
as a scan of its own (a core's exactly, an overlapping window's to rounding)."""
import numpy as np
import pytest

from lap_planner.optimizer import PlanOptions
from lap_planner.optimizer.setup_cache import SETUP_CACHE, workspace_band
from lap_planner.optimizer.window_types import WindowContour, reference_branch
from lap_planner.optimizer.windows import plan_program

from test_windows import STEP, WINDOW, smooth_contour

pytestmark = pytest.mark.slow


def own_band(robot, contour, w):
    """The band a plan of window ``w`` would scan for itself."""
    home = robot.home_rotation()
    branch = float(reference_branch(contour, np.array([w.t0]), home)[0])
    window = WindowContour(contour, w.t0, w.t1 - w.t0, branch)
    samples = window.grid(len(w.t) - 1, robot.config.tool_length)
    reference = window.reference_phi(samples.t, home)[0]
    return workspace_band(robot, samples, reference, cache=None)[1]


def test_every_program_grid_point_is_scanned_once(robots):
    robot = robots['stewart']
    contour = smooth_contour()
    opts = PlanOptions(problem='p2', window_segments=int(round(WINDOW / STEP)), window=WINDOW)
    SETUP_CACHE.clear()
    try:
        result = plan_program(robot, contour, opts, workers=1)
        scanned = sum(len(entry[0]) for entry in SETUP_CACHE._entries.values())
        misses = SETUP_CACHE.misses
    finally:
        SETUP_CACHE.clear()
    assert result.success, result.error
    cores = len(result.windows)
    assert misses == cores == 3
    # the program's points, a joint of two cores in both (the overlapping windows alone had
    # 1.5 times as many)
    assert scanned == len(result.t) + cores - 1
    for w in result.windows:
        own = own_band(robot, contour, w)
        assert np.array_equal(w.phi_lower, own.lower) and np.array_equal(w.phi_upper, own.upper)
    for w in result.first_pass:
        own = own_band(robot, contour, w)
        np.testing.assert_allclose(w.phi_lower, own.lower, rtol=0, atol=1e-12)
        np.testing.assert_allclose(w.phi_upper, own.upper, rtol=0, atol=1e-12)


class CountingContour(type(smooth_contour())):
    """The test's CL contour, counting the instants it is asked to sample."""

    asked = 0

    def sample(self, t, tool_length):
        self.asked += np.size(t)
        return super().sample(t, tool_length)


def test_a_window_samples_the_same_instants_once():
    """A window's plan samples its grid, its reference's instants and the dense check's
    again and again: the window answers a repeat from its memo, with copies."""
    contour = smooth_contour()
    parent = CountingContour.__new__(CountingContour)
    parent.__dict__.update(contour.__dict__)
    window = WindowContour(parent, 2.0, 5.0)
    t = np.linspace(0.0, 5.0, 501)
    first = window.sample(t, 0.1)
    asked = parent.asked
    again = window.sample(t, 0.1)
    assert parent.asked == asked == len(t)
    assert np.array_equal(first.P, again.P) and np.array_equal(first.R0, again.R0)
    again.P[:] = 0.0                    # a copy: the next answer is the contour's
    assert np.array_equal(window.sample(t, 0.1).P, first.P)
    window.sample(t, 0.2)               # another tool length: sampled
    assert parent.asked == 2 * len(t)
