"""The bounded kinematic check (verification at the dense rate, the band scan) gives the
plain evaluation's answer: the same mask, the same first-failing limit, the same verdict and
message, the same band. Trajectories are made to cross each limit between grid points by
tightening that limit to just inside the worst value the trajectory reaches."""
import dataclasses

import numpy as np
import pytest

from lap_planner import verification
from lap_planner.constraints import kinematic_limits as kl
from lap_planner.constraints import phi_bounds as pb
from lap_planner.constraints.kinematic_limits import (_PAIRS, kinematic_margins,
                                                      kinematically_feasible, plain_feasible)
from lap_planner.geometry import condition_number, segment_distances
from lap_planner.robots.base import platform_orientation

RATE = 250.0       # Hz: fewer instants than 1 kHz, so anchors lie further apart


def trajectory(robot, contour, amplitude=0.3, rate=1.7):
    """A smooth phi(t) around the plan's reference (home orientation), ``traj(t, nu)``."""
    home = robot.home_rotation()

    def traj(t, nu):
        p, pd, pdd = contour.reference_phi(t, home)
        wave = amplitude * np.array([np.sin(rate * t), rate * np.cos(rate * t),
                                     -rate**2 * np.sin(rate * t)])
        return (p, pd, pdd)[nu] + wave[nu]
    return traj


def force(t):
    return np.full(len(t), 120.0)


def plain_dense_check(robot, contour, rate, traj, force):
    """The dense check as written before the bounds: every limit exactly at every instant."""
    worst, message = None, ''
    for t in verification.dense_chunks(contour.duration, rate):
        ev = verification.evaluate_dense(robot, contour, t, traj(t, 0), traj(t, 1),
                                         traj(t, 2), force(t))
        v = verification.force_violation(t, ev.tau, ev.lower, ev.upper)
        if worst is None:
            worst = v
        else:
            first = worst if worst.fraction >= v.fraction else v
            worst = verification.Violation(newtons=max(worst.newtons, v.newtons),
                                           fraction=first.fraction, time=first.time,
                                           actuator=first.actuator)
        if not message:
            ok, why = plain_feasible(robot, ev.samples, ev.phi)
            if not np.all(ok):
                i = int(np.argmin(ok))
                message = (f'the {why[i]} limit fails at t = {t[i]:.4f} s (phi = '
                           f'{ev.phi[i]:.4f} rad) between grid points')
    n = verification.dense_count(contour.duration, rate)
    return verification.DenseCheck(force=worst, rate=float((n - 1) / contour.duration),
                                   kinematics_ok=not message, kinematics_error=message)


def extremes(robot, samples, phi):
    """The trajectory's worst value of each limit's quantity over the instants."""
    R = platform_orientation(samples.R0, phi)
    geo = robot.geometry(samples.P, R)
    base, plat = robot.joint_angles(geo, R)
    dist = segment_distances(geo.lower[:, _PAIRS[:, 0]], geo.joints[:, _PAIRS[:, 0]],
                             geo.lower[:, _PAIRS[:, 1]], geo.joints[:, _PAIRS[:, 1]])
    nearest = dist.min(axis=1)
    # the Stewart's nearest legs are closest at their fixed base joints: a constant distance
    # a trajectory cannot cross at a few instants (the random poses below cover it)
    varies = nearest.max() - nearest.min() > 1e-6
    return {'stroke': geo.q.max(), 'base_joint': base.max(), 'platform_joint': plat.max(),
            'link_distance': nearest.min() if varies else None,
            'singularity': condition_number(geo.jacobian).max()}


def tightened(robot, limit, worst, side):
    """The robot with ``limit`` set just inside (side -1: crossed) or just outside (+1: held)
    the trajectory's worst value."""
    cfg = robot.config
    eps = side * 1e-7
    change = {
        'stroke': {'stroke': np.array([cfg.stroke[0], worst * (1 + eps)])},
        'base_joint': {'base_max_angle': worst * (1 + eps)},
        'platform_joint': {'platform_max_angle': worst * (1 + eps)},
        'link_distance': {'min_link_distance': worst * (1 - eps)},
        'singularity': {'max_condition': worst * (1 + eps)},
    }[limit]
    return type(robot)(dataclasses.replace(cfg, **change))


@pytest.fixture(scope='module')
def dense(robots, circle):
    out = {}
    for name, robot in robots.items():
        t = verification.dense_times(circle.duration, RATE)
        traj = trajectory(robot, circle)
        samples = circle.sample(t, robot.config.tool_length)
        out[name] = (traj, samples, traj(t, 0), extremes(robot, samples, traj(t, 0)))
    return out


