"""The node's plan workflow in this process, without DDS: a real robot, a contour made from a
Path message as the node makes it, real plans and real bags; outputs collected by the
workflow's in-process :class:`PlanOutputs`."""
import logging
import threading
from pathlib import Path

import pytest
from visualization_msgs.msg import Marker

from support.paths import CONFIG, ROBOT_FILES

from lap_planner.errors import ConfigError
from lap_planner.optimizer import PlanOptions
from lap_planner.ros import messages as rm
from lap_planner.ros.bag import scan_bag
from lap_planner.ros.parameters import load_robot_file, node_parameters
from lap_planner.ros.plan_inputs import PlanRequest
from lap_planner.ros.plan_outputs import PlanOutputs
from lap_planner.ros.plan_workflow import ERROR, OK, PlanWorkflow

TOPICS = {k: f'/lap_planner/{k}' for k in (
    'joint_trajectory', 'phi_trajectory', 'platform_trajectory', 'feedforward', 'result',
    'status', 'contour', 'program', 'request', 'program_report', 'cutting',
    'joint_trajectory_chunks', 'phi_trajectory_chunks', 'feedforward_chunks', 'execution',
    'markers', 'platform_path')}


def _circle_path():
    import numpy as np
    t = np.linspace(0.0, 4.0, 41)
    s = np.sin(0.5 * np.pi * t / 4.0) ** 2 * 2 * np.pi
    pos = np.c_[0.03 * np.cos(s), 0.03 * np.sin(s), 0.25 + 0 * t]
    return rm.contour_to_path(t, pos, np.tile([0.0, 0.0, 1.0], (len(t), 1)), start=10.0)


@pytest.fixture(scope='module')
def hexaglide():
    return load_robot_file(str(ROBOT_FILES['hexaglide']), [CONFIG])


class Statuses(list):
    def __call__(self, what, level, message, values):
        self.append((what, level, message, dict(values)))


def _request(robot, tmp_path, record=True, **overrides):
    msg = _circle_path()
    p = {name: default for name, (default, _) in node_parameters().items()}
    p.update(segments=40, record=record, bag_dir=str(tmp_path))
    p.update(overrides)
    try:
        options = PlanOptions(problem=p['problem'], segments=p['segments'],
                              force=p.get('force_option'))
    except ConfigError as exc:
        options = exc
    ident = rm.contour_identity(msg, TOPICS['contour'])
    return PlanRequest(robot, rm.path_to_contour(msg), msg, ident, p, options,
                       Path(tmp_path), TOPICS)


def _workflow():
    outputs, statuses = PlanOutputs(), Statuses()
    return PlanWorkflow(outputs, statuses, logging.getLogger('test_plan_workflow')), \
        outputs, statuses


@pytest.mark.slow
def test_a_plan_is_recorded_published_and_reported(hexaglide, tmp_path):
    flow, outputs, statuses = _workflow()
    request = _request(hexaglide, tmp_path)
    report = flow.request(lambda: request)
    assert report['success'], report
    assert report['contour']['sha256'] == rm.path_digest(request.contour_msg)
    keys = [k for k, _ in outputs.published]
    assert keys == ['markers', 'platform_path', 'result']    # commands only on execute
    result = outputs.published[-1][1]
    assert report['plan_id'] in result.data
    bag = scan_bag(report['bag'])
    assert bag.complete and bag.closed_reason == 'completed'
    topics = [r[0] for r in bag.records()]
    for key in ('contour', 'request', 'joint_trajectory', 'result'):
        assert TOPICS[key] in topics, key
    events = [(w, lvl) for w, lvl, _, _ in statuses]
    assert events[0] == ('plan', OK) and events[-1] == ('plan', OK)
    assert ('progress', OK) in events
    assert 'succeeded' in statuses[-1][2]
    assert not flow.running and flow.recorder is None


