"""The planner node as a user starts it, and a supervisor client over DDS.

:class:`NodeProcess` runs ``python -m lap_planner.ros.node`` in its own process, ROS domain and
directories; :class:`Supervisor` is the cell's client (the test's side). Every node gets its
own ``ROS_DOMAIN_ID`` from the range ``LAP_TEST_DOMAINS=LO-HI`` (default 20-99) and stays on
localhost, so suites run side by side never share a domain.
"""
import itertools
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from support.paths import CONFIG

_RNG = random.Random(os.getpid() * 7919 + int(time.time()))
# LAP_TEST_DOMAINS=LO-HI confines the domains to LO..HI, so that suites run side by side (one
# range each) never share a domain; the default range serves one suite on the machine.
_LO, _HI = (int(x) for x in os.environ.get('LAP_TEST_DOMAINS', '20-99').split('-'))
_DOMAINS = itertools.cycle(_RNG.sample(range(_LO, _HI + 1), _HI + 1 - _LO))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException, ShutdownException  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory  # noqa: E402
from lap_planner_interfaces.srv import Execute  # noqa: E402


LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
NODE = '/lap_planner'


def new_domain():
    return next(_DOMAINS)


def small_circle(radius=0.03, duration=4.0, n=41, centre=(0.0, 0.0, 0.25)):
    """Cutter-location points of a small circle around the home pose's tool tip."""
    t = np.linspace(0.0, duration, n)
    s = np.sin(0.5 * np.pi * t / duration) ** 2 * 2 * np.pi      # rest-to-rest angle
    pos = np.c_[centre[0] + radius * np.cos(s), centre[1] + radius * np.sin(s),
                centre[2] + 0 * t]
    axes = np.tile([0.0, 0.0, 1.0], (n, 1))
    return t, pos, axes


class NodeProcess:
    """The planner as a user starts it: its own process and domain, a params file (key
    ``/**``), confined to ``config_dirs`` (the repository's config/ and ``tmp``) and
    ``bag_root`` (``tmp/bags``)."""

    def __init__(self, tmp, extra_args=(), domain=None, **params):
        self.tmp = Path(tmp)
        self.domain = new_domain() if domain is None else domain     # a restart: the same
        self.bag_root = self.tmp / 'bags'
        values = yaml.safe_load((CONFIG / 'planner.yaml').read_text())['/**']['ros__parameters']
        values.update(segments=40, warm_up=False, config_dirs=[str(CONFIG), str(self.tmp)],
                      bag_root=str(self.bag_root))
        values.update(params)
        self.params_file = self.tmp / 'planner_params.yaml'
        self.params_file.write_text(yaml.safe_dump({'/**': {'ros__parameters': values}}))
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain))
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'lap_planner.ros.node', '--ros-args', '--params-file',
             str(self.params_file), *extra_args], env=env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)

    def stop(self, sig=signal.SIGTERM, timeout=15):
        """Send ``sig``; the exit status and the seconds it took."""
        t0 = time.monotonic()
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        return rc, time.monotonic() - t0


