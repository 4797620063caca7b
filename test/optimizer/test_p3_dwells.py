"""P3 keeps a programmed dwell whole: the path speed is 0 at the dwelling vertex for the
dwell's time, no cutting force meanwhile, phi continuous through it; the plan verifies."""
import numpy as np
import pytest

from lap_planner.contours.loading import load_contour
from lap_planner.optimizer.options import PlanOptions
from lap_planner.optimizer.planning import plan_job

ROOT = __import__('pathlib').Path(__file__).resolve().parents[2]
PROGRAM = ('%\nG17 G21 G90 G94\nS20000 M3\nG0 X0 Y0 Z2\nG1 Z0 F300\nG1 X10 F900\n'
           'G4 P0.5\nG1 Y10\nG1 X0\nG4 P0.25\nG1 Y0\nG0 Z2\nM5\nM30\n%\n')


@pytest.fixture(scope='module')
def dwelling(robots, tmp_path_factory):
    d = tmp_path_factory.mktemp('dwell')
    (d / 'dwell.ngc').write_text(PROGRAM)
    (d / 'dwell.yaml').write_text(
        f'program: {d / "dwell.ngc"}\nformat: gcode\nkinematics: xyz\n'
        f'robot: {ROOT / "config" / "stewart.yaml"}\nplacement: auto\n'
        'time_law:\n  path_tolerance: 5.0e-5\n  rapid_feed: 0.05\n')
    robot = robots['stewart']
    contour = load_contour(str(d / 'dwell.yaml'), robot=robot)
    r = plan_job(robot, contour, PlanOptions(problem='p3', force=200.0, segments=40))
    return contour, r


def test_p3_plan_with_dwells_verifies(dwelling):
    contour, r = dwelling
    assert r.success, r.error
    assert r.verification.passed and r.verification.dense_rate >= 999.0
    assert r.cycle_time_s > 0.75 + 0.5 * (contour.duration - 0.75)     # the dwells kept


def test_p3_keeps_each_dwell_whole(dwelling):
    contour, r = dwelling
    law = r.contour.time_law
    np.testing.assert_allclose(law.hold_end - law.hold_start, [0.5, 0.25], atol=1e-12)
    for t0, t1, v in zip(law.hold_start, law.hold_end, law.hold_vertex):
        t = np.linspace(t0, t1, 51)
        s, sd, sdd, sddd = law.sigma(t)
        np.testing.assert_allclose(s, law.S[v], atol=1e-12)
        assert np.all(sd == 0.0) and np.all(sdd == 0.0) and np.all(sddd == 0.0)
        assert not np.any(r.contour.cutting_mask(t[1:-1]))
        phi = r.interpolant(t, 0)
        np.testing.assert_allclose(phi, phi[0], atol=1e-12)
        np.testing.assert_allclose(r.interpolant(t, 1), 0.0, atol=1e-12)
        # continuous into and out of the dwell
        for edge in (t0, t1):
            e = np.array([edge - 1e-9, edge + 1e-9])
            assert abs(np.diff(r.interpolant(e, 0))[0]) <= 1e-9
