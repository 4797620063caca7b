"""Recording: safe file names, never overwritten, readable by independent readers."""
import pytest

from lap_planner.errors import ConfigError
from lap_planner.ros.recording import BagRecorder, bag_path, qos_yaml


@pytest.mark.parametrize('plan_id', ['../escape', 'a/b', '', '.hidden', 'x' * 200])
def test_plan_ids_cannot_escape_the_bag_directory(tmp_path, plan_id):
    with pytest.raises(ConfigError, match='plan_id'):
        bag_path(tmp_path, plan_id)


def test_a_bag_is_never_overwritten_and_its_directory_is_created(tmp_path):
    from std_msgs.msg import String
    target = tmp_path / 'new' / 'dir'
    with BagRecorder(target, 'session-1') as bag:
        bag.write('/x', String(data='first'), qos_yaml())
    with pytest.raises(ConfigError, match='never overwritten'):
        BagRecorder(target, 'session-1')
    from rosbags.highlevel import AnyReader
    with AnyReader([target / 'session-1.mcap']) as reader:
        (conn,) = reader.connections
        data = [reader.deserialize(raw, conn.msgtype).data for _, _, raw in reader.messages()]
    assert data == ['first']
