"""Fuzzing the node over DDS: 1000 malformed or odd ``~/contour`` messages and 500 parameter
sets (random types, NaN/inf, huge/tiny values, odd paths, devices, FIFOs, symlinks out of
the roots). Every case must get a clear answer (a contour status, a parameter result with a
reason), the node must answer a cheap service after each and a real ``~/plan`` every so
often; no crash, no hang. Prints the reliability table row (tried / clear / crashes / hangs).
"""
import json
import os
import random
import string
import time

import numpy as np
import pytest

from support.node import NodeProcess, Supervisor, small_circle
from lap_planner.ros import messages as rm
from lap_planner.ros.parameters import option_parameters

pytestmark = pytest.mark.dds

CONTOUR_CASES = 1000
PARAMETER_CASES = 500
PLAN_EVERY = 250            # contour cases between real plans
ALIVE_EVERY = 10            # contour cases between service checks
PLAN_EVERY_PARAMETERS = 100
ANSWER_S = 60.0             # s without an answer: a hang (a bound, not a timing check)
PLAN_S = 600.0              # s without a plan's answer: a hang

CLEAR_CONTOUR = ('contour accepted', 'contour rejected: contour')


def _odd_text(rng, n=None):
    n = rng.randrange(0, 40) if n is None else n
    alphabet = string.printable + 'äöü€漢字\u202e'
    return ''.join(rng.choice(alphabet) for _ in range(n))


def fuzz_contour(rng):
    """One Path message of a random kind; the kind's name for the failure message."""
    kind = rng.choice(['valid', 'valid', 'empty', 'few', 'nan_pos', 'inf_pos',
                       'huge_pos', 'tiny_pos', 'quat_huge', 'quat_zero', 'quat_nan',
                       'quat_tiny', 'quat_random', 'unordered', 'equal', 'before_header',
                       'huge_stamp', 'frame_id', 'long_duration', 'axis_flip', 'dense',
                       'offset'])
    n = rng.randrange(6, 80)
    t, pos, axes = small_circle(radius=rng.uniform(0.002, 0.05), n=n,
                                duration=rng.uniform(0.5, 20.0))
    if kind == 'dense':
        t, pos, axes = small_circle(radius=0.01, n=2000, duration=rng.uniform(0.5, 3.0))
    if kind == 'long_duration':
        t = t * rng.choice([1e3, 1e4, 1e5])
    if kind == 'offset':
        pos = pos + rng.uniform(-0.5, 0.5)
    msg = rm.contour_to_path(t, pos, axes, start=rng.uniform(0, 1e6))
    poses = msg.poses
    k = rng.randrange(len(poses))
    if kind == 'empty':
        msg.poses = []
    elif kind == 'few':
        msg.poses = poses[:rng.randrange(1, 6)]
    elif kind in ('nan_pos', 'inf_pos', 'huge_pos', 'tiny_pos'):
        value = {'nan_pos': float('nan'), 'inf_pos': rng.choice([1, -1]) * float('inf'),
                 'huge_pos': rng.choice([1e300, -1e200, 1e20]), 'tiny_pos': 1e-300}[kind]
        setattr(poses[k].pose.position, rng.choice('xyz'), value)
    elif kind.startswith('quat'):
        q = poses[k].pose.orientation
        if kind == 'quat_huge':
            q.x, q.w = rng.choice([1e200, 1e154, 1e308]), 1.0
        elif kind == 'quat_zero':
            q.x = q.y = q.z = q.w = 0.0
        elif kind == 'quat_nan':
            setattr(q, rng.choice('xyzw'), rng.choice([float('nan'), float('inf')]))
        elif kind == 'quat_tiny':
            q.x = q.y = q.z = q.w = 1e-200
        else:
            for p in poses:
                v = np.array([rng.gauss(0, 1) for _ in range(4)])
                o = p.pose.orientation
                o.x, o.y, o.z, o.w = map(float, v)
    elif kind == 'unordered':
        j = min(k + 1, len(poses) - 1)
        poses[k].header.stamp, poses[j].header.stamp = poses[j].header.stamp, \
            poses[k].header.stamp
    elif kind == 'equal':
        poses[-1].header.stamp = poses[-2].header.stamp
    elif kind == 'before_header':
        msg.header.stamp.sec = min(2 ** 31 - 1, msg.header.stamp.sec + 100)
    elif kind == 'huge_stamp':
        poses[-1].header.stamp.sec = 2 ** 31 - 1
        poses[-1].header.stamp.nanosec = rng.choice([0, 999_999_999])
    elif kind == 'frame_id':
        msg.header.frame_id = _odd_text(rng, rng.choice([0, 5, 300, 10000]))
    elif kind == 'axis_flip':
        o = poses[k].pose.orientation
        o.x, o.y, o.z, o.w = 1.0, 0.0, 0.0, 0.0
    return kind, msg


class Counts:
    def __init__(self):
        self.tried = self.clear = self.crashes = self.hangs = 0
        self.unclear = []

    def row(self, what):
        return (f'{what}: tried {self.tried}, answered clearly {self.clear}, crashes '
                f'{self.crashes}, hangs {self.hangs}')


