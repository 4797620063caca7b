"""The ROS 2 node, driven over DDS by a supervisor client, as a cell would use it.

The node runs as a separate process (``python -m lap_planner.ros.node``); this module is the CNC
supervisor. Each run uses its own ROS_DOMAIN_ID and stays on localhost.
"""
import json
import os
import random
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import CONFIG, ROBOT_FILES

DOMAIN = random.Random(os.getpid() * 7919 + int(time.time())).randrange(20, 100)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory  # noqa: E402

from lap_planner.ros import messages as rm  # noqa: E402

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
NODE = '/lap_planner'


def small_circle(radius=0.03, duration=4.0, n=41, centre=(0.0, 0.0, 0.25)):
    """Cutter-location points of a small circle around the home pose's tool tip."""
    t = np.linspace(0.0, duration, n)
    s = np.sin(0.5 * np.pi * t / duration) ** 2 * 2 * np.pi      # rest-to-rest angle
    pos = np.c_[centre[0] + radius * np.cos(s), centre[1] + radius * np.sin(s),
                centre[2] + 0 * t]
    axes = np.tile([0.0, 0.0, 1.0], (n, 1))
    return t, pos, axes


class Supervisor:
    """The test's client node, spun in a background thread."""

    def __init__(self, domain, name='supervisor'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = {'joint': [], 'phi': [], 'platform': [], 'status': []}
        n = self.node
        n.create_subscription(JointTrajectory, f'{NODE}/joint_trajectory',
                              self.received['joint'].append, LATCHED)
        n.create_subscription(JointTrajectory, f'{NODE}/phi_trajectory',
                              self.received['phi'].append, LATCHED)
        n.create_subscription(MultiDOFJointTrajectory, f'{NODE}/platform_trajectory',
                              self.received['platform'].append, LATCHED)
        n.create_subscription(DiagnosticArray, f'{NODE}/status', self.received['status'].append,
                              QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
        self.contour_pub = n.create_publisher(PathMsg, f'{NODE}/contour', LATCHED)
        self.plan_client = n.create_client(Trigger, f'{NODE}/plan')
        self.param_client = n.create_client(SetParameters, f'{NODE}/set_parameters')
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def wait(self, future, timeout=120.0):
        end = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > end:
                raise TimeoutError('no answer from the node')
            time.sleep(0.01)
        return future.result()

    def plan(self, timeout=180.0):
        resp = self.wait(self.plan_client.call_async(Trigger.Request()), timeout)
        return resp.success, json.loads(resp.message)

    def set(self, **values):
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
        return self.wait(self.param_client.call_async(req)).results

    def statuses(self, name):
        return [s for msg in self.received['status'] for s in msg.status if s.name.endswith(name)]

    def wait_for(self, predicate, timeout=30.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(0.02)
        return False

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope='module')
def bag_dir(tmp_path_factory):
    return tmp_path_factory.mktemp('bags')


@pytest.fixture(scope='module')
def node_process(bag_dir):
    """The planner as a user starts it: its own process, parameters from a params file."""
    import yaml
    params = yaml.safe_load((CONFIG / 'planner.yaml').read_text())
    params['lap_planner']['ros__parameters'].update(
        segments=40, bag_dir=str(bag_dir), robot_config=str(ROBOT_FILES['stewart']),
        contour=str(CONFIG / 'contours' / 'paper_circle.yaml'))
    params_file = bag_dir / 'planner.yaml'
    params_file.write_text(yaml.safe_dump(params))
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN))
    proc = subprocess.Popen(
        [sys.executable, '-m', 'lap_planner.ros.node', '--ros-args', '--params-file',
         str(params_file)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    yield proc
    proc.terminate()
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()


@pytest.fixture(scope='module')
def supervisor(node_process):
    sup = Supervisor(DOMAIN)
    assert sup.plan_client.wait_for_service(timeout_sec=60), 'planner did not come up'
    assert sup.param_client.wait_for_service(timeout_sec=30)
    yield sup
    sup.close()


def _publish_contour(sup, msg, expect):
    before = len(sup.statuses('contour'))
    sup.contour_pub.publish(msg)
    assert sup.wait_for(lambda: len(sup.statuses('contour')) > before)
    status = sup.statuses('contour')[-1]
    assert expect in status.message, status.message
    return status


@pytest.fixture(scope='module')
def hexaglide_plan(supervisor):
    """The supervisor switches to the Hexaglide, sends a contour and plans."""
    sup = supervisor
    result = sup.set(robot_config=str(ROBOT_FILES['hexaglide']))
    assert result[0].successful, result[0].reason
    t, pos, axes = small_circle()
    msg = rm.contour_to_path(t, pos, axes, start=1000.0)
    _publish_contour(sup, msg, 'contour accepted')
    ok, report = sup.plan()
    assert sup.wait_for(lambda: all(sup.received[k] for k in ('joint', 'phi', 'platform')))
    return ok, report, msg, sup.received['joint'][-1], sup.received['phi'][-1]


def test_switch_robot_send_contour_plan_and_receive_matching_trajectories(supervisor,
                                                                          hexaglide_plan):
    from lap_planner.optimizer import PlanOptions, plan
    from lap_planner.robots import load_robot
    sup = supervisor
    ok, report, msg, joint, phi = hexaglide_plan
    assert ok, report
    assert report['robot'] == 'hexaglide' and report['problem'] == 'p2'
    for key in ('plan_id', 'converged', 'iterations', 'f_min', 'f_max', 'f_const',
                'max_violation_N', 'solve_time_s', 'bag', 'error'):
        assert key in report
    assert joint.joint_names == [f'actuator_{i}' for i in range(1, 7)]
    times = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in joint.points]
    assert np.all(np.diff(times) > 0) and times[-1] == pytest.approx(4.0)
    assert np.allclose(joint.points[-1].velocities, 0.0)
    assert joint.header.stamp.sec == 0 and joint.header.stamp.nanosec == 0
    # the same plan made here, from the same message, gives the same feed-forward forces
    robot = load_robot(ROBOT_FILES['hexaglide'])
    contour = rm.path_to_contour(msg, 'tool_tip')
    mine = plan(robot, contour, PlanOptions(problem='p2', segments=40))
    samples = rm.trajectory_samples(robot, contour, mine, 100.0)
    effort = np.array([p.effort for p in joint.points])
    np.testing.assert_allclose(effort, samples['tau'], atol=1e-6)
    np.testing.assert_allclose([p.effort[0] for p in phi.points], samples['f'], atol=1e-6)
    assert report['f_const'] == pytest.approx(mine.f_const, abs=1e-6)
    # a controller that starts after the plan still receives it
    late = []
    sub = sup.node.create_subscription(JointTrajectory, f'{NODE}/joint_trajectory',
                                       late.append, LATCHED)
    assert sup.wait_for(lambda: late)
    assert [p.effort for p in late[0].points] == [p.effort for p in joint.points]
    sup.node.destroy_subscription(sub)


def test_bad_robot_files_are_refused_and_the_old_robot_stays(supervisor, hexaglide_plan,
                                                             tmp_path):
    sup = supervisor
    missing = sup.set(robot_config=str(tmp_path / 'missing.yaml'))[0]
    assert not missing.successful and 'file not found' in missing.reason
    bad = tmp_path / 'bad.yaml'
    bad.write_text('type: stewart\nbase_joints: [[0, 0]]\n')
    malformed = sup.set(robot_config=str(bad))[0]
    assert not malformed.successful and 'base_joints' in malformed.reason
    unknown = sup.set(problem='p9')[0]
    assert not unknown.successful and 'problem' in unknown.reason
    ok, report = sup.plan()
    assert ok and report['robot'] == 'hexaglide'


@pytest.mark.parametrize('mutate,words', [
    (lambda t, p, a: (t[::-1].copy(), p, a), 'contour.t'),
    (lambda t, p, a: (t, p + [0.0, 0.0, 1.5], a), 'outside the workspace'),
])
def test_bad_contours_are_rejected_in_status_and_the_previous_one_kept(supervisor, mutate,
                                                                       words):
    sup = supervisor
    t, pos, axes = mutate(*small_circle())
    if words == 'contour.t':
        msg = rm.contour_to_path(np.sort(t), pos, axes, start=10.0)
        msg.poses[5].header.stamp, msg.poses[6].header.stamp = (msg.poses[6].header.stamp,
                                                                msg.poses[5].header.stamp)
    else:
        msg = rm.contour_to_path(t, pos, axes, start=10.0)
    _publish_contour(sup, msg, 'contour rejected')
    assert words in sup.statuses('contour')[-1].message
    ok, report = sup.plan()
    assert ok, report


def test_zero_axis_is_rejected(supervisor):
    sup = supervisor
    msg = rm.contour_to_path(*small_circle(), start=10.0)
    msg.poses[3].pose.orientation.x = msg.poses[3].pose.orientation.y = 0.0
    msg.poses[3].pose.orientation.z = msg.poses[3].pose.orientation.w = 0.0
    _publish_contour(sup, msg, 'zero quaternion')


def test_infeasible_force_is_explained_and_the_node_keeps_serving(supervisor, bag_dir):
    from lap_planner.ros.replay import read_bag
    sup = supervisor
    assert sup.set(problem='margin', force=5000.0)[0].successful
    ok, report = sup.plan()
    assert not ok and report['error']
    assert 'explanation' in report and report['explanation']['actuator'] in range(1, 7)
    records = read_bag(report['bag'])
    from rclpy.serialization import deserialize_message
    statuses = [deserialize_message(r[2], DiagnosticArray) for r in records
                if r[0].endswith('/status')]
    assert any('failed' in s.status[0].message for s in statuses)
    assert sup.set(problem='p2', force=0.0)[0].successful
    ok, report = sup.plan()
    assert ok, report


def test_second_plan_while_one_runs_is_busy_and_cancel_stops_it(supervisor):
    sup = supervisor
    assert sup.set(segments=400)[0].successful
    first = sup.plan_client.call_async(Trigger.Request())
    time.sleep(1.0)
    busy = sup.wait(sup.plan_client.call_async(Trigger.Request()), timeout=10)
    assert not busy.success and json.loads(busy.message)['busy']
    assert sup.set(output_rate=100.0)[0].successful      # parameters still served
    cancel = sup.node.create_client(Trigger, f'{NODE}/cancel')
    assert cancel.wait_for_service(timeout_sec=10)
    sup.wait(cancel.call_async(Trigger.Request()), timeout=10)
    result = sup.wait(first, timeout=180)
    assert not result.success and 'cancel' in json.loads(result.message)['error']
    assert sup.set(segments=40)[0].successful
    ok, report = sup.plan()
    assert ok, report


def test_bags_are_read_by_rosbags_and_mcap_ros2_and_equal_what_was_published(hexaglide_plan):
    from pathlib import Path

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    _, report, _, joint, _ = hexaglide_plan
    bag = Path(report['bag'])
    with AnyReader([bag]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics[f'{NODE}/joint_trajectory'] == 'trajectory_msgs/msg/JointTrajectory'
        assert topics[f'{NODE}/contour'] == 'nav_msgs/msg/Path'
        assert topics[f'{NODE}/request'] == 'std_msgs/msg/String'
        for conn, _, raw in reader.messages():
            if conn.topic == f'{NODE}/joint_trajectory':
                msg = reader.deserialize(raw, conn.msgtype)
                np.testing.assert_array_equal([p.effort for p in msg.points],
                                              [p.effort for p in joint.points])
    seen = {}
    stamps = []
    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, message, ros_msg in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            assert 'offered_qos_profiles' in channel.metadata
            seen.setdefault(channel.topic, ros_msg)
            stamps.append(message.log_time)
    assert stamps == sorted(stamps)
    assert [list(p.effort) for p in seen[f'{NODE}/joint_trajectory'].points] == \
        [list(p.effort) for p in joint.points]
    assert 'robot_config' in seen[f'{NODE}/request'].data


def test_replay_republishes_identical_messages(hexaglide_plan):
    _, report, _, ref, _ = hexaglide_plan
    bag = report['bag']
    domain = (DOMAIN + 1) % 100 + 1
    listener = Supervisor(domain, 'controller_under_test')
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        proc = subprocess.Popen([sys.executable, '-m', 'lap_planner.cli', 'replay', bag,
                                 '--rate', '20', '--linger', '10'], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        received = listener.wait_for(lambda: listener.received['joint'], timeout=30)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        assert received and 'replayed' in out
        got = listener.received['joint'][-1]
        assert [p.effort for p in got.points] == [p.effort for p in ref.points]
        assert [p.time_from_start for p in got.points] == [p.time_from_start for p in ref.points]
    finally:
        listener.close()


def test_namespace_remapping_moves_every_interface(tmp_path):
    domain = (DOMAIN + 7) % 100 + 1
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    proc = subprocess.Popen([sys.executable, '-m', 'lap_planner.cli', 'node', '--ros-args',
                             '-r', '__ns:=/cell2', '-p', f'bag_dir:={tmp_path}'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = Supervisor(domain, 'probe')
    try:
        client = probe.node.create_client(Trigger, '/cell2/lap_planner/plan')
        assert client.wait_for_service(timeout_sec=60)
        assert probe.wait_for(lambda: '/cell2/lap_planner/joint_trajectory' in
                              dict(probe.node.get_topic_names_and_types()), timeout=30)
    finally:
        probe.close()
        proc.terminate()
        proc.wait(timeout=15)
