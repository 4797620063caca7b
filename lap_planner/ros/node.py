"""The ROS 2 planning node ``lap_planner``: a thin layer over the plain-Python core.

A CNC supervisor sets parameters (the robot through ``robot_config``), publishes a contour
on ``~/contour`` and calls ``~/plan``; the node records every planning session as a rosbag2
bag ``<bag_root>/<bag_dir>/<plan_id>/`` and publishes the outcome on ``~/result``; only
``~/execute`` of that plan's id publishes its trajectories, volatile, with a start stamp.
docs/ros.md is the contract (topics, services, parameters, QoS, the supervisor's identity
check, which ros2_control setup consumes which topic, how to lock a cell down).

Dependable by construction: a plan uses every contour received before the ``~/plan``
request (pending contour messages are drained first) and its reply names the contour and
robot planned; every callback catches everything and answers or reports it; inputs are
bounded (Path size and span, a plan's memory against ``memory_budget_mb``) and files are
read and written only inside directories fixed at start-up; SIGTERM/SIGINT cancel a running
plan, answer its caller and close its bag before the process exits 0.
"""
import json
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.signals import SignalHandlerOptions
from builtin_interfaces.msg import Time
from std_srvs.srv import Trigger

from ..errors import LapPlannerError
from .execution import execute_arguments
from .node_outputs import CHUNKS, INSPECTION, TRAJECTORIES, VIEW, TopicOutputs
from .node_lifecycle import PlannerLifecycle
from .node_status import StatusReporter
from .parameters import ParameterHandler
from .plan_inputs import PlanRequest
from .plan_workflow import PlanWorkflow
from ..summary import json_safe

TOPICS = TRAJECTORIES + CHUNKS + INSPECTION + VIEW + ('status', 'contour', 'program',
                                                      'request', 'program_report', 'cutting')
SHUTDOWN_GRACE_S = 1.4        # s after the signal: a running plan's time to answer
SPIN_SLICE = 0.1              # s


class PlannerNode(LifecycleNode):
    """Planning service node (see the module docstring and docs/ros.md), a managed
    (lifecycle) node: a thin adapter holding the parameter handler (``params``), the status
    reporter (``status``), the outputs (``outputs``), the ROS-free plan workflow
    (``workflow``) and the lifecycle (``lifecycle``: the configured inputs and the request
    intake); it owns the services and turns their calls into workflow requests."""

    def __init__(self, **kwargs):
        super().__init__('lap_planner', **kwargs)
        self.topics = {k: self.resolve_topic_name(f'~/{k}') for k in TOPICS}
        self.workflow = PlanWorkflow(TopicOutputs(self), self._status, self.get_logger())
        self.outputs = self.workflow.outputs
        self.status = StatusReporter(self, self.topics['status'], self._summary,
                                     lambda: self.workflow.recorder)
        self.params = ParameterHandler(self, self.status)
        self.lifecycle = PlannerLifecycle(self)
        self.add_managed_entity(self.lifecycle)
        planning = ReentrantCallbackGroup()
        self.create_service(Trigger, '~/plan', self._on_plan, callback_group=planning)
        self.create_service(Trigger, '~/cancel', self._on_cancel, callback_group=planning)
        self.create_service(_execute_service(), '~/execute', self._on_execute,
                            callback_group=planning)
        from .action_server import PlanActionServer   # after the package check above
        self.action = PlanActionServer(self)

    def _status(self, what, level, message, values):
        self.status(what, level, message, values)

    def _summary(self):
        """What /diagnostics shows besides the last event."""
        inputs = self.lifecycle.inputs if hasattr(self, 'lifecycle') else None
        robot, _, _, contour_id = inputs.snapshot() if inputs else (None, None, None, {})
        return {'planning': self.workflow.running,
                'state': getattr(getattr(self, 'lifecycle', None), 'state', 'unconfigured'),
                'robot': getattr(robot, 'identity', {}).get('name', ''),
                'contour_sha256': (contour_id or {}).get('sha256', '')}

    def snapshot(self):
        """The plan request of the configured inputs and the parameters in use now."""
        inputs = self.lifecycle.inputs
        if inputs is None:
            raise LapPlannerError('the node is not configured (lifecycle)')
        p = self.params.values()
        options, bag_dir = self.params.plan_settings(p)
        return PlanRequest(*inputs.snapshot(), parameters=p, options=options,
                           bag_dir=bag_dir, topics=self.topics)

    def _take_request(self):
        """The pending inputs drained, then the request snapshot (inside the busy lock)."""
        intake = self.lifecycle.intake
        if intake is None:
            raise LapPlannerError('the node is not configured (lifecycle)')
        intake.drain()
        return self.snapshot()

    def destroy_node(self):
        self.lifecycle.stop_warm_up()
        return super().destroy_node()

    def _on_cancel(self, request, response):
        try:
            running = self.workflow.running
            if running:
                self.workflow.cancel('cancelled by ~/cancel')
            response.success = running
            response.message = ('cancelling the running plan' if running else
                                'no plan is running')
        except Exception as exc:    # noqa: BLE001
            response.success, response.message = False, f'internal error: {exc}'
        return response

    def _on_plan(self, request, response):
        report = self.workflow.request(self._take_request)
        try:
            response.success = bool(report.get('success'))
            response.message = json.dumps(json_safe(report))
        except Exception as exc:    # noqa: BLE001
            response.success, response.message = False, json.dumps(
                {'success': False, 'error': f'internal error: {type(exc).__name__}'})
        return response

    def _on_execute(self, request, response):
        """``~/execute`` (``lap_planner_interfaces/srv/Execute``): run the plan
        ``plan_id`` at ``start_time`` or after ``delay``; ``accepted`` and ``reason``, and
        for an accepted request the plan id, its contour digest, the start stamp and the
        execution record (docs/ros.md)."""
        try:
            args = execute_arguments(request.plan_id, request.start_time.sec,
                                     request.start_time.nanosec, request.delay)
            report = self.workflow.execute(*args, self.topics)
        except Exception as exc:    # noqa: BLE001 - a refused request, never a crash
            report = {'success': False, 'error': f'{str(exc)[:300]}'}
        response.accepted = bool(report['success'])
        response.reason = report.get('error', '')
        if response.accepted:
            record = {k: v for k, v in report.items() if k not in ('success', 'error')}
            response.plan_id = record['plan_id']
            response.contour_digest = record['contour_sha256']
            response.start = Time(**record['start'])
            response.execution = json.dumps(json_safe(record))
        return response

    def close_recording(self, reason):
        """Close a session's bag from outside the plan (shutdown after the grace time)."""
        rec = self.workflow.recorder
        if rec is not None:
            rec.close(reason=reason or 'failed')


