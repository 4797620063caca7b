"""Fewer LP/QPs per plan: the default MAP rules (``settings.FEWER``) against plain
trust-region steps (``settings.LEGACY``, an experiment's baseline) on fixed plans of the
paper circle, m = 200. Upper bounds on the LP/QP counts the default rules achieve (measured with
the cutting torque against the spin: Stewart P2 6 = 3 force LPs + 3 QPs, plain steps 7; Hexaglide
P2 15, plain 17; P1 3 / 7, plain 4 / 7),
the result within 0.05 % of the old rules' and the 1 kHz verification passing."""
import numpy as np
import pytest

from lap_planner.errors import ConfigError
from lap_planner.optimizer import PlanOptions, plan
from lap_planner.optimizer.iteration import _tail_flat
from lap_planner.optimizer.settings import FEWER, LEGACY, OptimizerSettings

pytestmark = pytest.mark.slow

M = 200
# (robot, problem): largest LP/QP count of the default rules, and the old rules' count
BOUNDS = {('stewart', 'p2'): (6, 7), ('hexaglide', 'p2'): (15, 17),
          ('stewart', 'p1'): (3, 4), ('hexaglide', 'p1'): (7, 7)}


@pytest.fixture(scope='module')
def pairs(robots, circle):
    cache = {}

    def get(robot, problem):
        if (robot, problem) not in cache:
            out = []
            for r in (LEGACY, FEWER):
                out.append(plan(robots[robot], circle, PlanOptions(problem=problem, segments=M),
                                settings=OptimizerSettings(rules=r)))
            cache[robot, problem] = out
        return cache[robot, problem]
    return get


def _result(res):
    return res.f_const if res.options.problem == 'p2' else float(np.mean(res.f))


@pytest.mark.parametrize('robot,problem', sorted(BOUNDS))
def test_fewer_solves_same_result_verified(pairs, robot, problem):
    old, new = pairs(robot, problem)
    assert old.success and new.success, (old.error, new.error)
    bound, old_count = BOUNDS[robot, problem]
    assert len(new.iterations) <= bound
    assert len(old.iterations) >= old_count     # the old rules still behave as they did
    assert _result(new) == pytest.approx(_result(old), rel=5e-4)
    assert new.verification.passed
    assert new.verification.dense.fraction <= new.options.max_violation_fraction


def test_p2_distribution_is_no_worse_than_with_the_old_rules(pairs):
    """The QP stage is shorter but its objective (Eq. 45 + jerk term) ends at most 0.5 %
    above the old rules' (Stewart: 0.4 % below, measured)."""
    for robot in ('stewart', 'hexaglide'):
        old, new = pairs(robot, 'p2')
        final = [[it.objective for it in r.iterations
                  if it.stage == 'p2_distribution' and it.accepted][-1] for r in (old, new)]
        assert final[1] <= final[0] * 1.005, robot


def test_the_correction_lets_the_first_distribution_step_through(pairs):
    """Stewart P2: the QP's first full step (0.5 rad/s^2) breaks the pinned force bounds
    by 2e-4 of their range; the old rules took a quarter of it, the second-order
    correction keeps it whole, within the bounds."""
    old, new = pairs('stewart', 'p2')
    first = [next(it for it in r.iterations if it.stage == 'p2_distribution')
             for r in (old, new)]
    assert first[0].step == pytest.approx(0.125)
    assert first[1].step == pytest.approx(0.5) and first[1].accepted
    assert first[1].max_violation_N <= 1e-3


def test_the_geometric_tail_stops_only_a_fast_shrinking_series():
    assert _tail_flat([16.6, 0.347], 0.025, 0.5)            # tail 0.007 < 0.025
    assert not _tail_flat([16.6, 0.347], 0.005, 0.5)        # tail above the limit
    assert not _tail_flat([1.0, 0.6], 10.0, 0.5)            # shrinking too slowly
    assert not _tail_flat([0.347], 1.0, 0.5)                # one gain is no series
    assert not _tail_flat([-1.0, 0.1], 1.0, 0.5)


def test_rules_are_the_defaults_and_checked():
    """The rules come with a plan's settings: the defaults are FEWER, and anything but a
    Rules object is refused with the field's name."""
    assert OptimizerSettings().rules is FEWER
    with pytest.raises(ConfigError) as err:
        OptimizerSettings(rules='legacy')
    assert 'settings.rules' in str(err.value)
