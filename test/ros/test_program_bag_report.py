"""``lap-planner report BAG`` draws the program plots of a part program's plan: the bag holds
the program report (``~/program_report``, a ``std_msgs/String`` of JSON) next to the
result; bags of the CLI (``plan --bag``, one piece and windowed) and of the node."""
import json
from pathlib import Path

import pytest

from support.paths import CONFIG
from support.node import NodeProcess, Supervisor
from test_program_node import _apt_program

from lap_planner.cli import main
from lap_planner.errors import ConfigError
from lap_planner.ros.bag import scan_bag
from lap_planner.ros.bag_report import bag_program_report, check_program_report

pytestmark = pytest.mark.slow

SLOT = CONFIG / 'jobs' / 'slot_3axis.yaml'
PLOTS = ('program_feed.png', 'program_phi.png', 'program_margin.png', 'program_path.png')


def _report(capsys, bag, out):
    status = main(['report', str(bag), '--out', str(out)])
    text = capsys.readouterr()
    assert status == 0, text.err
    for name in PLOTS + ('phi.png',):
        assert (out / name).stat().st_size > 10000, name
    return text.out


@pytest.mark.parametrize('grid', [('--segments', '40'), ('--window', '10', '--window-segments',
                                                         '40')], ids=['one piece', 'windowed'])
def test_cli_bag_of_a_program_plan_reports_its_program_plots(tmp_path, capsys, grid):
    status = main(['plan', '--contour', str(SLOT), *grid, '--json', '--quiet',
                   '--bag', str(tmp_path / 'bags')])
    data = json.loads(capsys.readouterr().out)
    assert status == 0 and data['success'], data.get('error')
    recorded = bag_program_report(scan_bag(data['bag']))
    # the bag's program report is the plan's own (same time law, same plan series)
    assert recorded['cycle_time_s'] == pytest.approx(data['program']['cycle_time_s'])
    for key in ('t', 'feed', 'margin', 'f'):
        assert recorded['series'][key] == pytest.approx(data['program']['series'][key])
    assert recorded['per_move']['margin_min'] == pytest.approx(
        data['program']['per_move']['margin_min'])
    out = _report(capsys, data['bag'], tmp_path / 'report')
    assert 'program: ' in out and 'cycle' in out


@pytest.mark.dds
def test_node_bag_of_a_program_plan_reports_its_program_plots(tmp_path, capsys):
    from std_msgs.msg import String
    from lap_planner.ros.node_programs import PROGRAM_QOS
    node = NodeProcess(tmp_path, problem='p2', segments=40)
    sup = Supervisor(node.domain)
    try:
        pub = sup.node.create_publisher(String, '/lap_planner/program', PROGRAM_QOS)
        assert sup.ready(), 'planner did not come up'
        assert sup.wait_for(lambda: pub.get_subscription_count() > 0, 30)
        pub.publish(String(data='format: apt\n---\n' + _apt_program(tmp_path)))
        assert sup.wait_for(lambda: any('program accepted' in s.message
                                        for s in sup.statuses('program')), 60)
        ok, report = sup.plan(timeout=300)
        assert ok, report['error']
    finally:
        sup.close()
        rc, _ = node.stop()
    assert rc == 0
    bag = Path(report['bag'])
    recorded = bag_program_report(scan_bag(bag))
    assert recorded['series']['margin'] and recorded['weakest_move']['line'] > 0
    _report(capsys, bag, tmp_path / 'report')


def test_a_bad_program_report_names_its_field():
    good = {'cycle_time_s': 1.0, 'nominal_time_s': 0.9,
            'series': {'t': [0.0, 1.0], 'feed': [0.0, 0.1], 'programmed_feed': [0.1, 0.1],
                       'cutting': [1, 0], 'tip': [[0, 0, 0], [0, 0, 1e-3]]}}
    assert check_program_report(good) is good
    bad = [([], 'bag.program_report'),
           ({**good, 'cycle_time_s': 'long'}, 'cycle_time_s'),
           ({**good, 'series': None}, 'series'),
           ({**good, 'series': {**good['series'], 'tip': [[0, 0], [0, 1]]}}, 'series.tip'),
           ({**good, 'series': {**good['series'], 'feed': [0.0, float('nan')]}}, 'series.feed'),
           ({**good, 'series': {**good['series'], 't': [1.0, 0.0]}}, 'series.t'),
           ({**good, 'series': {**good['series'], 'margin': ['x', 1]}}, 'series.margin'),
           ({**good, 'weakest_move': {'line': 'a'}}, 'weakest_move')]
    for data, field in bad:
        with pytest.raises(ConfigError, match=field):
            check_program_report(data)
