"""Offline use of recorded sessions: ``lap-planner replay BAG`` and ``lap-planner report BAG``.

Replay republishes the recorded outputs with their original timing and QoS, so controllers
can be tested without the planner; report makes the plan's plots from a bag alone.

Bags are read defensively: a regular file of at most ``MAX_BAG_BYTES``, records of at most
``MAX_RECORD_BYTES``, chunks of at most ``MAX_CHUNK_BYTES`` once decompressed (checked
before decompressing, CRC-checked after), at most ``MAX_MESSAGES`` messages. A truncated or
damaged file (a killed writer, a full disk) is read up to its last complete chunk and said to
be truncated. No module is ever imported by a name taken from a file: replay builds messages
only from an allow-list of ROS message packages, after checking that the bag's schema text
is this installation's definition; report decodes from the bag's own schema text
(``mcap-ros2-support``).
"""
import argparse
import importlib
import io
import json
import math
import os
import re
import stat
import struct
import sys
import time
import zlib
from dataclasses import dataclass, field

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema

from ..errors import ConfigError
from ..inputs import parse_yaml
from .recording import CLOSED_METADATA, MAX_BAG_BYTES

MAX_RECORD_BYTES = 64 * 2**20     # one MCAP record (a chunk, a message)
MAX_CHUNK_BYTES = 64 * 2**20      # one chunk, decompressed
MAX_SCHEMA_BYTES = 1 * 2**20      # one message definition
MAX_MESSAGES = 1_000_000
MAGIC = b'\x89MCAP0\r\n'

OUTPUTS = ('joint_trajectory', 'phi_trajectory', 'platform_trajectory', 'feedforward', 'result',
           'status')
# The only packages replay builds messages from: common_interfaces, what the node records.
MESSAGE_MODULES = {pkg: f'{pkg}.msg' for pkg in (
    'std_msgs', 'nav_msgs', 'trajectory_msgs', 'diagnostic_msgs', 'geometry_msgs',
    'builtin_interfaces')}
_TYPE_NAME = re.compile(r'^([a-z][a-z0-9_]{0,63})/msg/([A-Z][A-Za-z0-9]{0,63})$')


class _Damaged(Exception):
    """The file stops being valid MCAP here (the reader keeps what came before)."""


@dataclass
class BagContents:
    """What could be read from one bag, and whether the file is complete."""

    path: str
    size: int
    schemas: dict = field(default_factory=dict)     # id -> mcap Schema
    channels: dict = field(default_factory=dict)    # id -> mcap Channel
    messages: list = field(default_factory=list)    # (channel_id, log_time_ns, cdr bytes)
    metadata: dict = field(default_factory=dict)    # name -> {str: str}
    chunks: int = 0
    good_bytes: int = 0      # end of the last complete record
    footer: bool = False
    problem: str = ''        # why reading stopped early ('' if it did not)

    @property
    def complete(self):
        return self.footer and not self.problem

    @property
    def closed_reason(self):
        """The reason the recorder was closed with, or None if it never was."""
        meta = self.metadata.get(CLOSED_METADATA)
        return None if meta is None else meta.get('reason', '')

    def state(self):
        """One line: complete and how it was closed, or where and why it is truncated."""
        n = f'{len(self.messages)} messages on {len(self.channels)} topics'
        if self.complete:
            reason = self.closed_reason
            return f'complete ({n}' + ('' if reason is None else
                                       f', closed: {reason or "no reason given"}') + ')'
        return (f'TRUNCATED: readable up to byte {self.good_bytes} of {self.size} '
                f'({self.chunks} complete chunks, {n} recovered); {self.problem}; '
                f'the recording was not closed (killed, or the disk was full)')

    def records(self):
        """``[(topic, type_name, cdr_bytes, log_time_ns, qos_yaml)]`` in log-time order."""
        out = []
        for cid, log_time, data in sorted(self.messages, key=lambda m: m[1]):
            ch = self.channels[cid]
            schema = self.schemas.get(ch.schema_id)
            out.append((ch.topic, schema.name if schema else '', data, log_time,
                        ch.metadata.get('offered_qos_profiles', '')))
        return out

    def last(self, name):
        """``(channel, data)`` of the last message on a topic ending in ``/name``, or None."""
        found = None
        for cid, log_time, data in self.messages:
            ch = self.channels[cid]
            if ch.topic.rsplit('/', 1)[-1] == name and (found is None or log_time >= found[0]):
                found = (log_time, ch, data)
        return None if found is None else found[1:]


