"""The fast model paths (issue 11) reproduce the straightforward model to rounding.

``test/support/reference_model.py`` is the model as it was: every evaluation recomputes the pose,
each body's wrench goes through its 6x6 (or 3x3 factor) Jacobian, ``B``, ``C`` come from
four tiled evaluations and ``D`` from a complex-step evaluation with a complex solve. The
fast paths share one pose between rate levels, sum the links' wrenches in closed form and
form ``J_p^-T`` once; they must give the same numbers at random states of both robots.

Tolerance: 1e-12 of each quantity's largest magnitude; for the forces and their
coefficients (``tau``, ``B``, ``C``, ``D``, ``K``, ``A0..A4``), of the largest actuator
force: ``J_p^-T`` (condition numbers up to ~70 on these states) amplifies the rounding of
the summed wrenches, so both paths carry ~1e-12 of ``tau`` of float64 rounding, and ``B``,
``C`` (the reference's differences of forces at unit steps) that rounding too. An
extended-precision evaluation (:func:`test_fast_path_is_as_accurate_as_the_reference`)
shows where the floor is.
"""
import numpy as np
import pytest

from lap_planner.dynamics import (actuator_forces, dtau_dphi, force_split, generalised_force,
                                  linearise, parametric_coefficients)

from support import reference_model as ref

RTOL = 1e-12


def _states(robot, circle, seed, n=80, spread=0.3):
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, circle.duration, n)
    s = circle.sample(t, robot.config.tool_length)
    phi = circle.reference_phi(t)[0] + rng.uniform(-spread, spread, n)
    return s, phi, rng.normal(0, 2, n), rng.normal(0, 30, n), rng.uniform(0, 400, n)


FORCES = ('tau', 'B', 'C', 'D', 'K', 'tau0')


def _close(new, old, scale=None, what=''):
    scale = np.abs(old).max() if scale is None else max(scale, np.abs(old).max())
    assert scale > 0, what
    np.testing.assert_allclose(new, old, rtol=0, atol=RTOL * scale, err_msg=what)


@pytest.mark.parametrize('seed', [21, 22])
def test_linearise_equals_the_four_batch_reference(robot, circle, seed):
    s, phi, pd, pdd, f = _states(robot, circle, seed)
    new = linearise(robot, s, phi, pd, pdd, f)
    old = ref.linearise(robot, s, phi, pd, pdd, f)
    assert np.abs(old.tau).max() > 50.0 and np.abs(old.D).max() > 1.0   # real loads
    tau_scale = np.abs(old.tau).max()
    for key in old.__dict__:
        _close(getattr(new, key), getattr(old, key), tau_scale if key in FORCES else None, key)


def test_linearise_at_scalar_and_constant_arguments(robot, circle):
    """Broadcast arguments (a constant force, phi_dot = 0) take the same path."""
    s, phi, pd, pdd, f = _states(robot, circle, 23, n=7)
    new = linearise(robot, s, phi, 0.0, pdd, 150.0)
    old = ref.linearise(robot, s, phi, np.zeros(7), pdd, np.full(7, 150.0))
    for key in old.__dict__:
        _close(getattr(new, key), getattr(old, key),
               np.abs(old.tau).max() if key in FORCES else None, key)


def test_force_split_equals_the_reference_exact_evaluation(robot, circle):
    s, phi, pd, pdd, f = _states(robot, circle, 24)
    new = force_split(robot, s, phi, pd, pdd)
    old = ref.exact(robot, s, phi, pd, pdd, f)
    scale = np.abs(old['tau']).max()
    for key in ('tau0', 'a1', 'q', 'q_dot', 'R'):
        _close(getattr(new, key), old[key], scale if key in FORCES else None, key)
    _close(new.tau0 + new.a1 * f[:, None], old['tau'], what='tau')


def test_actuator_forces_and_motion_equal_the_reference(robot, circle):
    s, phi, pd, pdd, f = _states(robot, circle, 25)
    motion = robot.motion(s, phi, pd, pdd)
    old = ref.motion(robot, s, phi, pd, pdd)
    _close(actuator_forces(robot, s, phi, pd, pdd, f, motion=motion),
           ref.actuator_forces(robot, s, phi, pd, pdd, f, mot=old), what='tau')
    for key in ('q', 'q_dot', 'q_ddot', 'R', 'jacobian'):
        _close(getattr(motion, key), old[key], what=key)


