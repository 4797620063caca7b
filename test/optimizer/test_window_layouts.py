"""P2 over a program is one number, the largest constant force every cutting move carries:
two window layouts of one program must give it to the issue's 0.1 %, and the automatic
layout must not follow the worker count (else the plan depends on the machine)."""
import pytest

from support.paths import CONFIG

from lap_planner.optimizer import PlanOptions
from lap_planner.optimizer.windows import WINDOW_MAX, WINDOW_MIN, layout, plan_program
from lap_planner.programs.contour import load_program
from lap_planner.programs.job import load_job
from lap_planner.robots import load_robot

pytestmark = pytest.mark.slow

SLOT = CONFIG / 'jobs' / 'slot_3axis.yaml'


def test_two_window_layouts_give_the_same_p2_force():
    """The slot program (20.7 s) in 2 and in 4 windows: before, a window whose cut start
    fell on a cutting move had phi pinned to the reference there and capped f* (276.2 N in
    2 windows, 285.1 N in 4)."""
    robot, contour = load_robot(load_job(SLOT).robot), load_program(SLOT)
    forces = []
    for window in (10.0, 5.0):
        result = plan_program(robot, contour, PlanOptions(problem='p2', window_segments=30,
                                                          window=window), workers=1)
        assert result.success, result.error
        assert len(result.windows) == round(contour.duration / window)
        forces.append(result.f_const)
    assert forces[0] == pytest.approx(forces[1], rel=1e-3)


@pytest.mark.parametrize('duration', [61.0, 114.0, 300.0, 1204.0])
def test_the_automatic_layout_does_not_follow_the_workers(duration):
    options = PlanOptions(problem='p2')
    one = layout(duration, options, 1)
    assert all(layout(duration, options, w) == one for w in (2, 3, 8, 64))
    assert 0.9 * WINDOW_MIN <= one[1] * one[3] <= 1.1 * WINDOW_MAX     # equal cores


def test_the_window_grid_is_its_own_option():
    """A windowed plan's grid is ``window_segments`` (segments of one core), whatever the
    one-piece grid ``segments`` says: no default of one option read as another's."""
    base = layout(300.0, PlanOptions())
    assert base[1] == PlanOptions().window_segments == 100
    assert layout(300.0, PlanOptions(segments=300)) == base
    assert layout(300.0, PlanOptions(window_segments=50))[1] == 50


@pytest.mark.parametrize('flags, field', [
    (['--window', '10', '--segments', '40'], 'segments'),       # windowed: window_segments
    (['--window-segments', '40'], 'window_segments'),           # one piece: segments
    (['--window', '10', '--window-segments', '20000'], 'window_segments'),  # finer than 1 kHz
])
def test_the_cli_refuses_a_grid_the_plan_does_not_use(capsys, flags, field):
    from lap_planner import cli
    code = cli.main(['plan', '--contour', str(SLOT), '--quiet', *flags])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and field in err[0], err
