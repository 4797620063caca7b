"""Programs of any length: the windowed plan equals the monolithic one where both can be
made, is continuous across window joints, does not depend on the number of workers, and
reports a cancelled or failed window (with a readable bag)."""
import json
import time
from pathlib import Path

import numpy as np
import pytest

from lap_planner.contours.cutter_location import CutterLocationContour
from lap_planner.errors import ConfigError
from lap_planner.optimizer import PlanOptions, plan
from lap_planner.optimizer.windows import plan_program, wants_windows

pytestmark = pytest.mark.slow

DURATION, STEP, WINDOW = 15.0, 0.1, 5.0


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x * x)


def smooth_contour(duration=DURATION, rate=20.0, ramp=2.0, force=None):
    """A CL contour of ``duration`` s: two laps of a wavy loop with a precessing 8 degree
    tool tilt, rest to rest (the phase speed ramps by a quintic smoothstep)."""
    contour = CutterLocationContour(*smooth_table(duration, rate, ramp), reference='tool_tip')
    contour.force_profile = force
    return contour


def smooth_table(duration, rate=20.0, ramp=2.0):
    """``t, tool tips, axes`` of :func:`smooth_contour`."""
    t = np.linspace(0.0, duration, int(duration * rate) + 1)
    fine = np.linspace(0.0, duration, 20 * len(t))
    v = np.minimum(_smoothstep(fine / ramp), _smoothstep((duration - fine) / ramp))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(fine))])
    s = np.interp(t, fine, s / s[-1])
    a, b, tilt = 4 * np.pi * s, 2 * np.pi * s, np.radians(8.0)
    tip = np.stack([0.03 * np.cos(a) + 0.01 * np.sin(2 * a), 0.025 * np.sin(a),
                    0.275 + 0.003 * np.sin(5 * a)], axis=1)
    axes = np.stack([np.sin(tilt) * np.cos(b), np.sin(tilt) * np.sin(b),
                     np.full(len(t), np.cos(tilt))], axis=1)
    return t, tip, axes


@pytest.fixture(scope='module')
def contour():
    return smooth_contour()


@pytest.fixture(scope='module')
def stewart(robots):
    return robots['stewart']


@pytest.fixture(scope='module')
def windowed(stewart, contour):
    opts = PlanOptions(problem='p2', window_segments=int(round(WINDOW / STEP)), window=WINDOW)
    return plan_program(stewart, contour, opts, workers=1)


def _joint_states(result):
    """(phi, phi_dot, phi_ddot) at every joint from the left and the right core."""
    left, right = [], []
    for a, b in zip(result.windows[:-1], result.windows[1:]):
        left.append([a.phi[-1], a.phi_dot[-1], a.phi_ddot[-1]])
        right.append([b.phi[0], b.phi_dot[0], b.phi_ddot[0]])
    return np.array(left), np.array(right)


def test_windowed_plan_equals_the_monolithic_plan_and_is_continuous(stewart, contour,
                                                                    windowed):
    mono = plan(stewart, contour, PlanOptions(problem='p2',
                                              segments=int(round(DURATION / STEP))))
    assert mono.success, mono.error
    assert windowed.success, windowed.error
    assert len(windowed.windows) == 3 and windowed.window_seconds == pytest.approx(WINDOW)
    # the same grid, the same constant force within 0.1 %
    np.testing.assert_allclose(windowed.t, mono.t, atol=1e-9)
    assert windowed.f_const == pytest.approx(mono.f_const, rel=1e-3)
    # the summary names the grid planned: the program's, and one window's core
    summary = windowed.summary()
    assert summary['segments'] == mono.options.segments
    assert summary['window_segments'] == int(round(WINDOW / STEP))
    assert np.all(windowed.f == windowed.f_const)
    # both cores honour the joint state: phi, phi_dot, phi_ddot continuous to 1e-9
    left, right = _joint_states(windowed)
    assert np.max(np.abs(left - right)) <= 1e-9
    assert windowed.joint_mismatch <= 1e-9
    # ... and so is the published C2 trajectory, from both sides of each joint
    for w in windowed.windows[1:]:
        for nu in range(3):
            before = windowed.interpolant(np.array([w.t0 - 1e-7]), nu)[0]
            after = windowed.interpolant(np.array([w.t0 + 1e-7]), nu)[0]
            assert abs(after - before) <= (1e-5 if nu == 2 else 1e-6)
    # the whole program verified at 1 kHz, as the cores were
    v = windowed.verification
    assert v.passed and v.dense_rate >= 999.0
    assert v.dense.fraction <= windowed.options.max_violation_fraction


