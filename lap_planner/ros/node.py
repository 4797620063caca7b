"""The ROS 2 planning node ``lap_planner``: a thin layer over the plain-Python core.

A CNC supervisor sets parameters (the robot through ``robot_config``), publishes a contour
on ``~/contour`` and calls ``~/plan``; the node publishes the feed-forward trajectories
(latched) and records every planning session to ``bag_dir/<plan_id>.mcap``. The README's
"Use from ROS" section is the contract.
"""
import json
import threading
import traceback

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from .. import paths
from . import messages as rm
from ..constraints.phi_bounds import check_workspace
from ..contours import load_contour
from ..errors import ConfigError, LapPlannerError
from ..optimizer import PlanOptions, plan
from .recording import BagRecorder, new_plan_id, qos_yaml, record_plan, request_text
from ..robots import load_robot
from ..summary import json_safe

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_YAML = qos_yaml(reliable=True, transient_local=True, depth=1)
STATUS_YAML = qos_yaml(reliable=True, transient_local=False, depth=50)
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def _float(desc, lo, hi):
    return ParameterDescriptor(description=desc, floating_point_range=[
        FloatingPointRange(from_value=lo, to_value=hi, step=0.0)])


def _int(desc, lo, hi):
    return ParameterDescriptor(description=desc, integer_range=[
        IntegerRange(from_value=lo, to_value=hi, step=1)])


def _text(desc):
    return ParameterDescriptor(description=desc)


PARAMETERS = {
    'robot_config': (str(paths.default_robot()), _text(
        'Robot configuration YAML; setting it loads and validates the robot at once.')),
    'contour': (str(paths.default_contour()), _text(
        'Contour file (YAML or CSV) used until a nav_msgs/Path arrives on ~/contour.')),
    'contour_reference': ('tool_tip', _text(
        'Whether ~/contour positions are the tool tip (tool_tip) or the platform centre.')),
    'problem': ('p2', _text('p1 (max cutting force), p2 (max constant force, mid-bound '
                            'actuator forces) or margin (given force, max force margin).')),
    'force': (0.0, _float('Given cutting force for problem margin, N.', 0.0, 1e6)),
    'segments': (200, _int('Time segments m of the optimisation grid.', 4, 20000)),
    'tolerance': (1e-4, _float('Convergence tolerance on max |delta phi_ddot|, rad/s^2.',
                               1e-12, 1.0)),
    'max_iterations': (50, _int('Iterations per MAP loop.', 1, 10000)),
    'method': ('default', _text('default or paper (the paper\'s Algorithms 1 and 2).')),
    'output_rate': (100.0, _float('Rate of the published trajectory points, Hz.', 1.0, 1e4)),
    'bag_dir': ('bags', _text('Directory of the session recordings (created if missing).')),
    'record': (True, _text('Record every planning session to MCAP.')),
    'warm_up': (True, _text('At start-up, plan once with the initial configuration and '
                            'publish nothing, so the first ~/plan finds its LP/QPs compiled.')),
}


