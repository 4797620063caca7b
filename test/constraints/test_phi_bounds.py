"""phi bounds (Eq. 27): the band exists along the paper's circle and is tight."""
import numpy as np

from lap_planner.constraints.kinematic_limits import kinematically_feasible
from lap_planner.constraints.phi_bounds import phi_bounds


def test_band_exists_along_the_circle_and_holds_minus_theta(robot, circle):
    s = circle.grid(100, robot.config.tool_length)
    minus_theta = -circle.theta(s.t)[0]
    bounds = phi_bounds(robot, s, minus_theta)
    assert np.all(bounds.lower < minus_theta) and np.all(minus_theta < bounds.upper)
    assert np.all(bounds.upper - bounds.lower > 0.2)
    assert bounds.contains(minus_theta)


def test_band_edges_are_where_a_limit_starts_to_fail(robot, circle):
    s = circle.grid(30, robot.config.tool_length)
    ref = -circle.theta(s.t)[0]
    bounds = phi_bounds(robot, s, ref)
    for edge, sign, limits in ((bounds.lower, -1, bounds.lower_limit),
                               (bounds.upper, 1, bounds.upper_limit)):
        inside, _ = kinematically_feasible(robot, s, edge - sign * 1e-4)
        outside, why = kinematically_feasible(robot, s, edge + sign * 1e-3)
        assert np.all(inside)
        assert not np.any(outside[limits != 'span'])
        # the reported binding limit is the one that fails just outside
        assert np.all((why == limits) | (limits == 'span'))
