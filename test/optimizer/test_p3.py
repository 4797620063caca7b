"""P3 (minimum cycle time at a given force): the plan verifies at 1 kHz, runs no slower than
the program's Cartesian time law, keeps the programmed feed on cutting moves and the path-
speed jerk bound, starts and ends at rest, and refuses a missing or non-positive force by
name."""
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from lap_planner.contours.loading import load_contour
from lap_planner.errors import ConfigError
from lap_planner.optimizer import plan
from lap_planner.optimizer.options import PlanOptions
from lap_planner.summary import format_plan
from lap_planner.optimizer.time_optimal.grid import PathGrid
from lap_planner.optimizer.time_optimal.plan import plan_p3, reference_rows
from lap_planner.optimizer.time_optimal.problem import optimise, path_jerk
from lap_planner.optimizer.time_optimal.speed_law import PathSpeed

ROOT = __import__('pathlib').Path(__file__).resolve().parents[2]
SLOT = ROOT / 'config' / 'jobs' / 'slot_3axis.yaml'
FORCE = 200.0



@pytest.fixture(scope='module')
def planned(corners_fast):
    robot, contour = corners_fast
    return plan(robot, contour, PlanOptions(problem='p3', force=FORCE, segments=100))


@pytest.mark.slow
def test_p3_plan_verifies_at_1khz(planned):
    r = planned
    assert r.success, r.error
    assert r.verification.passed and r.verification.dense_rate >= 999.0
    assert r.verification.dense.fraction <= r.options.max_violation_fraction
    assert r.cycle_time_s == pytest.approx(r.contour.duration)
    assert r.summary()['cycle_time_s'] == r.cycle_time_s
    # the published series are the timed program's: phi(t) by the interpolant on its grid
    assert r.t[0] == 0.0 and r.t[-1] == pytest.approx(r.cycle_time_s)
    np.testing.assert_allclose(r.interpolant(r.t, 0), r.phi, atol=1e-12)


@pytest.mark.slow
def test_p3_no_slower_than_the_time_law(corners_fast, planned):
    _, contour = corners_fast
    assert planned.cycle_time_s <= contour.duration


@pytest.mark.slow
def test_p3_not_slower_than_fixed_phi(corners_fast, planned):
    robot, contour = corners_fast
    fixed = plan_p3(robot, contour, planned.options, fixed_phi=True)
    assert fixed.success, fixed.error
    assert planned.cycle_time_s <= fixed.cycle_time_s * (1 + 1e-9)


def test_p3_feed_bound_and_rest(planned):
    timed = planned.contour
    law = timed.time_law
    t = np.linspace(0.0, timed.duration, 20001)
    m = law.evaluate(t, jerk=True)
    speed = np.linalg.norm(m['tip_dot'], axis=1)
    feed = law.programmed_feed[m['move']]
    cut = np.asarray(timed.cutting_mask(t), dtype=bool)
    assert cut.any()
    # the programmed feed on cutting moves (rapids at rapid_feed), never above
    assert np.all(speed[cut] <= feed[cut] * (1 + 2e-3))
    assert np.all(speed <= feed * (1 + 2e-3))
    # at rest at both ends, the path acceleration continuous from 0
    s, sd, sdd, _ = law.sigma(np.array([0.0, timed.duration]))
    np.testing.assert_allclose(sd, 0.0, atol=1e-12)
    np.testing.assert_allclose(sdd, 0.0, atol=1e-9)


def test_p3_path_speed_jerk_bounded(corners_fast, planned):
    _, contour = corners_fast
    law = planned.contour.time_law
    t = np.linspace(0.0, planned.cycle_time_s, 40001)
    jerk = np.abs(law.sigma(t)[3])
    # the bound on the grid law, sampled through the quintic sigma(t): 1 % at most
    assert jerk.max() <= 1.01 * contour.settings.max_jerk


def test_path_speed_law_is_consistent():
    """sigma(t) through grid values: sigma_dot^2 = b and sigma_ddot = a at the grid, the
    constant-jerk start (sigma = J t^3 / 6)."""
    s = np.linspace(0.0, 0.01, 11)
    a = np.r_[0.0, 0.5, 0.3, 0.1, 0.0, 0.0, 0.0, -0.1, -0.3, -0.5, 0.0]
    b = np.zeros(11)
    b[1] = 1.5 * 0.001 * a[1]
    for k in range(1, 8):
        b[k + 1] = b[k] + 0.001 * (a[k] + a[k + 1])
    b[-2] = -1.5 * 0.001 * a[-2]
    law = PathSpeed(s, b, a)
    tk = law.time_at(s)
    tk[-1] = law.duration            # a -> 0 like (T - t): bisection's last bit matters
    p, v, acc, _ = law.sigma(tk)
    np.testing.assert_allclose(p, s, atol=1e-12)
    np.testing.assert_allclose(v ** 2, b, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(acc, a, atol=1e-6)


@pytest.mark.parametrize('force', [None, 0.0])
def test_p3_refuses_no_or_zero_force(force):
    with pytest.raises(ConfigError) as exc:
        PlanOptions(problem='p3', force=force)
    assert exc.value.field == 'force'


def test_p3_refuses_negative_force():
    with pytest.raises(ConfigError) as exc:
        replace(PlanOptions(), problem='p3', force=-1.0)
    assert exc.value.field == 'force'


@pytest.mark.slow
def test_cli_p3_without_force_names_the_field():
    out = subprocess.run([sys.executable, '-m', 'lap_planner.cli', 'plan', '--contour',
                          str(SLOT), '--problem', 'p3'], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and 'force' in lines[0], out.stderr


def test_p3_refuses_a_timed_contour(robots, circle):
    with pytest.raises(ConfigError) as exc:
        plan(robots['stewart'], circle, PlanOptions(problem='p3', force=10.0))
    assert exc.value.field == 'contour'


@pytest.mark.slow
def test_p3_shipped_job_no_slower_than_its_time_law(robots):
    robot = robots['stewart']
    contour = load_contour(str(SLOT), robot=robot)
    r = plan(robot, contour, PlanOptions(problem='p3', force=FORCE, segments=400))
    assert r.success, r.error
    assert r.cycle_time_s <= contour.duration


def test_p3_converges_in_few_iterations(planned):
    """The jerk rows' inner approximation and the second-order correction of the force
    rows let the trust region grow: a handful of QPs, not the iteration limit."""
    assert planned.converged
    assert len(planned.iterations) <= 20


def test_p3_first_step_meets_the_path_speed_jerk_bound(corners_fast):
    """Every QP answer meets the exact jerk bound |da/dsigma| sqrt(b) <= max_jerk (the
    rows are an inner approximation at the iterate), the unlimited first step too."""
    robot, contour = corners_fast
    grid = PathGrid(robot, contour, 60, FORCE)
    law, n = contour.time_law, grid.n
    _, sd, sdd = law.sigma(law.time_at(grid.s), order=2)
    jerk = contour.settings.max_jerk
    x0 = np.r_[np.zeros(3 * n), sd ** 2, sdd]
    it, _ = optimise(grid, x0, jerk, fixed=reference_rows(grid), max_iterations=1)
    assert path_jerk(grid, it.x).max() <= jerk * (1 + 1e-6)


def test_p3_plan_text_summary(planned):
    """The CLI's plain-text account of a P3 plan (no initial trajectory to describe)."""
    text = format_plan(planned)
    assert 'P3' in text and 'OK' in text
