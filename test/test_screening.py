"""Row screening of the direct LP/QPs (solverwrapper.SCREENING) changes no plan.

A screened solve keeps the phi band and force-bound rows nearest activity at the plan's
previous solution of that problem, checks every row at its answer and re-solves with the
violated rows added (or solves whole): the plan must be the plan of the whole problems.
"""
import numpy as np
import pytest

from lap_planner.contours import load_contour
from lap_planner.optimizer import PlanOptions, plan
from lap_planner.optimizer import solverwrapper
from lap_planner.paths import config_dir
from lap_planner.robots import load_robot


def _plan(monkeypatch, robot_name, problem, screening, keep=None):
    robot = load_robot(config_dir() / f'{robot_name}.yaml')
    contour = load_contour(config_dir() / 'contours' / 'paper_circle.yaml', robot=robot)
    monkeypatch.setattr(solverwrapper, 'SCREENING', screening)
    if keep is not None:
        monkeypatch.setattr(solverwrapper, 'SCREEN_KEEP', keep)
    screened = []
    original = solverwrapper._screened

    def counted(*args):
        status = original(*args)
        screened.append(status)
        return status
    monkeypatch.setattr(solverwrapper, '_screened', counted)
    force = 150.0 if problem == 'margin' else None
    return plan(robot, contour, PlanOptions(problem=problem, segments=100, force=force)), screened


@pytest.mark.parametrize('robot_name, problem', [('stewart', 'p2'), ('hexaglide', 'p1'),
                                                 ('stewart', 'margin')])
def test_screened_plans_are_the_plans_of_the_whole_problems(monkeypatch, robot_name, problem):
    whole, none = _plan(monkeypatch, robot_name, problem, False)
    assert not none
    screened, used = _plan(monkeypatch, robot_name, problem, True)
    assert used and all(status == 'optimal' for status in used), used
    assert whole.success and screened.success
    assert len(screened.iterations) == len(whole.iterations)
    assert screened.verification.passed and whole.verification.passed
    # the same optimum; where it is not unique (P2's start, where no bound is near; the
    # margin problem away from its critical instants) the interior point's answer moves
    # within the optimal face: measured up to 9e-6 rad (P2) and 3e-4 rad (margin)
    if problem == 'margin':
        assert screened.margin == pytest.approx(whole.margin, rel=1e-6)
    elif problem == 'p2':
        assert screened.f_const == pytest.approx(whole.f_const, rel=1e-6)
    else:
        assert screened.f.mean() == pytest.approx(whole.f.mean(), rel=1e-6)
    np.testing.assert_allclose(screened.phi, whole.phi, atol=1e-3)
    np.testing.assert_allclose(screened.tau, whole.tau, rtol=0,
                               atol=1e-2 * np.abs(whole.tau).max())


def test_a_screen_that_drops_active_rows_re_solves_to_the_same_plan(monkeypatch):
    """With almost every screenable row dropped the first answers violate dropped rows: the
    re-solves (or the whole problem) still give the whole problems' plan."""
    whole, _ = _plan(monkeypatch, 'stewart', 'p2', False)
    tight, used = _plan(monkeypatch, 'stewart', 'p2', True, keep=0.001)
    assert used
    assert tight.success
    assert tight.verification.passed
    assert tight.f_const == pytest.approx(whole.f_const, rel=1e-6)
    np.testing.assert_allclose(tight.phi, whole.phi, atol=1e-4)
