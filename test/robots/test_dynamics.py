"""Dynamics: Eq. 25 reproduces Eq. 16, d tau/d phi, power balance, static equilibrium."""
import copy

import numpy as np

from support.cases import wobble
from lap_planner.config import GRAVITY
from lap_planner.contours.base import MotionSamples
from lap_planner.dynamics import (actuator_forces, cutting_wrench, dtau_dphi, energy,
                                  linearise, parametric_coefficients, spindle_motor_power)
from lap_planner.robots import make_robot


def _random_points(robot, circle, seed, n, spread):
    """``n`` random times of the circle: the random stream, the samples and a phi within
    ``spread`` of the reference."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, circle.duration, n)
    s = circle.sample(t, robot.config.tool_length)
    phi = circle.reference_phi(t)[0] + rng.uniform(-spread, spread, n)
    return rng, s, phi


def test_parametric_form_reproduces_full_dynamics(robot, circle):
    n = 40
    rng, s, phi = _random_points(robot, circle, 4, n, 0.25)
    par = parametric_coefficients(robot, s, phi)
    for _ in range(3):
        pd, pdd, f = rng.normal(0, 2, n), rng.normal(0, 20, n), rng.uniform(0, 300, n)
        full = actuator_forces(robot, s, phi, pd, pdd, f)
        np.testing.assert_allclose(par.forces(pd, pdd, f), full, rtol=1e-9,
                                   atol=1e-9 * np.abs(full).max())


def test_dtau_dphi_matches_finite_differences(robot, circle):
    n = 20
    rng, s, phi = _random_points(robot, circle, 5, n, 0.2)
    pd, pdd, f = rng.normal(0, 1, n), rng.normal(0, 5, n), rng.uniform(0, 200, n)
    h = 1e-6
    fd = (actuator_forces(robot, s, phi + h, pd, pdd, f)
          - actuator_forces(robot, s, phi - h, pd, pdd, f)) / (2 * h)
    exact = dtau_dphi(robot, s, phi, pd, pdd, f)
    np.testing.assert_allclose(exact, fd, atol=1e-6 * np.abs(fd).max())


def test_linearisation_is_exact_at_the_iterate_and_first_order_nearby(robot, circle):
    n = 30
    s = circle.grid(n - 1, robot.config.tool_length)
    phi, pd, pdd = wobble(circle, s.t)
    f = np.full(n, 120.0)
    lin = linearise(robot, s, phi, pd, pdd, f)
    model = (lambda a, b, c, g: lin.B * c[:, None] + lin.C * b[:, None] + lin.D * a[:, None]
             + lin.E * g[:, None] + lin.K)
    np.testing.assert_allclose(model(phi, pd, pdd, f), actuator_forces(robot, s, phi, pd, pdd, f),
                               atol=1e-9)
    errors = []
    for eps in (1e-2, 5e-3):
        d = eps * np.ones(n)
        exact = actuator_forces(robot, s, phi + d, pd + d, pdd + d, f + 100 * d)
        errors.append(np.abs(model(phi + d, pd + d, pdd + d, f + 100 * d) - exact).max())
    assert errors[1] < errors[0] / 3.0   # second-order remainder


def _power_balance(robot, circle, f):
    rng = np.random.default_rng(6)
    t = rng.uniform(0.3, circle.duration - 0.3, 25)
    h = 1e-4

    def total_energy(tt):
        return energy(robot, robot.motion(circle.sample(tt, robot.config.tool_length),
                                          *wobble(circle, tt)))

    dE = (total_energy(t + h) - total_energy(t - h)) / (2 * h)
    s = circle.sample(t, robot.config.tool_length)
    m = robot.motion(s, *wobble(circle, t))
    tau = actuator_forces(robot, s, *wobble(circle, t), f, motion=m)
    twist = np.concatenate([s.P_dot, m.omega], axis=1)
    actuators = np.sum(tau * m.q_dot, axis=1)
    cutting = np.sum(cutting_wrench(robot.config, s, np.full(len(t), f)) * twist, axis=1)
    motor = spindle_motor_power(robot, m)
    return dE, actuators, cutting, motor


def test_power_balance_closes_with_all_fourteen_bodies(robot, circle):
    """tau.q_dot + F_f.[P_dot; omega] + c spin (alpha.w) = dE/dt (docs/method.md §9)."""
    dE, actuators, cutting, motor = _power_balance(robot, circle, 150.0)
    scale = np.abs(actuators).max()
    assert scale > 1.0 and np.abs(cutting).max() > 1.0
    np.testing.assert_allclose(actuators + cutting + motor, dE, atol=1e-6 * scale)
    # without the spindle motor the balance misses by a measurable amount
    assert np.abs(actuators + cutting - dE).max() > 1e3 * np.abs(actuators + cutting
                                                                 + motor - dE).max()


def _at_rest(samples):
    z = np.zeros_like(samples.P)
    return MotionSamples(samples.t, samples.P, z, z, samples.R0, z, z, samples.u_t)


def test_static_equilibrium_balances_the_weight(robot, circle):
    """At rest, gravity only: J_p^T tau is the gradient of the potential energy, and with
    massless links it equals minus the weight wrench of platform and spindle about P."""
    s = _at_rest(circle.sample(np.array([0.0, 2.5, 6.0]), robot.config.tool_length))
    phi = circle.reference_phi(s.t)[0]
    tau = actuator_forces(robot, s, phi, 0.0, 0.0, 0.0)
    m = robot.motion(s, phi)
    jt_tau = np.einsum('nji,nj->ni', m.jacobian, tau)
    # potential energy gradient by finite differences of body positions
    from lap_planner.geometry import axis_angle

    def potential(P, R):
        ss = MotionSamples(s.t[:1], P[None], *(np.zeros((1, 3)),) * 2, R[None],
                           np.zeros((1, 3)), np.zeros((1, 3)), s.u_t[:1])
        mm = robot.motion(ss, np.zeros(1))
        return sum(-(np.asarray(b.mass) * (b.position @ GRAVITY)).sum() for b in mm.bodies)

    h = 1e-6
    for k in range(len(s)):
        grad = np.empty(6)
        for j in range(6):
            d = np.zeros(3)
            d[j % 3] = h
            if j < 3:
                grad[j] = (potential(s.P[k] + d, m.R[k]) - potential(s.P[k] - d, m.R[k])) / (2 * h)
            else:
                grad[j] = (potential(s.P[k], axis_angle(d / h, h) @ m.R[k])
                           - potential(s.P[k], axis_angle(d / h, -h) @ m.R[k])) / (2 * h)
        np.testing.assert_allclose(jt_tau[k], grad, atol=1e-6)

    light = copy.deepcopy(robot.config)
    object.__setattr__(light, 'link1', type(light.link1)(1e-12, light.link1.offset,
                                                         light.link1.inertia))
    object.__setattr__(light, 'link2', type(light.link2)(1e-12, light.link2.offset,
                                                         light.link2.inertia))
    bare = make_robot(light)
    tau = actuator_forces(bare, s, phi, 0.0, 0.0, 0.0)
    jt_tau = np.einsum('nji,nj->ni', m.jacobian, tau)
    mass_p, mass_s = light.platform.mass, light.spindle.mass
    arm = light.spindle.offset * m.R[:, :, 2]
    weight = np.concatenate([np.broadcast_to((mass_p + mass_s) * GRAVITY, (len(s), 3)),
                             np.cross(arm, mass_s * GRAVITY)], axis=1)
    np.testing.assert_allclose(jt_tau + weight, 0.0, atol=1e-9)


def test_cutting_torque_resists_the_spin(robot, circle):
    """The chip resists the tool's rotation: about the spindle axis the cutting wrench's
    moment is ``-s r_t f`` (``s`` the spin's sign about ``w``, +1 for M3), so the torque's
    power on the spinning rotor is negative (docs/method.md, "The sign of the cutting
    torque"); for M3 and M4, the row-major and the component-first forms alike."""
    from dataclasses import replace
    from lap_planner.dynamics import cutting_wrench_c
    cfg, f = robot.config, 150.0
    t = np.linspace(0.1, circle.duration - 0.1, 9)
    s = circle.sample(t, cfg.tool_length)
    for sign in (1.0, -1.0):
        spun = replace(s, spin=np.full(len(t), sign * cfg.spindle_speed))
        for wrench in (cutting_wrench(cfg, spun, f), cutting_wrench_c(cfg, spun, f).T):
            axial = np.sum(wrench[:, 3:] * s.w, axis=1)
            np.testing.assert_allclose(axial, -sign * cfg.tool_radius * f, rtol=1e-9)
            assert np.all(axial * sign * cfg.spindle_speed < 0.0)
