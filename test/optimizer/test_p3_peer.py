"""P3 is optimal on its own discretisation: on a short program where the actuators bind
(corners_fast with feeds and Cartesian limits x10 at 200 N), its cycle time T(b) is within
1 % of IPOPT's optimum of the same discretised problem and objective (the time with P3's
smoothness price on phi'') with the exact nonlinear force and jerk rows
(bench/peer_p3_ipopt.py). IPOPT starts from P3's answer: with exact second derivatives it
leaves a point that is not a local optimum (without the price it takes 1.9 % off P3's time
from there); the benchmark also starts it from a feasible slow profile made without P3."""
import pytest

from bench_p3 import dynamic_job
from peer_p3_ipopt import compare
from support.paths import ROOT

CORNERS = ROOT / 'config' / 'jobs' / 'corners_fast.yaml'
SEGMENTS = 20
GAP = 0.01


@pytest.fixture(scope='module')
def compared(tmp_path_factory):
    job = dynamic_job(CORNERS, 10.0, tmp_path_factory.mktemp('p3peer'))
    return compare(job, 200.0, SEGMENTS, starts=('p3',))


@pytest.mark.slow
def test_p3_within_one_percent_of_ipopt(compared):
    peer = compared['ipopt']['p3']
    assert peer['status'] == 'Solve_Succeeded', peer['status']
    assert compared['p3']['T'] <= (1.0 + GAP) * peer['T'], (compared['p3']['T'], peer['T'])


@pytest.mark.slow
def test_both_answers_hold_the_rows_and_p3_verifies(compared):
    for answer in (compared['p3'], compared['ipopt']['p3']):
        assert answer['violation'] <= 1e-6
    assert compared['p3']['verified'], compared['p3']['excess']
