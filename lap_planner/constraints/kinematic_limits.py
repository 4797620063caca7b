"""The kinematic limits at poses: their margins (:func:`kinematic_margins`), and which poses
meet all of them (:func:`kinematic_check`, exactly the plain evaluation's answer from exact
values at anchor poses and bounds elsewhere: :mod:`.anchor_bounds`). The limits: reach,
actuator strokes, passive-joint deflections, minimum distance between links, and a
singularity margin ``cond(J_p) <= max_condition``."""
import numpy as np

from ..geometry import (condition_number, norm, row_max, row_min, segment_distances,
                        segment_distances_c)
from ..robots.base import platform_orientation
from .anchor_bounds import bounded, spread

LIMITS = ('reach', 'stroke', 'base_joint', 'platform_joint', 'link_distance', 'singularity')
_PAIRS = np.array([(i, j) for i in range(6) for j in range(i + 1, 6)])


def kinematic_margins(robot, P, R):
    """Margins of every kinematic limit for poses ``P`` (..., 3), ``R`` (..., 3, 3).

    Returns a dict ``limit -> (...)`` array, positive where the limit holds, in the limit's
    own unit (m, rad, or condition number); ``reach`` is +1/-1.
    """
    cfg = robot.config
    reach = robot.reachable(P, R)
    geo = robot.geometry(P, R)
    lo, hi = cfg.stroke
    q = np.where(reach[..., None], geo.q, np.nan)
    base, plat = robot.joint_angles(geo, R)
    dist = segment_distances(geo.lower[..., _PAIRS[:, 0], :], geo.joints[..., _PAIRS[:, 0], :],
                             geo.lower[..., _PAIRS[:, 1], :], geo.joints[..., _PAIRS[:, 1], :])
    jac = np.where(reach[..., None, None], geo.jacobian, np.eye(6))
    cond = condition_number(jac)
    margins = {
        'reach': np.where(reach, 1.0, -1.0),
        'stroke': np.minimum(q - lo, hi - q).min(axis=-1),
        'base_joint': (cfg.base_max_angle - base).min(axis=-1),
        'platform_joint': (cfg.platform_max_angle - plat).min(axis=-1),
        'link_distance': dist.min(axis=-1) - cfg.min_link_distance,
        'singularity': cfg.max_condition - cond,
    }
    return {k: np.where(reach, np.nan_to_num(v, nan=-1.0), -1.0) if k != 'reach' else v
            for k, v in margins.items()}


def kinematically_feasible(robot, samples, phi, R=None, geo=None, step=None):
    """Mask (N,) of grid points whose pose at ``phi`` meets every kinematic limit, and the
    name of the first violated limit per point (``''`` where feasible).

    The same answer as :func:`kinematic_margins` (:func:`plain_feasible`), cheaper: the link
    distances and ``cond(J_p)`` are first bounded from exact values at nearby poses
    (:func:`kinematic_check`, blocks of ``step`` poses: :data:`DENSE_STEP` suits a densely
    sampled trajectory); ``R`` and ``geo`` (the poses' leg geometry) are recomputed unless
    given."""
    if R is None:
        R = platform_orientation(samples.R0, phi)
    if geo is None:
        geo = robot.geometry(samples.P, R)
    return kinematic_check(robot, samples.P, R, geo, step)


def plain_feasible(robot, samples, phi):
    """:func:`kinematically_feasible` from the plain margins (every limit exactly at every
    pose): the reference the bounded check must equal."""
    return plain_poses_feasible(robot, samples.P, samples.R0, phi)


def plain_poses_feasible(robot, P, R0, phi):
    """:func:`plain_feasible` of poses ``P`` (N, 3), ``R0`` (N, 3, 3) at ``phi``."""
    margins = kinematic_margins(robot, P, platform_orientation(R0, phi))
    stack = np.stack([margins[k] for k in LIMITS])
    ok = np.all(stack > 0, axis=0)
    first = np.array(LIMITS)[np.argmax(stack <= 0, axis=0)]
    return ok, np.where(ok, '', first)


# poses per block of kinematic_check: one exactly evaluated anchor (the block's middle pose)
# per block; the band scan's poses (neighbouring grid points) lie further apart than the
# 1 kHz check's (DENSE_STEP), so their blocks are shorter (bench/bench_verify.py --steps
# measures the choice)
ANCHOR_STEP = 8
DENSE_STEP = 32
# fewer poses than this are evaluated exactly at once (the bounds' bookkeeping would cost more)
FEW_POSES = 128
# relative safety of the bounded tests against the rounding of the exact values (eigvalsh
# of J^T J: ~1e-8 relative at cond = 100)
_SAFETY = 1e-6
# joint-angle cosines this close to the cosine of the limit are decided by the angle itself
# (arccos and cos round by ~1e-16; anything further from the limit is decided by the cosine)
_COS_BAND = 1e-12
# the first violated limit's name per count of limits held (they are nested: each test runs
# only where all before it hold)
_FIRST = np.array(LIMITS + ('',))


