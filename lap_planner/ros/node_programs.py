"""The node's part-program input (read here, taken in by ``contour_intake``) and the QoS of
the long-program outputs.

- ``~/program`` (``std_msgs/String``): a supervisor sends a part program as text, so it need
  not be on the planner's disk. The message is a small header of ``key: value`` lines, a line
  ``---``, then the program::

      format: apt            # apt | gcode (required)
      kinematics: xyz        # G-code reference kinematics (optional)
      placement: auto        # auto | identity (optional, default auto)
      ---
      UNITS/MM
      ...

  It is read (``programs.reader``), placed, given the time law (``programs.contour.
  ProgramContour``) and becomes the contour the next ``~/plan`` plans (the last
  ``~/contour`` or ``~/program`` to arrive wins, by reception time: ``contour_intake``).
- Contours longer than the ``window_threshold`` parameter (60 s), and any contour when the
  ``window`` parameter is set, are planned by ``windows.plan_program`` (``plan_workflow``)
  over ``workers`` processes on a grid of ``window_segments`` per window (shorter ones in
  one piece, on ``segments``); ``~/status`` gets a progress message per
  finished window with the estimated time left; ``~/cancel`` stops it. ``~/execute``
  publishes the plan as consecutive chunks with absolute ``header.stamp`` on
  ``~/joint_trajectory_chunks`` and ``~/phi_trajectory_chunks`` (reliable, volatile, deep
  enough for 4 h of 10 s chunks); the bag records every chunk in program time.
"""
import hashlib

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ..errors import ConfigError
from .plan_workflow import CHUNK_DEPTH

MAX_PROGRAM_BYTES = 64 << 20
HEADER_KEYS = ('format', 'kinematics', 'placement')
PLACEMENTS = ('auto', 'identity')
CHUNK_QOS = QoSProfile(depth=CHUNK_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
PROGRAM_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def parse_program_message(text):
    """``(header dict, program text)`` of a ``~/program`` message (ConfigError if bad)."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError('program', 'the message is empty')
    if len(text.encode('utf-8', 'surrogatepass')) > MAX_PROGRAM_BYTES:
        raise ConfigError('program', f'larger than {MAX_PROGRAM_BYTES >> 20} MiB')
    head, sep, body = text.partition('\n---\n')
    if not sep:
        raise ConfigError('program', "needs a header ('format: apt' or 'format: gcode'), a "
                          "line '---', then the program")
    header = {}
    for number, line in enumerate(head.splitlines(), 1):
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        key, colon, value = (part.strip() for part in line.partition(':'))
        if not colon or key not in HEADER_KEYS:
            raise ConfigError('program', f'header line {number}: expected one of '
                              f'{", ".join(HEADER_KEYS)} as "key: value", got {line[:60]!r}')
        if key in header:
            raise ConfigError('program', f'header line {number}: {key} given twice')
        header[key] = value
    if 'format' not in header:
        raise ConfigError('program.format', 'missing from the header (apt or gcode)')
    if header.get('placement', 'auto') not in PLACEMENTS:
        raise ConfigError('program.placement', f'must be one of {", ".join(PLACEMENTS)}')
    return header, body


def program_request(msg, robot, topic):
    """``(contour, identity)`` of a ``~/program`` message: read, placed for ``robot`` and
    given its time law (the input's own errors, or numpy's on absurd values, if bad); a
    program out of reach is refused on arrival, naming the line (:mod:`..programs.reach`:
    the programmed points before the time law is built, then the executed path)."""
    from ..programs.contour import job_contour
    from ..programs.job import job_from_text
    from ..programs.reach import check_program_reach, toolpath_check
    from ..programs.tooling import tooled_robot
    header, body = parse_program_message(msg.data)
    job = job_from_text(body, format=header['format'], kinematics=header.get('kinematics'),
                        placement=header.get('placement', 'auto'), source=topic)
    contour = job_contour(job, robot=robot, check=toolpath_check(robot, field='program'))
    tooled = robot if getattr(contour, 'tool', None) is None else tooled_robot(robot,
                                                                            contour.tool)
    check_program_reach(contour, tooled, field='program', points=False)
    ident = {'source': 'program', 'topic': topic, 'format': header['format'],
             'lines': body.count('\n') + 1, 'duration_s': contour.duration,
             'sha256': hashlib.sha256(msg.data.encode('utf-8', 'surrogatepass')).hexdigest()}
    return contour, ident
