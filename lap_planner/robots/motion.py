"""The motion of the robot along a grid: a :class:`~.pose.Pose` and its
:class:`~.rates.Rates`, computed in cache-sized pieces of the grid and joined on use."""
from .pose import JoinedPose, join_along_grid
from .rates import Rates

# rate-level evaluations (points x rate sets) per piece of the model's evaluations, the
# default of their ``block``: a dense-check chunk (4001 instants) in one piece, linearise's 4
# rate sets in pieces of 2048 points (smaller pieces pay per-call overheads and the joins,
# larger ones the cache; bench/bench_model.py measures it)
BLOCK = 8192


def blocks(n, size):
    """Slices cutting ``range(n)`` into equal pieces of at most ``size`` points."""
    k = max(1, -(-n // size))
    edges = [n * i // k for i in range(k + 1)]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


class RobotMotion:
    """Everything the dynamics needs along a grid: a :class:`~.pose.Pose` and its
    :class:`~.rates.Rates`, computed in pieces of the grid (``parts``: ``(slice, Pose,
    Rates)``, :func:`blocks`).

    Each field is joined from the pieces on first use (the 1 kHz verification reads a few
    of them; :class:`~.pose.JoinedPose`); ``bodies`` (the 14 bodies' own motion,
    :class:`~.bodies.BodyMotion`: energy, kinematic tests) is built on first use too.
    Eq. 16 needs only ``inertial_c`` and the joined pose's ``J_p^T`` factorisation.
    """

    def __init__(self, robot, samples, parts):
        self._robot, self._samples, self.parts = robot, samples, parts
        self._joined = {}
        self.pose = parts[0][1] if len(parts) == 1 else JoinedPose([p[1] for p in parts])

    def _rates_field(self, key):
        """One component-first field of the rates, joined along the grid."""
        if key not in self._joined:
            self._joined[key] = join_along_grid([getattr(rates, key)
                                                 for _, _, rates in self.parts])
        return self._joined[key]

    @property
    def rates(self):
        if len(self.parts) == 1:
            return self.parts[0][2]
        rates = {k: self._rates_field(k) for k in Rates.__dataclass_fields__ if k != 'batch'}
        return Rates(**rates, batch=self.parts[0][2].batch)

    R = property(lambda self: self.pose.R)
    geometry = property(lambda self: self.pose.geometry)
    q = property(lambda self: self.pose.q_c.T)
    jacobian = property(lambda self: self.pose.jacobian_c.transpose(2, 1, 0))
    omega = property(lambda self: self._rates_field('omega_c')[:, 0].T)
    alpha = property(lambda self: self._rates_field('alpha_c')[:, 0].T)
    q_dot = property(lambda self: self._rates_field('q_dot_c')[0].T)
    q_ddot = property(lambda self: self._rates_field('q_ddot_c')[0].T)
    inertial_c = property(lambda self: self._rates_field('inertial_c')[:, 0])
    inertial = property(lambda self: self.inertial_c.T)

    @property
    def bodies(self):
        """BodyMotion: platform, spindle, link1, link2 (built once, on first use)."""
        if 'bodies' not in self._joined:
            self._joined['bodies'] = self._robot.bodies(self._samples, self.pose, self.rates)
        return self._joined['bodies']