def test_complex_step_derivatives_equal_the_reference(robot, circle):
    """``dtau_dphi`` (a complex motion through the fast path) = the reference's complex
    evaluation; and ``linearise``'s ``D`` (no complex solve) = both."""
    s, phi, pd, pdd, f = _states(robot, circle, 26)
    h = 1e-30
    old = ref.actuator_forces(robot, s, phi + 1j * h, pd + 0j, pdd + 0j, f).imag / h
    new = dtau_dphi(robot, s, phi, pd, pdd, f)
    scale = np.abs(ref.actuator_forces(robot, s, phi, pd, pdd, f)).max()
    _close(new, old, scale, 'dtau_dphi')
    _close(linearise(robot, s, phi, pd, pdd, f).D, old, scale, 'D')


def test_closed_form_wrenches_equal_the_bodies_jacobians(robot, circle):
    """The rate level's ``sum_b J_b^T F_b`` (closed form per leg) = the sum over the 14
    bodies' own Jacobians and wrenches (Eq. 7), which test_kinematics checks against finite
    differences of the geometry."""
    s, phi, pd, pdd, f = _states(robot, circle, 27)
    motion = robot.motion(s, phi, pd, pdd)
    _close(motion.inertial, generalised_force(motion, np.zeros((len(s), 6))), what='inertial')
    assert np.abs(motion.inertial).max() > 10.0


def test_a_batch_of_rate_levels_equals_separate_evaluations(robot, circle):
    s, phi, pd, pdd, f = _states(robot, circle, 28, n=30)
    pose = robot.pose(s, phi)
    batch = robot.rate_level(pose, s, np.stack([pd, 2 * pd]), np.stack([pdd, -pdd]))
    for k, (a, b) in enumerate(((pd, pdd), (2 * pd, -pdd))):
        one = robot.rate_level(pose, s, a, b)
        for key in ('omega', 'alpha', 'p_dot', 'p_ddot', 'q_dot', 'q_ddot', 'inertial'):
            _close(getattr(batch, key)[k], getattr(one, key), what=key)


def test_parametric_coefficients_equal_the_reference(robot, circle):
    """Eq. 25's ``A0..A4`` from one pose = five tiled reference evaluations, to 1e-12 of the
    force or to twice the reference's own float64 error (against extended precision) where
    that is larger: at zero speed the spindle's gyroscopic terms (``spin^2 I_s``, ~1e4)
    cancel to ~1e-11 N m in both paths."""
    s, phi, pd, pdd, f = _states(robot, circle, 29, n=40)
    par = parametric_coefficients(robot, s, phi)
    n = len(s)
    one, zero = np.ones(n), np.zeros(n)
    t0, tp, tm, ta, tf = (ref.actuator_forces(robot, s, phi, a, b, c) for a, b, c in
                          ((zero, zero, zero), (one, zero, zero), (-one, zero, zero),
                           (zero, one, zero), (zero, zero, one)))
    scale = max(np.abs(x).max() for x in (t0, tp, tm, ta, tf))
    floor = max(_reference_error(robot, s, phi, a, b, c) for a, b, c in
                ((zero, zero, zero), (one, zero, zero), (-one, zero, zero), (zero, one, zero)))
    assert floor < 1e-11 * scale
    scale = max(scale, 2.0 * floor / RTOL)
    _close(par.A0, t0, scale, 'A0')
    _close(par.A1, tf - t0, scale, 'A1')
    _close(par.A2, (tp - tm) / 2.0, scale, 'A2')
    _close(par.A3, (tp + tm) / 2.0 - t0, 2.0 * scale, 'A3')     # a second difference
    _close(par.A4, ta - t0, scale, 'A4')


def _solve_extended(A, b):
    """``A x = b`` for (N, 6, 6), (N, 6) in extended precision (Gauss, partial pivoting):
    numpy's LAPACK has no long double."""
    A, b = A.astype(np.longdouble), b.astype(np.longdouble)
    rows, n = np.arange(len(A)), A.shape[-1]
    for k in range(n):
        p = k + np.argmax(np.abs(A[:, k:, k]), axis=1)
        A[rows, k], A[rows, p] = A[rows, p], A[rows, k].copy()
        b[rows, k], b[rows, p] = b[rows, p], b[rows, k].copy()
        m = A[:, k + 1:, k] / A[:, k, k][:, None]
        A[:, k + 1:, :] -= m[..., None] * A[:, k, None, :]
        b[:, k + 1:] -= m * b[:, k, None]
    x = np.zeros_like(b)
    for i in range(n - 1, -1, -1):
        x[:, i] = (b[:, i] - np.sum(A[:, i, i + 1:] * x[:, i + 1:], axis=1)) / A[:, i, i]
    return x


