"""RS274/NGC G-code as CAM posts write it for LinuxCNC-class controllers -> :class:`Toolpath`.

A small reader of its own (see docs/programs.md for why no package parser): one block per
line, ``( )`` and ``;`` comments, spaces ignored, words ``letter + number``. Supported:
``G0 G1 G2 G3`` (arcs by ``I J K`` or ``R``, full circles, helices, ``P`` turns) in planes
``G17 G18 G19``, ``G20 G21``, ``G90 G91``, ``G90.1 G91.1`` (arc centre mode), ``G93 G94``,
``F``, ``N``, ``M3 M4 M5`` (spindle: cutting or not), ``M2 M30`` (end); harmless modal codes
(``G40 G49 G43 G54..G59 G61 G64 G80 G98 G99``, ``S``, ``T``, ``M6``, coolant ...) are
ignored with a note. Rotary words ``A B C`` are read through the reference kinematics
(:mod:`.rotary`). Everything else -- expressions, ``#`` parameters, ``O`` words, canned
cycles, cutter compensation, ``G92`` offsets, ``G53`` -- is refused with the line number.

Order inside a block follows RS274/NGC: feed mode, F, spindle, plane, units, distance mode,
then motion; F is taken in the units in force when the move executes.
"""
import re

import numpy as np

from ..errors import ConfigError
from . import rotary
from ._builder import (ARC, CHORD_TOLERANCE, LINEAR, RAPID, ROTARY_STEP_DEG,
                       ToolpathBuilder, arc_samples, program_error)

INCH, MM = 0.0254, 0.001
_NUMBER = r'[+-]?(?:\d+\.?\d*|\.\d+)'
_WORD = re.compile(r'([A-Z])(' + _NUMBER + r')')
_LETTERS = set('GMNFSTXYZABCIJKRPQDHE')   # E: refused below with a message
_FAST_LETTERS = _LETTERS - {'E'}
_BLOCK = re.compile(r'(?:[A-Z]' + _NUMBER + r')*')
# plane code -> (u, v, normal) axis indices, u x v = normal (RS274/NGC: G18 seen from +Y)
_PLANES = {170: (0, 1, 2), 180: (2, 0, 1), 190: (1, 2, 0)}
_IGNORED_G = {
    400: 'G40 (cutter compensation off)', 490: 'G49 (tool length offset off)',
    430: 'G43 (tool length offset: X Y Z are the tool tip)',
    610: 'G61 (exact path)', 611: 'G61.1 (exact stop)',
    640: 'G64 (path blending: the time law\'s path tolerance applies)',
    800: 'G80 (cancel canned cycle)', 980: 'G98', 990: 'G99', 150: 'G15', 500: 'G50',
    691: 'G69', 940: None, 930: None, 170: None, 180: None, 190: None, 200: None, 210: None,
    900: None, 910: None, 901: None, 911: None,
}
_WORK_OFFSETS = {540, 550, 560, 570, 580, 590, 591, 592, 593}
_REFUSED_G = {
    **{c: 'canned cycles are not supported: expand them in the CAM post (linear moves)'
       for c in (730, 740, 760, 810, 820, 830, 840, 850, 860, 870, 880, 890)},
    410: 'cutter radius compensation is not supported: post the tool-centre path',
    420: 'cutter radius compensation is not supported: post the tool-centre path',
    411: 'cutter radius compensation is not supported: post the tool-centre path',
    421: 'cutter radius compensation is not supported: post the tool-centre path',
    920: 'G92 offsets are not supported: put the offset into the placement',
    921: 'G92 offsets are not supported: put the offset into the placement',
    922: 'G92 offsets are not supported: put the offset into the placement',
    923: 'G92 offsets are not supported: put the offset into the placement',
    530: 'G53 machine coordinates are not supported: replace a retract such as "G53 G0 Z0" '
         'by a G0 move in workpiece coordinates',
    280: 'G28 (go home) is not supported: replace a retract such as "G28 G91 Z0" by a G0 '
         'move in workpiece coordinates',
    300: 'G30 (go to a stored position) is not supported: program the move explicitly',
    100: 'G10 (set offsets or tool data) is not supported',
    40: 'G4 dwell is not supported by the time law: remove it',
    950: 'G95 feed per revolution is not supported: post feeds in units per minute (G94)',
    330: 'spindle-synchronised motion (G33) is not supported',
    331: 'rigid tapping (G33.1) is not supported',
    50: 'splines (G5) are not supported: post linear moves or arcs',
    51: 'splines (G5.1) are not supported: post linear moves or arcs',
    52: 'NURBS (G5.2) are not supported: post linear moves or arcs',
    70: 'lathe diameter mode (G7) is not supported', 80: 'lathe radius mode (G8)',
    160: 'polar coordinates (G16) are not supported',
    681: 'rotated coordinates (G68) are not supported: put the rotation into the placement',
    510: 'scaling (G51) is not supported',
}
_IGNORED_M = {6: 'M6 tool change', 7: 'M7 coolant', 8: 'M8 coolant', 9: 'M9 coolant off',
              0: 'M0 program pause', 1: 'M1 optional pause', 60: 'M60 pallet change pause',
              48: 'M48 overrides on', 49: 'M49 overrides off'}
