"""The node's status: ``~/status`` events (also recorded), the ``/diagnostics`` summary
(name and hardware_id the node's fully qualified name) and internal errors reported, never
raised."""
import traceback

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from . import messages as rm
from .recording import qos_yaml

STATUS_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
STATUS_YAML = qos_yaml(reliable=True, transient_local=False, depth=50)
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class StatusReporting:
    """Mixin of :class:`~.node.PlannerNode`: status events and diagnostics."""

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