def _extended_truth(robot, s, phi, pd, pdd, f):
    """Eq. 16 by the reference evaluated in extended precision (64-bit mantissa)."""
    mot = ref.motion(robot, s, *(np.asarray(x, dtype=np.longdouble) for x in (phi, pd, pdd)))
    assert mot['jacobian'].dtype == np.longdouble
    total = ref.cutting_wrench(robot.config, s, np.asarray(f, dtype=np.longdouble))
    for body in mot['bodies']:
        c = ref._generalised(body, ref._effective_wrench(body))
        total = total + (c.sum(axis=1) if c.ndim == 3 else c)
    return -_solve_extended(np.swapaxes(mot['jacobian'], -1, -2), total)


def _reference_error(robot, s, phi, pd, pdd, f):
    """The float64 reference's own largest error in ``tau``, N."""
    truth = _extended_truth(robot, s, phi, pd, pdd, f)
    return float(np.abs(ref.actuator_forces(robot, s, phi, pd, pdd, f) - truth).max())


def test_fast_path_is_as_accurate_as_the_reference(robot, circle):
    """Against the reference evaluated in extended precision (64-bit mantissa), the fast
    ``tau`` is within twice the reference's own float64 error and 1e-11 of the force."""
    s, phi, pd, pdd, f = _states(robot, circle, 30, n=40)
    truth = _extended_truth(robot, s, phi, pd, pdd, f)
    scale = float(np.abs(truth).max())
    old_error = float(np.abs(ref.actuator_forces(robot, s, phi, pd, pdd, f) - truth).max())
    new_error = float(np.abs(actuator_forces(robot, s, phi, pd, pdd, f) - truth).max())
    lin_error = float(np.abs(linearise(robot, s, phi, pd, pdd, f).tau - truth).max())
    assert old_error > 0.0
    assert max(new_error, lin_error) < max(2.0 * old_error, 1e-14 * scale)
    assert max(new_error, lin_error) < 1e-11 * scale