_REFUSED_M = {98: 'subroutine calls (M98) are not supported: expand them in the post',
              99: 'subroutine returns (M99) are not supported: expand them in the post'}


def _code(value):
    """``G90.1`` -> 901, ``G01`` -> 10: modal codes as integers."""
    return int(round(value * 10))


def _strip_comments(raw, source, line):
    """The block without ``( )`` and ``;`` comments, uppercase, spaces removed."""
    if '(' not in raw and ')' not in raw:
        return raw.split(';', 1)[0].replace(' ', '').replace('\t', '').upper()
    out, depth = [], 0
    for ch in raw:
        if depth:
            if ch == '(':
                raise program_error(source, line, 'nested comment "(" inside "( )"')
            if ch == ')':
                depth = 0
            continue
        if ch == '(':
            depth = 1
        elif ch == ';':
            break
        elif ch == ')':
            raise program_error(source, line, 'unbalanced ")"')
        else:
            out.append(ch)
    if depth:
        raise program_error(source, line, 'comment "(" is not closed on this line')
    return ''.join(out).replace(' ', '').replace('\t', '').upper()


def _words(block, source, line):
    """``[(letter, value)]`` of a block; refuses what this reader cannot interpret."""
    if _BLOCK.fullmatch(block):
        words = _WORD.findall(block)
        if all(letter in _FAST_LETTERS for letter, _ in words):
            return [(letter, float(value)) for letter, value in words]
    return _diagnose(block, source, line)


def _diagnose(block, source, line):
    """:func:`_words` for a block that is not a plain sequence of supported words."""
    if '#' in block:
        raise program_error(source, line, '# parameters are not supported: post the '
                            'program with numeric values')
    if '[' in block or ']' in block:
        raise program_error(source, line, 'expressions [...] are not supported: post the '
                            'program with numeric values')
    words, pos = [], 0
    while pos < len(block):
        ch = block[pos]
        if ch == 'O':
            raise program_error(source, line, 'O-word subroutines and control flow are not '
                                'supported: expand them in the post')
        if ch == '/':
            raise program_error(source, line, 'block delete "/" is not supported: remove the '
                                '"/" or the block')
        if ch == '%' and block.strip('%') == '':
            return []
        m = _WORD.match(block, pos)
        if m is None:
            if ch.isalpha():
                rest = block[pos + 1:pos + 12]
                raise program_error(source, line, f'bad number after {ch}: {rest!r}')
            raise program_error(source, line, f'cannot read {block[pos:pos + 12]!r}')
        letter = m.group(1)
        if letter not in _LETTERS:
            what = ('U V W axes are not supported' if letter in 'UVW' else
                    f'word {letter} is not supported')
            raise program_error(source, line, what)
        if letter == 'E':
            raise program_error(source, line, 'E words (extruders) are not supported')
        # a number directly followed by "." or a digit was not fully matched: 1.2.3
        end = m.end()
        if end < len(block) and block[end] == '.':
            raise program_error(source, line, f'bad number after {letter}: '
                                f'{block[pos + 1:end + 6]!r}')
        if block[end:end + 1] == 'E' and re.match(r'E[+-]?\d', block[end:end + 3]):
            raise program_error(source, line, f'bad number after {letter}: '
                                f'{block[pos + 1:end + 6]!r}: neither exponents nor E words '
                                '(extruders) are RS274/NGC')
        words.append((letter, float(m.group(2))))
        pos = end
    return words


