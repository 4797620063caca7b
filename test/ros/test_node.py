"""The ROS 2 node, driven over DDS by a supervisor client, as a cell would use it.

The node runs as a separate process (``python -m lap_planner.ros.node``); this module is the CNC
supervisor. Each node uses its own ROS_DOMAIN_ID and stays on localhost. Tests that change
parameters start their own node (:class:`NodeProcess`); the shared node is only read.
"""
import hashlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from support.node import (LATCHED, NODE, NodeProcess, Supervisor, new_domain,
                          small_circle)
from support.paths import ROBOT_FILES

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import DescribeParameters
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from lap_planner.ros import messages as rm
from lap_planner.ros.bag import bag_file

pytestmark = pytest.mark.dds


def publish_contour(sup, msg, expect, timeout=30.0):
    """Publish ``msg`` and wait for the node's verdict on it (a new contour status)."""
    before = len(sup.statuses('contour'))
    sup.contour_pub.publish(msg)
    assert sup.wait_for(lambda: len(sup.statuses('contour')) > before, timeout)
    status = sup.statuses('contour')[before]
    assert expect in status.message, status.message
    return status


def check_identity(report, msg):
    """The reply names the contour that was sent (what docs/ros.md tells supervisors)."""
    ident = report['contour']
    assert ident['source'] == 'topic' and ident['topic'] == f'{NODE}/contour'
    assert ident['sha256'] == rm.path_digest(msg)
    assert ident['stamp'] == {'sec': msg.header.stamp.sec, 'nanosec': msg.header.stamp.nanosec}
    assert ident['frame_id'] == msg.header.frame_id and ident['poses'] == len(msg.poses)


@pytest.fixture(scope='module')
def shared_dir(tmp_path_factory):
    return tmp_path_factory.mktemp('shared_node')


@pytest.fixture(scope='module')
def node_process(shared_dir):
    node = NodeProcess(shared_dir, robot_config=str(ROBOT_FILES['hexaglide']))
    yield node
    node.stop()


@pytest.fixture(scope='module')
def supervisor(node_process):
    sup = Supervisor(node_process.domain)
    try:                  # closed also when the node does not come up (a live spin thread
        assert sup.ready(), 'planner did not come up'    # at exit aborts the interpreter)
        yield sup
    finally:
        sup.close()


@pytest.fixture
def own_node(tmp_path):
    """A node of the test's own (for tests that change parameters)."""
    started = []

    def start(**params):
        node = NodeProcess(tmp_path, **params)
        sup = Supervisor(node.domain)
        started.append((node, sup))
        assert sup.ready(), 'planner did not come up'
        return node, sup
    yield start
    for node, sup in started:
        sup.close()
        node.stop()


@pytest.fixture(scope='module')
def hexaglide_plan(supervisor):
    """The supervisor sends a contour and calls ~/plan at once, without waiting for the
    node's status on the contour (the README's snippet did this and got the old one); it
    waits only for DDS's acknowledgement that the node's reader has it (without it, a Path
    still in flight at load is not seen by the drain: seen at load 9)."""
    sup = supervisor
    t, pos, axes = small_circle()
    msg = rm.contour_to_path(t, pos, axes, start=1000.0)
    sup.send_contour(msg)
    ok, report = sup.plan()
    assert ok, report
    executed, record = sup.execute(report['plan_id'])
    assert executed, record
    assert sup.wait_for(lambda: all(sup.received[k] for k in ('joint', 'phi', 'platform')))
    return ok, report, msg, sup.received['joint'][-1], sup.received['phi'][-1]


def test_a_contour_published_just_before_plan_is_the_one_planned(supervisor, hexaglide_plan):
    ok, report, msg, _, _ = hexaglide_plan
    assert ok, report
    check_identity(report, msg)
    assert report['robot']['name'] == 'hexaglide'
    assert report['robot']['sha256'] == hashlib.sha256(
        ROBOT_FILES['hexaglide'].read_bytes()).hexdigest()
    result = supervisor.result_of(report['plan_id'])
    assert result['contour'] == report['contour']
    # again, twice in a row with different contours and no pause at all
    for radius in (0.02, 0.025):
        again = rm.contour_to_path(*small_circle(radius=radius), start=2000.0 + radius)
        supervisor.send_contour(again)
        ok, report = supervisor.plan()
        assert ok, report
        check_identity(report, again)


