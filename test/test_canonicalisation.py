"""The short cut through cvxpy's COO canonicalisation changes nothing but the time: every
problem this package builds compiles to the same parametric data with and without it."""
import cvxpy as cp
import numpy as np
import pytest
from cvxpy import settings as s

from lap_planner.optimizer import canonicalisation
from lap_planner.optimizer.formulations import LinearisedProblem

CASES = [
    ('p1', dict(midpoints=True, step_penalty=True)),
    ('p2_force', dict(midpoints=True, step_penalty=True, closed=True)),
    ('p2_distribution', dict(midpoints=True, step_penalty=True,
                             extra=(np.array([3, 7]), np.array([0.25, 0.8])))),
    ('margin', dict(midpoints=True, force_rate=500.0)),
    ('phase1', dict(midpoints=True)),
    ('p1', dict(scheme='euler', condensed=True)),
]


def _compiled(kind, options, short_cut):
    options = dict(options)
    scheme = options.pop('scheme', 'cubic')
    (canonicalisation.install if short_cut else canonicalisation.uninstall)()
    try:
        lp = LinearisedProblem(13, 0.1, scheme, kind, **options)
        data, _, _ = lp.problem.get_problem_data(cp.CLARABEL, canon_backend='COO')
    finally:
        canonicalisation.install()
    return data[s.PARAM_PROB]


def _as_csr(tensor):
    return None if tensor is None else tensor.tocsr()


@pytest.mark.parametrize('kind, options', CASES,
                         ids=[f'{k}-{i}' for i, (k, _) in enumerate(CASES)])
def test_the_short_cut_compiles_to_the_same_problem_data(kind, options):
    fast, reference = (_compiled(kind, options, flag) for flag in (True, False))
    for name in ('A', 'q', 'P'):
        a, b = _as_csr(getattr(fast, name)), _as_csr(getattr(reference, name))
        if b is None:
            assert a is None
            continue
        assert a.shape == b.shape
        assert abs(a - b).max() == 0.0, name
    assert fast.A.nnz > 0


def test_the_short_cut_is_in_place_once_the_formulations_are_imported():
    # if this fails after a cvxpy upgrade, compilation is quadratic in m again
    assert canonicalisation.installed()