def _angles_ok(cosines, max_angle):
    """Rows (N,) of joint cosines (N, 6) whose angles ``arccos(clip(c))`` are all below
    ``max_angle`` (in (0, pi)): ``c > cos(max_angle)``, with the arccos itself only where a
    cosine lies within :data:`_COS_BAND` of that (either side could round the other way)."""
    limit = np.cos(max_angle)
    smallest = row_min(cosines)
    ok = smallest > limit + _COS_BAND
    near = np.flatnonzero(~ok & (smallest >= limit - _COS_BAND))
    if len(near):
        angles = np.arccos(np.clip(cosines[near], -1.0, 1.0))
        ok[near] = (max_angle - angles).min(axis=-1) > 0
    return ok


def _moving_lower(geo):
    """Whether the links' lower ends move between the poses (the Hexaglide's sliders; the
    Stewart's base joints do not, whatever the array's layout)."""
    lower = geo.lower
    if lower.ndim < 3 or lower.strides[0] == 0:
        return False
    return not np.all(lower == lower[:1])


# poses per piece of _pair_distances: its ~40 temporaries (poses x 15 pairs) then stay in
# the cache (about twice as fast as all poses at once)
_PAIR_POSES = 500


def _pair_distances(low, top):
    """(k, 15) exact distances between the leg segments ``low``-``top`` (k, 6, 3) of k poses
    (component-first: :func:`segment_distances_c`)."""
    i, j = _PAIRS[:, 0], _PAIRS[:, 1]
    low, top = (np.ascontiguousarray(np.moveaxis(x, -1, 0)) for x in (low, top))   # (3, k, 6)
    pieces = [segment_distances_c(low[:, p][..., i], top[:, p][..., i], low[:, p][..., j],
                                  top[:, p][..., j])
              for p in (slice(a, a + _PAIR_POSES) for a in range(0, low.shape[1], _PAIR_POSES))]
    return pieces[0] if len(pieces) == 1 else np.concatenate(pieces)


# poses gathered at once from an array whose poses are scattered in memory (the
# component-first model's layout) above which the gather reads a grid-first copy instead
_FEW_GATHERED = 256


def _gatherer(x):
    """``x[positions]`` of an array over the poses (grid first); many positions are read
    from a grid-first contiguous copy of ``x``, made once (a component-first array keeps a
    pose's components far apart: a gather would touch a cache line per number)."""
    copy = []
    scattered = not (x.flags.c_contiguous or x.strides[0] == 0)

    def take(pos):
        if scattered and not copy and len(pos) > _FEW_GATHERED:
            copy.append(np.ascontiguousarray(x))
        return (copy[0] if copy else x)[pos]
    return take


def _gram(jac):
    """``J^T J`` of a batch (matmul: faster than einsum on 6 x 6)."""
    return np.swapaxes(jac, -1, -2) @ jac


def _link_sure(cfg, d, move):
    """Where the anchors' pair distances ``d`` (k, 15), each leg's ends moved by at most
    ``move`` (k, 6), surely keep every pair above ``min_link_distance``: first the nearest
    pair against the largest move, then pair by pair where that does not decide."""
    limit = cfg.min_link_distance
    margin = _SAFETY * limit
    sure = d.min(axis=-1) - 2.0 * move.max(axis=-1) - limit > margin
    todo = np.flatnonzero(~sure)
    if len(todo):
        pair = (d[todo] - move[todo][:, _PAIRS[:, 0]] - move[todo][:, _PAIRS[:, 1]]).min(axis=-1)
        sure[todo] = pair - limit > margin
    return sure


def _link_ok(cfg, geo, rows, step):
    """Link-distance limit at the poses ``rows`` (:func:`.anchor_bounds.bounded`: the segments' distances
    exact at anchors; a block's leg ends moved by at most their spread)."""
    limit = cfg.min_link_distance
    every = len(rows) == len(geo.joints)
    top = geo.joints if every else geo.joints[rows]
    low = geo.lower if every or geo.lower.strides[0] == 0 else geo.lower[rows]
    top_at, low_at = _gatherer(top), _gatherer(low)

    def distances(pos):
        return _pair_distances(low_at(pos), top_at(pos))

    def exact(pos):
        return distances(pos).min(axis=-1) - limit > 0

    if len(rows) < FEW_POSES:
        with np.errstate(invalid='ignore'):
            return exact(np.arange(len(rows)))
    fixed = not _moving_lower(geo)

    def moved(starts, size, anchors):
        move = norm(spread(top, starts, size, anchors))
        if not fixed:
            move = np.maximum(move, norm(spread(low, starts, size, anchors)))
        return move

    def pose_moved(pos, anchors):
        move = norm(top_at(pos) - top_at(anchors))
        if not fixed:
            move = np.maximum(move, norm(low_at(pos) - low_at(anchors)))
        return move

    with np.errstate(invalid='ignore'):
        return bounded(len(rows), step, distances, moved, pose_moved,
                        lambda d, move: _link_sure(cfg, d, move), exact)


