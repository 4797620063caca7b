"""The ROS 2 planning node ``lap_planner``: a thin layer over the plain-Python core.

A CNC supervisor sets parameters (the robot through ``robot_config``), publishes a contour
on ``~/contour`` and calls ``~/plan``; the node publishes the feed-forward trajectories
(latched) and records every planning session to ``<bag_root>/<bag_dir>/<plan_id>.mcap``.
docs/ros.md is the contract (topics, services, parameters, QoS, the supervisor's identity
check, which ros2_control setup consumes which topic, how to lock a cell down).

Dependable by construction: a plan uses every contour received before the ``~/plan``
request (pending contour messages are drained first) and its reply names the contour and
robot planned; every callback catches everything and answers or reports it; inputs are
bounded (Path size and span, a plan's memory against ``memory_budget_mb``) and files are
read and written only inside directories fixed at start-up; SIGTERM/SIGINT cancel a running
plan, answer its caller and close its bag before the process exits 0.
"""
import hashlib
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from .. import inputs, paths
from . import messages as rm
from ..constraints.phi_bounds import check_workspace
from ..contours import load_contour
from ..errors import ConfigError, LapPlannerError
from ..optimizer import memory_estimate, plan
from ..optimizer.options import PlanOptions, specs as option_specs
from .node_programs import ProgramMixin
from .recording import BagRecorder, RecordingError, new_plan_id, qos_yaml, request_text
from ..robots import load_robot
from ..summary import json_safe

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
LATCHED_YAML = qos_yaml(reliable=True, transient_local=True, depth=1)
STATUS_YAML = qos_yaml(reliable=True, transient_local=False, depth=50)
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
OUTPUTS = ('joint_trajectory', 'phi_trajectory', 'platform_trajectory', 'feedforward')
CONTOUR_REFERENCES = ('tool_tip', 'platform')
DIAGNOSTICS_PERIOD_S = 1.0
SHUTDOWN_GRACE_S = 1.4        # s after the signal: a running plan's time to answer
DRAIN_WAIT_S = 5.0            # longest wait for a contour callback already under way
MAX_PENDING_CONTOURS = 100    # drained per ~/plan at most (then the newest wins anyway)


def _memory_estimate_mb(contour, options):
    """Peak memory of a plan, MB (``optimizer.memory_estimate``, fitted to measured RSS)."""
    return memory_estimate(contour, options) / 2 ** 20


# -- parameters ------------------------------------------------------------------------------

def _descriptor(description, kind, read_only=False, constraints='', lo=None, hi=None):
    d = ParameterDescriptor(description=description, type=kind, read_only=read_only,
                            additional_constraints=constraints)
    if kind == ParameterType.PARAMETER_DOUBLE and lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    if kind == ParameterType.PARAMETER_INTEGER and lo is not None:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


# the "automatic" value of an optional option, per ROS type (a ROS parameter cannot be None)
UNSET = {int: 0, float: math.nan, str: ''}
_ROS_TYPE = {int: ParameterType.PARAMETER_INTEGER, float: ParameterType.PARAMETER_DOUBLE,
             str: ParameterType.PARAMETER_STRING}


def option_parameters():
    """``{name: (default, descriptor)}`` of the node's plan options, generated from
    :class:`PlanOptions`'s field table (the CLI's ``plan`` flags come from the same one)."""
    out = {}
    for name, spec in option_specs().items():
        default = PlanOptions.__dataclass_fields__[name].default
        text = spec.help + (f' ({spec.unit})' if spec.unit else '')
        constraint = spec.describe()
        lo = hi = None
        if spec.optional:
            unset = UNSET[spec.kind]
            constraint += f'; {"nan" if spec.kind is float else repr(unset)} = unset'
            if spec.kind is int:
                lo, hi = 0, spec.hi
            default = unset
        elif spec.kind is not str and not spec.allow_inf:
            lo, hi = spec.lo, spec.hi
        out[name] = (default, _descriptor(text, _ROS_TYPE[spec.kind], constraints=constraint,
                                          lo=lo, hi=hi))
    return out