def _open_bag(path):
    if not isinstance(path, (str, os.PathLike)) or str(path) in ('', '-') or '\x00' in str(path):
        raise ConfigError('bag', f'{path!r} is not a file name')
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)   # a FIFO must not block the open
    except FileNotFoundError:
        raise ConfigError('bag', f'file not found: {path}') from None
    except OSError as exc:
        raise ConfigError('bag', f'cannot open {path}: {exc.strerror or exc}') from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise ConfigError('bag', f'{path} is not a regular file')
    if info.st_size > MAX_BAG_BYTES:
        os.close(fd)
        raise ConfigError('bag', f'{path} is {info.st_size} bytes, more than the limit of '
                          f'{MAX_BAG_BYTES} bytes')
    return os.fdopen(fd, 'rb'), info.st_size


def _decompress(chunk):
    """A chunk's records, bounded before any byte is decompressed."""
    size = chunk.uncompressed_size
    if size > MAX_CHUNK_BYTES:
        raise _Damaged(f'a chunk claims {size} bytes uncompressed, more than the limit of '
                       f'{MAX_CHUNK_BYTES}')
    if chunk.compression == 'zstd':
        import zstandard
        try:
            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as r:
                data = r.read(size + 1)
        except zstandard.ZstdError as exc:
            raise _Damaged(f'a chunk does not decompress: {exc}') from None
    elif chunk.compression == 'lz4':
        import lz4.frame
        try:
            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size + 1)
        except RuntimeError as exc:
            raise _Damaged(f'a chunk does not decompress: {exc}') from None
    elif chunk.compression == '':
        data = chunk.data
    else:
        raise _Damaged(f'unknown chunk compression {chunk.compression[:40]!r}')
    if len(data) != size:
        raise _Damaged(f'a chunk holds {len(data)} bytes, not the {size} it claims')
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise _Damaged('a chunk fails its CRC check')
    return data


def _records(buf, limit, what):
    """``(opcode, payload)`` of the records in ``buf`` (bytes), each checked to fit."""
    offset = 0
    while offset < len(buf):
        if len(buf) - offset < 9:
            raise _Damaged(f'{what}: a partial record header at its end')
        opcode, length = struct.unpack_from('<BQ', buf, offset)
        if length > limit:
            raise _Damaged(f'{what}: a {length}-byte record exceeds the limit of {limit}')
        if offset + 9 + length > len(buf):
            raise _Damaged(f'{what}: a record runs past its end')
        yield opcode, buf[offset + 9:offset + 9 + length]
        offset += 9 + length


def _parse(opcode, payload):
    stream = ReadDataStream(io.BytesIO(payload))
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(payload))
    cls = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.CHUNK: Chunk,
           Opcode.METADATA: Metadata, Opcode.HEADER: Header, Opcode.FOOTER: Footer}.get(opcode)
    return None if cls is None else cls.read(stream)


def scan_bag(path):
    """Read a bag front to back (no index needed), keeping everything up to the first damage.

    Raises :class:`ConfigError` only when nothing is readable (not a file, too large, not
    MCAP); a truncated file gives its contents with ``problem`` set.
    """
    f, size = _open_bag(path)
    bag = BagContents(path=str(path), size=size)
    with f:
        head = f.read(len(MAGIC))
        if size == 0:
            raise ConfigError('bag', f'{path} is empty (0 bytes): nothing was recorded')
        if head != MAGIC:
            raise ConfigError('bag', f'{path} is not an MCAP file (it does not start with '
                              f'the MCAP magic)')
        bag.good_bytes = offset = len(MAGIC)
        first = True
        try:
            while not bag.footer:
                header = f.read(9)
                if len(header) == 0:
                    raise _Damaged('the file ends without a footer')
                if len(header) < 9:
                    raise _Damaged(f'a partial record at byte {offset}')
                opcode, length = struct.unpack('<BQ', header)
                if length > MAX_RECORD_BYTES:
                    raise _Damaged(f'a {length}-byte record at byte {offset} exceeds the '
                                   f'limit of {MAX_RECORD_BYTES}')
                if offset + 9 + length > size:
                    raise _Damaged(f'a partial record at byte {offset} ({size - offset - 9} '
                                   f'of {length} bytes)')
                payload = f.read(length)
                if first and opcode != Opcode.HEADER:
                    raise ConfigError('bag', f'{path} is not an MCAP file (no header record)')
                first = False
                _take(bag, opcode, payload, offset)
                offset += 9 + length
                bag.good_bytes = offset
            if f.read(len(MAGIC)) != MAGIC:
                raise _Damaged('the footer is not followed by the closing magic')
            bag.good_bytes = offset + len(MAGIC)
        except _Damaged as exc:
            bag.problem = str(exc)
        except (ValueError, struct.error, UnicodeDecodeError, KeyError) as exc:
            bag.problem = f'a malformed record after byte {bag.good_bytes} ({exc})'
    return bag


