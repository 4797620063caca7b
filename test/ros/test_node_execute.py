"""Nothing executes a stale or foreign plan, over DDS: a plan's trajectories reach a
controller only when a supervisor executes that plan by its id; a late-joining controller
(transient local or volatile) gets nothing from a plan alone; a failed plan withdraws the
one before it, and the latched ``~/result`` says so."""
import json

import pytest

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from support.node import COMMAND, LATCHED, NODE, small_circle
from test_node import own_node  # noqa: F401 - fixture

from lap_planner.errors import ConfigError
from lap_planner.ros import messages as rm
from lap_planner.ros.execution import execute_arguments

pytestmark = pytest.mark.dds
DEEP_LATCHED = QoSProfile(depth=1500, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _late(sup, topic, kind, qos):
    got = []
    sup.node.create_subscription(kind, f'{NODE}/{topic}', got.append, qos)
    return got


def _latest_result(sup, plan_id):
    """A late ~/result subscriber's first message: the latched (latest) plan outcome."""
    got = _late(sup, 'result', String, LATCHED)
    assert sup.wait_for(lambda: got, 30)
    data = json.loads(got[0].data)
    assert data['plan_id'] == plan_id, (data['plan_id'], plan_id)
    return data


def test_a_late_controller_gets_no_plan_until_that_plan_is_executed(own_node):
    _, sup = own_node()
    path = rm.contour_to_path(*small_circle(), start=300.0)
    sup.contour_pub.publish(path)
    ok, report = sup.plan()
    assert ok, report
    # controllers that connect after the plan, latched or not
    latched = _late(sup, 'joint_trajectory', JointTrajectory, LATCHED)
    chunks = _late(sup, 'joint_trajectory_chunks', JointTrajectory, DEEP_LATCHED)
    volatile = _late(sup, 'joint_trajectory', JointTrajectory, COMMAND)
    # the latched result reaches a late joiner: discovery and delivery are done by then
    result = _latest_result(sup, report['plan_id'])
    assert sup.wait_for(lambda: sup.node.count_publishers(f'{NODE}/joint_trajectory'), 30)
    assert not sup.wait_for(lambda: latched or chunks or volatile, 3.0)
    assert not latched and not chunks and not volatile and not sup.received['joint']
    assert result['executable'] and result['contour']['sha256'] == rm.path_digest(path)
    # a foreign plan id is refused and publishes nothing
    refused, why = sup.execute('19990101T000000000000Z')
    assert not refused and 'not the executable plan' in why['error']
    # the plan, by its id, with a start time
    now = sup.node.get_clock().now().nanoseconds * 1e-9
    executed, record = sup.execute(report['plan_id'], start_time=now + 3.0)
    assert executed, record
    assert sup.wait_for(lambda: volatile, 30)
    traj = volatile[0]
    assert traj.header.frame_id == 'base'
    assert {'sec': traj.header.stamp.sec, 'nanosec': traj.header.stamp.nanosec} == \
        record['start']
    assert rm.stamp_seconds(traj.header.stamp) > now
    # the typed reply names the plan, its contour and the start stamp it runs
    reply = record['response']
    assert reply.plan_id == report['plan_id'] and reply.reason == ''
    assert reply.contour_digest == rm.path_digest(path)
    assert reply.start == traj.header.stamp
    # the stamp ties the trajectory to its plan and contour, on the latched ~/execution
    got = _late(sup, 'execution', String, LATCHED)
    assert sup.wait_for(lambda: got, 30)
    execution = json.loads(got[0].data)
    assert execution['plan_id'] == report['plan_id']
    assert execution['contour_sha256'] == rm.path_digest(path)
    assert record['start'] in execution['stamps'][f'{NODE}/joint_trajectory']
    assert not latched and not chunks        # nothing latched ever carries a command


def test_a_failed_plan_withdraws_the_plan_before_it(own_node):
    _, sup = own_node(robot_config='hexaglide.yaml')
    ok, first = sup.plan()
    assert ok, first
    assert sup.set(problem='margin', force=5000.0)[0].successful
    ok, failed = sup.plan()
    assert not ok and failed['error']
    result = _latest_result(sup, failed['plan_id'])
    assert not result['success'] and not result['executable']
    for plan_id in (first['plan_id'], failed['plan_id']):
        executed, why = sup.execute(plan_id)
        assert not executed and 'no executable plan' in why['error'], why
    # a refused plan too is the latest outcome, and withdraws the one before
    assert sup.set(problem='p2', force=float('nan'))[0].successful
    ok, good = sup.plan()
    assert ok, good
    assert sup.set(segments=20000)[0].successful
    ok, refused = sup.plan()
    assert not ok and 'memory_budget_mb' in refused['error']
    result = _latest_result(sup, refused['plan_id'])
    assert not result['executable'] and 'memory_budget_mb' in result['error']
    assert not sup.execute(good['plan_id'])[0]
    assert not sup.received['joint']


def test_execute_is_a_typed_service_and_refuses_malformed_requests(own_node):
    """``~/execute`` is ``lap_planner_interfaces/srv/Execute`` (no other form); a bad field is
    refused with its name, nothing is published, and the node then runs the plan."""
    _, sup = own_node()
    sup.contour_pub.publish(rm.contour_to_path(*small_circle(), start=50.0))
    ok, report = sup.plan()
    assert ok, report
    assert sup.wait_for(lambda: dict(sup.node.get_service_names_and_types()).get(
        f'{NODE}/execute'), 30)
    types = dict(sup.node.get_service_names_and_types())[f'{NODE}/execute']
    assert types == ['lap_planner_interfaces/srv/Execute'], types
    now = sup.node.get_clock().now().nanoseconds * 1e-9
    for when, field in (({'delay': -1.0}, 'execute.delay'),
                        ({'delay': float('nan')}, 'execute.delay'),
                        ({'start_time': now - 5.0}, 'execute.start_time'),
                        ({'start_time': now + 5.0, 'delay': 2.0}, 'not both')):
        accepted, why = sup.execute(report['plan_id'], **when)
        assert not accepted and field in why['error'], (when, why['error'])
        assert why['response'].plan_id == '' and why['response'].execution == ''
    accepted, why = sup.execute('')
    assert not accepted and 'execute.plan_id' in why['error']
    assert not sup.received['joint']
    accepted, record = sup.execute(report['plan_id'], delay=0.5)
    assert accepted, record
    assert sup.wait_for(lambda: sup.received['joint'], 30)


def test_execute_arguments_refuse_a_malformed_start():
    assert execute_arguments('p', 0, 0, 0.0) == ('p', None, None)
    assert execute_arguments('p', 12, 500_000_000, 0.0) == ('p', 12.5, None)
    assert execute_arguments('p', 0, 0, 2.0) == ('p', None, 2.0)
    for args, field in ((('p', 12, 1_000_000_000, 0.0), 'execute.start_time.nanosec'),
                        (('', 0, 0, 0.0), 'execute.plan_id'),
                        (('x' * 65, 0, 0, 0.0), 'execute.plan_id')):
        with pytest.raises(ConfigError, match=field.replace('.', r'\.')):
            execute_arguments(*args)


def test_the_documented_execute_example_runs_against_the_node(own_node):
    """docs/ros.md's supervisor example (identity check, ``~/execute``, timeouts and a retry)
    plans and executes on a live node."""
    import os
    import subprocess
    import sys
    from support.paths import ROOT
    proc, sup = own_node()
    text = (ROOT / 'docs' / 'ros.md').read_text()
    section = text.split('## Supervisor example (identity check, execution', 1)[1]
    example = section.split('```python\n', 1)[1].split('```', 1)[0]
    env = dict(os.environ, ROS_DOMAIN_ID=str(proc.domain))
    out = subprocess.run([sys.executable, '-c', example], env=env, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    last = out.stdout.strip().splitlines()[-1].split()
    assert last[:2] == ['starts', 'at'] and last[4] == 'plan', out.stdout[-500:]
    assert sup.wait_for(lambda: sup.received['joint'], 30)    # matched since the start
    stamp = sup.received['joint'][0].header.stamp
    assert [stamp.sec, stamp.nanosec] == [int(last[2]), int(last[3])]
