"""The node's contour intake: ``~/contour`` messages validated on receipt, and drained
before every plan so that a plan never runs on a superseded contour."""
import time

from nav_msgs.msg import Path as PathMsg
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

from . import messages as rm
from ..constraints.phi_bounds import check_workspace
from ..errors import LapPlannerError
from .node_status import ERROR, OK

DRAIN_WAIT_S = 5.0            # longest wait for a contour callback already under way
MAX_PENDING_CONTOURS = 100    # drained per ~/plan at most (then the newest wins anyway)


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


class ContourIntake:
    """Mixin of :class:`~.node.PlannerNode`: the ``~/contour`` subscription's callbacks."""

    def _on_contour(self, msg):
        try:
            self._accept_contour(msg)
        except Exception as exc:    # noqa: BLE001 - a bad message must never kill the node
            self._report_internal('contour', exc)

    def _accept_contour(self, msg):
        reference = self.get_parameter('contour_reference').value
        poses = len(msg.poses)
        try:
            arrays = rm.pose_arrays(msg)         # one walk over the poses, for both
            contour = rm.path_to_contour(msg, reference, arrays)
            with self._lock:
                robot = self.robot
            samples = contour.grid(100, robot.config.tool_length)
            check_workspace(robot, samples,
                            contour.reference_phi(samples.t, robot.home_rotation())[0])
            ident = rm.contour_identity(msg, self.topics['contour'], arrays)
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
        self._drain(self._contour_sub, PathMsg, self._accept_contour, MAX_PENDING_CONTOURS,
                    'contour')

    def _drain(self, sub, msg_type, accept, limit, what):
        """Hold ``sub``'s callback group, then ``accept`` each of at most ``limit`` messages
        of ``msg_type`` still waiting in ``sub`` (shared by the contour and program inputs)."""
        if not self._contour_group.acquire(sub, DRAIN_WAIT_S):
            raise LapPlannerError(f'a {what} callback did not finish in time')
        try:
            for _ in range(limit):
                with sub.handle:
                    taken = sub.handle.take_message(msg_type, False)
                if taken is None:
                    break
                accept(taken[0])
        finally:
            self._contour_group.ending_execution(sub)
