"""The one entry point (optimizer.planning): one rule for one piece or windows, used by the
CLI and the node alike, the memory that plan needs, and the initial trajectory's failure as
a PlanningError (not a ValueError that a broad catch would take for bad input)."""
import numpy as np
import pytest

from lap_planner.contours.cutter_location import CutterLocationContour
from lap_planner.contours.paper_circle import PaperCircle
from lap_planner.errors import ConfigError, PlanningError
from lap_planner.optimizer.discretisation import initial_trajectory
from lap_planner.optimizer.memory import memory_estimate
from lap_planner.optimizer.options import PlanOptions
from lap_planner.optimizer.planning import memory_needed, plan_job, windowed
from lap_planner.optimizer.settings import OptimizerSettings
from lap_planner.optimizer.windows import memory_estimate_program
from lap_planner.ros.plan_workflow import plan_memory_mb


def long_contour(duration=70.0, n=400):
    """Cutter-location data of a slow circle, longer than the windows' default threshold
    (60 s)."""
    t = np.linspace(0.0, duration, n)
    s = 2 * np.pi * t / duration
    pos = np.c_[0.02 * np.cos(s), 0.02 * np.sin(s), 0.25 + 0 * t]
    return CutterLocationContour(t, pos, np.tile([0.0, 0.0, 1.0], (n, 1)))


def test_one_rule_decides_windows():
    long, short = long_contour(), PaperCircle()
    assert windowed(long, PlanOptions(problem='p2'))
    assert not windowed(long, PlanOptions(problem='p3', force=100.0))   # P3: one piece
    assert not windowed(short, PlanOptions(problem='p2'))
    assert windowed(short, PlanOptions(problem='p2', window=1.0))
    # the threshold is an option: a plan with another one decides by it
    assert not windowed(long, PlanOptions(problem='p2', window_threshold=80.0))
    assert windowed(short, PlanOptions(problem='p2', window_threshold=0.5 * short.duration))


def test_the_node_estimates_the_plan_the_cli_makes():
    """A long contour that is not a part program (a ~/contour Path): windows for the node
    too, and its memory is the windowed plan's."""
    long, options = long_contour(), PlanOptions(problem='p2')
    assert memory_needed(long, options) == memory_estimate_program(long, options)
    assert plan_memory_mb(long, options) == memory_needed(long, options) / 2 ** 20
    short = PaperCircle()
    assert plan_memory_mb(short, options) == memory_estimate(short, options) / 2 ** 20


def test_a_windowed_plan_refuses_settings_it_cannot_use(robots):
    with pytest.raises(ConfigError, match='settings'):
        plan_job(robots['stewart'], long_contour(), PlanOptions(problem='p2'),
                 settings=OptimizerSettings())


def test_no_initial_trajectory_is_a_planning_error():
    n = 21
    lower, upper = np.zeros(n), np.full(n, 0.1)
    with pytest.raises(PlanningError) as err:
        initial_trajectory(np.full(n, 0.05), lower, upper, 0.1, 'euler', 5.0)
    assert not isinstance(err.value, ValueError)