def test_joint_names_base_frame_and_the_plans_view(hexaglide, tmp_path):
    """The trajectories carry the joint_names and base_frame parameters; the plan's markers
    and platform poses are published (latched) and recorded in the base frame."""
    flow, outputs, _ = _workflow()
    names = [f'slider_{i}' for i in range(1, 7)]
    report = flow.request(lambda: _request(hexaglide, tmp_path, joint_names=names,
                                           base_frame='cell_base'))
    assert report['success'], report
    assert flow.execute(report['plan_id'], delay=1.0)['success']
    out = dict(outputs.published)
    assert out['joint_trajectory'].joint_names == names
    assert out['platform_trajectory'].header.frame_id == 'cell_base'
    markers = out['markers'].markers
    assert markers[0].action == Marker.DELETEALL and len(markers) > 3
    assert {m.header.frame_id for m in markers} == {'cell_base'}
    assert any(report['plan_id'] in m.text for m in markers)
    assert out['platform_path'].header.frame_id == 'cell_base'
    assert len(out['platform_path'].poses) > 2
    recorded = {r[0] for r in scan_bag(report['bag']).records()}
    assert {TOPICS['markers'], TOPICS['platform_path']} <= recorded


def test_over_the_memory_budget_is_refused_before_anything_is_recorded(hexaglide, tmp_path):
    flow, outputs, statuses = _workflow()
    report = flow.request(lambda: _request(hexaglide, tmp_path, memory_budget_mb=256,
                                           segments=4000))
    assert not report['success'] and 'memory_budget_mb' in report['error']
    assert report['bag'] is None and not list(tmp_path.iterdir())
    assert [k for k, _ in outputs.published] == ['markers', 'platform_path', 'result']
    assert statuses[-1][:2] == ('plan', ERROR) and 'refused' in statuses[-1][2]


def test_bad_options_are_refused_naming_the_field(hexaglide, tmp_path):
    flow, outputs, statuses = _workflow()
    report = flow.request(lambda: _request(hexaglide, tmp_path, segments=1))
    assert not report['success'] and 'segments' in report['error']
    assert [k for k, _ in outputs.published] == ['markers', 'platform_path', 'result']


@pytest.mark.slow
def test_a_failed_plan_publishes_its_result_but_no_trajectory(hexaglide, tmp_path):
    flow, outputs, statuses = _workflow()
    report = flow.request(lambda: _request(hexaglide, tmp_path, problem='margin',
                                           force_option=5000.0))
    assert not report['success'] and report['error']
    assert report['explanation']['actuator'] in range(1, 7)
    assert [k for k, _ in outputs.published] == ['markers', 'platform_path', 'result']
    assert [m.action for m in outputs.published[0][1].markers] == [Marker.DELETEALL]
    assert statuses[-1][:2] == ('plan', ERROR)


@pytest.mark.slow
def test_busy_while_a_plan_runs_and_cancel_stops_it(hexaglide, tmp_path):
    flow, outputs, _ = _workflow()
    started, reports = threading.Event(), []
    flow.progress_listeners.append(lambda event: started.set())
    worker = threading.Thread(target=lambda: reports.append(flow.request(
        lambda: _request(hexaglide, tmp_path, segments=400))))
    worker.start()
    assert started.wait(120)
    assert flow.running
    busy = flow.request(lambda: _request(hexaglide, tmp_path))
    assert busy['busy'] and not busy['success']
    assert flow.cancel('cancelled by the test')
    worker.join(120)
    assert reports and reports[0]['cancelled'] and 'cancelled by the test' in \
        reports[0]['error']
    assert scan_bag(reports[0]['bag']).closed_reason == 'cancelled'
    assert [k for k, _ in outputs.published] == ['markers', 'platform_path', 'result']
    flow.shutting_down.set()
    late = flow.request(lambda: _request(hexaglide, tmp_path))
    assert late['cancelled'] and 'shutting down' in late['error']


def test_an_error_taking_the_request_is_an_answer_not_a_crash(hexaglide, tmp_path):
    flow, _, _ = _workflow()

    def broken():
        raise RuntimeError('no request today')
    report = flow.request(broken)
    assert not report['success'] and 'internal error: RuntimeError' in report['error']
    assert not flow.running