def _weyl_sure(cfg, smin, smax, dj):
    """Where singular values ``smin``/``smax`` of an anchor, the matrix moved by at most
    ``dj`` (Frobenius), surely keep ``cond < max_condition`` (Weyl)."""
    low = smin - dj
    return ((smax + dj) < cfg.max_condition * (1.0 - _SAFETY) * low) & (low > 0)


def _singularity_ok(cfg, geo, rows, step):
    """``cond(J_p) < max_condition`` at the poses ``rows`` (:func:`.anchor_bounds.bounded`: singular values
    exact at anchors; a block's ``J_p`` moved by at most its entries' spread, Weyl)."""
    jac = geo.jacobian
    here = jac if len(rows) == len(jac) else jac[rows]
    at = _gatherer(here)

    def exact(pos):
        return cfg.max_condition - condition_number(at(pos)) > 0

    if len(rows) < FEW_POSES:
        return exact(np.arange(len(rows)))

    def distance(pos, anchors):     # ||J - J_anchor||_F per pose
        return norm((at(pos) - at(anchors)).reshape(len(pos), -1))

    def singular_values(pos):
        eig = np.linalg.eigvalsh(_gram(at(pos)))
        return np.sqrt(eig[:, [0, -1]])

    def sure(sv, dj):
        return _weyl_sure(cfg, sv[:, 0], sv[:, 1], dj)

    with np.errstate(invalid='ignore'):
        return bounded(len(rows), step, singular_values,
                        lambda starts, size, anchors: norm(
                            spread(here, starts, size, anchors).reshape(len(starts), -1)),
                        distance, sure, exact)


def kinematic_check(robot, P, R, geo, step=None):
    """``(ok, first violated limit)`` of poses ``P`` (N, 3), ``R`` (N, 3, 3) with leg
    geometry ``geo``: exactly :func:`plain_feasible`'s answer, at a fraction of its cost.

    Reach and strokes are cheap and evaluated everywhere, the joint angles as cosines
    (:func:`_angles_ok`). The link distances and ``cond(J_p)`` (needed only where those hold)
    are evaluated exactly at anchor poses (the middle of each block of ``step`` consecutive
    poses, default :data:`ANCHOR_STEP`) and bounded at the other poses of the block, decided
    where the bound is conclusive:

    - a segment distance changes by at most the sum of the largest end displacements of the
      two segments, so ``d >= d_anchor - move_a - move_b``;
    - singular values are 1-Lipschitz in the matrix (Weyl):
      ``|sigma(J) - sigma(J_anchor)| <= ||J - J_anchor||_F``.

    Each bound is tried first for a whole block at once (the displacement bounded by the
    per-component spread of the block's values around the anchor's: no per-pose work), then
    pose by pose in the blocks it did not decide. Poses neither decides (close to a limit,
    or far from their anchor) are evaluated exactly: no pose is skipped and no limit relaxed.
    """
    cfg = robot.config
    step = ANCHOR_STEP if step is None else int(step)
    n = len(P)
    reach = np.asarray(robot.reachable(P, R), dtype=bool).reshape(n)
    lo, hi = cfg.stroke
    with np.errstate(invalid='ignore'):
        # q > lo exactly where q - lo > 0 (IEEE subtraction), as kinematic_margins tests it
        q = geo.q
        stroke = reach & (row_min(q) > lo) & (row_max(q) < hi)
        base, plat = robot.joint_cosines(geo, R)
        base_ok = stroke & _angles_ok(base, cfg.base_max_angle)
        plat_ok = base_ok & _angles_ok(plat, cfg.platform_max_angle)
    # which limit fails first only matters where all before it hold
    rows = np.flatnonzero(plat_ok)
    link_ok = np.zeros(n, dtype=bool)
    sing_ok = np.zeros(n, dtype=bool)
    if len(rows):
        link_ok[rows] = _link_ok(cfg, geo, rows, step)
        rows = rows[link_ok[rows]]
    if len(rows):
        sing_ok[rows] = _singularity_ok(cfg, geo, rows, step)
    # nested: the number of limits held is the position of the first violated one
    held = (reach.view(np.int8) + stroke.view(np.int8) + base_ok.view(np.int8)
            + plat_ok.view(np.int8) + link_ok.view(np.int8) + sing_ok.view(np.int8))
    return sing_ok, _FIRST[held]