def test_a_late_viewer_gets_the_plans_markers_and_poses(supervisor, hexaglide_plan):
    """~/markers and ~/platform_path are latched: a viewer that subscribes after a plan gets
    the latest plan's markers (DELETEALL first, its plan id in the label) and poses, in the
    base frame."""
    import json

    from nav_msgs.msg import Path as PathMsg
    from visualization_msgs.msg import Marker, MarkerArray
    from support.node import LATCHED
    ok, report, _, _, _ = hexaglide_plan
    assert ok, report
    got = {'markers': [], 'platform_path': []}
    subs = [supervisor.node.create_subscription(kind, f'{supervisor.prefix}/{key}',
                                                got[key].append, LATCHED)
            for key, kind in (('markers', MarkerArray), ('platform_path', PathMsg))]
    def latest():
        return json.loads(supervisor.received['result'][-1].data)['plan_id']
    try:      # the markers go out just before the result: wait for both of the last plan
        assert supervisor.wait_for(lambda: got['markers'] and got['platform_path'] and
                                   latest() in got['markers'][-1].markers[-1].text)
    finally:
        for sub in subs:
            supervisor.node.destroy_subscription(sub)
    markers = got['markers'][-1].markers
    assert markers[0].action == Marker.DELETEALL
    assert {m.header.frame_id for m in markers} == {'base'}
    assert markers[-1].ns == 'label' and latest() in markers[-1].text
    assert got['platform_path'][-1].header.frame_id == 'base'
    assert len(got['platform_path'][-1].poses) > 2


def test_plan_and_receive_matching_trajectories(supervisor, hexaglide_plan):
    from lap_planner.optimizer import PlanOptions, plan
    from lap_planner.robots import load_robot
    sup = supervisor
    ok, report, msg, joint, phi = hexaglide_plan
    assert ok, report
    assert report['problem'] == 'p2'
    for key in ('plan_id', 'converged', 'iterations', 'f_min', 'f_max', 'f_const',
                'max_violation_N', 'solve_time_s', 'bag', 'error'):
        assert key in report
    assert joint.joint_names == [f'actuator_{i}' for i in range(1, 7)]
    times = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in joint.points]
    assert np.all(np.diff(times) > 0) and times[-1] == pytest.approx(4.0)
    assert np.allclose(joint.points[-1].velocities, 0.0)
    assert rm.stamp_seconds(joint.header.stamp) > 0 and joint.header.frame_id == 'base'
    # the same plan made here, from the same message, gives the same feed-forward forces
    robot = load_robot(ROBOT_FILES['hexaglide'])
    contour = rm.path_to_contour(msg, 'tool_tip')
    mine = plan(robot, contour, PlanOptions(problem='p2', segments=40))
    samples = rm.trajectory_samples(robot, contour, mine, 100.0)
    effort = np.array([p.effort for p in joint.points])
    np.testing.assert_allclose(effort, samples['tau'], atol=1e-6)
    np.testing.assert_allclose([p.effort[0] for p in phi.points], samples['f'], atol=1e-6)
    assert report['f_const'] == pytest.approx(mine.f_const, abs=1e-6)


def test_bad_and_outside_files_are_refused_and_the_old_robot_stays(supervisor, shared_dir,
                                                                   hexaglide_plan):
    sup = supervisor
    missing = sup.set(robot_config=str(shared_dir / 'missing.yaml'))[0]
    assert not missing.successful and 'file not found' in missing.reason
    bad = shared_dir / 'bad.yaml'
    bad.write_text('type: stewart\nbase_joints: [[0, 0]]\n')
    malformed = sup.set(robot_config=str(bad))[0]
    assert not malformed.successful and 'base_joints' in malformed.reason
    secret = Path('/tmp') / f'lap_planner_secret_{os.getpid()}.yaml'
    secret.write_text('type: SECRET-TOKEN-4711\n')
    link = shared_dir / 'link.yaml'
    link.unlink(missing_ok=True)
    link.symlink_to(secret)
    try:
        for path in ('/etc/passwd', str(secret), str(link), str(shared_dir / '../x.yaml')):
            res = sup.set(robot_config=path)[0]
            assert not res.successful and 'outside the allowed' in res.reason, res.reason
            assert 'SECRET' not in res.reason
    finally:
        secret.unlink()
    for path in ('/etc', '/dev/shm', '', '../../tmp/escape'):
        res = sup.set(bag_dir=path)[0]
        assert not res.successful and 'bag_dir' in res.reason, (path, res.reason)
    ok, report = sup.plan()
    assert ok and report['robot']['name'] == 'hexaglide'


