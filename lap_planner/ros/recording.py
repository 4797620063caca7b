"""Recording planning sessions to MCAP, readable by ``ros2 bag`` (rosbag2's MCAP storage),
Foxglove, ``rosbags`` and ``mcap-ros2-support``.

Profile ``ros2``; schemas ``ros2msg`` with full definitions; messages CDR-encoded by rclpy's
own serializer; each channel carries rosbag2's ``offered_qos_profiles``. A bag is opened
exclusively (never overwritten) and every message is flushed into the file's chunks as it is
written, so a session that fails still leaves a complete, readable file once closed.
"""
import re
import time
from pathlib import Path

import yaml
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from rclpy.serialization import serialize_message

from ..errors import ConfigError
from .messages import message_definition

_INF_SEC, _INF_NSEC = 2147483647, 4294967295
PLAN_ID = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$')


def qos_yaml(reliable=True, transient_local=False, depth=1):
    """rosbag2's ``offered_qos_profiles`` text for one publisher."""
    inf = {'sec': _INF_SEC, 'nsec': _INF_NSEC}
    return yaml.safe_dump([{
        'history': 1, 'depth': depth, 'reliability': 1 if reliable else 2,
        'durability': 1 if transient_local else 2, 'deadline': inf, 'lifespan': inf,
        'liveliness': 1, 'liveliness_lease_duration': inf,
        'avoid_ros_namespace_conventions': False}], sort_keys=False)


def bag_path(bag_dir, plan_id):
    """``bag_dir/<plan_id>.mcap``; ``plan_id`` may not escape ``bag_dir``."""
    if not PLAN_ID.match(plan_id) or '..' in plan_id:
        raise ConfigError('plan_id', f'{plan_id!r} is not a safe file name')
    root = Path(bag_dir).resolve()
    path = (root / f'{plan_id}.mcap').resolve()
    if path.parent != root:
        raise ConfigError('plan_id', f'{plan_id!r} escapes the bag directory')
    return path


def _type_name(msg):
    module = type(msg).__module__.split('.')
    return f'{module[0]}/{module[1]}/{type(msg).__name__}'


class BagRecorder:
    """One MCAP file of one planning session."""

    def __init__(self, bag_dir, plan_id):
        self.path = bag_path(bag_dir, plan_id)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.path, 'xb')
        except FileExistsError:
            raise ConfigError('plan_id', f'{self.path} exists; bags are never overwritten') \
                from None
        self._writer = Writer(self._file, compression=CompressionType.ZSTD, chunk_size=64 * 1024)
        self._writer.start(profile='ros2', library='lap_planner')
        self._schemas, self._channels, self._seq = {}, {}, 0
        self.closed = False

    def write(self, topic, msg, qos, stamp_ns=None):
        """Record ``msg`` on ``topic`` (``qos``: text from :func:`qos_yaml`)."""
        if self.closed:
            return
        name = _type_name(msg)
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_schema(
                name=name, encoding=SchemaEncoding.ROS2,
                data=message_definition(name).encode())
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.CDR,
                schema_id=self._schemas[name], metadata={'offered_qos_profiles': qos})
        now = time.time_ns() if stamp_ns is None else int(stamp_ns)
        self._seq += 1
        self._writer.add_message(channel_id=self._channels[topic], log_time=now,
                                 data=serialize_message(msg), publish_time=now,
                                 sequence=self._seq)

    def close(self):
        if not self.closed:
            self._writer.finish()
            self._file.close()
            self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def new_plan_id():
    """A sortable, unique-enough id: UTC time to the microsecond."""
    t = time.time()
    return time.strftime('%Y%m%dT%H%M%S', time.gmtime(t)) + f'{int((t % 1) * 1e6):06d}Z'


def request_text(robot, contour_source, options, extra=None):
    """The effective robot configuration and parameters, as YAML (``~/request``)."""
    data = {'robot_config': robot.config.source, 'contour': contour_source,
            'options': options.as_dict()}
    data.update(extra or {})
    return yaml.safe_dump(data, sort_keys=False)


def record_plan(recorder, names, robot, contour, result, rate, stamp_ns=None):
    """Record a plan's outputs (and its JSON result) on the node's topic names.

    ``names`` maps 'joint_trajectory', 'phi_trajectory', 'platform_trajectory', 'result' to
    topics. Returns the three trajectory messages (also what the node publishes).
    """
    import json

    from std_msgs.msg import String

    from . import messages as rm
    latched = qos_yaml(reliable=True, transient_local=True, depth=1)
    msgs = rm.plan_messages(robot, contour, result, rate)
    for key, msg in msgs.items():
        recorder.write(names[key], msg, latched, stamp_ns)
    from ..summary import json_safe
    recorder.write(names['result'], String(data=json.dumps(json_safe(result.to_json()))),
                   latched, stamp_ns)
    return msgs


OFFLINE_TOPICS = {k: f'/lap_planner/{k}' for k in
                  ('joint_trajectory', 'phi_trajectory', 'platform_trajectory', 'result',
                   'request', 'status', 'contour')}


def record_offline_plan(bag_dir, robot, contour, options, result, rate=100.0):
    """What ``lap-planner plan --bag`` writes: the node's recording of the same plan."""
    from std_msgs.msg import String

    from . import messages as rm
    plan_id = new_plan_id()
    with BagRecorder(bag_dir, plan_id) as bag:
        bag.write(OFFLINE_TOPICS['request'], String(data=request_text(
            robot, getattr(contour, 'source', None), options, {'plan_id': plan_id})),
            qos_yaml(transient_local=True))
        ok = result.success
        stamp = rm.to_time(time.time())
        bag.write(OFFLINE_TOPICS['status'], rm.status_message(
            'lap_planner: plan', 0 if ok else 2, 'plan succeeded' if ok else result.error,
            {k: v for k, v in result.summary().items() if k not in ('work', 'explanation')},
            stamp), qos_yaml(depth=10))
        record_plan(bag, OFFLINE_TOPICS, robot, contour, result, rate)
        return bag.path
