"""Windows of a long program on a Dask cluster (a LocalCluster of 2 worker processes on
localhost): the same plan, bit for bit, as with the process pool."""
import contextlib
import io
import json

import numpy as np
import pytest

from lap_planner import cli

from lap_planner.errors import ConfigError
from lap_planner.optimizer import PlanOptions
from lap_planner.optimizer.windows import plan_program
from test_windows import STEP, WINDOW, smooth_contour, smooth_table

pytestmark = pytest.mark.slow

SERIES = ('t', 'phi', 'phi_dot', 'phi_ddot', 'f', 'tau', 'q', 'q_dot', 'tau_lower',
          'tau_upper')


@pytest.fixture(scope='module')
def cluster():
    # imported here, not at collection (dask and distributed take ~1 s to import); it is in
    # the test install, so a missing one fails
    import distributed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cl:
        yield cl


SEGMENTS = int(round(WINDOW / STEP)) // 2


@pytest.fixture(scope='module')
def pool_plan(robots):
    opts = PlanOptions(problem='p2', window_segments=SEGMENTS, window=WINDOW)
    return plan_program(robots['stewart'], smooth_contour(), opts, workers=2)


def test_windows_on_a_dask_cluster_give_the_process_pools_plan(robots, cluster, pool_plan):
    import distributed
    opts = PlanOptions(problem='p2', window_segments=SEGMENTS, window=WINDOW)
    with distributed.Client(cluster, set_as_default=False) as client:
        remote = plan_program(robots['stewart'], smooth_contour(), opts,
                              executor=client.get_executor(pure=False))
    assert pool_plan.success and remote.success, (pool_plan.error, remote.error)
    assert remote.workers == 2 and remote.f_const == pool_plan.f_const
    for key in SERIES:
        np.testing.assert_array_equal(getattr(remote, key), getattr(pool_plan, key),
                                      err_msg=key)


def test_cli_batch_on_a_scheduler_gives_the_same_plans(cluster, pool_plan, tmp_path):
    """``plan A B --scheduler ...``: two programs (CL tables) planned on the cluster, each
    the process pool's plan bit for bit."""
    t, tip, axes = smooth_table(smooth_contour().duration)
    files = []
    for name in ('a.csv', 'b.csv'):
        path = tmp_path / name
        rows = np.column_stack([t, tip, axes])
        path.write_text('t,x,y,z,wx,wy,wz\n' + ''.join(
            ','.join(repr(float(v)) for v in row) + '\n' for row in rows))
        files.append(str(path))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = cli.main(['plan', *files, '--scheduler', cluster.scheduler_address,
                         '--window', str(WINDOW), '--window-segments', str(SEGMENTS), '--json',
                         '--quiet'])
    assert code == 0
    programs = json.loads(buf.getvalue())['programs']
    assert [p['source'] for p in programs] == files
    for p in programs:
        np.testing.assert_array_equal(p['phi'], pool_plan.phi)
        assert p['workers'] == 2


def test_an_unreachable_scheduler_is_one_clear_refusal(robots):
    opts = PlanOptions(problem='p2', window_segments=20, window=WINDOW,
                       scheduler='tcp://127.0.0.1:9')
    with pytest.raises(ConfigError) as err:
        plan_program(robots['stewart'], smooth_contour(), opts)
    assert err.value.field == 'scheduler' and 'cannot reach' in str(err.value)
