"""APT CL data (ISO 4343 CLDATA text, the CAM system's output before post-processing) ->
:class:`Toolpath`.

One record per statement: ``MAJOR/param, param, ...`` or a bare ``MAJOR``; ``$$`` starts a
comment, a ``$`` ending a line continues the record on the next line. Supported:
``UNITS/MM|INCHES``, ``MULTAX[/ON|OFF]``, ``FROM``, ``GOTO/x,y,z[,i,j,k]`` (tool tip and tool
axis, tip -> spindle), ``GODLTA/dx,dy,dz``, ``TLAXIS/i,j,k``, ``FEDRAT/f[,MMPM|IPM]``,
``RAPID`` (the next motion only), ``CIRCLE/xc,yc,zc,i,j,k,r[,...]`` + the ``GOTO`` ending the
arc (counter-clockwise about ``(i,j,k)`` by the right-hand rule; the end may lie off the
circle's plane: a helix), ``SPINDL`` (``OFF`` stops it, anything else runs it), ``END``,
``FINI``. Records that do not move the tool (``LOADTL COOLNT PPRINT PARTNO CUTTER ...``) are
ignored with a note; unknown records and those that change the path in ways this reader does
not model (``CYCLE CUTCOM MSYS COPY ...``) are refused with the line number.
"""
import math
import re

import numpy as np

from ..errors import ConfigError
from ._builder import (ARC, CHORD_TOLERANCE, LINEAR, MAX_POINTS, RAPID, ToolpathBuilder,
                       arc_samples, program_error)

INCH, MM = 0.0254, 0.001
_NUMBER = re.compile(r'[+-]?(?:\d+\.?\d*|\.\d+)(?:[EeDd][+-]?\d+)?$')
_IGNORED = {
    'LOADTL': 'tool load', 'COOLNT': 'coolant', 'PPRINT': 'operator message',
    'PARTNO': 'part name', 'CUTTER': 'cutter description', 'TLDATA': 'tool data',
    'INTOL': 'CAM tolerance', 'OUTTOL': 'CAM tolerance', 'TOLER': 'CAM tolerance',
    'MACHIN': 'post-processor selection', 'CLRSRF': 'clearance surface',
    'SELCTL': 'tool preselection', 'TPRINT': 'tool list', 'DISPLY': 'display',
    'OPSTOP': 'optional stop', 'STOP': 'stop', 'PAINT': 'display colour',
    'TOOL PATH': 'operation header', 'OPERATION': 'operation name', 'END': 'end of section',
    'CLEARP': 'clearance plane', 'PREFUN': 'preparatory function', 'AUXFUN': 'auxiliary function',
    'HEAD': 'head selection', 'PITCH': 'pitch', 'RETRCT': 'retract plane', 'AIR': 'air',
    'TLON': 'tool on path', 'CATMAT': 'CAM material',
    'SEQNO': 'sequence numbers', 'MODE': 'mode', 'PLABEL': 'label', 'COMMENT': 'comment',
    'LOAD': 'tool load', 'SELECT': 'tool preselection', 'END-OF-PATH': 'end of operation',
    'AUTOPS': 'auto part surface', 'OPSKIP': 'optional skip switch',
}
# records harmless with these minor words only (CUTCOM/OFF, CYCLE/OFF)
_HARMLESS_OFF = ('CUTCOM', 'CYCLE')
_REFUSED = {
    'CYCLE': 'canned cycles are not supported: output the cycle as GOTO moves in the CAM',
    'CUTCOM': 'cutter compensation is not supported: output the tool-centre path',
    'MSYS': 'a second, different MSYS frame: one program, one placement -- split the '
            'CL file into one job per machine coordinate system',
    'COPY': 'COPY/INDEX repetitions are not supported: expand them in the CAM',
    'INDEX': 'COPY/INDEX repetitions are not supported: expand them in the CAM',
    'TRACUT': 'TRACUT transforms are not supported: put the transform into the placement',
    'ORIGIN': 'ORIGIN shifts are not supported: put the shift into the placement',
    'GOHOME': 'GOHOME is not supported: program the move with GOTO',
    'INSERT': 'INSERT passes machine code through: it cannot be interpreted here',
    'NURBS': 'NURBS motion is not supported: output GOTO points',
    'SPLINE': 'spline motion is not supported: output GOTO points',
}


