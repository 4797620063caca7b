"""Execution of a plan: nothing reaches a controller unless a supervisor asked for that
plan, by its id, to start at a given time.

A successful plan becomes the node's one :class:`ExecutablePlan`; a new plan request (any
outcome) withdraws it first. ``~/execute`` names the plan id and the start; the command
messages are then made with ``header.stamp`` = the start and published once, volatile (a long
program's chunks at the start plus their program time, streamed as they fall due:
``program_stream``), and an :func:`execution_record`
(plan id, contour digest, every stamp) is published latched on ``~/execution`` so each
trajectory on a command topic can be tied to its plan by its stamp. ROS-free: the node's
``~/execute`` service (``lap_planner_interfaces/srv/Execute``) turns its request into
:func:`start_time`'s arguments with :func:`execute_arguments`.
"""
from dataclasses import dataclass

from ..errors import ConfigError
from . import messages as rm
from .program_output import program_chunks
from .program_stream import CHUNK_SECONDS, ChunkStream, chunk_messages, chunk_slots

DEFAULT_DELAY_S = 1.0         # s from ~/execute to the start when no start is given
MAX_DELAY_S = 3600.0          # s: a start further ahead is refused
MIN_LEAD_S = 0.05             # s: a start closer than this (or past) is refused
MAX_PLAN_ID = 64              # characters of a plan id (they have 22)


def start_time(now_s, start=None, delay=None):
    """The absolute start (s, the node's clock) of an execution asked for at ``now_s``:
    ``start`` (absolute) or ``delay`` (from now), at most one; neither: DEFAULT_DELAY_S."""
    if start is not None and delay is not None:
        raise ConfigError('execute', 'give start_time or delay, not both')
    if isinstance(start, bool) or isinstance(delay, bool):
        raise ConfigError('execute', 'start_time and delay are numbers of seconds')
    if start is None:
        delay = DEFAULT_DELAY_S if delay is None else delay
        if not (isinstance(delay, (int, float)) and MIN_LEAD_S <= delay <= MAX_DELAY_S):
            raise ConfigError('execute.delay', f'must be a number in [{MIN_LEAD_S}, '
                              f'{MAX_DELAY_S:.0f}] s, got {delay!r}')
        return now_s + float(delay)
    if not (isinstance(start, (int, float)) and
            now_s + MIN_LEAD_S <= start <= now_s + MAX_DELAY_S):
        raise ConfigError('execute.start_time', f'must be between {MIN_LEAD_S} s and '
                          f'{MAX_DELAY_S:.0f} s from now ({now_s:.3f} s), got {start!r}')
    return float(start)


def execute_arguments(plan_id, start_sec, start_nanosec, delay):
    """``(plan_id, start, delay)`` for :meth:`~.plan_workflow.PlanWorkflow.execute` from the
    fields of an ``Execute`` request: ``start_time`` as ``sec``/``nanosec``, zero for "not
    given", as is a zero ``delay``. A malformed field is refused, never mended."""
    if not isinstance(plan_id, str) or not 0 < len(plan_id) <= MAX_PLAN_ID:
        raise ConfigError('execute.plan_id', f'required: the plan id of a ~/plan reply (at '
                          f'most {MAX_PLAN_ID} characters), got {str(plan_id)[:40]!r}')
    if not 0 <= start_nanosec < 1_000_000_000:
        raise ConfigError('execute.start_time.nanosec', f'must be in [0, 1e9), got '
                          f'{start_nanosec}')
    start = None if start_sec == 0 and start_nanosec == 0 else start_sec + 1e-9 * start_nanosec
    return plan_id, start, (None if delay == 0.0 else float(delay))


@dataclass
class ExecutablePlan:
    """A successful plan the node may execute: its id, its contour's identity and what the
    command messages are made from. ``messages``: a one-piece plan's trajectories
    (``header.stamp`` 0 until executed); a windowed plan's chunks are made at execution
    (one chunk in memory at a time)."""
    plan_id: str
    contour_id: dict
    messages: dict
    robot: object = None
    contour: object = None
    result: object = None
    chunking: dict = None         # chunk_settings of the parameters planned with

    def commands(self, start_s):
        """A one-piece plan's ``(key, message)`` in publication order, stamped for a start
        at ``start_s``."""
        stamp = rm.to_time(start_s)
        for key, msg in self.messages.items():
            msg.header.stamp = stamp
            yield key, msg

    def stream(self, start_s):
        """A windowed plan's :class:`~.program_stream.ChunkStream` for a start at
        ``start_s``: each chunk's messages on their ``*_chunks`` keys, published when due
        (the first one second before the start)."""
        s = self.chunking
        slots = chunk_slots(self.contour.duration, CHUNK_SECONDS, s['rules'])

        def build(slot):
            msgs = chunk_messages(self.robot, self.contour, self.result, slot, start_s,
                                  s['rate'], s['form'], s['frame_id'], s['joints'])
            return {f'{key}_chunks': msg for key, msg in msgs.items()}
        return ChunkStream(slots, build, start_s)


def chunk_settings(p):
    """What a windowed plan's chunks are made with, from the parameter values ``p``."""
    return {'rate': p['output_rate'], 'frame_id': p['base_frame'],
            'form': p['trajectory_form'], 'rules': p['trajectory_replacement'],
            'joints': p['joint_names']}


def chunk_commands(robot, contour, result, settings, start_s):
    """Per chunk, in time order, its ``[(command key, message)]``: ``joint_trajectory``,
    ``phi_trajectory`` (and ``feedforward`` in the split form) on their ``*_chunks`` keys;
    ``start_s`` the absolute program start (0: program time)."""
    for msgs in program_chunks(robot, contour, result, settings['rate'], CHUNK_SECONDS,
                               start_s, settings['frame_id'], settings['form'],
                               settings['rules'], settings['joints']):
        yield [(f'{key}_chunks', msg) for key, msg in msgs.items()]


def execution_record(plan, start_s, stamps, topics):
    """What ``~/execution`` says of one execution: the plan id, its contour digest, the
    start and the stamp of every message published on each topic."""
    start = rm.to_time(start_s)
    return {'plan_id': plan.plan_id, 'contour_sha256': plan.contour_id.get('sha256', ''),
            'contour': plan.contour_id,
            'start': {'sec': start.sec, 'nanosec': start.nanosec},
            'stamps': {topics.get(key, key): [{'sec': s.sec, 'nanosec': s.nanosec}
                                              for s in values]
                       for key, values in stamps.items()}}