def test_descriptors_state_allowed_values_and_start_up_parameters_are_read_only(supervisor):
    sup = supervisor
    names = ['problem', 'method', 'contour_reference', 'trajectory_form', 'p2_search',
             'warm_up', 'config_dirs', 'bag_root', 'memory_budget_mb', 'segments']
    resp = sup.wait(sup.describe_client.call_async(DescribeParameters.Request(names=names)))
    d = {n: desc for n, desc in zip(names, resp.descriptors)}
    assert 'p1, p2, margin' in d['problem'].additional_constraints
    assert 'default, paper' in d['method'].additional_constraints
    assert 'tool_tip, platform' in d['contour_reference'].additional_constraints
    assert 'combined, split' in d['trajectory_form'].additional_constraints
    assert 'direct, bisection' in d['p2_search'].additional_constraints
    assert d['segments'].integer_range[0].to_value == 20000
    for name in ('warm_up', 'config_dirs', 'bag_root', 'memory_budget_mb'):
        assert d[name].read_only, name
        assert not sup.set(**{name: sup.get(name)[name]})[0].successful
    refused = sup.set(problem='p9')[0]
    assert not refused.successful and 'p1, p2, margin' in refused.reason
    assert not sup.set(tolerance=float('inf'))[0].successful
    assert not sup.set(max_iterations=10 ** 12)[0].successful


def test_status_summary_on_diagnostics_with_a_stable_name(supervisor):
    got = []
    sub = supervisor.node.create_subscription(DiagnosticArray, '/diagnostics', got.append, 10)
    try:
        assert supervisor.wait_for(lambda: len(got) >= 2, timeout=10)
    finally:
        supervisor.node.destroy_subscription(sub)
    names = {(s.name, s.hardware_id) for msg in got for s in msg.status}
    assert names == {(NODE, NODE)}


def test_the_supervisor_keeps_hearing_the_node_after_a_callback_error(supervisor):
    """The test harness itself: an error in one of the supervisor's callbacks ends one spin,
    not the spinning (``executor.spin`` would have stopped for good)."""
    bad, good = [], []

    def failing(msg):
        bad.append(msg)
        raise RuntimeError('a callback error of the test')
    subs = [supervisor.node.create_subscription(DiagnosticArray, '/diagnostics', cb, 10)
            for cb in (failing, good.append)]
    try:
        assert supervisor.wait_for(lambda: len(bad) >= 1, timeout=10)
        seen = len(good)
        assert supervisor.wait_for(lambda: len(good) >= seen + 2, timeout=10)
    finally:
        for sub in subs:
            supervisor.node.destroy_subscription(sub)
    assert any('a callback error of the test' in e for e in supervisor.spin_errors)


def _swap_two_times(t, p, a):
    t = t.copy()
    t[5], t[6] = t[6], t[5]
    return t, p, a


@pytest.mark.parametrize('mutate,words', [
    (lambda t, p, a: (t[::-1].copy(), p, a), 'contour.t'),      # time runs backwards
    (_swap_two_times, 'contour.t'),                              # two stamps out of order
    (lambda t, p, a: (t, p + [0.0, 0.0, 1.5], a), 'outside the workspace'),
])
def test_bad_contours_are_rejected_in_status_and_the_previous_one_kept(supervisor, mutate,
                                                                       words, hexaglide_plan):
    sup = supervisor
    t, pos, axes = mutate(*small_circle())
    msg = rm.contour_to_path(t, pos, axes, start=10.0)
    publish_contour(sup, msg, 'contour rejected')
    assert words in sup.statuses('contour')[-1].message
    ok, report = sup.plan()
    assert ok, report
    assert report['contour']['sha256'] != rm.path_digest(msg)


@pytest.mark.parametrize('component,words', [(0.0, 'zero quaternion'),
                                             (1e200, 'contour'),
                                             (float('nan'), 'not finite')])