def _records(text, source):
    """``(line, major, params)`` of every record; ``$`` continuations joined."""
    pending, start = '', None
    for number, raw in enumerate(text.splitlines(), start=1):
        body = raw.split('$$', 1)[0].rstrip()
        if start is None:
            start = number
        if body.endswith('$'):
            pending += body[:-1] + ' '
            continue
        body = (pending + body).strip()
        first, pending = start, ''
        start = None
        if not body:
            continue
        if '/' in body:
            major, params = body.split('/', 1)
            params = [p.strip() for p in params.split(',')]
        else:
            major, params = body, []
        yield first, ' '.join(major.upper().split()), params
    if pending.strip():
        raise program_error(source, start, 'the last record ends with a "$" continuation')


def _number(text, source, line, what):
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or '_' in text or not math.isfinite(value):
        if _NUMBER.match(text):              # also the Fortran exponent 1.5D3
            value = float(text.upper().replace('D', 'E'))
        if value is None or not math.isfinite(value) or '_' in text:
            raise program_error(source, line, f'{what}: bad number {text!r}')
    return value


def _numbers(params, source, line, major):
    return [_number(p, source, line, major) for p in params]


def read_apt(text, source='<program>', chord_tolerance=CHORD_TOLERANCE, max_points=MAX_POINTS):
    """Read APT CL data into a workpiece-frame :class:`Toolpath` (SI units).

    ``chord_tolerance`` (m) bounds the distance of the sampled arcs from the true arcs;
    ``max_points`` the points of the toolpath (arcs sampled). Every error is a
    :class:`ConfigError` naming ``source`` and the line.
    """
    if not (np.isfinite(chord_tolerance) and chord_tolerance > 0):
        raise ConfigError('chord_tolerance', f'must be a positive length in m, got '
                          f'{chord_tolerance!r}')
    reader = _AptReader(ToolpathBuilder(source, max_points), chord_tolerance)
    for line, major, params in _records(text, source):
        if major == 'FINI':
            break
        reader.record(line, major, params)
    return reader.finish()