def test_one_and_two_workers_give_the_same_plan(stewart, contour, windowed):
    opts = PlanOptions(problem='p2', window_segments=int(round(WINDOW / STEP)), window=WINDOW)
    seen = []
    two = plan_program(stewart, contour, opts, workers=2, progress=seen.append)
    assert two.success, two.error
    assert two.workers == 2
    for key in ('phi', 'phi_dot', 'phi_ddot', 'f', 'tau'):
        np.testing.assert_allclose(getattr(two, key), getattr(windowed, key), rtol=0,
                                   atol=1e-9, err_msg=key)
    assert two.f_const == windowed.f_const
    # progress after every window, with an estimated time left, ending at total
    assert [p.done for p in seen] == list(range(1, len(seen) + 1))
    assert seen[-1].done == seen[-1].total == 6
    assert all(p.eta_s is not None and p.eta_s >= 0 for p in seen)
    assert seen[-1].eta_s == 0


def _read_bag(path):
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(path)]) as reader:
        return [(conn.topic, reader.deserialize(raw, conn.msgtype))
                for conn, _, raw in reader.messages()]


def test_a_cancelled_plan_is_reported_and_leaves_a_readable_bag(stewart, contour, tmp_path):
    from lap_planner.ros.program_output import record_offline_program
    opts = PlanOptions(problem='p2', window_segments=int(round(WINDOW / STEP)), window=WINDOW)
    seen = []
    start = time.perf_counter()
    res = plan_program(stewart, contour, opts, workers=2, progress=seen.append,
                       cancel=lambda: len(seen) >= 1)
    assert time.perf_counter() - start < 30
    assert res.cancelled and not res.success
    assert 'cancelled' in res.error
    assert any('cancelled' in w.error for w in res.first_pass)
    assert res.windows == []             # the core pass never started
    bag = record_offline_program(tmp_path, stewart, contour, opts, res)
    records = _read_bag(bag)
    topics = [t for t, _ in records]
    assert '/lap_planner/status' in topics and '/lap_planner/result' in topics
    assert '/lap_planner/joint_trajectory' not in topics
    status = next(m for t, m in records if t == '/lap_planner/status')
    assert 'cancelled' in status.status[0].message


def _force_beyond_reach_6_to_8_s(t):
    """A given force that no trajectory can carry between 6 and 8 s only (module level: the
    workers may be started by forkserver, which pickles the contour)."""
    t = np.asarray(t)
    return np.where((t > 6.0) & (t < 8.0), 900.0, 100.0)


def test_a_failed_window_is_reported_with_its_time_range_and_reason(stewart, tmp_path):
    from lap_planner.ros.program_output import record_offline_program
    contour = smooth_contour(force=_force_beyond_reach_6_to_8_s)
    opts = PlanOptions(problem='margin', window_segments=int(round(WINDOW / STEP)), window=WINDOW)
    res = plan_program(stewart, contour, opts, workers=2)
    assert not res.success
    failed = res.summary()['failed_windows']
    assert failed and all(f['t0'] < 8.0 and f['t1'] > 6.0 for f in failed)
    assert any(f['index'] == 1 for f in failed)
    assert 'window 1' in res.error and '[' in res.error and 'margin' in res.error.lower() \
        or 'force' in res.error.lower()
    bag = record_offline_program(tmp_path, stewart, contour, opts, res)
    status = next(m for t, m in _read_bag(bag) if t == '/lap_planner/status')
    assert 'window 1' in status.status[0].message


def test_long_contours_go_to_windows_and_bad_window_settings_are_refused(stewart, contour):
    assert not wants_windows(contour, PlanOptions())
    assert wants_windows(smooth_contour(61.0, rate=5.0, ramp=5.0), PlanOptions())
    assert not wants_windows(smooth_contour(61.0, rate=5.0, ramp=5.0),
                             PlanOptions(window_threshold=70.0))
    assert wants_windows(contour, PlanOptions(window_threshold=DURATION - 1.0))
    opts = PlanOptions(problem='p2')
    for bad in (0.0, -1.0, float('nan'), float('inf')):
        opts.window = bad
        with pytest.raises(ConfigError, match='window'):
            plan_program(stewart, contour, opts, workers=1)
    opts.window = None
    with pytest.raises(ConfigError, match='workers'):
        plan_program(stewart, contour, opts, workers=0)
    with pytest.raises(ConfigError, match='method'):
        plan_program(stewart, contour, PlanOptions(method='paper'), workers=1)