@pytest.mark.slow
def test_pieces_of_a_long_grid_equal_the_whole(robot, circle):
    """Above ``block`` points the model is evaluated in pieces (for the cache; ``linearise``
    above ``block / 4``); the pieces put together are the reference's whole-grid evaluation
    (``block`` made small here, below the default ``BLOCK``, to keep the test short)."""
    from lap_planner.robots.motion import BLOCK, blocks
    block = 1024
    assert block < BLOCK
    n = block + 77
    assert [b.stop - b.start for b in blocks(n, block)] == [n // 2, n - n // 2]
    s, phi, pd, pdd, f = _states(robot, circle, 31, n=n)
    old = ref.linearise(robot, s, phi, pd, pdd, f)
    new = linearise(robot, s, phi, pd, pdd, f, block=block)
    scale = np.abs(old.tau).max()
    for key in old.__dict__:
        _close(getattr(new, key), getattr(old, key), scale if key in FORCES else None, key)
    split = force_split(robot, s, phi, pd, pdd, block=block)
    _close(split.tau0 + split.a1 * f[:, None], old.tau, what='force_split')
    motion = robot.motion(s, phi, pd, pdd, block=block)
    assert len(motion.parts) == 2
    _close(actuator_forces(robot, s, phi, pd, pdd, f, motion=motion), old.tau, what='tau')
    _close(motion.q_dot, old.q_dot, what='q_dot')
    _close(motion.geometry.joints, ref.geometry(robot, s.P, motion.R)['joints'], what='joints')
    assert len(motion.bodies) == 4 and motion.bodies[2].position.shape == (n, 6, 3)


def test_analytic_pose_derivatives_equal_the_complex_step(robot, circle):
    """``Robot.pose_step``'s ``d/dphi`` of ``q``, ``l``, ``s``, ``J_p`` and the inertias
    (analytic) = the complex step of the whole pose."""
    s, phi, pd, pdd, f = _states(robot, circle, 32)
    h = 1e-30
    step, jac_dphi = robot.pose_step(s, robot.pose(s, phi), h)
    cs = robot.pose(s, phi + 1j * h)
    pairs = ((jac_dphi.transpose(2, 1, 0), cs.geometry.jacobian.imag / h),
             (step.geometry.q.imag / h, cs.geometry.q.imag / h),
             (step.direction_c.imag / h, cs.direction_c.imag / h),
             (step.arms_c.imag / h, cs.arms_c.imag / h))
    for k, (new, old) in enumerate(pairs):
        assert np.abs(old).max() > 1e-3, k
        _close(new, old, what=str(k))
    # an inertia axisymmetric about w does not change with phi: compare at its own scale
    for new, old in ((step.platform_inertia_c, cs.platform_inertia_c),
                     (step.spindle_inertia_c, cs.spindle_inertia_c)):
        _close(new.imag / h, old.imag / h, np.abs(old.real).max(), 'inertia')


def test_general_inertias_take_the_general_path(robot, circle):
    """A platform and a spindle that are not axisymmetric about ``w`` (the rotor's closed
    form does not apply): the generic ``R I R^T`` path and its ``d/dphi`` equal the
    reference too."""
    from dataclasses import replace
    cfg = robot.config
    tilt = np.array([[1.0, 0.2, -0.1], [0.2, 1.5, 0.3], [-0.1, 0.3, 2.0]])
    general = type(robot)(replace(cfg, platform=replace(cfg.platform, inertia=0.01 * tilt),
                                  spindle=replace(cfg.spindle, inertia=2e-3 * tilt)))
    assert general._rotor is None and robot._rotor is not None
    s, phi, pd, pdd, f = _states(general, circle, 33, n=50)
    new = linearise(general, s, phi, pd, pdd, f)
    old = ref.linearise(general, s, phi, pd, pdd, f)
    scale = np.abs(old.tau).max()
    for key in old.__dict__:
        _close(getattr(new, key), getattr(old, key), scale if key in FORCES else None, key)
    motion = general.motion(s, phi, pd, pdd)
    _close(actuator_forces(general, s, phi, pd, pdd, f, motion=motion),
           ref.actuator_forces(general, s, phi, pd, pdd, f), what='tau')
    _close(motion.inertial, generalised_force(motion, np.zeros((len(s), 6))), what='inertial')


def test_derived_constants_follow_the_config_and_are_not_pickled(robot, circle):
    """The robots' closed-form constants (``robots.base.derived``) are recomputed when the
    config is replaced in place, and a robot pickles (the setup cache's digest) the same
    before and after the model has used them."""
    import copy
    import pickle
    from dataclasses import replace
    robot = copy.deepcopy(robot)
    before = pickle.dumps(robot)
    s, phi, pd, pdd, f = _states(robot, circle, 34, n=20)
    tau = actuator_forces(robot, s, phi, pd, pdd, f)
    assert pickle.dumps(robot) == before
    cfg = robot.config
    robot.config = replace(cfg, link2=replace(cfg.link2, mass=3.0 * cfg.link2.mass),
                           spindle=replace(cfg.spindle, offset=cfg.spindle.offset + 0.02))
    heavier = actuator_forces(robot, s, phi, pd, pdd, f)
    expected = ref.actuator_forces(robot, s, phi, pd, pdd, f)
    _close(heavier, expected, what='tau after the config changed')
    assert np.abs(heavier - tau).max() > 1.0


def test_block_factorisation_of_jp_transposed_equals_lapack(robot, circle):
    """``TransposedJacobian`` (3x3 blocks, explicit inverses) = LAPACK's solves: with the
    robot's pivot legs, with a pivot triple that is ill-conditioned at some poses (those
    points go to LAPACK), for a batch of right-hand sides; a singular ``J_p`` raises as
    LAPACK does."""
    from lap_planner.geometry import inverse3_c
    from lap_planner.robots.jacobian import WELL_CONDITIONED, TransposedJacobian
    s, phi, pd, pdd, f = _states(robot, circle, 35, n=400, spread=1.5)
    pose = robot.pose(s, phi)
    jac_t = np.ascontiguousarray(pose.jacobian_c.transpose(2, 0, 1))       # (N, 6, 6)
    rhs = np.random.default_rng(35).normal(size=(6, 3, len(s)))
    want = np.linalg.solve(jac_t, rhs.transpose(2, 0, 1)).transpose(1, 2, 0)
    ratios = {tri: inverse3_c(pose.jacobian_c[:3, list(tri)], robot.unit_columns)[1].min()
              for tri in ((0, 1, 3), (0, 1, 4), (2, 4, 5), (1, 4, 5))}
    weak = min(ratios, key=ratios.get)
    assert ratios[weak] < WELL_CONDITIONED
    for pivot in (robot.pivot_legs, weak):
        solver = TransposedJacobian(pose.jacobian_c, pivot, robot.unit_columns)
        assert (len(solver.fallback) > 0) == (pivot == weak)
        got = solver.solve(rhs)
        _close(got, want, what=str(pivot))
        _close(solver.solve(rhs[:, 0]), want[:, 0], what=str(pivot))
    singular = pose.jacobian_c.copy()
    singular[:, 4, 7] = 0.0                             # a leg without a line at one point
    with pytest.raises(np.linalg.LinAlgError):
        TransposedJacobian(singular, robot.pivot_legs, robot.unit_columns).solve(rhs)
