"""What a windowed plan of a part program says: errors in program time with the program
line, and windows a later pass planned again reported as re-planned (not as failed)."""
import re

import numpy as np

from support.paths import CONFIG
from lap_planner.contours.loading import load_contour
from lap_planner.optimizer import PlanOptions
from lap_planner.optimizer.window_types import ProgramResult, WindowResult
from lap_planner.optimizer.windows import plan_program


def test_window_errors_are_in_program_time_and_name_the_program_line(robots):
    robot = robots['stewart']
    contour = load_contour(CONFIG / 'jobs' / 'slot_3axis.yaml', robot=robot)
    # a force no trajectory carries: every window fails, each naming its worst instant
    opts = PlanOptions(problem='margin', force=2000.0, window_segments=40, window=10.0)
    res = plan_program(robot, contour, opts, workers=1)
    assert not res.success
    later = [w for w in res.first_pass if w.index > 0 and w.error]
    assert later, res.error
    for w in later:
        assert w.lines is not None and f'lines {w.lines[0]}-{w.lines[1]}' in w.describe()
        times = [(float(t), int(line)) for t, line in
                 re.findall(r't = ([0-9.]+) s \(line (\d+)\)', w.error)]
        assert times, w.error
        for t, line in times:
            assert w.t0 - 1e-6 <= t <= w.t1 + 1e-6, (w.describe(), w.error)
            assert line == contour.time_law.line[int(contour.move_at(np.array([t]))[0])]
        if w.explanation:
            assert w.t0 - 1e-6 <= w.explanation['t'] <= w.t1 + 1e-6
            assert 'line' in w.explanation
    assert 'lines ' in res.error and '(line ' in res.error


def _window(index, stage, success, error='', converged=True):
    w = WindowResult(index=index, stage=stage, t0=5.0 * index, t1=5.0 * index + 5.0,
                     success=success, converged=converged, error=error, lines=(10, 20))
    w.phi = np.zeros(3)
    return w


def test_first_pass_windows_a_verified_plan_replanned_are_not_listed_as_failed():
    result = ProgramResult(options=PlanOptions(), robot='stewart')
    result.first_pass = [_window(0, 'overlap', True),
                         _window(1, 'overlap', False, 'verification failed: 0.8 % at '
                                 't = 7.0 s')]
    assert [w.verdict() for w in result.first_pass] == ['ok', 'proposed']
    assert _window(2, 'overlap', False, 'LP/QP infeasible', converged=False).verdict() \
        == 'failed'
    result.supersede(result.first_pass, 'the core pass planned it again')
    result.windows = [_window(0, 'core', True), _window(1, 'core', True)]
    s = result.summary()
    assert s['failed_windows'] == []
    assert [(r['index'], r['stage']) for r in s['replanned_windows']] == [(1, 'overlap')]
    assert s['replanned_windows'][0]['replanned'] == 'the core pass planned it again'
    assert s['replanned_windows'][0]['lines'] == [10, 20]