def test_degenerate_orientations_are_rejected_and_the_node_lives(supervisor, component, words):
    sup = supervisor
    msg = rm.contour_to_path(*small_circle(), start=10.0)
    q = msg.poses[3].pose.orientation
    q.x = q.y = q.z = q.w = component
    if component == 1e200:
        q.w = 1.0
    status = publish_contour(sup, msg, 'contour')
    assert 'rejected' in status.message or 'accepted' in status.message
    assert words in status.message
    assert sup.cancel().message == 'no plan is running'


@pytest.mark.parametrize('edit,words', [
    (lambda m: setattr(m.header, 'frame_id', 'workpiece'), "frame 'workpiece'"),
    (lambda m: setattr(m.poses[2].header, 'frame_id', 'tool0'), "pose 2 is in frame 'tool0'"),
    (lambda m: setattr(m.poses[4].header.stamp, 'nanosec', 1_000_000_000), 'nanosec'),
])
def test_a_path_outside_the_base_frame_or_with_bad_stamps_is_refused(supervisor, edit, words):
    msg = rm.contour_to_path(*small_circle(), start=10.0)
    edit(msg)
    status = publish_contour(supervisor, msg, 'contour rejected')
    assert words in status.message


def test_a_path_beyond_the_limits_is_refused_before_it_is_modelled(supervisor):
    t, pos, axes = small_circle()
    long = rm.contour_to_path(t * 1e5, pos, axes)        # 4e5 s
    status = publish_contour(supervisor, long, 'contour rejected')
    assert 'more than the limit' in status.message


def test_memory_budget_and_infeasible_force_are_answered_and_the_node_keeps_serving(own_node):
    from lap_planner.ros.replay import read_bag
    from rclpy.serialization import deserialize_message
    _, sup = own_node(robot_config=str(ROBOT_FILES['hexaglide']), memory_budget_mb=256)
    # beyond the memory budget: refused before it starts, without a bag
    assert sup.set(segments=4000)[0].successful
    ok, report = sup.plan()
    assert not ok and 'memory_budget_mb' in report['error'], report
    assert report['bag'] is None               # refused before it started
    assert sup.set(segments=40, problem='margin', force=5000.0)[0].successful
    ok, report = sup.plan()
    assert not ok and report['error']
    assert 'explanation' in report and report['explanation']['actuator'] in range(1, 7)
    records = read_bag(report['bag'])
    statuses = [deserialize_message(r[2], DiagnosticArray) for r in records
                if r[0].endswith('/status')]
    assert any('failed' in s.status[0].message for s in statuses)
    assert sup.set(problem='p2', force=0.0)[0].successful
    ok, report = sup.plan()
    assert ok, report
    # P2 finds its own force: the one left set is said to be unused, not ignored silently
    assert any(n.startswith('force not used: problem p2 finds its own cutting force')
               for n in report.get('notes', [])), report


def test_second_plan_while_one_runs_is_busy_and_cancel_stops_it(own_node):
    _, sup = own_node(segments=400)
    first = sup.plan_client.call_async(Trigger.Request())
    assert sup.wait_for(lambda: sup.statuses('progress'), timeout=60)
    busy = sup.wait(sup.plan_client.call_async(Trigger.Request()), timeout=10)
    assert not busy.success and json.loads(busy.message)['busy']
    assert sup.set(output_rate=100.0)[0].successful      # parameters still served
    assert sup.cancel().success
    result = sup.wait(first, timeout=180)
    assert not result.success and 'cancel' in json.loads(result.message)['error']
    assert sup.set(segments=40)[0].successful
    ok, report = sup.plan()
    assert ok, report


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_mid_plan_answers_cancelled_closes_the_bag_and_exits_0(own_node, sig):
    from mcap.reader import make_reader
    from lap_planner.ros.replay import read_bag
    node, sup = own_node(segments=400)
    call = sup.plan_client.call_async(Trigger.Request())
    assert sup.wait_for(lambda: sup.statuses('progress'), timeout=60)
    rc, seconds = node.stop(sig)        # killed (rc -9) if still running after 15 s
    assert rc == 0, (rc, seconds, node.proc.stdout.read())
    resp = sup.wait(call, timeout=2)
    report = json.loads(resp.message)
    assert not resp.success and report['cancelled'] and 'shutting down' in report['error']
    topics = [r[0] for r in read_bag(report['bag'])]
    assert f'{NODE}/request' in topics and f'{NODE}/result' in topics
    with open(bag_file(report['bag']), 'rb') as f:       # the bag directory's MCAP file
        closed = [m.metadata for m in make_reader(f).iter_metadata()
                  if m.name == 'lap_planner.closed']
    assert closed and closed[0]['reason'] == 'shutdown'