def _take(bag, opcode, payload, offset):
    try:
        rec = _parse(opcode, payload)
    except Exception as exc:     # noqa: BLE001 - any malformed record is damage here
        raise _Damaged(f'a malformed record at byte {offset} ({type(exc).__name__})') from None
    if isinstance(rec, Chunk):
        data = _decompress(rec)
        for inner_op, inner in _records(data, MAX_RECORD_BYTES, f'the chunk at byte {offset}'):
            if inner_op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                _take(bag, inner_op, inner, offset)
        bag.chunks += 1
    elif isinstance(rec, Schema):
        if len(rec.data) > MAX_SCHEMA_BYTES:
            raise _Damaged(f'schema {rec.name[:80]!r} is larger than {MAX_SCHEMA_BYTES} bytes')
        bag.schemas.setdefault(rec.id, rec)
    elif isinstance(rec, Channel):
        bag.channels.setdefault(rec.id, rec)
    elif isinstance(rec, Message):
        if rec.channel_id not in bag.channels:
            raise _Damaged(f'a message at byte {offset} on an undeclared channel')
        if len(bag.messages) >= MAX_MESSAGES:
            raise _Damaged(f'more than {MAX_MESSAGES} messages')
        bag.messages.append((rec.channel_id, rec.log_time, rec.data))
    elif isinstance(rec, Metadata):
        bag.metadata[rec.name] = dict(rec.metadata)
    elif isinstance(rec, Footer):
        bag.footer = True


def read_bag(path):
    """``[(topic, type_name, cdr_bytes, log_time_ns, qos_yaml)]`` in log-time order (what is
    readable; see :func:`scan_bag` for completeness)."""
    return scan_bag(path).records()


# -- replay: messages from an allow-list only ------------------------------------------------
def _definition_lines(text):
    """The field and constant lines of a message definition's top-level part."""
    top = text.split('\n' + '=' * 80 + '\n', 1)[0]
    lines = (re.sub(r'\s+', ' ', line.split('#', 1)[0]).strip() for line in top.splitlines())
    return [line for line in lines if line]


def message_class(type_name, topic='', schema_text=None):
    """The rclpy class of an allow-listed ``pkg/msg/Name``; a clear refusal otherwise.

    The package must be one of ``MESSAGE_MODULES`` (imported by that table's own names) and,
    if ``schema_text`` is given, the bag's definition must be this installation's.
    """
    where = f'channel {topic!r}: ' if topic else ''
    m = _TYPE_NAME.match(type_name or '')
    if m is None or m.group(1) not in MESSAGE_MODULES:
        raise ConfigError('bag', f'{where}message type {str(type_name)[:80]!r} is not one '
                          f'replay publishes (allowed packages: {", ".join(MESSAGE_MODULES)})')
    module = importlib.import_module(MESSAGE_MODULES[m.group(1)])
    cls = getattr(module, m.group(2), None)
    if not (isinstance(cls, type) and hasattr(cls, 'get_fields_and_field_types')):
        raise ConfigError('bag', f'{where}{type_name} is not a message of this ROS '
                          f'installation')
    if schema_text is not None:
        from .messages import message_definition
        if _definition_lines(schema_text) != _definition_lines(message_definition(type_name)):
            raise ConfigError('bag', f'{where}the recorded definition of {type_name} differs '
                              f'from this installation\'s; refusing to reinterpret it')
    return cls


def replay_messages(bag):
    """The bag's outputs as rclpy messages: ``[(topic, message, log_time_ns, qos_yaml)]``.

    Everything is checked and deserialised before anything is published."""
    from rclpy.serialization import deserialize_message
    out, classes = [], {}
    for cid, log_time, data in sorted(bag.messages, key=lambda m: m[1]):
        ch = bag.channels[cid]
        if not _is_output(ch.topic):
            continue
        if cid not in classes:
            schema = bag.schemas.get(ch.schema_id)
            if schema is None or schema.encoding != 'ros2msg' or ch.message_encoding != 'cdr':
                raise ConfigError('bag', f'channel {ch.topic!r}: not a ROS 2 CDR channel with '
                                  f'a ros2msg schema')
            classes[cid] = message_class(schema.name, ch.topic,
                                         schema.data.decode('utf-8', 'replace'))
        try:
            msg = deserialize_message(data, classes[cid])
        except Exception as exc:      # noqa: BLE001 - rclpy raises several kinds
            raise ConfigError('bag', f'channel {ch.topic!r}: a message does not deserialise '
                              f'as {classes[cid].__name__} ({type(exc).__name__})') from None
        out.append((ch.topic, msg, log_time, ch.metadata.get('offered_qos_profiles', '')))
    return out


