"""Offline use of recorded sessions: ``lap-planner replay BAG`` and ``lap-planner report BAG``.

Replay republishes the recorded outputs with their original timing and QoS, so controllers
can be tested without the planner; report makes the plan's plots from a bag alone.
"""
import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import yaml
from mcap.reader import make_reader

from ..errors import ConfigError

OUTPUTS = ('joint_trajectory', 'phi_trajectory', 'platform_trajectory', 'result', 'status')


def read_bag(path):
    """``[(topic, type_name, cdr_bytes, log_time_ns, qos_yaml)]`` in log-time order."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError('bag', f'file not found: {path}')
    out = []
    try:
        with open(path, 'rb') as f:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(log_time_order=True):
                out.append((channel.topic, schema.name, message.data, message.log_time,
                            channel.metadata.get('offered_qos_profiles', '')))
    except Exception as exc:    # noqa: BLE001 - any corrupt file is a user error here
        raise ConfigError('bag', f'{path} is not a readable MCAP file: {exc}') from None
    return out


def message_class(type_name):
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def qos_from_yaml(text):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    try:
        prof = (yaml.safe_load(text) or [{}])[0]
    except yaml.YAMLError:
        prof = {}
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=int(prof.get('depth', 10) or 10),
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
    from rclpy.serialization import deserialize_message
    records = [r for r in read_bag(bag) if _is_output(r[0])]
    if not records:
        raise ConfigError('bag', f'{bag} has no recorded outputs')
    rclpy.init(args=ros_args)
    node = rclpy.create_node('lap_planner_replay')
    try:
        pubs = {}
        for topic, type_name, _, _, qos in records:
            if topic not in pubs:
                pubs[topic] = node.create_publisher(message_class(type_name), topic,
                                                    qos_from_yaml(qos))
        time.sleep(0.5)      # let subscribers match before the first message
        while True:
            start_wall, start_log = time.monotonic(), records[0][3]
            for topic, type_name, data, log_time, _ in records:
                delay = (log_time - start_log) / 1e9 / rate - (time.monotonic() - start_wall)
                if delay > 0:
                    time.sleep(delay)
                pubs[topic].publish(deserialize_message(data, message_class(type_name)))
            if not loop:
                break
        end = time.monotonic() + linger
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return len(records)


def bag_result(bag):
    """The plan result JSON recorded in a bag (``~/result``)."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String
    results = [r for r in read_bag(bag) if r[0].rsplit('/', 1)[-1] == 'result']
    if not results:
        raise ConfigError('bag', f'{bag} holds no plan result (the session failed before '
                          f'planning; see its status messages)')
    return json.loads(deserialize_message(results[-1][2], String).data)


def _rounded(value, digits=2):
    """A number for the report line: rounded to ``digits`` decimals; 'none' when absent."""
    if value is None:
        return 'none'
    try:
        return f'{float(value):.{digits}f}'
    except (TypeError, ValueError):
        return str(value)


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
        return int(exc.code or 0)
    if args.command == 'replay':
        if not args.rate > 0:
            raise ConfigError('--rate', 'must be positive')
        n = replay(args.bag, args.rate, args.loop, args.linger, ['replay'] + ros_args)
        print(f'replayed {n} messages from {args.bag}')
        return 0
    from ..plots import plot_plan
    data = bag_result(args.bag)
    files = plot_plan(data, args.out)
    print(f"{data['robot']} {data['problem'].upper()} ({data['method']}): "
          f"{'OK' if data['success'] else 'FAILED'}; f_min {_rounded(data['f_min'])} N, "
          f"f_const {_rounded(data['f_const'])} N, max violation "
          f"{_rounded(data['max_violation_N'], 3)} N; "
          f"error: {data['error'] or 'none'}")
    print('plots: ' + ', '.join(files))
    return 0


def _split_ros_args(argv):
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return list(argv), []


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
