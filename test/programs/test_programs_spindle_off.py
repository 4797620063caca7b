"""A program whose spindle is off between two cuts: a planning window that holds no
cutting instant has no cutting force to report, and plans like any other (one worker and
two)."""
import json
import subprocess
import sys

import pytest

from support.paths import ROOT

PROGRAM = """G21 G90 G94
G0 X0 Y0 Z5
S10000 M3
G1 Z0 F300
G1 X10 F600
G1 X10 Y5
M5
G1 X0 Y5 F300
G1 X0 Y0
G1 X10 Y0
G1 X10 Y5
M3
G1 X0 F600
G1 Y0
G0 Z5
M30
"""


@pytest.fixture(scope='module')
def job(tmp_path_factory):
    d = tmp_path_factory.mktemp('spindle_off')
    (d / 'gap.ngc').write_text(PROGRAM)
    (d / 'gap.yaml').write_text('program: gap.ngc\nkinematics: xyz\nplacement: auto\n'
                                f'robot: {ROOT / "config" / "stewart.yaml"}\n'
                                'planning: {problem: p2}\n')
    return d / 'gap.yaml'


@pytest.mark.slow
@pytest.mark.parametrize('workers', [1, 2])
def test_a_window_without_cutting_plans(job, workers):
    # 2 s windows: the spindle-off stretch (2.6 s to 8.6 s) fills whole windows
    out = subprocess.run([sys.executable, '-m', 'lap_planner.cli', 'plan', '--contour',
                          str(job), '--window', '2', '--workers', str(workers),
                          '--window-segments', '60', '--json', '--quiet'],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result['converged'] and result['f_const'] > 0
