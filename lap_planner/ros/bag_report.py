"""``lap-planner report BAG``: the plan's summary and plots from a bag alone, decoded from
the bag's own schema text (``mcap-ros2-support``), no ROS needed."""
import json
import math

import numpy as np

from ..errors import ConfigError
from ..inputs import parse_yaml
from .bag import BagContents, scan_bag


def _decode(bag, found, expected):
    """Decode ``found = (channel, data)`` from the bag's schema text; must be ``expected``."""
    from mcap_ros2.decoder import DecoderFactory
    channel, data = found
    schema = bag.schemas.get(channel.schema_id)
    if schema is None or schema.name != expected:
        name = None if schema is None else schema.name[:80]
        raise ConfigError('bag', f'channel {channel.topic!r} holds {name!r}, not {expected}')
    try:
        decoder = DecoderFactory().decoder_for(channel.message_encoding, schema)
        if decoder is None:
            raise ValueError(f'encoding {channel.message_encoding[:20]!r}')
        return decoder(data)
    except Exception as exc:      # noqa: BLE001 - any decoding failure is the file's fault
        raise ConfigError('bag', f'channel {channel.topic!r}: a message does not decode as '
                          f'{expected} ({type(exc).__name__})') from None


def bag_result(bag):
    """The plan result JSON recorded in a bag (``~/result``), checked for what report uses."""
    contents = bag if isinstance(bag, BagContents) else scan_bag(bag)
    found = contents.last('result')
    if found is None:
        raise ConfigError('bag', f'{contents.path} holds no plan result (' + (
            'the file is truncated' if not contents.complete else
            'the session ended before a result') + '; see its status messages)')
    text = _decode(contents, found, 'std_msgs/msg/String').data
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise ConfigError('bag.result', f'is not valid JSON ({type(exc).__name__})') from None
    return check_result(data)


_TEXT = ('robot', 'problem', 'method')
_NUMBERS = ('f_min', 'f_max', 'f_const', 'max_violation_N', 'solve_time_s', 'iterations',
            'margin')
_SERIES = ('t', 'phi', 'phi_lower', 'phi_upper', 'f', 'tau', 'tau_lower', 'tau_upper')


def check_result(data):
    """``data`` if it is a plan result report can use; ConfigError naming the field if not."""
    if not isinstance(data, dict) or not data:
        raise ConfigError('bag.result', 'is empty' if data in ({}, [], None, '') else
                          f'must be a JSON object, got {type(data).__name__}')
    for key in _TEXT:
        if not isinstance(data.get(key), str) or not data[key]:
            raise ConfigError(f'bag.result.{key}', 'missing' if key not in data else
                              'must be a non-empty string')
    if not isinstance(data.get('success'), bool):
        raise ConfigError('bag.result.success', 'missing' if 'success' not in data else
                          'must be true or false')
    for key in _NUMBERS:
        v = data.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ConfigError(f'bag.result.{key}', 'must be a number or null')
    if data.get('error') is not None and not isinstance(data['error'], str):
        raise ConfigError('bag.result.error', 'must be a string or null')
    if not has_series(data):
        return data
    arrays = {}
    for key in _SERIES + ('initial_phi', 'initial_f_max'):
        if key not in data or data[key] is None:
            if key.startswith('initial'):
                continue
            raise ConfigError(f'bag.result.{key}', 'missing (the result has a time grid)')
        try:
            arrays[key] = np.asarray(data[key], dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f'bag.result.{key}', 'must be an array of numbers') from None
    t = arrays['t']
    if t.ndim != 1 or not 2 <= len(t) <= 10**6 or not np.all(np.isfinite(t)) or \
            np.any(np.diff(t) < 0):
        raise ConfigError('bag.result.t', 'must be 2 to 1e6 finite, non-decreasing times')
    for key, a in arrays.items():
        shape = (len(t), 6) if key.startswith('tau') else (len(t),)
        if a.shape != shape:
            raise ConfigError(f'bag.result.{key}', f'has shape {a.shape}, expected {shape}')
    return data


_PROGRAM_SERIES = ('t', 'feed', 'programmed_feed', 'cutting', 'tip')
_PROGRAM_OPTIONAL = ('margin', 'f', 'line')
MAX_PROGRAM_POINTS = 10**6


def bag_program_report(bag):
    """The part program's plan report recorded in a bag (``~/program_report``), checked
    for what the program plots use; None if the bag has none (a contour, not a program)."""
    found = bag.last('program_report')
    if found is None:
        return None
    text = _decode(bag, found, 'std_msgs/msg/String').data
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise ConfigError('bag.program_report', f'is not valid JSON ({type(exc).__name__})') \
            from None
    return check_program_report(data)