class _State:
    def __init__(self, kinematics):
        self.kinematics = kinematics
        self.unit = MM
        self.units_seen = False
        self.absolute = True
        self.arc_absolute = False          # G91.1 (LinuxCNC default): I J K from the start
        self.inverse_time = False
        self.plane = 170
        self.motion = None                 # 0, 1, 2, 3
        self.feed = None                   # raw F value, units / min
        self.spindle = False
        self.spindle_seen = False
        self.position = np.full(3, np.nan)  # tool tip, m, workpiece frame
        self.rotary = np.zeros(3)          # A, B, C, degrees
        self.work_offset = None


def read_gcode(text, source='<program>', kinematics='xyz', chord_tolerance=CHORD_TOLERANCE):
    """Read RS274/NGC text into a workpiece-frame :class:`Toolpath` (SI units).

    ``kinematics`` (:data:`.rotary.KINEMATICS`) says what the rotary words mean;
    ``chord_tolerance`` (m) bounds the distance of the sampled arcs from the true arcs.
    Every error is a :class:`ConfigError` naming ``source`` and the line.
    """
    kinematics = rotary.check_kinematics(kinematics)
    if not (np.isfinite(chord_tolerance) and chord_tolerance > 0):
        raise ConfigError('chord_tolerance', f'must be a positive length in m, got '
                          f'{chord_tolerance!r}')
    allowed_rotary = rotary.ROTARY_WORDS[kinematics]
    st = _State(kinematics)
    out = ToolpathBuilder(source)
    ended_at = None
    skipped_unknown_start = None
    for number, raw in enumerate(text.splitlines(), start=1):
        block = _strip_comments(raw, source, number)
        if not block or block.strip('%') == '':
            continue
        if ended_at is not None:
            out.note(number, 'after end', f'blocks after the program end (M2/M30 on line '
                     f'{ended_at}) ignored')
            break
        words = _words(block, source, number)
        if not words:
            continue
        seen = {}
        gcodes, mcodes = [], []
        for letter, value in words:
            if letter == 'G':
                gcodes.append(_code(value))
            elif letter == 'M':
                if value != int(value):
                    raise program_error(source, number, f'M{value:g}: M codes are integers')
                mcodes.append(int(value))
            else:
                if letter in seen:
                    raise program_error(source, number, f'word {letter} appears twice')
                seen[letter] = value
        ended = _block(st, out, number, gcodes, mcodes, seen, allowed_rotary,
                       chord_tolerance)
        if ended == 'unknown-start':
            skipped_unknown_start = skipped_unknown_start or number
        elif ended:
            ended_at = number
    if skipped_unknown_start:
        out.note(skipped_unknown_start, 'unknown start', 'moves before X, Y and Z are all '
                 'known start from an unknown position and are not part of the toolpath')
    if not st.units_seen:
        out.note(None, 'units', 'no G20/G21: millimetres assumed')
    return out.build(spindle_seen=st.spindle_seen)


def _one_of(codes, group, source, line, name):
    found = [c for c in codes if c in group]
    if len(found) > 1:
        raise program_error(source, line, f'two {name} codes in one block: '
                            + ' '.join(f'G{c / 10:g}' for c in found))
    return found[0] if found else None


