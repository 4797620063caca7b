"""Part-program input: format detection and dispatch to the APT or G-code reader.

Files come through :func:`lap_planner.inputs.read_text` (regular files, bounded size,
optional ``roots``); a supervisor's program arrives as text (:func:`read_program_text`).
"""
import re
from pathlib import Path

from .. import inputs
from ..errors import ConfigError
from ._builder import CHORD_TOLERANCE
from .apt import read_apt
from .gcode import read_gcode

FORMATS = ('apt', 'gcode')
#: file extensions -> format
EXTENSIONS = {'.apt': 'apt', '.cls': 'apt', '.cl': 'apt', '.cldata': 'apt', '.aptsource': 'apt',
              '.ngc': 'gcode', '.nc': 'gcode', '.gcode': 'gcode', '.tap': 'gcode',
              '.cnc': 'gcode', '.mpf': 'gcode', '.iso': 'gcode', '.h': None}
_APT_RECORD = re.compile(r'^\s*(GOTO|FEDRAT|UNITS|MULTAX|CIRCLE|PARTNO|LOADTL|SPINDL|FROM|'
                         r'RAPID|FINI|TLAXIS|PPRINT|COOLNT|CUTTER)\b', re.I | re.M)
_GCODE_WORD = re.compile(r'^\s*(N\d+\s*)?[GM]\d', re.I | re.M)


def program_extension(path):
    """The format an extension names, or None."""
    return EXTENSIONS.get(Path(str(path)).suffix.lower())


def detect_format(text, path=None):
    """``'apt'`` or ``'gcode'``: from the extension, else from the content (the first
    4 KiB: APT records ``WORD/`` versus blocks starting with ``G`` or ``M`` words)."""
    if path is not None:
        fmt = program_extension(path)
        if fmt:
            return fmt
    head = text[:4096]
    apt, gcode = len(_APT_RECORD.findall(head)), len(_GCODE_WORD.findall(head))
    if apt == gcode == 0:
        raise ConfigError('program.format', f'{path or "the program"}: neither APT CL data '
                          'nor G-code (no GOTO/FEDRAT records, no G/M blocks): give the '
                          'format (apt or gcode)')
    return 'apt' if apt > gcode else 'gcode'


def check_format(fmt, field='program.format'):
    if fmt is None:
        return None
    if not isinstance(fmt, str) or fmt.lower() not in FORMATS:
        raise ConfigError(field, f'must be one of {", ".join(FORMATS)}, got {fmt!r}')
    return fmt.lower()


def read_program_text(text, format=None, source='<message>', kinematics='xyz',
                      chord_tolerance=CHORD_TOLERANCE):
    """A workpiece-frame :class:`~.toolpath.Toolpath` from program text (a supervisor's
    message); ``format`` None detects it from the content."""
    if not isinstance(text, str):
        raise ConfigError('program', 'must be text')
    if len(text.encode('utf-8', 'surrogatepass')) > inputs.MAX_CONTOUR_BYTES:
        raise ConfigError('program', f'is more than {inputs.MAX_CONTOUR_BYTES} bytes')
    fmt = check_format(format) or detect_format(text)
    if fmt == 'apt':
        if kinematics not in (None, 'xyz'):
            raise ConfigError('kinematics', 'APT CL data give the tool axis directly: no '
                              'reference kinematics applies')
        return read_apt(text, source, chord_tolerance)
    return read_gcode(text, source, kinematics or 'xyz', chord_tolerance)


def read_program(path, format=None, kinematics='xyz', chord_tolerance=CHORD_TOLERANCE,
                 roots=None, field='program'):
    """A workpiece-frame :class:`~.toolpath.Toolpath` from a program file (format from
    ``format``, else the extension, else the content)."""
    text = inputs.read_text(path, field, inputs.MAX_CONTOUR_BYTES, roots)
    fmt = check_format(format) or detect_format(text, path)
    return read_program_text(text, fmt, str(path), kinematics, chord_tolerance)