class _AptReader:
    """A CL file being read, record by record: the modal state (units, feed, tool axis, a
    pending ``RAPID`` or ``CIRCLE``, the spindle, the ``MSYS`` frame) and one method per
    record that moves the tool or changes that state."""

    def __init__(self, out, chord_tolerance):
        self.out, self.source, self.chord_tolerance = out, out.source, chord_tolerance
        self.unit, self.units_seen = MM, False
        self.feed = None                        # m/s
        self.axis = np.array([0.0, 0.0, 1.0])
        self.rapid_next = False
        self.arc = None                         # CIRCLE: (line, centre, normal, radius)
        self.spindle, self.spindle_seen = True, False
        self.frame = None                       # MSYS's nine numbers
        self.handlers = {'UNITS': self.units, 'MULTAX': self.multax, 'FEDRAT': self.fedrat,
                         'RAPID': self.rapid, 'DELAY': self.delay, 'SPINDL': self.spindl,
                         'TLAXIS': self.tlaxis, 'CIRCLE': self.circle, 'GOTO': self.motion,
                         'FROM': self.motion, 'GODLTA': self.motion, 'MSYS': self.msys}

    def error(self, line, text):
        return program_error(self.source, line, text)

    def record(self, line, major, params):
        """Read one record: its handler, or a note for a record that does not move the
        tool, or a refusal; a pending ``CIRCLE`` must be followed by the ``GOTO`` ending
        it."""
        handler = self.handlers.get(major)
        if handler is not None:
            handler(line, major, params)
        elif major in _HARMLESS_OFF and [p.upper() for p in params] == ['OFF']:
            self.out.note(line, major, f'{major}/OFF ignored')
        elif major in _REFUSED:
            raise self.error(line, f'{major}: {_REFUSED[major]}')
        elif major in _IGNORED:
            self.out.note(line, major, f'{major} ignored ({_IGNORED[major]})')
        else:
            raise self.error(line, f'unknown APT record {major!r}: remove it or output the '
                             'CL file without it')
        if self.arc is not None and major not in ('CIRCLE', 'FEDRAT', 'PPRINT', 'RAPID'):
            if major not in _IGNORED:
                raise self.error(line, f'CIRCLE on line {self.arc[0]} must be followed by the '
                                 f'GOTO that ends the arc, not {major}')

    def finish(self):
        """The toolpath, once every record is read."""
        if self.arc is not None:
            raise self.error(self.arc[0], 'CIRCLE is not followed by the GOTO ending it')
        if not self.units_seen:
            self.out.note(None, 'units', 'no UNITS record: millimetres assumed')
        return self.out.build(spindle_seen=self.spindle_seen)

    def units(self, line, major, params):
        word = params[0].upper() if params else ''
        if word in ('MM', 'MILLIMETERS', 'MILLIMETRES'):
            self.unit = MM
        elif word in ('INCHES', 'INCH', 'IN'):
            self.unit = INCH
        else:
            raise self.error(line, f'UNITS/{word or "?"}: unknown units (MM or INCHES)')
        self.units_seen = True

    def multax(self, line, major, params):
        word = params[0].upper() if params else 'ON'
        if word not in ('ON', 'OFF'):
            raise self.error(line, f'MULTAX/{word}: ON or OFF expected')
        if word == 'OFF':
            self.axis = np.array([0.0, 0.0, 1.0])

    def fedrat(self, line, major, params):
        self.feed = _fedrat(params, self.unit, self.source, line)

    def rapid(self, line, major, params):
        self.rapid_next = True

    def delay(self, line, major, params):
        if any(p.upper() == 'REV' for p in params):
            raise self.error(line, 'DELAY/REV (a dwell in spindle revolutions) is not '
                             'supported: give it in seconds')
        values = _numbers(params, self.source, line, major)
        if len(values) != 1:
            raise self.error(line, 'DELAY needs one time in seconds')
        self.out.dwell(values[0], self.spindle, line, f'DELAY/{values[0]:g}')

    def spindl(self, line, major, params):
        words = {p.upper() for p in params}
        self.spindle = 'OFF' not in words and 'LOCK' not in words
        self.spindle_seen = True
        self.out.spindle_state = _spindl(params, self.out.spindle_state, self.spindle,
                                         self.source, line)

    def tlaxis(self, line, major, params):
        self.axis = _axis(_numbers(params, self.source, line, major)[:3], self.source, line)

    def circle(self, line, major, params):
        values = _numbers(params, self.source, line, major)
        if len(values) < 7:
            raise self.error(line, 'CIRCLE needs xc, yc, zc, i, j, k, r')
        if not self.out.started:
            raise self.error(line, 'CIRCLE before the first GOTO: the arc has no start')
        normal = _axis(values[3:6], self.source, line, 'circle axis')
        if not values[6] > 0:
            raise self.error(line, f'CIRCLE radius {values[6]:g} must be positive')
        self.arc = (line, np.array(values[:3]) * self.unit, normal, values[6] * self.unit)

    def motion(self, line, major, params):
        """``GOTO``, ``FROM``, ``GODLTA``: the start of the toolpath, or a move (rapid,
        straight, or the arc of a pending ``CIRCLE``)."""
        out = self.out
        values = _numbers(params, self.source, line, major)
        if len(values) not in (3, 6):
            raise self.error(line, f'{major} needs 3 or 6 numbers, got {len(values)}')
        point = np.array(values[:3], dtype=float) * self.unit
        if major == 'GODLTA':
            if not out.started:
                raise self.error(line, 'GODLTA before the first GOTO')
            point = out.position + point
        if len(values) == 6:
            self.axis = _axis(values[3:], self.source, line)
        if major == 'FROM' or not out.started:
            if out.started:
                raise self.error(line, 'FROM after the first move')
            if self.arc is not None:
                raise self.error(line, 'CIRCLE before the first GOTO')
            out.start(point, self.axis)
            self.rapid_next = False
            return
        _goto(out, line, point, self.axis, self.feed, self.rapid_next, self.arc, self.spindle,
              self.chord_tolerance)
        self.rapid_next, self.arc = False, None

    def msys(self, line, major, params):
        values = tuple(_numbers(params, self.source, line, major))
        if len(values) != 9:
            raise self.error(line, 'MSYS needs 9 numbers (origin, X and Y axes)')
        if self.frame is not None and values != self.frame:
            raise self.error(line, f'MSYS: {_REFUSED["MSYS"]}')
        self.frame = values
        self.out.note(line, 'MSYS', 'MSYS: GOTOs are taken in the machine coordinate system '
                      'it names (the placement puts that frame on the robot)')