def test_cli_and_node_give_the_same_plan_for_a_contour_with_a_force_profile(own_node, tmp_path,
                                                                            capsys):
    """Item 3: margin with the contour's force profile; the node in the split form."""
    from lap_planner import cli
    t, pos, axes = small_circle(n=31)
    force = 20.0 + 10.0 * np.sin(np.pi * t / t[-1])
    path = tmp_path / 'forced.csv'
    np.savetxt(path, np.c_[t, pos, axes, force], delimiter=',', comments='',
               header='t,x,y,z,wx,wy,wz,force')
    flags = dict(problem='margin', segments=30, force_rate=5000.0, p2_search='direct')
    _, sup = own_node(contour=str(path), trajectory_form='split', **flags)
    ok, report = sup.plan()
    assert ok, report
    assert sup.execute(report['plan_id'])[0]
    assert report['contour']['source'] == 'file' and report['contour']['sha256'] == \
        hashlib.sha256(path.read_bytes()).hexdigest()
    node_result = sup.result_of(report['plan_id'])
    argv = ['plan', '--contour', str(path), '--json', '--quiet']
    for k, v in flags.items():
        argv += [f'--{k.replace("_", "-")}', str(v)]
    assert cli.main(argv) == 0
    cli_result = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(node_result['f'], np.interp(node_result['t'], t, force),
                               atol=1e-9)       # the contour's profile, not 0 N
    for key in ('phi', 'tau', 'f', 't'):
        np.testing.assert_allclose(node_result[key], cli_result[key], atol=1e-9)
    assert report['margin'] == pytest.approx(cli_result['margin'], abs=1e-12)
    # split form: joint positions without efforts, forces on ~/feedforward, same time base
    assert sup.wait_for(lambda: sup.received['joint'] and sup.received['feedforward'])
    joint, ff = sup.received['joint'][-1], sup.received['feedforward'][-1]
    assert all(len(p.effort) == 0 and len(p.positions) == 6 for p in joint.points)
    assert all(len(p.effort) == 6 and len(p.positions) == 0 for p in ff.points)
    assert [p.time_from_start for p in ff.points] == [p.time_from_start for p in joint.points]


def test_params_file_applies_under_a_namespace(tmp_path):
    node = NodeProcess(tmp_path, extra_args=('-r', '__ns:=/cell2'), segments=48,
                       problem='p1', trajectory_form='split')
    probe = Supervisor(node.domain, 'probe', prefix='/cell2/lap_planner')
    try:
        assert probe.ready()
        got = probe.get('segments', 'problem', 'trajectory_form', 'bag_root')
        assert got == {'segments': 48, 'problem': 'p1', 'trajectory_form': 'split',
                       'bag_root': str(node.bag_root)}
        assert probe.wait_for(lambda: '/cell2/lap_planner/joint_trajectory' in
                              dict(probe.node.get_topic_names_and_types()), timeout=30)
    finally:
        probe.close()
        node.stop()


def test_bags_are_read_by_rosbags_and_mcap_ros2_and_equal_what_was_published(hexaglide_plan):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    _, report, msg, joint, _ = hexaglide_plan
    bag = Path(report['bag'])
    with AnyReader([bag]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics[f'{NODE}/joint_trajectory'] == 'trajectory_msgs/msg/JointTrajectory'
        assert topics[f'{NODE}/contour'] == 'nav_msgs/msg/Path'
        assert topics[f'{NODE}/request'] == 'std_msgs/msg/String'
        for conn, _, raw in reader.messages():
            if conn.topic == f'{NODE}/joint_trajectory':
                got = reader.deserialize(raw, conn.msgtype)
                np.testing.assert_array_equal([p.effort for p in got.points],
                                              [p.effort for p in joint.points])
    seen = {}
    stamps = []
    with open(bag_file(bag), 'rb') as f:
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
    request = yaml.safe_load(seen[f'{NODE}/request'].data)
    assert request['contour']['sha256'] == rm.path_digest(msg)
    assert request['robot']['name'] == 'hexaglide' and request['robot']['sha256']


def test_replay_republishes_identical_messages(hexaglide_plan):
    _, report, _, ref, _ = hexaglide_plan
    bag = report['bag']
    domain = new_domain()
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
