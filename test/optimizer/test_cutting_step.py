"""The cutting force is a step in time at every cut / rapid switch: the same step in the
LP/QP rows (``collocation_maps``' ``Mf``), the exact scoring, the dense verification and the
published series, for the margin problem, P2 and P1; unmasked contours are unchanged."""
import numpy as np
import pytest

from lap_planner import paths
from lap_planner.optimizer import PlanOptions, plan
from lap_planner.optimizer.context import (SWITCH_OFFSET, PlanContext, StepForce,
                                           switch_subpoints, switch_times)
from lap_planner.optimizer.collocation import collocation_maps, subpoints
from lap_planner.programs.contour import ProgramContour, load_program
from lap_planner.programs.job import load_job
from lap_planner.robots import load_robot
from lap_planner.verification import dense_check

from support.programs import two_arcs

SLOT = paths.config_dir() / 'jobs' / 'slot_3axis.yaml'


@pytest.fixture(scope='module')
def slot():
    return load_program(SLOT), load_robot(load_job(SLOT).robot)


@pytest.fixture(scope='module')
def arcs():
    return ProgramContour(two_arcs()), load_robot(paths.default_robot())


def test_step_weights_in_mf():
    """Mf of a masked grid: a cutting sub-point takes its cutting ends' force, a non-cutting
    one none; a cut shorter than a segment takes the nearest cutting grid point; P1's two
    copies take one end each (the cutting one where only one cuts). All-cutting: the linear
    Mf of an unmasked plan, entry for entry."""
    n, h = 6, 0.5
    extra = (np.array([1, 3, 4]), np.array([0.2, 0.7, 0.3]))
    seg, frac = subpoints(n, extra)
    grid = np.array([1, 1, 0, 0, 0, 1], bool)
    # midpoints of segments 0..4, then the extras in segments 1, 3, 4
    sub = np.array([1, 1, 0, 1, 0, 1, 1, 0], bool)
    Mf = collocation_maps(n, h, True, False, extra, cutting=np.r_[grid, sub])[3].toarray()
    f = np.array([10.0, 20.0, 0.0, 0.0, 0.0, 60.0])
    row = Mf[n:] @ f
    assert np.array_equal(Mf[:n], np.eye(n))
    # seg 0 both cut: linear; seg 1 only the left end cuts: 20; seg 2, 3 no end cuts (3 is
    # nearer grid point 5 than 1 at fraction 0.5); seg 4: the right end; extras likewise
    assert row.tolist() == [15.0, 20.0, 0.0, 60.0, 0.0, 20.0, 60.0, 0.0]
    p1 = collocation_maps(n, h, True, True, extra, cutting=np.r_[grid, sub])[3].toarray()
    m = len(seg)
    left, right = p1[n:n + m] @ f, p1[n + m:] @ f
    assert left[0] == 10.0 and right[0] == 20.0
    assert left[1] == right[1] == 20.0 and left[4] == right[4] == 0.0
    everywhere = np.ones(n + m, bool)
    for p1_form in (False, True):
        old = collocation_maps(n, h, True, p1_form, extra)
        new = collocation_maps(n, h, True, p1_form, extra, cutting=everywhere)
        assert (old[3] != new[3]).nnz == 0
        assert all((a != b).nnz == 0 for a, b in zip(old[:3], new[:3]))


def test_switch_subpoints_straddle_every_switch(arcs):
    """Sub-points just before and just after each switch inside a segment; the bisection
    fallback (a contour without ``cutting_switches``) finds the same instants."""
    contour, _ = arcs
    t = np.linspace(0.0, contour.duration, 41)
    h = t[1]
    exact = contour.cutting_switches()
    assert len(exact) == 2

    class MaskOnly:
        duration = contour.duration

        def cutting_mask(self, tt):
            return contour.cutting_mask(tt)

    assert np.allclose(switch_times(MaskOnly(), t), exact, atol=1e-9)
    seg, frac = switch_subpoints(contour, t, h)
    at = t[seg] + frac * h
    assert np.allclose(np.sort(at), np.sort(np.r_[exact - SWITCH_OFFSET * h,
                                                  exact + SWITCH_OFFSET * h]))
    mask = contour.cutting_mask(np.sort(at))
    assert mask.tolist() == [True, False, False, True]


@pytest.mark.slow
def test_masked_margin_plan_sees_the_step_and_verifies(slot):
    """The slot program on a coarse grid (15 segments, 1.4 s) at 270 N: the last cut ends
    inside the last segment, where the old linear row force was half the given force at the
    midpoint and the plan failed its 1 kHz check (1.57 % at t = 19.99 s). The rows now carry
    the given force up to the switch and 0 after it, and the plan verifies."""
    contour, robot = slot
    options = PlanOptions(problem='margin', force=270.0, segments=15)
    ctx = PlanContext(robot, contour, options)
    rows = ctx.points.t
    from lap_planner.optimizer.evaluation import Evaluator
    ev = Evaluator(ctx)
    f = ev.row_force(ctx.given_force())
    assert np.array_equal(f, np.where(contour.cutting_mask(rows), 270.0, 0.0))
    for ts in contour.cutting_switches():
        near = np.abs(rows - ts) < 2 * SWITCH_OFFSET * ctx.h
        if ts % ctx.h > 1e-6:
            assert sorted(f[near].tolist()) == [0.0, 270.0]
    ctx.release()
    result = plan(robot, contour, options)
    assert result.success, result.error
    assert result.verification.dense.fraction <= options.max_violation_fraction
    assert result.margin > 0


@pytest.mark.slow
def test_p2_dense_force_is_the_level_up_to_the_switch(arcs):
    """P2 on the arcs program: the published force is the level on every cutting instant,
    right up to each switch, and 0 after; the verification is the dense check of exactly
    that force."""
    contour, robot = arcs
    result = plan(robot, contour, PlanOptions(problem='p2', segments=40))
    assert result.success, result.error
    level = result.f_const
    t = np.linspace(0.0, contour.duration, 7001)
    f = result.sample(t)[3]
    mask = contour.cutting_mask(t)
    assert np.array_equal(f[~mask], np.zeros((~mask).sum()))
    assert np.allclose(f[mask], level, rtol=0, atol=1e-9 * level)
    ts = contour.cutting_switches()
    edge = np.r_[ts - 1e-7, ts + 1e-7]
    f_edge = result.sample(edge)[3]
    assert np.allclose(np.where(contour.cutting_mask(edge), level, 0.0), f_edge, rtol=1e-12)
    again = dense_check(robot, contour, result.options.verify_rate, result.interpolant,
                        lambda tt: result.sample(tt)[3])
    assert again.force.fraction == pytest.approx(result.verification.dense.fraction,
                                                 rel=1e-9, abs=1e-12)


@pytest.mark.slow
def test_p1_zero_off_the_cut_and_step_force(arcs):
    """P1 on the arcs program: 0 on every non-cutting instant, the grid force of the
    cutting end next to a switch."""
    contour, robot = arcs
    result = plan(robot, contour, PlanOptions(problem='p1', segments=40))
    assert result.success, result.error
    t = np.linspace(0.0, contour.duration, 4001)
    mask = contour.cutting_mask(t)
    f = result.sample(t)[3]
    assert np.all(f[~mask] == 0.0) and np.all(f[mask] > 0)
    step = StepForce(result.t, result.f, result.cutting, contour)
    assert np.array_equal(step(t), f)