def _block(st, out, line, gcodes, mcodes, words, allowed_rotary, tol):
    """Execute one block; returns True at a program end (``'unknown-start'`` for a move
    from a position not yet fully known)."""
    src = out.source
    motion = None
    if gcodes:
        _check_gcodes(st, out, line, gcodes)
        _modal(st, gcodes, src, line)
        motion = _one_of(gcodes, {0, 10, 20, 30}, src, line, 'motion')
        if motion is not None:
            st.motion = motion // 10
    if 'F' in words:
        if not words['F'] > 0:
            raise program_error(src, line, f'feed F{words["F"]:g} must be positive')
        if not st.inverse_time:      # under G93 an F counts for its own block only
            st.feed = words['F']
    for letter in ('S', 'T'):
        if letter in words:
            out.note(line, letter, f'{letter} words ignored (spindle speed / tool number '
                     'do not change the path)')
    if mcodes:
        for m in mcodes:
            if m in _REFUSED_M:
                raise program_error(src, line, f'M{m}: {_REFUSED_M[m]}')
        spindle = [m for m in mcodes if m in (3, 4, 5)]
        if len(spindle) > 1:
            raise program_error(src, line, 'two spindle codes (M3/M4/M5) in one block')
        if spindle:
            st.spindle = spindle[0] in (3, 4)
            st.spindle_seen = True
        for m in mcodes:
            if m not in (3, 4, 5, 2, 30):
                out.note(line, f'M{m}', (_IGNORED_M.get(m) or f'M{m}') + ' ignored')
    return _motion(st, out, line, gcodes, mcodes, motion, words, allowed_rotary, tol)


def _check_gcodes(st, out, line, gcodes):
    """Refuse what cannot be interpreted; note what is ignored on purpose."""
    src = out.source
    for c in gcodes:
        if c in _REFUSED_G:
            raise program_error(src, line, f'G{c / 10:g}: {_REFUSED_G[c]}')
        if c in _WORK_OFFSETS:
            if st.work_offset is not None and st.work_offset != c:
                raise program_error(src, line, f'work offset changes from '
                                    f'G{st.work_offset / 10:g} to G{c / 10:g}: one program, '
                                    'one placement -- split the program into one job per '
                                    'work offset')
            st.work_offset = c
            out.note(line, 'work offset', f'G{c / 10:g}: the work offset is the placement '
                     'of the job')
        elif c not in _IGNORED_G and c not in (0, 10, 20, 30):
            raise program_error(src, line, f'G{c / 10:g} is not supported')
        elif _IGNORED_G.get(c):
            out.note(line, f'G{c}', f'{_IGNORED_G[c]} ignored')


def _modal(st, gcodes, src, line):
    """Feed mode, plane, units, distance modes (RS274/NGC order: before the motion)."""
    mode = _one_of(gcodes, {930, 940}, src, line, 'feed mode')
    if mode is not None:
        if st.inverse_time != (mode == 930):
            st.feed = None       # a per-minute feed must be given again after G93
        st.inverse_time = mode == 930
    plane = _one_of(gcodes, set(_PLANES), src, line, 'plane')
    if plane is not None:
        st.plane = plane
    units = _one_of(gcodes, {200, 210}, src, line, 'units')
    if units is not None:
        st.unit = INCH if units == 200 else MM
        st.units_seen = True
    dist = _one_of(gcodes, {900, 910}, src, line, 'distance mode')
    if dist is not None:
        st.absolute = dist == 900
    arc_dist = _one_of(gcodes, {901, 911}, src, line, 'arc distance mode')
    if arc_dist is not None:
        st.arc_absolute = arc_dist == 901