def node_parameters():
    """``{name: (default, descriptor)}`` of every parameter: the node's own, then the
    plan options. Start-up-only ones are read-only."""
    str_t, bool_t = ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_BOOL
    config = str(paths.config_dir())
    own = {
        'config_dirs': ([config], ParameterDescriptor(
            description='Directories robot configurations and contour files may be read '
                        'from (symlinks resolved; nothing outside is opened).',
            type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
            additional_constraints='existing directories; default: the installed config/')),
        'bag_root': (str(Path.cwd() / 'bags'), _descriptor(
            'The directory recordings go to; bag_dir lies inside it.', str_t, read_only=True,
            constraints='a directory (created if missing); default: bags/ under the working '
                        'directory')),
        'memory_budget_mb': (2048, _descriptor(
            'A plan whose estimated peak memory exceeds this is refused before it starts.',
            ParameterType.PARAMETER_INTEGER, read_only=True,
            constraints='an integer in [256, 1048576] MB', lo=256, hi=1 << 20)),
        'robot_config': (str(paths.default_robot()), _descriptor(
            'Robot configuration YAML inside config_dirs (relative: to the first); setting '
            'it loads and validates the robot at once.', str_t,
            constraints='a regular file of at most 1 MiB inside config_dirs')),
        'contour': (str(paths.default_contour()), _descriptor(
            'Contour file (YAML or CSV) inside config_dirs, used until a nav_msgs/Path '
            'arrives on ~/contour.', str_t,
            constraints='a regular file of at most 64 MiB inside config_dirs')),
        'contour_reference': ('tool_tip', _descriptor(
            'Whether ~/contour positions are the tool tip (tool_tip) or the platform centre.',
            str_t, constraints='one of ' + ', '.join(CONTOUR_REFERENCES))),
        'output_rate': (100.0, _descriptor('Rate of the published trajectory points (Hz).',
                                           ParameterType.PARAMETER_DOUBLE,
                                           constraints='a number in [1, 10000]', lo=1.0,
                                           hi=1e4)),
        'trajectory_form': ('combined', _descriptor(
            'combined: ~/joint_trajectory carries positions, velocities, accelerations and '
            'efforts (effort-interface controllers); split: it carries no efforts '
            '(position/velocity-interface joint_trajectory_controller) and ~/feedforward '
            'carries the actuator forces.', str_t,
            constraints='one of ' + ', '.join(rm.TRAJECTORY_FORMS))),
        'bag_dir': ('.', _descriptor('Directory of the session recordings, inside bag_root '
                                     '(relative: to it).', str_t,
                                     constraints='a path inside bag_root')),
        'record': (True, _descriptor('Record every planning session to MCAP.', bool_t)),
        'warm_up': (True, _descriptor(
            'At start-up, plan once with the initial configuration and publish nothing, so '
            'the first ~/plan finds its LP/QPs compiled.', bool_t, read_only=True)),
    }
    own.update(option_parameters())
    return own


# the table at import (``lap-planner node --help`` lists it); a node builds its own at start-up
PARAMETERS = node_parameters()

STRING_CHOICES = {'contour_reference': CONTOUR_REFERENCES,
                  'trajectory_form': rm.TRAJECTORY_FORMS}


def file_identity(path, field, roots, max_bytes):
    """``{'file', 'sha256'}`` of a file read the bounded, confined way."""
    text = inputs.read_text(path, field, max_bytes, roots)
    return {'file': str(inputs.resolve_inside(path, roots, field)),
            'sha256': hashlib.sha256(text.encode()).hexdigest()}


class _ContourGroup(MutuallyExclusiveCallbackGroup):
    """The contour subscription's group: ``~/plan`` holds it while draining pending
    messages, and it tells whether a contour callback is under way (the executor marks the
    group busy before it takes the message, so none slips between the two)."""

    def acquire(self, entity, timeout):
        end = time.monotonic() + timeout
        while not self.beginning_execution(entity):
            if time.monotonic() > end:
                return False
            time.sleep(0.002)
        return True


