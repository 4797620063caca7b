"""The experimental second-order force LPs (optimizer/curvature.py): the
Hessians of the normalised forces against the exact model, the PSD clip, the grid map
against its definition, the switch, and real plans (Hexaglide P2/P1, where the first-order
LPs crawl) with it on: verified, the same forces within 0.05 %, no more force LPs."""
import numpy as np
import pytest

from lap_planner.constraints.actuator_forces import normalised_force
from lap_planner.contours.loading import load_contour
from lap_planner.dynamics import force_split
from lap_planner.errors import ConfigError
from lap_planner.optimizer import PlanOptions, curvature, plan
from lap_planner.optimizer.context import PlanContext
from lap_planner.optimizer.settings import Curvature, OptimizerSettings
from lap_planner.optimizer.evaluation import Evaluator
from lap_planner.optimizer.collocation import collocation_maps
from lap_planner.optimizer.stages import P2_FORCE
from lap_planner.paths import config_dir
from lap_planner.robots import load_robot


@pytest.fixture(scope='module')
def circle():
    return load_contour(config_dir() / 'contours' / 'paper_circle.yaml')


@pytest.fixture(scope='module')
def hexaglide():
    return load_robot(config_dir() / 'hexaglide.yaml')


def test_row_hessians_match_the_exact_model(hexaglide, circle):
    ctx = PlanContext(hexaglide, circle, PlanOptions(problem='p2', segments=12))
    ev, lp = Evaluator(ctx), ctx.problem(P2_FORCE)
    points = len(ctx.points)
    t = np.linspace(0.0, 1.0, points)
    coll = (ctx.phi0 + 0.4 * np.sin(3 * t), 0.7 * np.cos(2 * t), -0.5 + t, np.full(points, 80.0))
    lin = ev.linearise(coll).take(lp.row_points)
    H = curvature.row_hessians(ctx, ev, lp, coll, lin, rates=True)
    assert H.shape == (len(lp.row_points), 6, 3, 3)

    def g(dphi=0.0, dphid=0.0, dphidd=0.0):
        phi, phid, phidd, f = coll
        s = force_split(hexaglide, ctx.points, phi + dphi, phid + dphid, phidd + dphidd)
        return normalised_force(hexaglide.config, s.tau0 + s.a1 * f[:, None], s.q_dot)

    e = 1e-4
    g0 = g()
    exact_pp = (g(e) - 2 * g0 + g(-e)) / e ** 2
    exact_pv = (g(e, e) - g(e, -e) - g(-e, e) + g(-e, -e)) / (4 * e * e)
    exact_pa = (g(e, 0, e) - g(e, 0, -e) - g(-e, 0, e) + g(-e, 0, -e)) / (4 * e * e)
    exact_vv = (g(0, 1.0) - 2 * g0 + g(0, -1.0))      # quadratic in phi_dot
    for got, want in ((H[..., 0, 0], exact_pp), (H[..., 0, 1], exact_pv),
                      (H[..., 0, 2], exact_pa), (H[..., 1, 1], exact_vv)):
        scale = np.abs(want).max()
        assert scale > 0
        assert np.abs(got - want).max() <= 1e-4 * scale     # forward difference: ~1e-5
    assert np.all(H[..., 2, 2] == 0)
    # one linearisation only: the phi column is the same, the phi_dot one left out
    H1 = curvature.row_hessians(ctx, ev, lp, coll, lin)
    assert np.array_equal(H1[..., 0, 0], H[..., 0, 0])
    assert np.all(H1[..., 1, 1] == 0)


def test_psd_clips_only_negative_eigenvalues():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(50, 3, 3))
    W = A + np.swapaxes(A, 1, 2)
    clipped = curvature.psd(W)
    assert np.linalg.eigvalsh(clipped).min() >= -1e-12
    assert np.allclose(clipped, np.swapaxes(clipped, 1, 2))
    already = np.einsum('rij,rkj->rik', A, A)
    assert np.allclose(curvature.psd(already), already, atol=1e-12)
    # the positive part is kept: W - clipped is negative semidefinite
    assert np.linalg.eigvalsh(W - clipped).max() <= 1e-12


@pytest.mark.parametrize('p1', [False, True])
def test_grid_map_is_the_sum_over_rows(p1):
    n, h = 7, 0.1
    maps = collocation_maps(n, h, True, p1, extra=([1, 4], [0.25, 0.8]))
    R = maps[0].shape[0]
    columns = 3 * n + 5            # more columns than the trajectory's (move, f, ...)
    grid = curvature.GridCurvature(maps, columns)
    rng = np.random.default_rng(1)
    W = rng.normal(size=(R, 3, 3))
    W = W + np.swapaxes(W, 1, 2)
    want = np.zeros((columns, columns))
    S = [M.toarray() for M in maps[:3]]
    for r in range(R):
        Sr = np.stack([M[r] for M in S])            # (3, 3n)
        want[:3 * n, :3 * n] += Sr.T @ W[r] @ Sr
    upper = grid.matrix(W)
    assert np.allclose(upper.toarray(), np.triu(want), atol=1e-12)
    x = rng.normal(size=columns)
    assert np.allclose(curvature.times(upper, x), want @ x, atol=1e-12)


def test_switch_is_off_by_default_and_checked():
    assert not OptimizerSettings().curvature.enabled
    assert not Curvature(enabled=True).distribution
    with pytest.raises(ConfigError, match='curvature.enabled'):
        Curvature(enabled='yes')
    with pytest.raises(ConfigError, match="curvature.gated"):
        Curvature(enabled=True, gated=1)


def _forces(res, problem):
    return res.f_const if problem == 'p2' else float(np.mean(res.f))


@pytest.mark.slow
@pytest.mark.parametrize('problem,stage', [('p2', 'p2_force'), ('p1', 'p1')])
def test_second_order_plans_verify_with_the_same_force(hexaglide, circle, problem, stage):
    opts = PlanOptions(problem=problem, segments=50)
    first = plan(hexaglide, circle, opts)
    second = plan(hexaglide, circle, opts, settings=OptimizerSettings(curvature=Curvature(True)))
    again = plan(hexaglide, circle, opts)          # the defaults: no state left behind
    assert first.success and second.success
    assert second.verification is not None and second.verification.passed
    count = (lambda res: sum(it.stage == stage for it in res.iterations))
    assert count(second) <= count(first)
    assert abs(_forces(second, problem) / _forces(first, problem) - 1) <= 5e-4
    assert [it.objective for it in again.iterations] == [it.objective
                                                         for it in first.iterations]


@pytest.mark.slow
def test_exact_distribution_hessian_plans_verify(hexaglide, circle):
    opts = PlanOptions(problem='p2', segments=50)
    first = plan(hexaglide, circle, opts)
    second = plan(hexaglide, circle, opts, settings=OptimizerSettings(
        curvature=Curvature(True, distribution=True)))
    assert second.success and second.verification.passed
    assert abs(second.f_const / first.f_const - 1) <= 5e-4
    assert any(it.stage == 'p2_distribution' for it in second.iterations)