@pytest.mark.slow
@pytest.mark.parametrize('limit', ['stroke', 'base_joint', 'platform_joint', 'link_distance',
                                   'singularity'])
def test_a_crossed_limit_gives_the_plain_verdict_and_message(robots, circle, dense, limit):
    for name, robot in robots.items():
        traj, samples, phi, worst = dense[name]
        if worst[limit] is None:
            assert name == 'stewart' and limit == 'link_distance'
            continue
        for side in (-1, 1):
            tight = tightened(robot, limit, worst[limit], side)
            ok, why = kinematically_feasible(tight, samples, phi)
            ok0, why0 = plain_feasible(tight, samples, phi)
            assert np.array_equal(ok, ok0) and np.array_equal(why, why0), (name, limit, side)
            if side < 0:      # crossed at a few instants only, and that limit fails there
                assert 0 < np.count_nonzero(~ok) < len(ok) // 4, (name, limit)
                assert set(why[~ok]) == {limit}
            else:
                assert ok.all(), (name, limit)
            check = verification.dense_check(tight, circle, RATE, traj, force)
            plain = plain_dense_check(tight, circle, RATE, traj, force)
            assert check == plain, (name, limit, side)
            assert check.kinematics_ok == (side > 0)
            if side < 0:
                assert f'the {limit} limit fails' in check.kinematics_error


@pytest.mark.slow
def test_the_1khz_check_of_a_plan_matches_the_plain_one(robots, circle):
    robot = robots['stewart']
    traj = trajectory(robot, circle, amplitude=0.2)
    check = verification.dense_check(robot, circle, 1000.0, traj, force)
    assert check == plain_dense_check(robot, circle, 1000.0, traj, force)
    assert check.kinematics_ok


@pytest.mark.slow
def test_random_poses_near_and_beyond_every_limit_match_the_plain_margins(robots, circle):
    """Poses in random order (anchors are then poor neighbours) over a wide phi range: many
    unreachable or infeasible, every limit represented."""
    rng = np.random.default_rng(11)
    for name, robot in robots.items():
        t = np.sort(rng.uniform(0, circle.duration, 3000))
        samples = circle.sample(t, robot.config.tool_length)
        ref = circle.reference_phi(t, robot.home_rotation())[0]
        phi = ref + rng.uniform(-2.5, 2.5, len(t))
        ok, why = kinematically_feasible(robot, samples, phi)
        ok0, why0 = plain_feasible(robot, samples, phi)
        assert np.array_equal(ok, ok0) and np.array_equal(why, why0), name
        assert len(set(why0)) >= 4, set(why0)
        # and the margins' own sign agrees with the mask
        margins = kinematic_margins(robot, samples.P, platform_orientation(samples.R0, phi))
        assert np.array_equal(ok0, np.all([margins[k] > 0 for k in kl.LIMITS], axis=0))


@pytest.mark.parametrize('step', [1, 3, 8, 50])
def test_every_anchor_step_gives_the_same_answer(robots, circle, dense, step):
    robot = robots['hexaglide']
    _, samples, phi, worst = dense['hexaglide']
    tight = tightened(robot, 'link_distance', worst['link_distance'], -1)
    R = platform_orientation(samples.R0, phi)
    geo = tight.geometry(samples.P, R)
    ok, why = kl.kinematic_check(tight, samples.P, R, geo, step=step)
    ok0, why0 = plain_feasible(tight, samples, phi)
    assert np.array_equal(ok, ok0) and np.array_equal(why, why0)


def _plain_band(monkeypatch, robot, samples, ref):
    with monkeypatch.context() as m:
        m.setattr(pb, '_poses_feasible', kl.plain_poses_feasible)
        moved = pb.check_workspace(robot, samples, ref)
        return moved, pb.phi_bounds(robot, samples, moved)


@pytest.mark.slow
def test_the_band_equals_the_plain_scan(robots, circle, monkeypatch):
    for name, robot in robots.items():
        s = circle.grid(60, robot.config.tool_length)
        ref = circle.reference_phi(s.t, robot.home_rotation())[0]
        moved0, plain = _plain_band(monkeypatch, robot, s, ref)
        moved = pb.check_workspace(robot, s, ref)
        band = pb.phi_bounds(robot, s, moved)
        assert np.array_equal(moved, moved0)
        for side in ('lower', 'upper'):
            assert np.max(np.abs(getattr(band, side) - getattr(plain, side))) <= 1e-9, name
            assert np.array_equal(getattr(band, side + '_limit'),
                                  getattr(plain, side + '_limit')), name