class PlannerNode(ProgramMixin, Node):
    """Planning service node; see the module docstring and docs/ros.md."""

    def __init__(self, **kwargs):
        super().__init__('lap_planner', **kwargs)
        self.parameters = node_parameters()
        for name, (default, descriptor) in self.parameters.items():
            self.declare_parameter(name, default, descriptor)
        p = self._params()
        self.roots = self._config_roots(p['config_dirs'])
        self.bag_root = Path(p['bag_root']).expanduser().resolve()
        if not (1 <= len(str(p['bag_root'])) <= 4096):
            raise ConfigError('bag_root', 'must be a non-empty path')
        self._validate(p, set())
        self.robot = self._load_robot(p['robot_config'])
        self.contour, self.contour_msg, self.contour_id = self._load_contour_file(p['contour'])
        self.fqn = self.get_fully_qualified_name()
        self._lock = threading.Lock()
        self._plan_lock = threading.Lock()
        self._cancel = threading.Event()
        self._cancel_reason = ''
        self.shutting_down = threading.Event()
        self._recorder = None
        self._pending = {}
        self._last = ('ready', OK, 'starting')
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.pub = {k: self.create_publisher(JointTrajectory, f'~/{k}', LATCHED)
                    for k in ('joint_trajectory', 'phi_trajectory', 'feedforward')}
        self.pub['platform_trajectory'] = self.create_publisher(
            MultiDOFJointTrajectory, '~/platform_trajectory', LATCHED)
        self.pub['result'] = self.create_publisher(String, '~/result', LATCHED)
        self.status_pub = self.create_publisher(DiagnosticArray, '~/status', STATUS_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                     DIAGNOSTICS_QOS)
        self._contour_group = _ContourGroup()
        self._contour_sub = self.create_subscription(PathMsg, '~/contour', self._on_contour,
                                                     LATCHED,
                                                     callback_group=self._contour_group)
        planning = ReentrantCallbackGroup()
        self.create_service(Trigger, '~/plan', self._on_plan, callback_group=planning)
        self.create_service(Trigger, '~/cancel', self._on_cancel, callback_group=planning)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics_timer,
                          callback_group=MutuallyExclusiveCallbackGroup())
        self.topics = {k: self.resolve_topic_name(f'~/{k}') for k in
                       OUTPUTS + ('result', 'status', 'contour', 'request')}
        self._init_programs()         # ~/program in, long programs' chunks out
        self._status('ready', OK, f'robot {self.robot.config.name} loaded',
                     {'robot': self.robot.config.name})
        self._stop_warm_up = threading.Event()
        if p['warm_up']:
            threading.Thread(target=self._warm_up, args=(p,), daemon=True,
                             name='lap_planner_warm_up').start()

    # -- files -------------------------------------------------------------------------------
    @staticmethod
    def _config_roots(dirs):
        if not dirs or len(dirs) > 64:
            raise ConfigError('config_dirs', 'must list 1 to 64 directories')
        roots = []
        for d in dirs:
            if not isinstance(d, str) or not d or '\x00' in d:
                raise ConfigError('config_dirs', 'must be non-empty paths')
            r = Path(d).expanduser().resolve()
            if not r.is_dir():
                raise ConfigError('config_dirs', f'{d} is not a directory')
            roots.append(r)
        return roots

    def _load_robot(self, path):
        ident = file_identity(path, 'robot_config', self.roots, inputs.MAX_CONFIG_BYTES)
        robot = load_robot(path, roots=self.roots)
        robot.identity = dict(name=robot.config.name, **ident)
        return robot

    def _load_contour_file(self, path):
        ident = file_identity(path, 'contour', self.roots, inputs.MAX_CONTOUR_BYTES)
        contour = load_contour(path, roots=self.roots)
        ident = {'source': 'file', 'file': ident['file'], 'stamp': None, 'frame_id': None,
                 'poses': len(getattr(contour, 'times', ())) or None,
                 'duration_s': contour.duration, 'sha256': ident['sha256']}
        return contour, None, ident

    def _bag_dir(self, value):
        """``bag_dir`` resolved inside ``bag_root`` (ConfigError otherwise)."""
        if not isinstance(value, str) or not value or len(value) > 4096:
            raise ConfigError('bag_dir', 'must be a non-empty path')
        p = Path(value)
        return inputs.resolve_inside(p if p.is_absolute() else self.bag_root / p,
                                     [self.bag_root], 'bag_dir')

    def _warm_up(self, p):
        """Plan once with the start-up robot, contour and options, publishing and recording
        nothing: cvxpy compiles that grid size's LP/QPs (about 0.15 s at m = 200), first
        code paths run, and the compiled problems are kept (``formulations.POOL``) for the
        first ~/plan. A ~/plan arriving meanwhile runs at once (it builds its own problems)."""
        try:
            options = self._options(p)
            if _memory_estimate_mb(self.contour, options) > p['memory_budget_mb']:
                raise ConfigError('memory_budget_mb', 'the start-up plan would exceed it')
            result = plan(self.robot, self.contour, options,
                          cancel=self._stop_warm_up.is_set)
            self.get_logger().info(f'warm-up plan done in {result.solve_time_s:.2f} s')
        except Exception as exc:    # noqa: BLE001 - a failed warm-up costs only speed
            self.get_logger().info(f'warm-up plan skipped: {exc}')

    def destroy_node(self):
        self._stop_warm_up.set()
        return super().destroy_node()

    # -- parameters --------------------------------------------------------------------------
    def _params(self, overrides=None):
        values = {name: self.get_parameter(name).value for name in self.parameters}
        values.update(overrides or {})
        return values

    @staticmethod
    def _options(p):
        """:class:`PlanOptions` from the parameters (each option's unset value -> None)."""
        kw = {}
        for name, spec in option_specs().items():
            value = p[name]
            if spec.optional and (value == UNSET[spec.kind] or (
                    spec.kind is float and isinstance(value, float) and math.isnan(value))):
                value = None
            if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            kw[name] = value
        return PlanOptions(**kw)

    def _validate(self, p, changed):
        """Refuse ``p`` (a ConfigError naming the parameter) unless it is a valid
        configuration; returns what the changed file parameters load to, for the commit."""
        self._options(p)
        for name, choices in STRING_CHOICES.items():
            if p[name] not in choices:
                raise ConfigError(name, f'must be one of {", ".join(choices)}, got '
                                  f'{str(p[name])[:60]!r}')
        if not (isinstance(p['output_rate'], float) and 1.0 <= p['output_rate'] <= 1e4):
            raise ConfigError('output_rate', 'must be a number in [1, 10000] Hz')
        if p['record']:
            self._bag_dir(p['bag_dir'])
        loaded = {}
        if 'robot_config' in changed:
            loaded['robot'] = self._load_robot(p['robot_config'])
        if 'contour' in changed:
            loaded['contour'] = self._load_contour_file(p['contour'])
        return loaded

    def _on_set_parameters(self, params):
        """Validate every change together (loading a new robot or contour file to check
        it); nothing is committed here (rclpy's post-set callback does that)."""
        try:
            new = {prm.name: prm.value for prm in params}
            unknown = [k for k in new if k not in self.parameters]
            if unknown:
                raise ConfigError(unknown[0], 'is not a parameter of this node')
            self._pending = self._validate(self._params(new), set(new))
            return SetParametersResult(successful=True)
        except LapPlannerError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:    # noqa: BLE001 - a refused request, never a crash
            return SetParametersResult(successful=False,
                                       reason=f'refused: {type(exc).__name__}: {exc}'[:500])

    def _on_parameters_set(self, params):
        """The commit, after the set succeeded: the new robot or contour file, and status."""
        try:
            loaded, self._pending = self._pending, {}
            with self._lock:
                if 'robot' in loaded:
                    self.robot = loaded['robot']
                if 'contour' in loaded:
                    self.contour, self.contour_msg, self.contour_id = loaded['contour']
            if 'robot' in loaded:
                robot = loaded['robot']
                self._status('robot', OK, f'robot {robot.config.name} loaded from '
                             f'{robot.identity["file"]}', dict(robot.identity))
            if 'contour' in loaded:
                self._status('contour', OK, f'contour file {loaded["contour"][2]["file"]} '
                             'accepted', dict(loaded['contour'][2]))
        except Exception as exc:    # noqa: BLE001 - report it, stay alive
            self._report_internal('parameters', exc)

    # -- contour -----------------------------------------------------------------------------
    def _on_contour(self, msg):
        try:
            self._accept_contour(msg)
        except Exception as exc:    # noqa: BLE001 - a bad message must never kill the node
            self._report_internal('contour', exc)

    def _accept_contour(self, msg):
        reference = self.get_parameter('contour_reference').value
        poses = len(msg.poses)
        try:
            contour = rm.path_to_contour(msg, reference)
            with self._lock:
                robot = self.robot
            samples = contour.grid(100, robot.config.tool_length)
            check_workspace(robot, samples,
                            contour.reference_phi(samples.t, robot.home_rotation())[0])
            ident = rm.contour_identity(msg, self.topics['contour'])
            ident['reference'] = reference
        except LapPlannerError as exc:
            self._status('contour', ERROR, f'contour rejected: {exc}', {'poses': poses})
            return
        except (ValueError, ArithmeticError, MemoryError, IndexError) as exc:
            self._status('contour', ERROR, f'contour rejected: {type(exc).__name__}: '
                         f'{str(exc)[:200]}', {'poses': poses})
            return
        with self._lock:
            self.contour, self.contour_msg, self.contour_id = contour, msg, ident
        self._status('contour', OK, f'contour accepted: {poses} poses, '
                     f'{contour.duration:.3f} s', ident)

    def _drain_contours(self):
        """Take and apply every contour message already delivered to the subscription (or
        being handled by a callback), so a plan never runs on a superseded contour."""
        if not self._contour_group.acquire(self._contour_sub, DRAIN_WAIT_S):
            raise LapPlannerError('a contour callback did not finish in time')
        try:
            for _ in range(MAX_PENDING_CONTOURS):
                with self._contour_sub.handle:
                    taken = self._contour_sub.handle.take_message(PathMsg, False)
                if taken is None:
                    break
                self._accept_contour(taken[0])
        finally:
            self._contour_group.ending_execution(self._contour_sub)

    # -- status ------------------------------------------------------------------------------
    def _status(self, what, level, message, values):
        try:
            msg = rm.status_message(f'lap_planner: {what}', level, message, values,
                                    self.get_clock().now().to_msg(), hardware_id=self.fqn)
            self.status_pub.publish(msg)
            rec = self._recorder
            if rec is not None:
                rec.write(self.topics['status'], msg, STATUS_YAML)
            self._last = (what, level, message)
            self._publish_diagnostics()
        except Exception as exc:    # noqa: BLE001 - status must never take the node down
            self.get_logger().error(f'status not published: {type(exc).__name__}: {exc}')

    def _publish_diagnostics(self):
        """One status per node on /diagnostics (the aggregator's and rqt_robot_monitor's
        topic): name and hardware_id are the node's fully qualified name."""
        what, level, message = self._last
        level = WARN if level == OK and self._plan_lock.locked() else level
        values = {'event': what, 'planning': self._plan_lock.locked(),
                  'robot': getattr(self.robot, 'identity', {}).get('name', ''),
                  'contour_sha256': (self.contour_id or {}).get('sha256', '')}
        msg = rm.status_message(self.fqn, level, message, values,
                                self.get_clock().now().to_msg(), hardware_id=self.fqn)
        self.diagnostics_pub.publish(msg)

    def _on_diagnostics_timer(self):
        try:
            self._publish_diagnostics()
        except Exception as exc:    # noqa: BLE001
            self.get_logger().error(f'diagnostics: {type(exc).__name__}: {exc}')

    def _report_internal(self, where, exc):
        self.get_logger().error(f'{where}: {traceback.format_exc(limit=5)}')
        self._status(where, ERROR, f'{where}: internal error, request refused: '
                     f'{type(exc).__name__}: {str(exc)[:200]}', {})

    # -- planning ----------------------------------------------------------------------------
    def _on_cancel(self, request, response):
        try:
            running = self._plan_lock.locked()
            if running:
                self.cancel('cancelled by ~/cancel')
            response.success = running
            response.message = ('cancelling the running plan' if running else
                                'no plan is running')
        except Exception as exc:    # noqa: BLE001
            response.success, response.message = False, f'internal error: {exc}'
        return response

    def cancel(self, reason):
        """Ask a running plan to stop (``~/cancel``, shutdown)."""
        self._cancel_reason = reason
        self._cancel.set()

    def _on_plan(self, request, response):
        try:
            if self.shutting_down.is_set():
                report = {'success': False, 'cancelled': True,
                          'error': 'cancelled: the node is shutting down'}
            elif not self._plan_lock.acquire(blocking=False):
                report = {'success': False, 'busy': True,
                          'error': 'busy: a plan is already running'}
            else:
                try:
                    self._cancel.clear()
                    self._cancel_reason = ''
                    report = self._run_plan()
                finally:
                    self._plan_lock.release()
        except Exception as exc:    # noqa: BLE001 - the node keeps serving
            self.get_logger().error(traceback.format_exc())
            report = {'success': False,
                      'error': f'internal error: {type(exc).__name__}: {str(exc)[:300]}'}
        try:
            response.success = bool(report.get('success'))
            response.message = json.dumps(json_safe(report))
        except Exception as exc:    # noqa: BLE001
            response.success, response.message = False, json.dumps(
                {'success': False, 'error': f'internal error: {type(exc).__name__}'})
        return response

    def _run_plan(self):
        self._drain_contours()
        self._drain_programs()
        p = self._params()
        with self._lock:
            robot, contour, contour_msg = self.robot, self.contour, self.contour_msg
            contour_id = dict(self.contour_id)
        plan_id = new_plan_id()
        report = {'plan_id': plan_id, 'success': False, 'problem': p['problem'],
                  'robot': dict(robot.identity), 'contour': contour_id,
                  'converged': False, 'iterations': 0, 'f_min': None, 'f_max': None,
                  'f_const': None, 'max_violation_N': None, 'solve_time_s': None,
                  'bag': None, 'error': ''}
        try:
            options = self._options(p)
            need = self._plan_memory_mb(contour, options)
            if need > p['memory_budget_mb']:
                raise ConfigError('memory_budget_mb', f'the plan needs about {need:.0f} MB, '
                                  f'more than the budget of {p["memory_budget_mb"]} MB '
                                  '(fewer segments, a lower verify_rate or a shorter contour)')
            report['memory_estimate_mb'] = round(need, 1)
        except LapPlannerError as exc:
            report['error'] = str(exc)
            self._status('plan', ERROR, f'plan {plan_id} refused: {exc}', {'plan_id': plan_id})
            return report
        recorder = None
        if p['record']:
            try:
                recorder = BagRecorder(self._bag_dir(p['bag_dir']), plan_id)
            except (OSError, LapPlannerError) as exc:
                report['error'] = f'cannot record to bag_dir {p["bag_dir"]}: ' + (
                    str(exc) if isinstance(exc, LapPlannerError) else
                    (exc.strerror or type(exc).__name__))
                return report
            report['bag'] = str(recorder.path)
            self._recorder = recorder
        reason = ''
        try:
            if recorder is not None:
                if contour_msg is not None:
                    recorder.write(self.topics['contour'], contour_msg, LATCHED_YAML)
                recorder.write(self.topics['request'], String(data=request_text(
                    robot, contour_id, options, {'plan_id': plan_id, 'robot': robot.identity,
                                                 'parameters': p})), LATCHED_YAML)
                recorder.flush()        # the request and the contour are on disk before planning
            self._status('plan', OK, f'planning {plan_id}', {'plan_id': plan_id})
            try:
                result = self._plan_any(robot, contour, options)
            except LapPlannerError as exc:
                report['error'] = str(exc)
                reason = 'failed'
                self._status('plan', ERROR, f'plan {plan_id} failed: {exc}',
                             {'plan_id': plan_id})
                return report
            summary = result.summary()
            report.update({k: summary[k] for k in ('converged', 'iterations', 'f_min', 'f_max',
                                                   'f_const', 'max_violation_N',
                                                   'solve_time_s', 'error')})
            report['success'] = result.success
            report['margin'] = summary['margin']
            if self._cancel.is_set() and not result.success:
                report['cancelled'] = True
                report['error'] = f'cancelled: {self._cancel_reason} ({result.error})'
                reason = 'shutdown' if self.shutting_down.is_set() else 'cancelled'
            if result.explanation:
                report['explanation'] = result.explanation
            if self._windowed(result):    # a long program: consecutive chunks instead
                msgs = {}
                report['chunks'] = self._program_outputs(robot, contour, result,
                                                         p['output_rate'], recorder)
            else:
                msgs = rm.plan_messages(robot, contour, result, p['output_rate'],
                                        p['trajectory_form'])
            data = json_safe(result.to_json())
            data.update({'plan_id': plan_id, 'robot_identity': robot.identity,
                         'contour': contour_id})
            result_msg = String(data=json.dumps(data))
            if recorder is not None:
                for key, msg in msgs.items():
                    recorder.write(self.topics[key], msg, LATCHED_YAML)
                recorder.write(self.topics['result'], result_msg, LATCHED_YAML)
            if result.success:
                for key, msg in msgs.items():
                    self.pub[key].publish(msg)
            self.pub['result'].publish(result_msg)
            level = OK if result.success else ERROR
            reason = reason or ('completed' if result.success else 'failed')
            self._status('plan', level, f'plan {plan_id} ' + (
                'succeeded' if result.success else f'failed: {report["error"]}'),
                {k: v for k, v in report.items()
                 if k not in ('explanation', 'robot', 'contour')})
            return report
        except RecordingError as exc:
            report['error'] = f'recording failed: {exc}'
            reason = 'failed: recording'
            self._status('plan', ERROR, f'plan {plan_id}: {report["error"]}',
                         {'plan_id': plan_id})
            return report
        except Exception as exc:
            reason = f'failed: internal error: {type(exc).__name__}'
            raise
        finally:
            self._recorder = None
            if recorder is not None:
                _close(recorder, reason)

    def _progress(self, it):
        self._status('progress', OK, f'{it.stage} iteration {it.index}', {
            'stage': it.stage, 'iteration': it.index, 'objective': it.objective,
            'step': it.step, 'max_violation_N': it.max_violation_N, 'accepted': it.accepted})

    def close_recording(self, reason):
        """Close a session's bag from outside the plan (shutdown after the grace time)."""
        rec = self._recorder
        if rec is not None:
            _close(rec, reason)


