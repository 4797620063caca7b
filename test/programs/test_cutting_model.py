"""The cutting force model (docs/method.md Eq. 14a): a plunge pushes along the spindle axis,
no feed forms no chip, the wrench is continuous in the feed direction and never aimed by
sideways tip speeds below resolution, M4 mirrors it; Eq. 14 is unchanged for sideways feeds."""
from dataclasses import replace

import numpy as np
import pytest

from support.paths import ROOT

from lap_planner.contours.base import MotionSamples, cutting_direction, feed_axial
from lap_planner.dynamics import cutting_weights, cutting_wrench, cutting_wrench_c
from lap_planner.programs.contour import ProgramContour, load_program
from lap_planner.programs.gcode import read_gcode
from lap_planner.programs.placement import Placement, place
from lap_planner.robots import load_robot



@pytest.fixture(scope='module')
def stewart():
    return load_robot(ROOT / 'config' / 'stewart.yaml')


def _samples(tangent, w, spin=None):
    """Samples at rest with the tool axis ``w`` and tip tangents ``tangent`` (N, 3)."""
    n = len(tangent)
    z = np.zeros((n, 3))
    u = np.cross(w, [0.3, 0.7, 0.1])
    u /= np.linalg.norm(u, axis=-1)[:, None]
    R0 = np.stack([u, np.cross(w, u), w], axis=-1)
    return MotionSamples(np.arange(n, dtype=float), z, z, z, R0, z, z,
                         cutting_direction(tangent, w, fallback=u), spin=spin,
                         feed_axial=feed_axial(tangent, w))


def _both(config, s, f=1.0):
    a = cutting_wrench(config, s, np.full(len(s), f))
    b = cutting_wrench_c(config, s, f).T
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)
    return a


def test_a_plunge_pushes_along_the_axis_against_the_feed(stewart):
    cfg = stewart.config
    w = np.tile([0.0, 0.0, 1.0], (2, 1))
    # feed along -w and along +w, with a sideways tip speed far below resolution
    s = _samples(np.array([[1e-9, 0.0, -1.0], [0.0, 1e-8, 1.0]]), w)
    wrench = _both(cfg, s, 257.0)
    np.testing.assert_allclose(wrench[:, :3], 257.0 * cfg.k_a * np.array([[0, 0, 1],
                                                                          [0, 0, -1]]),
                               atol=1e-5)
    # the cutting torque resists the (M3) spin about w
    np.testing.assert_allclose(wrench[:, 3:], -257.0 * cfg.tool_radius * w, atol=1e-5)


def test_the_wrench_is_continuous_through_the_axis(stewart):
    """Feed directions turning through the spindle axis (and past it): the wrench changes
    by at most a bounded multiple of the turn, nowhere a step."""
    cfg = stewart.config
    theta = np.linspace(-0.2, np.pi + 0.2, 20001)
    w = np.tile([0.0, 0.0, 1.0], (len(theta), 1))
    tangent = np.stack([np.cos(theta), 0 * theta, -np.sin(theta)], 1)
    wrench = _both(cfg, _samples(tangent, w))
    step = np.abs(np.diff(wrench, axis=0)).max() / (theta[1] - theta[0])
    assert step < 10.0
    # sideways feeds within the plunge angle: Eq. 14 exactly (full force, no thrust)
    side = np.abs(np.sin(theta)) < np.sin(cfg.plunge_angle) - 1e-6
    assert np.allclose(np.linalg.norm(wrench[side, :2], axis=1),
                       np.hypot(1.0, cfg.k_r)) and np.allclose(wrench[side, 2], 0.0)


def test_m4_mirrors_the_radial_part_and_the_torque(stewart):
    cfg = stewart.config
    w = np.tile([0.0, 0.0, 1.0], (3, 1))
    tangent = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.6, 0.0, -0.8]])
    cw = _both(cfg, _samples(tangent, w, spin=np.full(3, 1000.0)))
    ccw = _both(cfg, _samples(tangent, w, spin=np.full(3, -1000.0)))
    s = _samples(tangent, w)
    u_t, u_n = s.u_t, np.cross(w, s.u_t)
    for wr, sign in ((cw, 1.0), (ccw, -1.0)):
        g = cutting_weights(cfg, replace(s, spin=np.full(3, sign)))
        g = np.ones(3) if g is None else g[0]
        np.testing.assert_allclose(np.einsum('ni,ni->n', wr[:, :3], u_n), sign * cfg.k_r * g)
        np.testing.assert_allclose(wr[:, 5], -sign * cfg.tool_radius)     # against the spin


def test_sideways_contours_keep_eq_14(stewart, circle):
    s = circle.sample(np.linspace(0, circle.duration, 101), stewart.config.tool_length)
    assert cutting_weights(stewart.config, s) is None


def _plunge_contour(robot):
    text = 'G21\nG0 X0 Y0 Z5\nS18000 M3\nG1 Z-2 F300\nG1 X20 F600\nG0 Z5\n'
    tp = place(read_gcode(text, source='plunge'), Placement(np.eye(3), np.array([0, 0, 0.25])))
    return ProgramContour(tp, robot_config=robot.config)


def test_a_programs_plunge_has_no_sideways_force(stewart):
    c = _plunge_contour(stewart)
    law = c.time_law
    t0, t1 = law.time_at(law.S[[0, 1]])
    t = np.linspace(t0, t0 + 0.7 * (t1 - t0), 2001)[1:]   # inside the plunge, off the blend
    s = c.sample(t, stewart.config.tool_length)
    assert c.cutting_mask(t).all()
    wrench = cutting_wrench(stewart.config, s, np.full(len(t), 257.0))
    assert np.abs(wrench[:, :2]).max() < 1e-3               # today: the full 257 N sideways
    np.testing.assert_allclose(wrench[:, 2], -257.0 * stewart.config.k_a * np.sign(s.w[:, 2]),
                               rtol=1e-6)


def test_no_feed_no_chip_on_rotary_only_moves_and_dwells(stewart):
    """tilt_5axis's ``G1 A0 C360`` turns the tool about its tip: no cutting force there (the
    spindle runs); a dwell forms no chip either."""
    c = load_program(ROOT / 'config' / 'jobs' / 'tilt_5axis.yaml', robot=stewart)
    law = c.time_law
    rotary = np.flatnonzero((law.tip_length < 1e-7) & law.cutting)
    assert len(rotary) and not c.chip[rotary].any()
    t = 0.5 * (law.time_at(law.S[rotary]) + law.time_at(law.S[rotary + 1]))
    assert law.cutting_at(t).all() and not c.cutting_mask(t).any()
    assert any(abs(x - y) < 1e-9 for x in c.cutting_switches()
               for y in law.time_at(law.S[rotary]))
