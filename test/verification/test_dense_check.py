"""The cheaper 1 kHz dense check keeps its verdicts: block bounds (whole blocks of poses at
once, split where they do not decide), joint angles compared as cosines, the contour's samples
written out, the force excess computed once. Each is compared with a plain evaluation of the
same quantity at every instant."""
import dataclasses

import numpy as np
import pytest

from lap_planner import verification
from lap_planner.constraints import anchor_bounds as ab
from lap_planner.constraints import kinematic_limits as kl
from lap_planner.contours.base import MotionSamples, cutting_direction
from lap_planner.geometry import row_max, row_min
from lap_planner.robots.base import platform_orientation

from test_verification_bounds import extremes, force, plain_dense_check, trajectory


def _plain_bounded(x, step):
    """:func:`ab.bounded` on a scalar limit ``x > 0`` along a sequence (exact value at
    anchors, moved by at most the spread of ``x``)."""
    calls = {'exact': 0}

    def exact(pos):
        calls['exact'] += len(pos)
        return x[pos] > 0

    def moved(starts, size, anchors):
        return ab.spread(x, starts, size, anchors)

    ok = ab.bounded(len(x), step, lambda pos: x[pos], moved,
                     lambda pos, anchors: np.abs(x[pos] - x[anchors]),
                     lambda v, move: v - move > 0, exact)
    return ok, calls['exact']


@pytest.mark.parametrize('step', [1, 5, 8, 9, 32, 100, 5000])
def test_the_block_bound_gives_the_exact_verdict_of_any_sequence(step):
    """A random walk through zero (smooth stretches, jumps, a short failing stretch, a single
    failing instant inside a long good block): the bounded verdict is the exact one."""
    rng = np.random.default_rng(step)
    x = np.cumsum(rng.normal(0.0, 0.05, 3001)) + 1.0
    x[1500:1503] = -0.01                # three instants fail, between anchors
    x[2200] = -1e-9                     # one instant fails just, in a smooth stretch
    x[2600:] = np.abs(x[2600:]) + 0.5   # a long good stretch: whole blocks decided at once
    ok, exact = _plain_bounded(x, step)
    assert np.array_equal(ok, x > 0)
    assert not ok[1500:1503].any() and not ok[2200]
    if 8 < step <= 100:         # the bound decided most instants
        assert exact < len(x) // 2, exact


def test_the_spread_is_the_same_in_either_layout_and_gathered():
    """Grid-first and grid-last (component-first) arrays, all blocks or some: the largest
    deviation from the anchor, per block and component, as a loop over blocks finds it."""
    rng = np.random.default_rng(4)
    x = rng.normal(size=(1001, 6, 3))
    grid_last = np.moveaxis(np.ascontiguousarray(np.moveaxis(x, 0, -1)), -1, 0)
    # (3, 6, N) in memory, as the model's leg vectors: components in another order
    legs_last = np.ascontiguousarray(x.transpose(2, 1, 0)).transpose(2, 1, 0)
    assert ab.grid_last_order(grid_last) == (0, 1) and ab.grid_last_order(legs_last) == (1, 0)
    assert ab.grid_last_order(x) is None
    for size in (1, 7, 32, 1001, 2000):
        starts = np.arange(0, len(x), size)
        for pick in (slice(None), slice(1, None, 3)):
            st = starts[pick]
            anchors = (st + np.minimum(st + size, len(x)) - 1) // 2
            expect = np.array([np.abs(x[a:a + size] - x[c]).max(axis=0)
                               for a, c in zip(st, anchors)]).reshape((len(st), 6, 3))
            for arr in (x, grid_last, legs_last):
                assert np.array_equal(ab.spread(arr, st, size, anchors), expect), size
    # as many blocks as a tiling has, but not the tiling: gathered, not reduced as a view
    st = np.append(np.arange(0, 900, 100), 950)
    anchors = st + 3
    expect = np.array([np.abs(x[a:a + 100] - x[c]).max(axis=0) for a, c in zip(st, anchors)])
    for arr in (x, grid_last, legs_last):
        assert np.array_equal(ab.spread(arr[:1000], st, 100, anchors), expect)