def _motion(st, out, line, gcodes, mcodes, motion, words, allowed_rotary, tol):
    src = out.source
    if 'Q' in words and 640 not in gcodes:
        raise program_error(src, line, 'Q word without G64 (canned cycles are not supported)')
    axes_given = [k for k in 'XYZABC' if k in words]
    arc_words = [k for k in 'IJKR' if k in words]
    if ('P' in words and not (st.motion in (2, 3) and axes_given) and 640 not in gcodes
            and not any(62 <= m <= 68 for m in mcodes)):
        raise program_error(src, line, 'P word without an arc (turns), G64 or M62-M68')
    for k in axes_given:
        if k in 'ABC' and k not in allowed_rotary:
            raise program_error(src, line, f'rotary word {k} needs reference kinematics with '
                                f'{k} (the job\'s kinematics: one of '
                                f'{", ".join(n for n, w in rotary.ROTARY_WORDS.items() if k in w)}'
                                f'; now: {st.kinematics})')
    ended = any(m in (2, 30) for m in mcodes)
    if not axes_given:
        if arc_words and motion is None and st.motion not in (2, 3):
            raise program_error(src, line, 'I J K R words without an arc (G2/G3)')
        if motion in (20, 30):
            raise program_error(src, line, 'G2/G3 needs its end point (X Y Z words)')
        return ended
    if st.motion is None:
        raise program_error(src, line, 'axis words without a motion mode (G0/G1/G2/G3)')
    if arc_words and st.motion in (0, 1):
        raise program_error(src, line, f'{"".join(arc_words)} words on a straight move '
                            f'(G{st.motion})')
    # target
    target = st.position.copy()
    for i, k in enumerate('XYZ'):
        if k in words:
            value = words[k] * st.unit
            if st.absolute:
                target[i] = value
            elif np.isnan(st.position[i]):
                raise program_error(src, line, f'incremental (G91) {k} move from an unknown '
                                    f'{k} position: set it absolutely first')
            else:
                target[i] = st.position[i] + value
    rot = st.rotary.copy()
    for i, k in enumerate('ABC'):
        if k in words:
            rot[i] = words[k] if st.absolute else st.rotary[i] + words[k]
    if st.motion in (2, 3) and not np.all(np.isfinite(st.position)):
        raise program_error(src, line, 'arc from an unknown position: set X Y Z first')
    if not np.all(np.isfinite(target)):
        st.position, st.rotary = target, rot
        return 'unknown-start' if not ended else ended
    if not out.started:
        if not np.all(np.isfinite(st.position)):
            # first fully known position: the program starts here
            out.start(target, rotary.tool_axis(st.kinematics, rot))
            st.position, st.rotary = target, rot
            return ended
        out.start(st.position, rotary.tool_axis(st.kinematics, st.rotary))
    _move(st, out, line, target, rot, words, tol)
    st.position, st.rotary = target, rot
    return ended