@pytest.fixture(scope='module')
def fuzz_node(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('fuzz')
    node = NodeProcess(tmp, segments=20, record=False)
    sup = Supervisor(node.domain, 'fuzzer')
    assert sup.ready(), 'planner did not come up'
    yield node, sup, tmp
    sup.close()
    node.stop()


def _alive(node, sup, counts):
    """The node answers a cheap service (and its process lives)."""
    if node.proc.poll() is not None:
        counts.crashes += 1
        raise AssertionError(f'node died: {node.proc.stdout.read()[-3000:]}')
    try:
        assert sup.cancel(timeout=ANSWER_S).message == 'no plan is running'
    except TimeoutError:
        counts.hangs += 1
        raise


def _plan(sup, counts):
    """A real plan of a known small contour (a fuzzed contour may be valid but hours long,
    which plans correctly, in minutes). The Path is in the node's reader before ``~/plan``
    (acknowledged): one still in flight when the plan drains would leave the last fuzzed
    contour, or the file's, as the request. The reply is the answer (its contour identity
    or its error); the ``~/status`` events are not waited for: a plan publishes more of them
    than the status writer keeps (depth 50), and a reader slowed by the load misses some."""
    msg = rm.contour_to_path(*small_circle(), start=time.time())
    sup.send_contour(msg, timeout=ANSWER_S)
    try:
        ok, report = sup.plan(timeout=PLAN_S)
    except TimeoutError:
        counts.hangs += 1
        raise
    assert ok or report['error'], report
    if ok:
        assert report['contour']['sha256'] == rm.path_digest(msg), report['contour']
    return ok, report


def test_1000_fuzzed_contours_no_crash_no_hang_clear_answers(fuzz_node):
    node, sup, _ = fuzz_node
    rng = random.Random(4711)
    counts = Counts()
    kinds = {}
    t_start = time.monotonic()
    for case in range(CONTOUR_CASES):
        kind, msg = fuzz_contour(rng)
        counts.tried += 1
        before = len(sup.statuses('contour'))
        sup.contour_pub.publish(msg)
        if not sup.wait_for(lambda: len(sup.statuses('contour')) > before, ANSWER_S):
            counts.hangs += 1
            raise AssertionError(f'case {case} ({kind}): no contour status')
        status = sup.statuses('contour')[before]
        if status.message.startswith(CLEAR_CONTOUR):
            counts.clear += 1
        else:
            counts.unclear.append((kind, status.message))
        verdict = 'accepted' if 'accepted' in status.message else 'rejected'
        kinds.setdefault(kind, {}).setdefault(verdict, 0)
        kinds[kind][verdict] += 1
        # every contour got its status (the node's reader lives); its services every few
        if node.proc.poll() is not None or case % ALIVE_EVERY == ALIVE_EVERY - 1:
            _alive(node, sup, counts)
        if case % PLAN_EVERY == PLAN_EVERY - 1:
            _plan(sup, counts)
    # one Path beyond the pose limit
    big = rm.contour_to_path(*small_circle(), start=5.0)
    big.poses = big.poses * (rm.MAX_POSES // len(big.poses) + 1)
    before = len(sup.statuses('contour'))
    sup.contour_pub.publish(big)       # 200 001 poses: seconds to (de)serialise at load
    assert sup.wait_for(lambda: len(sup.statuses('contour')) > before, PLAN_S)
    assert 'more than the limit' in sup.statuses('contour')[before].message
    _alive(node, sup, counts)
    print('\n' + counts.row('node ~/contour'), f'({time.monotonic() - t_start:.0f} s)',
          json.dumps(kinds, sort_keys=True))
    assert not counts.unclear, counts.unclear[:5]
    assert counts.clear == counts.tried and kinds['valid'].get('accepted', 0) > 0


def _paths(tmp):
    """Odd files and paths, inside and outside the node's roots."""
    fifo = tmp / 'fifo.yaml'
    if not fifo.exists():
        os.mkfifo(fifo)
    links = {'out_link.yaml': '/etc/passwd', 'dev_link.yaml': '/dev/zero',
             'loop_a.yaml': tmp / 'loop_b.yaml', 'loop_b.yaml': tmp / 'loop_a.yaml'}
    for name, target in links.items():
        if not (tmp / name).is_symlink():
            (tmp / name).symlink_to(target)
    (tmp / 'big.yaml').write_text('a: ' + 'x' * (2 << 20))
    (tmp / 'binary.yaml').write_bytes(bytes(range(256)) * 10)
    (tmp / 'bomb.yaml').write_text('a: &a ["x","x","x","x","x","x","x","x","x"]\n' + ''.join(
        f'{c}: &{c} [*{p},*{p},*{p},*{p},*{p},*{p},*{p},*{p},*{p}]\n'
        for p, c in zip('abcdefgh', 'bcdefghi')))
    (tmp / 'deep.yaml').write_text('[' * 5000 + ']' * 5000)
    outside = tmp.parent / f'{tmp.name}_outside'
    outside.mkdir(exist_ok=True)
    (outside / 'secret.yaml').write_text('type: SECRET-TOKEN-4711\n')
    if not (tmp / 'secret.yaml').is_symlink():
        (tmp / 'secret.yaml').symlink_to(outside / 'secret.yaml')
    (tmp / 'dupe.yaml').write_text('type: stewart\ntype: stewart\n')
    (tmp / 'dir.yaml').mkdir(exist_ok=True)
    return ['/dev/zero', '/dev/null', '/dev/urandom', str(fifo), str(tmp / 'out_link.yaml'),
            str(tmp / 'dev_link.yaml'), str(tmp / 'loop_a.yaml'), str(tmp / 'big.yaml'),
            str(tmp / 'binary.yaml'), str(tmp / 'bomb.yaml'), str(tmp / 'deep.yaml'),
            str(tmp / 'secret.yaml'), str(outside / 'secret.yaml'),
            str(tmp / 'dupe.yaml'), str(tmp / 'dir.yaml'), '',
            '../../etc/passwd', '/etc/shadow', '/etc', '/proc/self/mem', 'x' * 5000,
            'stewart.yaml', 'hexaglide.yaml', 'contours/paper_circle.yaml', '/', '.',
            '~/x.yaml', str(tmp), '/dev/shm', '../../tmp/escape']


def _random_value(rng, paths):
    kind = rng.randrange(12)
    if kind == 0:
        return rng.choice([0, 1, -1, 3, 4, 20000, 20001, 10 ** 12, 2 ** 63 - 1, -2 ** 63])
    if kind == 1:
        return rng.choice([float('nan'), float('inf'), -float('inf'), 1e308, 1e-308, -0.0,
                           5e-324, 1e12, -1e-12])
    if kind == 2:
        return rng.uniform(-1e6, 1e6) * 10 ** rng.randrange(-12, 12)
    if kind in (3, 4, 5):
        return rng.choice(paths)
    if kind == 6:
        return rng.choice(['p1', 'p2', 'margin', 'paper', 'default', 'direct', 'bisection',
                           'tool_tip', 'platform', 'split', 'combined', 'clarabel', 'highs',
                           'osqp', 'P2', 'p2 ', '', 'gurobi'])
    if kind == 7:
        return _odd_text(rng)
    if kind == 8:
        return rng.choice([True, False])
    if kind == 9:
        return [rng.choice(paths) for _ in range(rng.randrange(0, 4))] or ['']
    if kind == 10:
        return [rng.uniform(-1, 1) for _ in range(rng.randrange(1, 5))]
    return rng.randrange(-10 ** 6, 10 ** 6)


def test_500_fuzzed_parameter_sets_no_crash_no_hang_clear_answers(fuzz_node):
    node, sup, tmp = fuzz_node
    rng = random.Random(815)
    paths = _paths(tmp)
    names = sorted(option_parameters()) + ['robot_config', 'contour', 'contour_reference',
                                           'output_rate', 'trajectory_form', 'bag_dir',
                                           'record', 'warm_up', 'config_dirs', 'bag_root',
                                           'memory_budget_mb', 'no_such_parameter']
    file_names = ('robot_config', 'contour', 'bag_dir')
    sane = {k: default for k, (default, _) in option_parameters().items()}
    sane.update(segments=20, output_rate=100.0, trajectory_form='combined',
                contour_reference='tool_tip')
    counts = Counts()
    accepted = 0
    t_start = time.monotonic()
    for case in range(PARAMETER_CASES):
        chosen = rng.sample(names, rng.choice([1, 1, 1, 2, 3]))
        values = {n: (rng.choice(paths) if n in file_names and rng.random() < 0.7
                      else _random_value(rng, paths)) for n in chosen}
        counts.tried += 1
        try:
            results = sup.set(timeout=ANSWER_S, **values)
        except TimeoutError:
            counts.hangs += 1
            raise AssertionError(f'case {case}: no answer to {values!r}')
        for res in results:
            if res.successful or (res.reason and len(res.reason) < 600):
                counts.clear += 1 / len(results)
            else:
                counts.unclear.append((values, res.reason))
            assert 'SECRET' not in res.reason
        accepted += all(r.successful for r in results)
        _alive(node, sup, counts)
        if case % PLAN_EVERY_PARAMETERS == PLAN_EVERY_PARAMETERS - 1:
            res = sup.set(**sane)
            assert all(r.successful for r in res), [r.reason for r in res]
            _plan(sup, counts)
    counts.clear = round(counts.clear)
    print('\n' + counts.row('node parameters'), f'accepted {accepted}',
          f'({time.monotonic() - t_start:.0f} s)')
    assert not counts.unclear, counts.unclear[:5]
    assert counts.clear == counts.tried
    res = sup.set(**sane)
    assert all(r.successful for r in res)
    ok, report = _plan(sup, counts)
    assert ok, report
    assert report['contour']['source'] in ('topic', 'file')
