"""The short cut through cvxpy's COO canonicalisation changes nothing but the time: every
problem this package builds compiles to the same parametric data with and without it."""
import cvxpy as cp
import numpy as np
import pytest
from cvxpy import settings as s

from lap_planner.optimizer import canonicalisation
from lap_planner.optimizer.formulations import LinearisedProblem
from lap_planner.optimizer.solverwrapper import compile_problem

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
    lp = LinearisedProblem(13, 0.1, scheme, kind, **options)
    if short_cut:
        with canonicalisation.patched():
            data, _, _ = lp.problem.get_problem_data(cp.CLARABEL, canon_backend='COO')
    else:
        assert not canonicalisation.installed()
        data, _, _ = lp.problem.get_problem_data(cp.CLARABEL, canon_backend='COO')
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


def test_the_short_cut_is_in_place_only_while_our_problems_compile():
    # if the first assertion fails after a cvxpy upgrade, compilation is quadratic in m again
    seen = []
    original = canonicalisation.CooCanonBackend._to_coo_tensor

    lp = LinearisedProblem(13, 0.1, 'cubic', 'p1', midpoints=True, step_penalty=True)
    for parameter in lp.problem.parameters():
        parameter.value = np.ones(parameter.shape)
    with canonicalisation.patched():
        seen.append(canonicalisation.installed())
        with canonicalisation.patched():          # nested: still in place
            seen.append(canonicalisation.installed())
        seen.append(canonicalisation.installed())
    assert seen == [True, True, True]
    assert not canonicalisation.installed()       # a host process's cvxpy is its own again
    assert canonicalisation.CooCanonBackend._to_coo_tensor is original
    compile_problem(lp.problem, 'clarabel', lambda: False)
    assert lp.problem._cache.param_prog is not None and not canonicalisation.installed()
