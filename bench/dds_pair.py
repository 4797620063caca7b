"""A publisher here and a subscriber in a second process, over DDS (localhost): what the
delivery benchmarks (``bench_jtc_delivery.py``, ``bench_first_chunk.py``) measure through.

The subscriber has the QoS of joint_trajectory_controller's ``~/joint_trajectory``
subscription (``rclcpp::SystemDefaultsQoS``: reliable, volatile, keep last 1) and prints, per
``JointTrajectory`` received, the wall time of its callback and the number of points; both
processes read the same wall clock. :class:`DdsPair` starts it, waits for its "ready" line
and for the match, and stops it on exit::

    with DdsPair('bench_first_chunk') as pair:
        sent = time.time()
        pair.publish(msg)
        arrived, points = pair.receive()
"""
import subprocess
import sys
import time

TOPIC = 'bench_jtc_trajectory'
MATCH_S = 20.0                 # s to wait for the subscriber to match
SETTLE_S = 0.5                 # s after the match, before the first message

SUBSCRIBER = r'''
import sys, time, rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from trajectory_msgs.msg import JointTrajectory
rclpy.init()
node = rclpy.create_node('bench_jtc_subscriber')
qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
def cb(msg):
    print(f'{time.time():.6f} {len(msg.points)}', flush=True)
node.create_subscription(JointTrajectory, sys.argv[1], cb, qos)
print('ready', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):    # the benchmark stops it: no traceback
    pass
'''


class DdsPair:
    """The subscriber process and this process's publisher node ``name`` on ``topic``
    (a context manager: ``rclpy`` initialised on entry, shut down on exit)."""

    def __init__(self, name, topic=TOPIC):
        self.name, self.topic = name, topic
        self.sub = self.node = self.pub = None

    def __enter__(self):
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from trajectory_msgs.msg import JointTrajectory
        self.sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER, self.topic],
                                    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                    text=True)
        try:
            line = self.sub.stdout.readline().strip()
            if line != 'ready':
                raise RuntimeError(f'the subscriber process did not start ({line!r})')
            rclpy.init()
            self.node = rclpy.create_node(self.name)
            self.pub = self.node.create_publisher(JointTrajectory, self.topic, QoSProfile(
                depth=1, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE))
            deadline = time.time() + MATCH_S
            while self.pub.get_subscription_count() == 0:
                if time.time() > deadline:
                    raise RuntimeError(f'the subscriber did not match in {MATCH_S:.0f} s')
                time.sleep(0.05)
            time.sleep(SETTLE_S)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def publish(self, msg):
        self.pub.publish(msg)

    def receive(self):
        """``(wall time of the subscriber's callback, points)`` of the next message."""
        line = self.sub.stdout.readline().split()
        if len(line) != 2:
            raise RuntimeError('the subscriber process ended')
        return float(line[0]), int(line[1])

    def __exit__(self, *exc):
        import rclpy
        if self.node is not None:
            self.node.destroy_node()
            self.node = None
        rclpy.try_shutdown()
        if self.sub is not None:
            self.sub.terminate()
            self.sub.wait()
        return False