class PlannerNode(Node):
    """Planning service node; see the module docstring and the README."""

    def __init__(self, **kwargs):
        super().__init__('lap_planner', **kwargs)
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        p = self._params()
        self.robot = load_robot(p['robot_config'])
        self.contour = load_contour(p['contour'])
        self.contour_msg = None
        self.contour_source = {'file': p['contour']}
        self._check_options(p)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._lock = threading.Lock()
        self._plan_lock = threading.Lock()
        self._cancel = threading.Event()
        self._recorder = None
        self.pub = {
            'joint_trajectory': self.create_publisher(JointTrajectory, '~/joint_trajectory',
                                                      LATCHED),
            'phi_trajectory': self.create_publisher(JointTrajectory, '~/phi_trajectory', LATCHED),
            'platform_trajectory': self.create_publisher(MultiDOFJointTrajectory,
                                                         '~/platform_trajectory', LATCHED),
            'result': self.create_publisher(String, '~/result', LATCHED),
        }
        self.status_pub = self.create_publisher(DiagnosticArray, '~/status', STATUS_QOS)
        self.create_subscription(PathMsg, '~/contour', self._on_contour, LATCHED,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        planning = ReentrantCallbackGroup()
        self.create_service(Trigger, '~/plan', self._on_plan, callback_group=planning)
        self.create_service(Trigger, '~/cancel', self._on_cancel, callback_group=planning)
        self.topics = {k: self.resolve_topic_name(f'~/{k}') for k in
                       ('joint_trajectory', 'phi_trajectory', 'platform_trajectory', 'result',
                        'status', 'contour', 'request')}
        self._status('ready', OK, f'robot {self.robot.config.name} loaded',
                     {'robot': self.robot.config.name})
        self._stop_warm_up = threading.Event()
        if p['warm_up']:
            threading.Thread(target=self._warm_up, args=(p,), daemon=True,
                             name='lap_planner_warm_up').start()

    def _warm_up(self, p):
        """Plan once with the start-up robot, contour and options, publishing and recording
        nothing: cvxpy compiles that grid size's LP/QPs (about 0.15 s at m = 200), first
        code paths run, and the compiled problems are kept (``formulations.POOL``) for the
        first ~/plan. A ~/plan arriving meanwhile runs at once (it builds its own problems)."""
        try:
            result = plan(self.robot, self.contour, self._options(p),
                          cancel=self._stop_warm_up.is_set)
            self.get_logger().info(f'warm-up plan done in {result.solve_time_s:.2f} s')
        except Exception as exc:    # noqa: BLE001 - a failed warm-up costs only speed
            self.get_logger().info(f'warm-up plan skipped: {exc}')

    def destroy_node(self):
        self._stop_warm_up.set()
        return super().destroy_node()

    # -- parameters ----------------------------------------------------------------------
    def _params(self, overrides=None):
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        values.update(overrides or {})
        return values

    def _options(self, p):
        return PlanOptions(problem=p['problem'], method=p['method'], segments=p['segments'],
                           tolerance=p['tolerance'], max_iterations=p['max_iterations'],
                           force=p['force'] if p['problem'] == 'margin' else None)

    def _check_options(self, p):
        self._options(p)
        if p['contour_reference'] not in ('tool_tip', 'platform'):
            raise ConfigError('contour_reference', f'must be tool_tip or platform, got '
                              f'{p["contour_reference"]!r}')

    def _on_set_parameters(self, params):
        """Validate every change together; commit a new robot or contour only if all pass."""
        new = {prm.name: prm.value for prm in params}
        try:
            p = self._params(new)
            self._check_options(p)
            robot = load_robot(p['robot_config']) if 'robot_config' in new else None
            contour = load_contour(p['contour']) if 'contour' in new else None
        except LapPlannerError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:    # noqa: BLE001 - a refused request, never a crash
            return SetParametersResult(successful=False, reason=f'{type(exc).__name__}: {exc}')
        with self._lock:
            if robot is not None:
                self.robot = robot
            if contour is not None:
                self.contour, self.contour_msg = contour, None
                self.contour_source = {'file': p['contour']}
        if robot is not None:
            self._status('robot', OK, f'robot {robot.config.name} loaded from '
                         f'{p["robot_config"]}', {'robot': robot.config.name})
        return SetParametersResult(successful=True)

    # -- contour -------------------------------------------------------------------------
    def _on_contour(self, msg):
        reference = self.get_parameter('contour_reference').value
        try:
            contour = rm.path_to_contour(msg, reference)
            with self._lock:
                robot = self.robot
            samples = contour.grid(100, robot.config.tool_length)
            check_workspace(robot, samples,
                            contour.reference_phi(samples.t, robot.home_rotation())[0])
        except LapPlannerError as exc:
            self._status('contour', ERROR, f'contour rejected: {exc}', {'poses': len(msg.poses)})
            return
        with self._lock:
            self.contour, self.contour_msg = contour, msg
            self.contour_source = {'topic': self.topics['contour'], 'poses': len(msg.poses),
                                   'reference': reference}
        self._status('contour', OK, f'contour accepted: {len(msg.poses)} poses, '
                     f'{contour.duration:.3f} s', {'poses': len(msg.poses),
                                                   'duration_s': contour.duration})

    # -- status --------------------------------------------------------------------------
    def _status(self, what, level, message, values):
        msg = rm.status_message(f'lap_planner: {what}', level, message, values,
                                self.get_clock().now().to_msg())
        self.status_pub.publish(msg)
        rec = self._recorder
        if rec is not None:
            rec.write(self.topics['status'], msg, STATUS_YAML)

    # -- planning ------------------------------------------------------------------------
    def _on_cancel(self, request, response):
        running = self._plan_lock.locked()
        if running:
            self._cancel.set()
        response.success = running
        response.message = 'cancelling the running plan' if running else 'no plan is running'
        return response

    def _on_plan(self, request, response):
        if not self._plan_lock.acquire(blocking=False):
            response.success = False
            response.message = json.dumps({'error': 'busy: a plan is already running',
                                           'busy': True})
            return response
        try:
            self._cancel.clear()
            report = self._run_plan()
        except Exception as exc:    # noqa: BLE001 - the node keeps serving
            self.get_logger().error(traceback.format_exc())
            report = {'success': False, 'error': f'internal error: {type(exc).__name__}: {exc}'}
        finally:
            self._plan_lock.release()
        response.success = bool(report.get('success'))
        response.message = json.dumps(json_safe(report))
        return response

    def _run_plan(self):
        p = self._params()
        with self._lock:
            robot, contour, contour_msg = self.robot, self.contour, self.contour_msg
            source = dict(self.contour_source)
        plan_id = new_plan_id()
        report = {'plan_id': plan_id, 'problem': p['problem'], 'robot': robot.config.name,
                  'converged': False, 'iterations': 0, 'f_min': None, 'f_max': None,
                  'f_const': None, 'max_violation_N': None, 'solve_time_s': None,
                  'bag': None, 'error': ''}
        recorder = None
        if p['record']:
            try:
                recorder = BagRecorder(p['bag_dir'], plan_id)
            except (OSError, LapPlannerError) as exc:
                report['error'] = f'cannot record to {p["bag_dir"]}: {exc}'
                return report
            report['bag'] = str(recorder.path)
            self._recorder = recorder
        try:
            if recorder is not None:
                if contour_msg is not None:
                    recorder.write(self.topics['contour'], contour_msg, LATCHED_YAML)
                recorder.write(self.topics['request'], String(data=request_text(
                    robot, source, self._options(p), {'plan_id': plan_id,
                                                      'parameters': p})), LATCHED_YAML)
            self._status('plan', OK, f'planning {plan_id}', {'plan_id': plan_id})
            try:
                result = plan(robot, contour, self._options(p), progress=self._progress,
                              cancel=self._cancel.is_set)
            except LapPlannerError as exc:
                report['error'] = str(exc)
                self._status('plan', ERROR, f'plan {plan_id} failed: {exc}',
                             {'plan_id': plan_id})
                return report
            summary = result.summary()
            report.update({k: summary[k] for k in ('converged', 'iterations', 'f_min', 'f_max',
                                                   'f_const', 'max_violation_N',
                                                   'solve_time_s', 'error')})
            report['success'] = result.success
            report['margin'] = summary['margin']
            if result.explanation:
                report['explanation'] = result.explanation
            names = dict(self.topics)
            msgs = record_plan(recorder, names, robot, contour, result, p['output_rate']) \
                if recorder is not None else rm.plan_messages(robot, contour, result,
                                                              p['output_rate'])
            if result.success:
                for key, msg in msgs.items():
                    self.pub[key].publish(msg)
            self.pub['result'].publish(String(data=json.dumps(json_safe(result.to_json()))))
            level = OK if result.success else ERROR
            self._status('plan', level, f'plan {plan_id} ' + (
                'succeeded' if result.success else f'failed: {result.error}'),
                {k: v for k, v in report.items() if k not in ('explanation',)})
            return report
        finally:
            self._recorder = None
            if recorder is not None:
                recorder.close()

    def _progress(self, it):
        self._status('progress', OK, f'{it.stage} iteration {it.index}', {
            'stage': it.stage, 'iteration': it.index, 'objective': it.objective,
            'step': it.step, 'max_violation_N': it.max_violation_N, 'accepted': it.accepted})


SPIN_SLICE = 0.25    # s


def main(args=None):
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = PlannerNode()
        except LapPlannerError as exc:
            print(f'lap_planner: error: {exc}', flush=True)
            return 2
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        # spin in slices: a SIGTERM that shuts the context down while the warm-up plan runs
        # was seen to leave spin() waiting for ever (the wake-up was lost; 1 start in ~7 in
        # a sweep of signal times); each slice re-checks the context
        while rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=SPIN_SLICE)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    import sys
    sys.exit(main())