def _move(st, out, line, target, rot, words, tol):
    src = out.source
    start = st.position
    kind = RAPID if st.motion == 0 else (LINEAR if st.motion == 1 else ARC)
    feed, block_time = np.nan, np.nan
    if st.motion != 0:
        if st.inverse_time:
            if 'F' not in words:
                raise program_error(src, line, 'inverse time (G93): every feed move needs '
                                    'its own F')
            block_time = 60.0 / words['F']
        elif st.feed is None:
            raise program_error(src, line, 'a feed move before any feed (F)')
        else:
            feed = st.feed * st.unit / 60.0
    if kind == ARC:
        u, v, n = _PLANES[st.plane]
        normal = np.eye(3)[n]
        offset_letters = 'IJK'
        if 'R' in words:
            if any(k in words for k in offset_letters):
                raise program_error(src, line, 'an arc takes R or I J K, not both')
            centre = _centre_from_radius(st, start, target, words['R'] * st.unit, u, v, src,
                                         line)
        else:
            centre = start.copy()
            given = [k for k in offset_letters if k in words]
            need = {offset_letters[u], offset_letters[v]}
            if not given or not set(given) & need:
                raise program_error(src, line, f'arc needs its centre: {"/".join(sorted(need))}'
                                    ' or R')
            stray = set(given) - need
            if stray:
                raise program_error(src, line, f'{"".join(sorted(stray))} is not in the '
                                    f'arc\'s plane (G{st.plane / 10:g})')
            for i in (u, v):
                k = offset_letters[i]
                if k in words:
                    value = words[k] * st.unit
                    centre[i] = value if st.arc_absolute else start[i] + value
            r0 = np.hypot(*(start - centre)[[u, v]])
            r1 = np.hypot(*(target - centre)[[u, v]])
            if abs(r0 - r1) > max(1.27e-5, 1e-3 * r0):
                raise program_error(src, line, f'arc end is {1e3 * abs(r0 - r1):.4g} mm off '
                                    f'the circle (radius {1e3 * r0:.4g} mm at the start, '
                                    f'{1e3 * r1:.4g} mm at the end)')
        turns = words.get('P', 1.0)
        if turns != int(turns) or turns < 1:
            raise program_error(src, line, f'P{turns:g}: arc turns must be a whole number >= 1')
        turns = int(turns)
        centre[n] = start[n]
        drot = np.max(np.abs(rot - st.rotary))
        try:
            pts, sweep = arc_samples(start, target, centre, normal, st.motion == 3,
                                     turns, tol, min_pieces=np.ceil(drot / ROTARY_STEP_DEG),
                                     max_pieces=out.room)
        except ValueError as exc:
            raise program_error(src, line, str(exc)) from None
        frac = np.arange(1, len(pts) + 1) / len(pts)
    else:
        drot = max(abs(rot[0] - st.rotary[0]), abs(rot[1] - st.rotary[1]),
                   abs(rot[2] - st.rotary[2]))
        if drot == 0.0:
            # the common straight block: one move, the tool axis unchanged
            out.move(target, out.axis, feed, block_time, kind, st.spindle, line)
            return
        pieces = max(np.ceil(drot / ROTARY_STEP_DEG - 1e-9), 1)
        if pieces > out.room:
            raise program_error(src, line, f'a rotary move of {drot:.6g} degrees needs more '
                                f'points than the limit of {out.max_points}')
        pieces = int(pieces)
        if st.motion != 0 and not st.inverse_time and np.linalg.norm(target - start) < 1e-12:
            # a pure rotary move: the feed is in degrees per minute of the joint motion
            block_time = 60.0 * np.linalg.norm(rot - st.rotary) / st.feed
            feed = np.nan
        if pieces == 1:
            out.move(target, rotary.tool_axis(st.kinematics, rot), feed, block_time, kind,
                     st.spindle, line)
            return
        frac = np.arange(1, pieces + 1) / pieces
        pts = start + frac[:, None] * (target - start)
    # rotary joints interpolate linearly with the block (as the controller does)
    angles = st.rotary + frac[:, None] * (rot - st.rotary)
    axes = rotary.tool_axis(st.kinematics, angles)
    out.moves(pts, axes, feed, block_time, kind, st.spindle, line)


def _centre_from_radius(st, start, target, radius, u, v, src, line):
    """The centre of an ``R`` arc: the short way for R > 0, the long way for R < 0."""
    p0, p1 = start[[u, v]], target[[u, v]]
    chord = p1 - p0
    d = np.hypot(*chord)
    r = abs(radius)
    if d < 1e-12:
        raise program_error(src, line, 'a full circle cannot be given by R: use I J K')
    if r == 0:
        raise program_error(src, line, 'arc radius R is zero')
    if d > 2 * r * (1 + 1e-9) + 1e-9:
        raise program_error(src, line, f'arc radius {1e3 * r:.4g} mm is less than half the '
                            f'distance to the end point ({1e3 * d / 2:.4g} mm)')
    h = np.sqrt(max(r * r - d * d / 4, 0.0))
    left = np.array([-chord[1], chord[0]]) / d
    ccw = st.motion == 3
    side = 1.0 if ccw != (radius < 0) else -1.0
    c2 = (p0 + p1) / 2 + side * h * left
    centre = start.copy()
    centre[u], centre[v] = c2
    return centre