def _execute_service():
    """``~/execute``'s type, ``lap_planner_interfaces/srv/Execute`` (the package also has
    the action), or a start-up error saying how to install the package."""
    try:
        from lap_planner_interfaces.srv import Execute
    except ImportError as exc:
        raise LapPlannerError(f'the lap_planner_interfaces package (with srv/Execute) is not '
                              f'installed: pip install ./interfaces/lap_planner_interfaces, '
                              f'or colcon build it ({exc})') from exc
    return Execute


class _Signals:
    """SIGTERM/SIGINT: stop spinning and cancel the running plan (``node`` once made);
    SIGXFSZ ignored, so a file-size limit (or a quota) is an error the recorder reports
    (EFBIG), not a signal that kills the node mid-plan. ``restore()`` puts back the old
    handlers."""

    def __init__(self):
        self.stop = threading.Event()
        self.node = None
        self.at = None                # monotonic time of the first signal
        self._previous = {s: signal.signal(s, self._on_signal)
                          for s in (signal.SIGTERM, signal.SIGINT)}
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    def _on_signal(self, signum, frame):
        self.at = self.at or time.monotonic()
        self.stop.set()
        node = self.node
        if node is not None:
            node.workflow.shutting_down.set()
            node.workflow.cancel(f'node shutting down ({signal.Signals(signum).name})')

    def restore(self):
        for s, h in self._previous.items():
            signal.signal(s, h)


def _spin_until_stopped(node, signals):
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    while not signals.stop.is_set() and not node.lifecycle.finished.is_set() and rclpy.ok():
        executor.spin_once(timeout_sec=SPIN_SLICE)
    return executor


def _auto_activate(node):
    """Configure and activate at once (``auto_activate``, a plain ``ros2 run``); the
    configure error, or None."""
    if not node.params.values()['auto_activate']:
        return None
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        return node.lifecycle.error or LapPlannerError('configure failed')
    node.trigger_activate()
    return None


def _drain_and_exit(node, executor, signals):
    """After a signal: let the running plan see the cancel and answer its caller, the reply
    leave, its bag close; then exit 0 at once (every file is closed: the interpreter's
    teardown of numpy/scipy and the executor's thread joins take ~1 s under load)."""
    t_stop = signals.at or time.monotonic()
    end = t_stop + SHUTDOWN_GRACE_S
    while node.workflow.running and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
    linger = min(time.monotonic() + 0.15, end + 0.15)      # let the reply leave
    while time.monotonic() < linger:
        executor.spin_once(timeout_sec=0.02)
    if node.workflow.running:
        node.get_logger().warning('plan still running at shutdown; its bag is closed')
        node.close_recording('shutdown')
    node.get_logger().info(f'shutting down: plan answered after '
                           f'{time.monotonic() - t_stop:.2f} s')
    node.destroy_node()
    rclpy.try_shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def main(args=None):
    """Run the node (configured and activated at once unless ``auto_activate`` is false);
    SIGTERM/SIGINT cancel a running plan, let it answer its caller (``cancelled``) and close
    its bag, and exit 0 within ~2 s; the lifecycle's shutdown exits 0; 2 on a bad start-up
    configuration."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signals = _Signals()
    node = None
    try:
        try:
            node = signals.node = PlannerNode()
            error = _auto_activate(node)
        except LapPlannerError as exc:
            error = exc
        if error is not None:
            print(f'lap_planner: error: {error}', flush=True)
            return 2
        if signals.stop.is_set():
            return 0
        _drain_and_exit(node, _spin_until_stopped(node, signals), signals)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        signals.restore()
        if node is not None:
            try:
                node.destroy_node()
            except Exception:   # noqa: BLE001 - exiting anyway
                pass
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