def test_the_cli_plans_long_contours_in_windows_and_bags_the_whole_plan(
        tmp_path, capsys):
    from lap_planner import cli
    from lap_planner.ros.messages import stamp_seconds
    t, tip, axes = smooth_table(12.0)
    csv = tmp_path / 'long.csv'
    np.savetxt(csv, np.column_stack([t, tip, axes]), delimiter=',', comments='',
               header='t,x,y,z,wx,wy,wz')
    code = cli.main(['plan', '--contour', str(csv), '--json', '--quiet', '--bag',
                     str(tmp_path / 'bags'), '--window-segments', '60',
                     '--window-threshold', '10'])     # a 12 s contour counts as long
    data = json.loads(capsys.readouterr().out)
    assert code == 0, data['error']
    assert data['windowed'] and data['windows'] == 2 and data['success']
    assert data['t'][0] == 0.0 and data['t'][-1] == pytest.approx(12.0)
    assert len(data['t']) == 2 * 60 + 1 and len(data['phi']) == len(data['t'])
    records = _read_bag(data['bag'])
    chunks = [m for topic, m in records if topic == '/lap_planner/joint_trajectory']
    assert len(chunks) == 2            # 10 s chunks at 100 Hz, the second from 8 s on
    ends = [stamp_seconds(c.header.stamp) + c.points[-1].time_from_start.sec
            + 1e-9 * c.points[-1].time_from_start.nanosec for c in chunks]
    assert stamp_seconds(chunks[1].header.stamp) == pytest.approx(8.0, abs=1e-6)
    assert ends[0] == pytest.approx(11.0, abs=1e-6)       # 10 s and the stop tail
    assert ends[1] - stamp_seconds(chunks[0].header.stamp) == pytest.approx(12.0, abs=1e-6)
    assert [len(c.points) for c in chunks] == [1000 + 2, 400 + 1]
    assert all(list(c.points[-1].velocities) == [0.0] * 6 for c in chunks)


def test_a_chunk_has_absolute_stamps_and_ends_at_rest():
    """A chunk's stamp is the absolute time of its first point; an intermediate chunk ends
    with a stop tail (at rest where a constant deceleration ends), the last one at rest."""
    from lap_planner.ros.messages import STOP_TAIL_S, chunk_trajectory, stamp_seconds
    t = 8.0 + np.arange(201) / 100.0
    q = np.stack([np.sin(t + k) for k in range(6)], axis=1)
    samples = {'t': t, 'q': q, 'q_dot': np.cos(q), 'q_ddot': -q, 'tau': 10 * q}
    c = chunk_trajectory(samples, 1.7e9)
    assert stamp_seconds(c.header.stamp) == pytest.approx(1.7e9 + 8.0, abs=1e-6)
    assert len(c.points) == len(t) + 1
    tail, last = c.points[-1], c.points[-2]
    assert tail.time_from_start.sec + 1e-9 * tail.time_from_start.nanosec == \
        pytest.approx(2.0 + STOP_TAIL_S)
    np.testing.assert_allclose(tail.positions, q[-1] + 0.5 * STOP_TAIL_S * np.cos(q[-1]))
    assert list(tail.velocities) == [0.0] * 6 and list(tail.accelerations) == [0.0] * 6
    assert list(tail.effort) == list(last.effort)
    f = chunk_trajectory(samples, 0.0, final=True, effort=False)
    assert len(f.points) == len(t) and list(f.points[-1].velocities) == [0.0] * 6
    assert all(len(p.effort) == 0 for p in f.points)
    assert f.joint_names == [f'actuator_{i}' for i in range(1, 7)]


def test_a_program_from_opencamlib_drop_cutter_plans_end_to_end(stewart, tmp_path):
    import make_program as mp     # bench/ (setup.cfg's pythonpath): picklable by reference
    program = mp.make_program(passes=2, use_ocl=True, width=0.03)
    assert program['source'] == 'opencamlib drop-cutter'
    contour = mp.program_contour(program)
    assert 8.0 < contour.duration < 15.0
    cutting = contour.cutting_mask(np.linspace(0.0, contour.duration, 1001))
    assert 0.2 < cutting.mean() < 0.8          # passes cut, retract/rapid/plunge do not
    opts = PlanOptions(problem='p2', window_segments=50, window=5.0)
    res = plan_program(stewart, contour, opts, workers=2)
    assert res.success, res.error
    cutting = contour.cutting_mask(res.t)
    assert np.all(res.f[cutting] == res.f_const) and np.all(res.f[~cutting] == 0.0)
    mp.write_apt(program, tmp_path / 'part.apt')
    text = (tmp_path / 'part.apt').read_text()
    assert text.startswith('PARTNO') and 'RAPID' in text and 'GOTO/' in text
