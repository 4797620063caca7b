"""P3 in windows of the path parameter: a program over P3's one-piece limit is planned and
verified at 1 kHz, the states are continuous across the joints, and on a program that fits
one piece the windowed cycle is the one-piece cycle (to 1e-6 of it)."""
import numpy as np
import pytest

from lap_planner.contours.loading import load_contour
from lap_planner.optimizer import plan
from lap_planner.optimizer.options import PlanOptions
from lap_planner.optimizer.planning import plan_job
from lap_planner.optimizer.time_optimal.plan import MAX_DURATION

pytestmark = pytest.mark.slow     # whole programs planned in windows

ROOT = __import__('pathlib').Path(__file__).resolve().parents[2]
FORCE = 200.0


@pytest.fixture(scope='module')
def windowed(corners_fast):
    robot, contour = corners_fast
    return plan_job(robot, contour, PlanOptions(problem='p3', force=FORCE, segments=20,
                                                window=1.0, workers=1))


def _verified(r):
    assert r.success, r.error
    assert r.verification.passed and r.verification.dense_rate >= 999.0


def test_p3_windowed_matches_one_piece(corners_fast, windowed):
    robot, contour = corners_fast
    # the same grid: 20 path steps per core, 3 cores
    one = plan(robot, contour, PlanOptions(problem='p3', force=FORCE, segments=60))
    _verified(one)
    _verified(windowed)
    assert len(windowed.joints_sigma) == 2          # 3 s in 1 s cores
    assert windowed.cycle_time_s == pytest.approx(one.cycle_time_s, rel=1e-6)


def test_p3_windowed_states_continuous_at_joints(windowed):
    """phi, phi_dot, phi_ddot, the path speed and its acceleration agree on both sides of
    every joint (the cores held the agreed states; the published law is one grid law)."""
    r = windowed
    assert r.joint_mismatch <= 1e-9
    law = r.contour.time_law
    tj = law.time_at(r.joints_sigma)
    for side in (-1e-12, 1e-12):
        assert np.all((tj + side > 0) & (tj + side < r.cycle_time_s))
    left, right = tj - 1e-12, tj + 1e-12
    for nu in (0, 1, 2):
        np.testing.assert_allclose(r.interpolant(left, nu), r.interpolant(right, nu),
                                   atol=1e-9, rtol=0)
    np.testing.assert_allclose(np.array(law.sigma(left, order=2)[1:]),
                               np.array(law.sigma(right, order=2)[1:]), atol=1e-9, rtol=0)


def _long_program(tmp_path):
    """A slow zig-zag cut (2 mm/s), over P3's one-piece limit (few grid points)."""
    ngc = tmp_path / 'long.ngc'
    legs = ''.join(f'G1 X{40 * (k % 2 == 0)} Y{2 * k}\nG1 Y{2 * k + 2}\n' for k in range(7))
    ngc.write_text('%\nG17 G21 G90 G94\nS20000 M3\nG0 X0 Y0 Z2\nG1 Z0 F300\nF120\n'
                   + legs + 'G0 Z2\nM5\nM30\n%\n')
    job = tmp_path / 'long.yaml'
    job.write_text(f'program: {ngc}\nformat: gcode\nkinematics: xyz\n'
                   f'robot: {ROOT / "config" / "stewart.yaml"}\nplacement: auto\n'
                   'time_law:\n  path_tolerance: 5.0e-5\n  rapid_feed: 0.05\n')
    return job


@pytest.mark.slow
def test_p3_long_program_planned_in_windows(robots, tmp_path):
    robot = robots['stewart']
    contour = load_contour(str(_long_program(tmp_path)), robot=robot)
    assert contour.duration > MAX_DURATION
    r = plan_job(robot, contour, PlanOptions(problem='p3', force=FORCE, segments=20,
                                             workers=1))
    _verified(r)
    assert len(r.joints_sigma) >= 1
    # the resolution of a one-piece plan per core, not over the whole program
    assert len(r.t) >= 20 * (len(r.joints_sigma) + 1)
    assert r.cycle_time_s <= contour.duration
    s, sd, sdd, _ = r.contour.time_law.sigma(np.array([0.0, r.cycle_time_s]))
    np.testing.assert_allclose(sd, 0.0, atol=1e-12)


def test_p3_window_progress_line(capsys):
    """The CLI's progress line for a finished P3 window (as for a P2 window)."""
    from lap_planner.optimizer.time_optimal.windowed import P3WindowResult
    from lap_planner.optimizer.window_types import ProgramProgress
    from lap_planner.plan_command import _window_progress
    for ok, word in ((True, 'ok'), (False, 'FAILED')):
        w = P3WindowResult(index=3, stage='core', t0=10.0, t1=20.0, success=ok)
        _window_progress(ProgramProgress(stage='core', done=4, total=8, elapsed_s=1.0,
                                         eta_s=1.0, window=w))
        assert f'window 3 [10.0, 20.0] s {word}' in capsys.readouterr().err