def test_row_min_and_row_max_equal_numpy_with_nan():
    rng = np.random.default_rng(3)
    for k in (1, 2, 6, 15):
        x = rng.normal(size=(50, k))
        x[7, k // 2] = np.nan
        assert np.array_equal(row_min(x), x.min(axis=-1), equal_nan=True)
        assert np.array_equal(row_max(x), x.max(axis=-1), equal_nan=True)


def test_a_joint_exactly_at_its_limit_gives_the_plain_verdict(robots, circle):
    """The limit set to a joint's own computed deflection (margin exactly zero: fails), and
    one float above it (holds there): the cosine test hands these to the angle itself."""
    t = verification.dense_times(circle.duration, 50.0)
    for name, robot in robots.items():
        samples = circle.sample(t, robot.config.tool_length)
        phi = trajectory(robot, circle)(t, 0)
        R = platform_orientation(samples.R0, phi)
        geo = robot.geometry(samples.P, R)
        base, plat = robot.joint_angles(geo, R)
        for key, angles in (('base_max_angle', base), ('platform_max_angle', plat)):
            worst = float(angles.max())
            for limit in (worst, np.nextafter(worst, 4.0), np.nextafter(worst, 0.0)):
                tight = type(robot)(dataclasses.replace(robot.config, **{key: limit}))
                ok, why = kl.kinematically_feasible(tight, samples, phi)
                ok0, why0 = kl.plain_feasible(tight, samples, phi)
                assert np.array_equal(ok, ok0) and np.array_equal(why, why0), (name, key)
                assert ok.all() == (limit > worst), (name, key, limit)


def _tight(robot, limit, worst, crossed):
    """The robot with ``limit`` crossed by the fraction ``crossed`` of the trajectory's worst
    value (< 0: held by that margin)."""
    value = worst * (1 + crossed) if limit == 'link_distance' else worst * (1 - crossed)
    key = {'link_distance': 'min_link_distance', 'singularity': 'max_condition'}[limit]
    return type(robot)(dataclasses.replace(robot.config, **{key: value}))


@pytest.mark.slow
@pytest.mark.parametrize('limit', ['link_distance', 'singularity'])
def test_a_limit_crossed_between_anchors_at_1khz_is_caught(robots, circle, limit):
    """At 1 kHz with the dense check's blocks (and larger ones, that must split): a limit
    tightened to inside the trajectory's worst value (just, or by 2 %: the bounds then decide
    poses near the failing ones) fails at some instants, not all of them anchors; the bounded
    check finds exactly the plain check's instants and message."""
    t = verification.dense_times(circle.duration, 1000.0)[:4001]
    for name, robot in robots.items():
        traj = trajectory(robot, circle)
        samples = circle.sample(t, robot.config.tool_length)
        phi = traj(t, 0)
        worst = extremes(robot, samples, phi)[limit]
        if worst is None:       # the Stewart's nearest legs: a constant distance
            continue
        for crossed in (1e-7, 0.02, -1e-7):
            tight = _tight(robot, limit, worst, crossed)
            motion = tight.motion(samples, phi, traj(t, 1), traj(t, 2))
            ok0, why0 = kl.plain_feasible(tight, samples, phi)
            for step in (kl.DENSE_STEP, 4 * kl.DENSE_STEP, 1000):
                ok, why = kl.kinematically_feasible(tight, samples, phi, R=motion.R,
                                                    geo=motion.geometry, step=step)
                assert np.array_equal(ok, ok0) and np.array_equal(why, why0), (name, step)
            if crossed > 0:
                bad = np.flatnonzero(~ok0)
                assert 0 < len(bad) < len(t) and set(why0[bad]) == {limit}, name
                assert np.any(bad % kl.DENSE_STEP != kl.DENSE_STEP // 2 - 1), name
            else:
                assert ok0.all()
        tight = _tight(robot, limit, worst, 1e-7)
        check = verification.dense_check(tight, circle, 1000.0, traj, force)
        assert check == plain_dense_check(tight, circle, 1000.0, traj, force)
        assert not check.kinematics_ok and f'the {limit} limit fails' in check.kinematics_error


def _circle_sample_by_products(contour, t, tool_length):
    """The paper circle's samples as matrix and vector products (the code before it was
    written out component by component)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    th, thd, thdd = contour.theta(t)
    c, s = np.cos(th), np.sin(th)
    zero = np.zeros_like(th)
    radial = np.stack([c, s, zero], axis=-1)
    tangent = np.stack([-s, c, zero], axis=-1)
    k = np.array([0.0, 0.0, 1.0])
    rz = np.zeros(th.shape + (3, 3))
    rz[..., 0, 0], rz[..., 0, 1], rz[..., 1, 0], rz[..., 1, 1] = c, -s, s, c
    rz[..., 2, 2] = 1.0
    R0 = rz @ contour.tilt
    w = R0[..., :, 2]
    tip_tangent = contour.radius * tangent + tool_length * np.cross(k, w)
    return MotionSamples(
        t=t, P=contour.centre + contour.radius * radial,
        P_dot=contour.radius * thd[:, None] * tangent,
        P_ddot=contour.radius * (thdd[:, None] * tangent - thd[:, None] ** 2 * radial),
        R0=R0, omega0=thd[:, None] * k, alpha0=thdd[:, None] * k,
        u_t=cutting_direction(tip_tangent, w))


def test_the_circle_samples_equal_the_products_bit_for_bit(circle):
    rng = np.random.default_rng(5)
    for t in (verification.dense_times(circle.duration, 1000.0),
              rng.uniform(-1.0, circle.duration + 1.0, 500), np.array([0.0, circle.duration])):
        for tool_length in (0.0, 0.137):
            a = circle.sample(t, tool_length)
            b = _circle_sample_by_products(circle, t, tool_length)
            for key in MotionSamples.__dataclass_fields__:
                assert np.array_equal(getattr(a, key), getattr(b, key)), key


def _same(v, w):
    """Violations equal field by field (NaN equal to NaN)."""
    return all(np.array_equal(a, b, equal_nan=True) for a, b in
               zip(dataclasses.astuple(v), dataclasses.astuple(w)))


def test_the_dense_evaluation_shares_one_excess(robots, circle):
    """The violation and the per-instant fraction from the instants with an excess equal the
    plain functions of the forces: with excesses, without any, and with a NaN force."""
    robot = robots['hexaglide']
    traj = trajectory(robot, circle)
    t = verification.dense_times(circle.duration, 1000.0)[:3001]
    for force_n in (300.0, 0.0):
        ev = verification.evaluate_dense(robot, circle, t, traj(t, 0), traj(t, 1), traj(t, 2),
                                         np.full(len(t), force_n))
        worst = verification.force_violation(t, ev.tau, ev.lower, ev.upper)
        assert (worst.newtons > 0) == (force_n > 0), worst
        for tau in (ev.tau, np.where(np.arange(len(t))[:, None] == 7, np.nan, ev.tau)):
            e = dataclasses.replace(ev, tau=tau)
            plain = verification.force_violation(t, e.tau, e.lower, e.upper)
            assert _same(e.violation(), plain), (force_n, e.violation(), plain)
            frac = (np.maximum(np.maximum(e.tau - e.upper, e.lower - e.tau), 0.0)
                    / (e.upper - e.lower)).max(axis=1)
            assert np.array_equal(e.excess_fraction(), frac, equal_nan=True)