def check_program_report(data):
    """``data`` if the program plots can draw it; ConfigError naming the field if not."""
    if not isinstance(data, dict):
        raise ConfigError('bag.program_report', f'must be a JSON object, got '
                          f'{type(data).__name__}')
    for key in ('cycle_time_s', 'nominal_time_s'):
        v = data.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f'bag.program_report.{key}', 'must be a finite number')
    series = data.get('series')
    if not isinstance(series, dict):
        raise ConfigError('bag.program_report.series', 'missing' if series is None else
                          'must be a JSON object')
    n = None
    for key in _PROGRAM_SERIES + _PROGRAM_OPTIONAL:
        if key not in series and key in _PROGRAM_OPTIONAL:
            continue
        try:
            a = np.asarray(series.get(key), dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f'bag.program_report.series.{key}', 'must be an array of '
                              'numbers') from None
        n = len(a) if n is None and a.ndim >= 1 else n
        shape = (n, 3) if key == 'tip' else (n,)
        if a.shape != shape or not np.all(np.isfinite(a)):
            raise ConfigError(f'bag.program_report.series.{key}',
                              f'must be {shape} finite numbers, got shape {a.shape}')
    if not 2 <= n <= MAX_PROGRAM_POINTS or np.any(np.diff(series['t']) < 0):
        raise ConfigError('bag.program_report.series.t', f'must be 2 to {MAX_PROGRAM_POINTS} '
                          'non-decreasing times')
    weak = data.get('weakest_move')
    if weak is not None and not (isinstance(weak, dict) and all(
            isinstance(weak.get(k), (int, float)) and not isinstance(weak.get(k), bool)
            for k in ('line', 'margin', 'start_s'))):
        raise ConfigError('bag.program_report.weakest_move', 'must have numbers line, '
                          'margin and start_s')
    return data


def has_series(data):
    """Whether a result holds a trajectory to plot (a plan that failed before one has only
    its time grid and phi band)."""
    return data.get('t') is not None and data.get('phi') is not None


def _num(value, unit='', fmt='.2f'):
    if value is None or not math.isfinite(value):
        return 'n/a' if value is None else str(value)
    return f'{value:{fmt}}' + (f' {unit}' if unit else '')


def result_line(data):
    """The one-line summary of a result, numbers rounded."""
    return (f"{data['robot']} {data['problem'].upper()} ({data['method']}): "
            f"{'OK' if data['success'] else 'FAILED'}; f_min {_num(data.get('f_min'), 'N')}, "
            f"f_const {_num(data.get('f_const'), 'N')}, max violation "
            f"{_num(data.get('max_violation_N'), 'N', '.3g')}, "
            f"{data.get('iterations', 'n/a')} iterations; error: {data.get('error') or 'none'}")


def report(path, out):
    """Print a bag's report and write its plots; returns the exit status (0 or 2).

    A bag without a usable result gets a partial report (what the file holds, the last
    status) and a ConfigError saying what is missing."""
    from ..plots import plot_plan
    bag = scan_bag(path)
    print(f'bag {path}: {bag.state()}')
    request = bag.last('request')
    if request is not None:
        try:
            req = parse_yaml(_decode(bag, request, 'std_msgs/msg/String').data[:2**20],
                             'bag.request')
            req = req if isinstance(req, dict) else {}
        except ConfigError:
            req = {}
        robot = req.get('robot_config', '?')
        robot = robot.get('name', '?') if isinstance(robot, dict) else robot
        print(f"request: plan {str(req.get('plan_id', '?'))[:80]}, robot {str(robot)[:200]}")
    try:
        data = bag_result(bag)
    except ConfigError:
        status = bag.last('status')
        if status is not None:
            try:
                st = _decode(bag, status, 'diagnostic_msgs/msg/DiagnosticArray').status
                print(f'last status: {st[0].message[:300]!r}' if st else 'last status: empty')
            except ConfigError as exc:
                print(f'last status: unreadable ({exc})')
        raise
    print(result_line(data))
    program = bag_program_report(bag)
    if program is not None:
        data['program'] = program
        print(f"program: {str(program.get('source', '?'))[:200]}, cycle "
              f"{program['cycle_time_s']:.2f} s (nominal {program['nominal_time_s']:.2f} s)")
    if not has_series(data) and program is None:
        print('plots: none (the plan produced no trajectory)')
        return 0
    try:
        if has_series(data):
            files = plot_plan(data, out)
        else:               # a program plan that failed before a trajectory: its time law
            from ..program_plots import plot_program
            files = plot_program({k: v for k, v in data.items() if k not in _SERIES}, out)
    except OSError as exc:
        raise ConfigError('--out', f'cannot write plots to {out}: {exc.strerror or exc}') \
            from None
    except Exception as exc:     # noqa: BLE001 - a checked result should plot; never a trace
        raise ConfigError('bag.result', f'cannot be plotted ({type(exc).__name__}: '
                          f'{str(exc)[:200]})') from None
    print('plots: ' + ', '.join(files))
    return 0
