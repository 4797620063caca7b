"""Every benchmark script runs, on a tiny case: a script that no longer runs against the code
(an import gone, an option renamed, a changed result type) fails here, not in a later
measurement. Each runs as a user runs it (``python bench/NAME.py ...`` from the repository,
``PYTHONPATH=test`` for the ones that use the test support) and must exit 0 without a
traceback; the process is a fork of one that has imported the heavy libraries already
(:mod:`support.preloaded`), so each script pays its own work, not the imports. What they
print is not checked: the numbers are the benchmarks' business."""
import os

import pytest

from support.paths import ROOT
from support.preloaded import Preloaded

BENCH = ROOT / 'bench'
# script -> arguments of a tiny case ('{tmp}' is the test's temporary directory)
TINY = {
    'bench_cluster.py': ['--minutes', '0.1'],
    'bench_iterations.py': ['--robots', 'stewart', '--problems', 'p2', '--segments', '30',
                            '--repeats', '1'],
    'bench_jobs.py': ['config/jobs/slot_3axis.yaml'],
    'bench_model.py': ['--repeats', '1', '--robots', 'stewart'],
    'bench_p3.py': ['--segments', '40', '--p3-segments', '40'],
    'bench_plans.py': ['--segments', '30', '--problems', 'p2', '--methods', 'default',
                       '--robots', 'stewart', '--peer-segments', '20'],
    'bench_programs.py': ['--minutes', '0.1', '--workers', '1', '--window-segments', '40'],
    'bench_reach.py': ['--blocks', '50', '--rounds', '1'],
    'bench_screening.py': ['--cases', 'stewart:p2:30', '--repeats', '1', '--dump-repeats', '1'],
    'bench_solves.py': ['--cases', 'stewart:p2:30', '--repeats', '1'],
    'bench_sqp.py': ['--robots', 'stewart', '--problems', 'p2', '--segments', '30',
                     '--repeats', '1'],
    'bench_startup.py': ['--repeats', '1', '--segments', '30'],
    'bench_timelaw.py': ['--moves', '200'],
    'bench_verify.py': ['--robots', 'stewart', '--segments', '30', '--repeats', '1',
                        '--steps', '8'],
    'bench_window_layouts.py': ['--minutes', '0.1', '--windows', '6',
                                '--window-segments', '40'],
    'cancel_latency.py': ['--segments', '100', '--duration', '4', '--delays', '0.1'],
    'compare_plans.py': ['dump', '{tmp}/plans.json', '--cases', 'stewart-p2-default-50'],
    'faults.py': ['--plans', '1', '--segments', '30'],
    'make_program.py': ['--minutes', '0.1', '--apt', '{tmp}/part.apt'],
    'memory.py': ['--cases', 'default:p2:30', '--durations', '4'],
    'peer_ipopt.py': ['--segments', '10', '--others', '', '--repeats', '1', '--vm'],
    'peer_p3_ipopt.py': ['--segments', '10', '--max-iter', '3', '--starts', 'p3'],
    'replay_mujoco.py': ['--segments', '40', '--rate', '200', '--dt', '1e-3'],
}
# imported by the scripts, not run: no case of their own
MODULES = {'timing.py', 'peer_toppra.py', 'dds_pair.py'}
# these talk DDS, in a domain of LAP_TEST_DOMAINS as the node tests do
DDS = {'soak_node.py': ['--plans', '2', '--max-segments', '30'],
       'bench_jtc_delivery.py': ['--minutes', '0.2', '--repeats', '1'],
       'bench_first_chunk.py': ['--minutes', '1', '--workers', '1'],
       'restart_request.py': ['--rounds', '1'],
       'bench_execute.py': ['--minutes', '0.4', '--workers', '1', '--window', '5'],
       'sigterm_exit.py': ['--rounds', '1', '--segments', '100']}


def test_every_bench_script_has_a_tiny_case():
    scripts = {p.name for p in BENCH.glob('*.py')}
    assert scripts == set(TINY) | set(DDS) | MODULES, scripts ^ (set(TINY) | set(DDS) | MODULES)


ENV = dict(PYTHONPATH=str(ROOT / 'test'), OMP_NUM_THREADS='1', OPENBLAS_NUM_THREADS='1',
           MPLBACKEND='Agg')


@pytest.fixture(scope='module')
def preloaded():
    server = Preloaded(dict(os.environ, **ENV))
    yield server
    server.close()


def run(preloaded, script, args, tmp_path, **env):
    argv = [a.format(tmp=tmp_path) for a in args]
    code, _, stderr = preloaded.run(BENCH / script, argv, cwd=ROOT, out_dir=tmp_path,
                                    env=dict(os.environ, **ENV, **env), timeout=600)
    assert code == 0 and 'Traceback' not in stderr, \
        f'{script} {" ".join(argv)}: exit {code}\n{stderr[-3000:]}'


@pytest.mark.slow
@pytest.mark.parametrize('script', sorted(TINY))
def test_bench_script_runs_on_a_tiny_case(preloaded, script, tmp_path):
    run(preloaded, script, TINY[script], tmp_path)


@pytest.mark.slow
@pytest.mark.dds
@pytest.mark.parametrize('script', sorted(DDS))
def test_bench_script_over_dds_runs_on_a_tiny_case(preloaded, script, tmp_path):
    from support.node import new_domain          # imports rclpy: only where DDS is used
    run(preloaded, script, DDS[script], tmp_path, ROS_DOMAIN_ID=str(new_domain()),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


SCRIPT = '''import os, sys
print(os.getcwd(), os.environ['PROBE'], sys.argv[1:], __name__, flush=True)
if sys.argv[1] == 'raise':
    raise ValueError('a bug')
sys.exit(int(sys.argv[1]))
'''


def test_a_preloaded_run_is_the_scripts_own_process(tmp_path):
    """What the smoke runs rely on: the script's exit status, traceback, working directory,
    environment and arguments are its own, as under ``python SCRIPT``."""
    script = tmp_path / 'probe.py'
    script.write_text(SCRIPT)
    server = Preloaded(dict(os.environ), modules=('json',))
    try:
        runs = {arg: server.run(script, [arg], cwd=tmp_path, out_dir=tmp_path, timeout=60,
                                env=dict(os.environ, PROBE=arg)) for arg in ('0', '3', 'raise')}
    finally:
        server.close()
    assert runs['0'] == (0, f"{tmp_path} 0 ['0'] __main__\n", '')
    assert runs['3'][0] == 3
    code, out, err = runs['raise']
    assert code == 1 and out.startswith(str(tmp_path))
    assert 'Traceback' in err and 'ValueError: a bug' in err