def _fedrat(params, unit, source, line):
    """Feed in m/s from ``FEDRAT/f[,MMPM|IPM]`` (or the unit word first)."""
    words = [p.upper() for p in params]
    per_rev = {'IPR', 'MMPR'} & set(words)
    if per_rev:
        raise program_error(source, line, f'FEDRAT/{per_rev.pop()}: feed per revolution is '
                            'not supported: output the feed per minute (MMPM or IPM)')
    scale = unit
    values = []
    for w in words:
        if w == 'MMPM':
            scale = MM
        elif w == 'IPM':
            scale = INCH
        elif w in ('', 'PERMIN'):
            continue
        else:
            values.append(_number(w, source, line, 'FEDRAT'))
    if len(values) != 1:
        raise program_error(source, line, 'FEDRAT needs one feed value')
    if not values[0] > 0:
        raise program_error(source, line, f'feed FEDRAT/{values[0]:g} must be positive')
    return values[0] * scale / 60.0


def _axis(values, source, line, what='tool axis'):
    if len(values) != 3:
        raise program_error(source, line, f'{what} needs 3 components')
    a = np.array(values, dtype=float)
    norm = math.sqrt(values[0] ** 2 + values[1] ** 2 + values[2] ** 2)
    if not norm > 1e-6:
        raise program_error(source, line, f'{what} ({", ".join(f"{x:g}" for x in a)}) is '
                            'zero')
    if abs(norm - 1.0) > 1e-2:
        raise program_error(source, line, f'{what} ({", ".join(f"{x:g}" for x in a)}) is '
                            f'not a unit vector (length {norm:.6g})')
    return a / norm


def _spindl(params, state, on, source, line):
    """``SPINDL/[n,]RPM[,CLW|CCW]``, ``SPINDL/ON``, ``SPINDL/OFF``: the spindle state
    ``(speed rad/s or NaN, direction)`` after the record; ``CLW`` is +1 (right-handed about
    ``w``, as G-code M3), ``CCW`` -1, ``OFF``/``LOCK`` 0; without either word the running
    direction is kept, and a stopped spindle starts ``CLW``. The speed is kept until the
    next ``SPINDL/n``."""
    speed, direction = state
    words = [p.upper() for p in params]
    numbers = [p for p in params if p.upper() not in ('RPM', 'CLW', 'CCW', 'ON', 'OFF',
                                                      'LOCK', 'SFM', 'SMM')]
    if numbers:
        values = _numbers(numbers, source, line, 'SPINDL')
        if len(values) != 1 or not (0.0 <= values[0] <= 1.0e6):
            raise program_error(source, line, 'SPINDL needs one speed in [0, 1e6] rev/min')
        if 'SFM' in words or 'SMM' in words:
            raise program_error(source, line, 'SPINDL/SFM|SMM (constant surface speed) is '
                                'not supported: give the speed in RPM')
        speed = values[0] * 2.0 * np.pi / 60.0
    if not on:
        return speed, 0.0
    return speed, -1.0 if 'CCW' in words else (1.0 if 'CLW' in words or direction == 0.0
                                                else direction)


def _goto(out, line, point, axis, feed, rapid, circle, spindle, tol):
    src = out.source
    if rapid:
        out.move(point, axis, np.nan, np.nan, RAPID, spindle, line)
        return
    if feed is None:
        raise program_error(src, line, 'a feed move before any FEDRAT')
    if circle is None:
        out.move(point, axis, feed, np.nan, LINEAR, spindle, line)
        return
    cline, centre, normal, radius = circle
    start = out.position
    for name, p in (('start', start), ('end', point)):
        d = p - centre
        r = np.linalg.norm(d - (d @ normal) * normal)
        if abs(r - radius) > max(1.27e-5, 1e-3 * radius):
            raise program_error(src, line, f'the arc {name} is {1e3 * r:.4g} mm from the '
                                f'axis of the CIRCLE on line {cline}, whose radius is '
                                f'{1e3 * radius:.4g} mm')
    try:
        pts, _ = arc_samples(start, point, centre, normal, True, 1, tol, max_pieces=out.room)
    except ValueError as exc:
        raise program_error(src, line, str(exc)) from None
    # the tool axis turns linearly (normalised) from the start's to the end's over the arc
    frac = np.arange(1, len(pts) + 1) / len(pts)
    axes = out.axis + frac[:, None] * (axis - out.axis)
    norms = np.linalg.norm(axes, axis=1)
    if np.any(norms < 1e-6):
        raise program_error(src, line, 'the tool axis reverses along the arc')
    out.moves(pts, axes / norms[:, None], feed, np.nan, ARC, spindle, line)
