"""The node plans P3 through its generated ``problem``/``force`` parameters over DDS and
commands the program as P3 timed it (real node process, real DDS)."""
import json

import pytest

from support.node import NodeProcess, Supervisor
from support.paths import ROOT

from lap_planner.contours.loading import load_contour
from lap_planner.robots import load_robot

pytestmark = [pytest.mark.dds, pytest.mark.slow]


def _seconds(duration):
    return duration.sec + 1e-9 * duration.nanosec


def test_the_node_plans_p3_and_commands_the_timed_program(tmp_path):
    job = ROOT / 'config' / 'jobs' / 'corners_fast.yaml'
    robot = load_robot(str(ROOT / 'config' / 'stewart.yaml'))
    time_law = load_contour(str(job), robot=robot).duration
    node = NodeProcess(tmp_path, problem='p3', force=200.0, segments=100,
                       contour='jobs/corners_fast.yaml')
    sup = Supervisor(node.domain)
    try:
        assert sup.ready(), 'planner did not come up'
        ok, report = sup.plan(timeout=300)
        assert ok, report['error']
        assert sup.wait_for(lambda: sup.received['result'], 30)
        result = json.loads(sup.received['result'][-1].data)
        assert result['success'] and result['problem'] == 'p3'
        cycle = result['cycle_time_s']
        assert cycle < time_law
        executed, record = sup.execute(report['plan_id'])
        assert executed, record
        assert sup.wait_for(lambda: sup.received['joint'], 30)
        # the commanded trajectory runs the P3 cycle, not the time law's
        traj = sup.received['joint'][-1]
        assert _seconds(traj.points[-1].time_from_start) == pytest.approx(cycle, abs=2e-3)
    finally:
        sup.close()
        rc, _ = node.stop()
    assert rc == 0
