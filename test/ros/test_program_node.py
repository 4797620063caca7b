"""The node plans a part program sent by a supervisor over DDS, in windows, and streams an
executable trajectory for the whole of it on ~/execute: chunks with absolute stamps."""
import json
from pathlib import Path

import pytest

from support.node import NodeProcess, Supervisor

from lap_planner.errors import ConfigError
from lap_planner.ros import messages as rm
from lap_planner.ros.node_programs import CHUNK_QOS, PROGRAM_QOS, parse_program_message

pytestmark = pytest.mark.dds


def _apt_program(tmp_path):
    import make_program as mp     # bench/ (setup.cfg's pythonpath)
    path = tmp_path / 'part.apt'
    mp.write_apt(mp.make_program(passes=2, width=0.03), path)
    return path.read_text()


def test_program_messages_need_a_header_and_name_what_is_wrong():
    header, body = parse_program_message('format: apt\nplacement: identity\n---\nGOTO/1,2,3\n')
    assert header == {'format': 'apt', 'placement': 'identity'} and body == 'GOTO/1,2,3\n'
    for bad, field in (('GOTO/1,2,3', 'program'), ('placement: auto\n---\nX', 'format'),
                       ('format: apt\ncolour: red\n---\nX', 'program'),
                       ('format: apt\nplacement: sideways\n---\nX', 'placement'),
                       ('format: apt\nformat: gcode\n---\nX', 'program'), ('', 'program')):
        with pytest.raises(ConfigError, match=field):
            parse_program_message(bad)


def test_the_node_plans_a_program_sent_over_dds_and_publishes_chunks(tmp_path):
    from std_msgs.msg import String
    from trajectory_msgs.msg import JointTrajectory
    text = 'format: apt\nplacement: auto\n---\n' + _apt_program(tmp_path)
    node = NodeProcess(tmp_path, problem='p2', window_segments=50, window=2.5, workers=2)
    sup = Supervisor(node.domain)
    try:
        chunks = []
        sup.node.create_subscription(JointTrajectory, '/lap_planner/joint_trajectory_chunks',
                                     chunks.append, CHUNK_QOS)
        pub = sup.node.create_publisher(String, '/lap_planner/program', PROGRAM_QOS)
        assert sup.ready(), 'planner did not come up'
        assert sup.wait_for(lambda: pub.get_subscription_count() > 0, 30)
        pub.publish(String(data='format: apt\n---\nGOTO/nonsense\n'))       # refused
        assert sup.wait_for(lambda: any('program rejected' in s.message
                                        for s in sup.statuses('program')), 60)
        pub.publish(String(data=text))
        assert sup.wait_for(lambda: any('program accepted' in s.message
                                        for s in sup.statuses('program')), 60)
        ok, report = sup.plan(timeout=300)
        assert ok, report['error']
        assert not chunks                 # planned, not executed: nothing commanded
        executed, record = sup.execute(report['plan_id'], delay=2.0)
        assert executed, record
        ident = report['contour']
        assert ident['source'] == 'program' and ident['format'] == 'apt'
        duration = ident['duration_s']
        assert report['chunks'] >= 1
        assert sup.wait_for(lambda: len(chunks) == report['chunks'], 30)
        # streamed at absolute times, laid out for a controller that replaces: each chunk
        # starts inside the one before (on its points), every one ends at rest
        starts = [rm.stamp_seconds(c.header.stamp) for c in chunks]
        ends = [s + c.points[-1].time_from_start.sec
                + 1e-9 * c.points[-1].time_from_start.nanosec for s, c in zip(starts, chunks)]
        begin = record['start']['sec'] + 1e-9 * record['start']['nanosec']
        assert starts[0] == pytest.approx(begin, abs=1e-6)
        assert [{'sec': c.header.stamp.sec, 'nanosec': c.header.stamp.nanosec}
                for c in chunks] == record['stamps']['/lap_planner/joint_trajectory_chunks']
        assert ends[-1] - starts[0] == pytest.approx(duration, abs=1e-6)
        for a, b, a_start, b_start in zip(chunks[:-1], chunks[1:], starts[:-1], starts[1:]):
            assert a_start < b_start < ends[chunks.index(a)]
            k = int(round((b_start - a_start) * 100.0))       # b's first point in a
            assert list(a.points[k].positions) == list(b.points[0].positions)
        assert all(list(c.points[-1].velocities) == [0.0] * 6 for c in chunks)
        # progress per window with the time left in ~/status
        progress = [s for s in sup.statuses('progress') if 'window' in s.message]
        assert progress and any('left' in s.message for s in progress)
        # the bag holds the whole plan: every chunk and the result
        from rosbags.highlevel import AnyReader
        with AnyReader([Path(report['bag'])]) as reader:
            topics = [c.topic for c, _, _ in reader.messages()]
        assert topics.count('/lap_planner/joint_trajectory_chunks') == report['chunks']
        result = json.loads(sup.received['result'][-1].data)
        assert result['windowed'] and result['success']
    finally:
        sup.close()
        rc, _ = node.stop()
    assert rc == 0