def test_only_the_executable_plan_executes_and_only_when_asked(hexaglide, tmp_path):
    from lap_planner.ros.execution import start_time
    clock = [1000.0]
    outputs, statuses = PlanOutputs(now_s=lambda: clock[0]), Statuses()
    flow = PlanWorkflow(outputs, statuses, logging.getLogger('test_plan_workflow'))
    first = flow.request(lambda: _request(hexaglide, tmp_path))
    assert first['success'] and first['executable']
    assert [k for k, _ in outputs.published] == ['markers', 'platform_path', 'result']
    refused = flow.execute('20000101T000000000000Z')
    assert not refused['success'] and 'not the executable plan' in refused['error']
    done = flow.execute(first['plan_id'], delay=2.5, topics=TOPICS)
    assert done['success'] and done['plan_id'] == first['plan_id']
    assert done['contour_sha256'] == first['contour']['sha256']
    assert done['start'] == {'sec': 1002, 'nanosec': 500000000}
    keys = [k for k, _ in outputs.published]
    assert keys == ['markers', 'platform_path', 'result', 'joint_trajectory',
                    'phi_trajectory', 'platform_trajectory', 'execution']
    for _, msg in outputs.published[3:6]:
        assert rm.stamp_seconds(msg.header.stamp) == 1002.5 and msg.header.frame_id == 'base'
    assert done['stamps'][TOPICS['joint_trajectory']] == [done['start']]
    # a failed plan withdraws the executable one: an older plan never looks current
    failed = flow.request(lambda: _request(hexaglide, tmp_path, problem='margin',
                                           force_option=5000.0))
    assert not failed['success'] and not failed['executable']
    assert not flow.execute(first['plan_id'])['success']
    assert not flow.execute(failed['plan_id'])['success']
    assert f'"plan_id": "{failed["plan_id"]}"' in outputs.published[-1][1].data
    # so does a refused one, and the refusal is the latest ~/result
    ok = flow.request(lambda: _request(hexaglide, tmp_path))
    refused = flow.request(lambda: _request(hexaglide, tmp_path, memory_budget_mb=256,
                                            segments=4000))
    assert ok['success'] and not refused['success']
    assert not flow.execute(ok['plan_id'])['success']
    assert f'"plan_id": "{refused["plan_id"]}"' in outputs.published[-1][1].data
    assert '"executable": false' in outputs.published[-1][1].data
    with pytest.raises(ConfigError, match='delay'):
        start_time(0.0, delay=0.0)
    with pytest.raises(ConfigError, match='start_time'):
        start_time(100.0, start=99.0)
    with pytest.raises(ConfigError, match='not both'):
        start_time(100.0, start=101.0, delay=1.0)
    assert start_time(100.0, start=101.0) == 101.0


def test_a_cancelled_plan_is_an_answer_not_an_error_status(hexaglide, tmp_path):
    flow, outputs, statuses = _workflow()
    flow.progress_listeners.append(lambda event: flow.cancel('cancelled by the operator'))
    report = flow.request(lambda: _request(hexaglide, tmp_path, segments=200))
    assert report['cancelled'] and not report['success']
    what, level, message, _ = statuses[-1]
    assert (what, level) == ('plan', OK) and 'cancelled by the operator' in message


def test_kept_problems_make_room_for_a_plan_within_the_memory_budget(hexaglide, tmp_path):
    """The problems the pool keeps from earlier plans count against memory_budget_mb: a plan
    starts only after the pool has shrunk to what its budget leaves (else a node's memory
    grew with every plan size it had seen)."""
    import math
    from lap_planner.optimizer.pool import POOL
    from lap_planner.ros.plan_workflow import plan_memory_mb
    flow, _, _ = _workflow()
    assert flow.request(lambda: _request(hexaglide, tmp_path, record=False,
                                         segments=150))['success']
    kept = POOL.nbytes()
    assert kept > 2 ** 21
    small = _request(hexaglide, tmp_path, record=False)
    need = plan_memory_mb(small.contour, small.options)
    room = 0.5                                      # MB left for kept problems
    seen = []
    flow.progress_listeners.append(lambda event: seen.append(POOL.nbytes()))
    report = flow.request(lambda: _request(hexaglide, tmp_path, record=False,
                                           memory_budget_mb=math.ceil(need) + room))
    assert report['success'], report
    assert seen and seen[0] <= (math.ceil(need) + room - need) * 2 ** 20 < kept
