"""A trajectory is evaluated once: the evaluator keeps the force splits of the last
trajectories it scored (a stage starts where the one before it ended), bit for bit what a new
evaluation gives; and the collocation maps are the cubic scheme's sums, entry for entry."""
import numpy as np
import scipy.sparse as sp

from lap_planner.optimizer import PlanOptions, plan
from lap_planner.optimizer.collocation import collocation_maps
from lap_planner.optimizer.context import PlanContext
from lap_planner.optimizer.evaluation import Evaluator
from lap_planner.optimizer.results import State


def _state(ctx, shift=0.0, f=100.0):
    n = ctx.n
    return State(ctx.reference + shift, np.zeros(n), np.zeros(n), np.full(n, f))


def test_a_trajectory_scored_again_is_not_evaluated_again(robots, circle):
    ctx = PlanContext(robots['stewart'], circle, PlanOptions(segments=30))
    ev = Evaluator(ctx)
    first = ev.exact(_state(ctx))
    again = ev.exact(_state(ctx, f=50.0))      # another force, the same trajectory
    assert ctx.evaluations['exact'] == 1
    fresh = Evaluator(ctx).exact(_state(ctx, f=50.0))
    for name in ('tau', 'q_dot', 'lower', 'upper', 'violation', 'f_max'):
        assert np.array_equal(getattr(again, name), getattr(fresh, name))
    assert np.array_equal(first.tau0, again.tau0)
    ev.exact(_state(ctx, shift=1e-3))
    assert ctx.evaluations['exact'] == 3        # (the fresh evaluator's counts too)


def test_the_stages_of_a_p2_plan_share_their_meeting_point(robots, circle):
    res = plan(robots['stewart'], circle, PlanOptions(problem='p2', segments=30))
    # each stage scores its start, each iteration its candidate (and the fractions and
    # corrections it tries); the distribution stage's start is the force stage's end
    stages = [it.stage for it in res.iterations]
    assert res.success and 'p2_distribution' in stages
    assert res.evaluations['exact'] <= 1 + len(res.iterations) + 3 * stages.count('p2_force')


def _scheme_sums(n, h, p1, extra):
    """The maps written as sums of the left- and right-end maps (scipy's sparse algebra)."""
    seg = np.concatenate([np.arange(n - 1), extra[0]])
    frac = np.concatenate([np.full(n - 1, 0.5), extra[1]])
    m, rows = len(seg), np.arange(len(seg))
    left = sp.csr_matrix((np.ones(m), (rows, seg)), shape=(m, n))
    right = sp.csr_matrix((np.ones(m), (rows, seg + 1)), shape=(m, n))
    s, z = sp.diags(frac * h), sp.csr_matrix((m, n))
    s2, s3 = sp.diags((frac * h) ** 2 / 2), sp.diags((frac * h) ** 3 / (6 * h))
    eye, zero = sp.identity(n, format='csr'), sp.csr_matrix((n, n))
    subs = [sp.hstack([left, s @ left, s2 @ left + s3 @ (right - left)]),
            sp.hstack([z, left, s @ left + sp.diags((frac * h) ** 2 / (2 * h)) @ (right - left)]),
            sp.hstack([z, z, left + sp.diags(frac) @ (right - left)])]
    grids = [sp.hstack([eye, zero, zero]), sp.hstack([zero, eye, zero]),
             sp.hstack([zero, zero, eye])]
    copies = 2 if p1 else 1
    mf = [left, right] if p1 else [left + sp.diags(frac) @ (right - left)]
    return ([sp.vstack([g] + [sub] * copies, format='csr') for g, sub in zip(grids, subs)]
            + [sp.vstack([eye] + mf, format='csr')])


def test_the_collocation_maps_are_the_scheme_entry_for_entry():
    rng = np.random.default_rng(3)
    for n in (3, 41):
        extra = (rng.integers(0, n - 1, 5), rng.random(5))
        h = 7.0 / (n - 1)
        for p1 in (False, True):
            for ours, sums in zip(collocation_maps(n, h, True, p1, extra),
                                  _scheme_sums(n, h, p1, extra)):
                assert ours.shape == sums.shape
                for part in ('indptr', 'indices', 'data'):
                    assert np.array_equal(getattr(ours, part), getattr(sums, part))