def qos_from_yaml(text):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    try:
        prof = (parse_yaml(text[:65536], 'bag.offered_qos_profiles') or [{}])[0]
        prof = prof if isinstance(prof, dict) else {}
        depth = int(prof.get('depth', 10) or 10)
    except (ConfigError, TypeError, ValueError, KeyError, IndexError, OverflowError):
        prof, depth = {}, 10
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=min(max(depth, 1), 1000),
        reliability=(ReliabilityPolicy.BEST_EFFORT if prof.get('reliability') in (2, 'best_effort')
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL
                    if prof.get('durability') in (1, 'transient_local')
                    else DurabilityPolicy.VOLATILE))


def _is_output(topic):
    return topic.rsplit('/', 1)[-1] in OUTPUTS


def replay(bag, rate=1.0, loop=False, linger=2.0, ros_args=None):
    """Republish the bag's outputs on their recorded topics with their recorded QoS."""
    import rclpy
    contents = scan_bag(bag)
    records = replay_messages(contents)
    if not records:
        raise ConfigError('bag', f'{bag} has no recorded outputs')
    if not contents.complete:
        print(f'lap-planner: warning: {bag}: {contents.state()}', file=sys.stderr)
    rclpy.init(args=ros_args)
    node = rclpy.create_node('lap_planner_replay')
    try:
        pubs = {}
        for topic, msg, _, qos in records:
            if topic not in pubs:
                pubs[topic] = node.create_publisher(type(msg), topic, qos_from_yaml(qos))
        time.sleep(0.5)      # let subscribers match before the first message
        while True:
            start_wall, start_log = time.monotonic(), records[0][2]
            for topic, msg, log_time, _ in records:
                delay = (log_time - start_log) / 1e9 / rate - (time.monotonic() - start_wall)
                if delay > 0:
                    time.sleep(min(delay, 3600.0))
                pubs[topic].publish(msg)
            if not loop:
                break
        end = time.monotonic() + linger
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return len(records)


# -- report: decoded from the bag's own schema text, no ROS needed ---------------------------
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
    if not has_series(data):
        print('plots: none (the plan produced no trajectory)')
        return 0
    try:
        files = plot_plan(data, out)
    except OSError as exc:
        raise ConfigError('--out', f'cannot write plots to {out}: {exc.strerror or exc}') \
            from None
    except Exception as exc:     # noqa: BLE001 - a checked result should plot; never a trace
        raise ConfigError('bag.result', f'cannot be plotted ({type(exc).__name__}: '
                          f'{str(exc)[:200]})') from None
    print('plots: ' + ', '.join(files))
    return 0


def main(argv, parser_class=argparse.ArgumentParser):
    parser = parser_class(prog='lap-planner')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=parser_class)
    p = sub.add_parser('replay', help='republish a bag\'s outputs with their timing')
    p.add_argument('bag')
    p.add_argument('--rate', type=float, default=1.0)
    p.add_argument('--loop', action='store_true')
    p.add_argument('--linger', type=float, default=2.0,
                   help='seconds to stay up after the last message (latched outputs)')
    p = sub.add_parser('report', help='plots and summary from a bag alone')
    p.add_argument('bag')
    p.add_argument('--out', required=True)
    own, ros_args = _split_ros_args(argv)
    try:
        args = parser.parse_args(own)
    except SystemExit as exc:
        return 0 if exc.code in (0, None) else 2
    if args.command == 'replay':
        if not 1e-3 <= args.rate <= 1e3:
            raise ConfigError('--rate', 'must lie in [0.001, 1000]')
        if not 0.0 <= args.linger <= 3600.0:
            raise ConfigError('--linger', 'must lie in [0, 3600] s')
        n = replay(args.bag, args.rate, args.loop, args.linger, ['replay'] + ros_args)
        print(f'replayed {n} messages from {args.bag}')
        return 0
    return report(args.bag, args.out)


def _split_ros_args(argv):
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return list(argv), []


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
