"""What a plan lets benchmarks observe without patching the library: its solve log
(``PlanResult.solves``: seconds, the solver's own seconds, iterations), the solver events of
``SolverSettings.listener``, and the formulation ``OptimizerSettings.formulation`` builds."""
import pytest

from lap_planner.errors import ConfigError
from lap_planner.optimizer import PlanOptions, plan
from lap_planner.optimizer.settings import Formulation, OptimizerSettings, SolverSettings
from lap_planner.optimizer.solverwrapper import SolverEvent


def _settings(listener=None, **formulation):
    return OptimizerSettings(solver=SolverSettings(listener=listener),
                             formulation=Formulation(**formulation))


def test_the_listener_hears_every_clarabel_set_up_and_solve_of_a_plan(robots, circle):
    events = []
    res = plan(robots['stewart'], circle, PlanOptions(problem='p2', segments=30),
               settings=_settings(events.append))
    assert res.success
    assert all(isinstance(e, SolverEvent) for e in events)
    solves = [e for e in events if e.action == 'solve']
    made = [e for e in events if e.action == 'setup']
    # every LP/QP solve of the log is one or more Clarabel solves (screening rounds,
    # a refined repetition), each with its iterations
    assert len(solves) >= len(res.solves) > 0
    assert made and all(e.data[2].shape == (e.rows, e.columns) for e in made)
    assert {e.kind for e in solves} == {s['stage'] for s in res.solves}
    assert sum(e.iterations for e in solves) >= sum(s['ipm_iterations'] for s in res.solves)
    # the log has the solver's own time and iterations of the direct problems too
    assert all(s['ipm_iterations'] > 0 and s['solver_s'] > 0 for s in res.solves)


def test_a_listener_changes_no_plan(robots, circle):
    opts = PlanOptions(problem='p2', segments=30)
    quiet = plan(robots['stewart'], circle, opts)
    heard = plan(robots['stewart'], circle, opts, settings=_settings(lambda e: None))
    assert (quiet.phi == heard.phi).all() and quiet.f_const == heard.f_const


@pytest.mark.parametrize('formulation', [dict(direct=False), dict(g_variables=True)])
def test_the_other_formulations_plan_the_same_force(robots, circle, formulation):
    events = []
    opts = PlanOptions(problem='p2', segments=30)
    direct = plan(robots['stewart'], circle, opts)
    other = plan(robots['stewart'], circle, opts, settings=_settings(events.append,
                                                                      **formulation))
    assert other.success
    assert other.f_const == pytest.approx(direct.f_const, rel=1e-5)
    qp = [e for e in events if e.kind == 'p2_distribution' and e.action == 'setup']
    if formulation.get('direct', True):
        # the uncondensed QP has its 6 R force variables: more columns than 3 n
        assert qp and all(e.columns > 3 * 31 for e in qp)
    else:
        assert not events      # cvxpy's problems: no direct solver events


def test_a_listener_must_be_callable():
    with pytest.raises(ConfigError, match='listener'):
        SolverSettings(listener='print')
    with pytest.raises(ConfigError, match='formulation.direct'):
        Formulation(direct='no')