class Supervisor:
    """The test's client node, spun in a background thread."""

    def __init__(self, domain, name='supervisor', prefix=NODE):
        self.prefix = prefix
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = {'joint': [], 'phi': [], 'platform': [], 'status': [],
                         'feedforward': [], 'result': [], 'execution': []}
        n = self.node
        for key, topic, kind, qos in (
                ('joint', 'joint_trajectory', JointTrajectory, COMMAND),
                ('phi', 'phi_trajectory', JointTrajectory, COMMAND),
                ('feedforward', 'feedforward', JointTrajectory, COMMAND),
                ('platform', 'platform_trajectory', MultiDOFJointTrajectory, COMMAND),
                ('result', 'result', String, LATCHED),
                ('execution', 'execution', String, LATCHED)):
            n.create_subscription(kind, f'{prefix}/{topic}', self.received[key].append, qos)
        self._by_name = {}
        n.create_subscription(DiagnosticArray, f'{prefix}/status', self._on_status,
                              QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE))
        self.contour_pub = n.create_publisher(PathMsg, f'{prefix}/contour', LATCHED)
        self.plan_client = n.create_client(Trigger, f'{prefix}/plan')
        self.cancel_client = n.create_client(Trigger, f'{prefix}/cancel')
        self.execute_client = n.create_client(Execute, f'{prefix}/execute')
        self.param_client = n.create_client(SetParameters, f'{prefix}/set_parameters')
        self.get_client = n.create_client(GetParameters, f'{prefix}/get_parameters')
        self.describe_client = n.create_client(DescribeParameters,
                                               f'{prefix}/describe_parameters')
        self.spin_errors = []
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        """Spin until closed. One spin's error is kept, not fatal: a test that creates or
        destroys a subscription from its own thread can race with the wait set (rclpy then
        raises in the executor), and ``executor.spin`` would end there, the supervisor deaf to
        the node from then on (every later test timed out, seen in a fresh-clone CI run)."""
        while not self._closing.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except (ExternalShutdownException, ShutdownException) as exc:
                self.spin_errors.append(f'spin ended: {exc!r}')
                return
            except Exception as exc:  # noqa: BLE001 - kept for the test that wants it
                self.spin_errors.append(repr(exc))

    def _on_status(self, msg):
        self.received['status'].append(msg)
        for s in msg.status:
            self._by_name.setdefault(s.name, []).append(s)

    def ready(self, timeout=300):
        """The node's services are up and its ~/contour subscription is matched (a Path
        published before discovery would reach it late, whatever the node does). The
        bound is for a hang only: a node's start-up took over 60 s at load 33."""
        return (self.plan_client.wait_for_service(timeout_sec=timeout)
                and self.param_client.wait_for_service(timeout_sec=timeout)
                and self.wait_for(lambda: self.contour_pub.get_subscription_count() > 0,
                                  timeout))

    def hearing(self):
        """Fail at once, saying why, if the supervisor no longer spins (its answers could
        never arrive)."""
        assert self._closing.is_set() or self._thread.is_alive(), \
            f'the supervisor stopped spinning: {self.spin_errors}'

    def wait(self, future, timeout=120.0):
        end = time.monotonic() + timeout
        while not future.done():
            self.hearing()
            if time.monotonic() > end:
                raise TimeoutError(f'no answer from the node (spin errors: {self.spin_errors})')
            time.sleep(0.005)
        return future.result()

    def plan(self, timeout=180.0):
        resp = self.wait(self.plan_client.call_async(Trigger.Request()), timeout)
        return resp.success, json.loads(resp.message)

    def send_contour(self, msg, timeout=30.0):
        """Publish a Path and wait until the node's reader has it (the reliable writer's
        acknowledgement): a ``~/plan`` called then finds it (a Path still in flight when
        the plan drains is not seen: DDS orders nothing across a topic and a service)."""
        from rclpy.duration import Duration
        self.contour_pub.publish(msg)
        assert self.contour_pub.wait_for_all_acked(Duration(seconds=timeout)), 'no ack'

    def execute(self, plan_id, timeout=30.0, start_time=None, delay=None):
        """``~/execute`` of ``plan_id`` (``start_time=`` or ``delay=`` in s): whether it was
        accepted and the execution record (JSON ``execution``) with ``error`` = the reason
        and ``response`` = the typed reply. Waits until the command topics are matched
        first (they are volatile: what is published before a subscriber matches is not
        delivered)."""
        topics = (f'{self.prefix}/joint_trajectory', f'{self.prefix}/joint_trajectory_chunks')
        assert self.wait_for(lambda: any(self.node.count_publishers(t) for t in topics),
                             timeout)
        req = Execute.Request(plan_id=plan_id, delay=0.0 if delay is None else delay)
        if start_time is not None:
            ns = int(round(start_time * 1e9))
            req.start_time.sec, req.start_time.nanosec = divmod(ns, 1_000_000_000)
        resp = self.wait(self.execute_client.call_async(req), timeout)
        record = json.loads(resp.execution) if resp.execution else {}
        return resp.accepted, dict(record, error=resp.reason, response=resp)

    def cancel(self, timeout=10.0):
        return self.wait(self.cancel_client.call_async(Trigger.Request()), timeout)

    def set(self, timeout=30.0, **values):
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
        return self.wait(self.param_client.call_async(req), timeout).results

    def get(self, *names):
        resp = self.wait(self.get_client.call_async(GetParameters.Request(names=list(names))))
        return {n: Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value
                for n, v in zip(names, resp.values)}

    def result_of(self, plan_id, timeout=30.0):
        """The ~/result JSON of ``plan_id`` (it may arrive after the service's reply)."""
        def find():
            for msg in reversed(list(self.received['result'])):
                data = json.loads(msg.data)
                if data.get('plan_id') == plan_id:
                    return data
        assert self.wait_for(lambda: find() is not None, timeout), plan_id
        return find()

    def statuses(self, name):
        found = [v for k, v in list(self._by_name.items()) if k.endswith(name)]
        return found[0] if len(found) == 1 else [s for v in found for s in v]

    def wait_for(self, predicate, timeout=30.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.hearing()
            time.sleep(0.005)
        return False

    def close(self):
        self._closing.set()
        self.executor.shutdown()
        # the spin thread must have left its wait set before the context goes (else rcl
        # raises 'the given context is not valid' in that thread)
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