def _close(recorder, reason):
    recorder.close(reason=reason or 'failed')


SPIN_SLICE = 0.1    # s


def main(args=None):
    """Run the node; SIGTERM/SIGINT cancel a running plan, let it answer its caller
    (``cancelled``) and close its bag, and exit 0 within ~2 s."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    stop = threading.Event()

    signalled = []

    def on_signal(signum, frame):
        signalled.append(time.monotonic())
        stop.set()
        if node is not None:
            node.shutting_down.set()
            node.cancel(f'node shutting down ({signal.Signals(signum).name})')

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        try:
            node = PlannerNode()
        except LapPlannerError as exc:
            print(f'lap_planner: error: {exc}', flush=True)
            return 2
        if stop.is_set():
            return 0
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_SLICE)
        # the running plan sees the cancel at its next check and answers its caller
        t_stop = signalled[0] if signalled else time.monotonic()
        end = t_stop + SHUTDOWN_GRACE_S
        while node._plan_lock.locked() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        linger = min(time.monotonic() + 0.15, end + 0.15)      # let the reply leave
        while time.monotonic() < linger:
            executor.spin_once(timeout_sec=0.02)
        if node._plan_lock.locked():
            node.get_logger().warning('plan still running at shutdown; its bag is closed')
            node.close_recording('shutdown')
        node.get_logger().info(f'shutting down: plan answered after '
                               f'{time.monotonic() - t_stop:.2f} s')
        # every file is closed: skip the interpreter's teardown of numpy/scipy/cvxpy and the
        # executor's thread joins (together ~1 s under load), which would break the 2 s
        node.destroy_node()
        rclpy.try_shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        if node is not None:
            try:
                node.destroy_node()
            except Exception:   # noqa: BLE001 - exiting anyway
                pass
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
