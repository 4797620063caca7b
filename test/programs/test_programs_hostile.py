"""Absurd programs get one line naming the program line, from the reader both the CLI and
the node use: feeds too slow to finish, points no machine reaches, more than 4 h of
programmed time, and programs too large for the memory budget (refused before parsing).
Dwells are kept whole, never clamped."""
import subprocess
import sys

import numpy as np
import pytest

from lap_planner.errors import ConfigError
from lap_planner.programs.contour import ProgramContour
from lap_planner.programs.placement import Placement, place
from lap_planner.programs.reader import BYTES_PER_MOVE, check_intake, read_program_text
from lap_planner.programs.timelaw import TimeLawSettings

from support.paths import ROOT

G = 'G21 G90 G94\nG0 X0 Y0 Z5\n'
APT = 'UNITS/MM\nFROM/0,0,5\n'


@pytest.mark.parametrize('text, fmt, line, words', [
    (G + 'G1 X20 F0.000000001\nM30\n', 'gcode', 3, 'below the slowest feed'),
    (APT + 'FEDRAT/0.000000001\nGOTO/20,0,5\nFINI\n', 'apt', 4, 'below the slowest feed'),
    (G + 'G1 X1000000000 F100\nM30\n', 'gcode', 3, '10 m a machine reaches'),
    (APT + 'FEDRAT/100\nGOTO/0,1E9,5\nFINI\n', 'apt', 4, '10 m a machine reaches'),
    # 9 m at 1 mm/min: 150 h
    (G + 'G1 X1000 F100\nG1 X9000 F1\nM30\n', 'gcode', 4, 'more than 14400 s'),
    # inverse time: F0.001 is a 1000 min block
    (G + 'G93 G1 X1 F0.001\nM30\n', 'gcode', 3, 'more than 14400 s'),
    # dwells count: the fourth G4 P3600 at one point (line 7) ends after 4 h
    (G + 'G1 X1 F100\n' + 'G4 P3600\n' * 5 + 'G1 X2\nM30\n', 'gcode', 7, 'more than 14400 s'),
])
def test_absurd_programs_are_refused_naming_the_line(text, fmt, line, words):
    with pytest.raises(ConfigError, match=f'line {line}: .*{words}'):
        read_program_text(text, format=fmt)


def test_the_cli_says_so_in_one_line(tmp_path):
    (tmp_path / 'slow.ngc').write_text(G + 'G1 X20 F0.000000001\nM30\n')
    (tmp_path / 'slow.yaml').write_text('program: slow.ngc\nplacement: auto\n')
    out = subprocess.run([sys.executable, '-m', 'lap_planner.cli', 'plan', '--contour',
                          str(tmp_path / 'slow.yaml')], capture_output=True, text=True,
                         cwd=ROOT)
    assert out.returncode == 2
    assert out.stderr.count('\n') == 1 and 'slow.ngc, line 3' in out.stderr
    assert 'bug' not in out.stderr and 'window' not in out.stderr


def test_rapids_count_towards_the_program_time_in_the_time_law():
    tp = place(read_program_text(G + 'G0 X9000\nG0 X-9000\nM30\n'), Placement())
    with pytest.raises(ConfigError, match='line 4: .*more than 14400 s'):
        ProgramContour(tp, TimeLawSettings(rapid_feed=1e-3))


def test_dwells_at_one_point_are_kept_whole():
    # two G4 P3000 at one point were summed, then clamped to 3600 s
    text = G + 'G1 X10 F600\nG4 P3000\nG4 P3000\nG1 X0\nM30\n'
    tp = read_program_text(text)
    assert tp.dwell.max() == 6000.0
    contour = ProgramContour(place(tp, Placement()))
    assert contour.duration == pytest.approx(6000.0 + 2.0, abs=0.5)


def _big_program(blocks, stroke=1000):
    """``blocks`` linear moves: one stroke of ``stroke`` blocks along X, repeated (formatting
    a million numbers one by one took longer than the refusal being tested)."""
    x = np.round(np.linspace(0, 50, stroke), 3)
    return G + 'G1 F600\n' + ''.join(f'X{v:.3f} Y1.5 Z0.25\n' for v in x) * (blocks // stroke) \
        + 'M30\n'


def test_a_program_over_the_memory_budget_is_refused_before_parsing():
    text = _big_program(1_000_000)          # 23 MB of G-code
    with pytest.raises(ConfigError, match='memory_budget_mb: .*1000004 blocks need about '
                                          '3[0-9]{3} MB .* budget of 1024 MB'):
        read_program_text(text, memory_budget_mb=1024)
    assert check_intake(text) > 1_000_000
    assert check_intake(text, memory_budget_mb=4000) == int(4000e6 / BYTES_PER_MOVE)


def test_a_budget_bounds_what_arcs_may_add_while_reading():
    # 5 lines, but the helix of 200 turns samples to 14 000 points: over a 1 MB budget
    text = G + 'G2 X0 Y0 Z-5 I5 J0 P200 F600\nM30\n'
    with pytest.raises(ConfigError, match='line 3: the arc needs .* than the limit of 33[0-9]'):
        read_program_text(text, memory_budget_mb=1)
    assert read_program_text(text).moves > 1000


@pytest.mark.parametrize('fmt, body, line', [
    ('gcode', G + 'G1 X20 F0.000000001\nM30\n', 3),
    ('apt', APT + 'FEDRAT/0.000000001\nGOTO/20,0,5\nFINI\n', 4),
    ('gcode', G + 'G1 X1000000000 F100\nM30\n', 3),
])
def test_the_node_refuses_them_through_the_same_reader(robots, fmt, body, line):
    from std_msgs.msg import String

    from lap_planner.ros.node_programs import program_request
    msg = String(data=f'format: {fmt}\n---\n{body}')
    with pytest.raises(ConfigError, match=f'~/program, line {line}: '):
        program_request(msg, robots['stewart'], '~/program')
