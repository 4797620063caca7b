"""Benchmark: executing a long program's plan as a chunk stream, on DDS and through the
joint_trajectory_controller model.

    ROS_DOMAIN_ID=... ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
        PYTHONPATH=test .venv/bin/python bench/bench_first_chunk.py [--minutes 20] [--workers 2] [--model]

Plans the flowline program of ``bench/make_program.py`` (``--minutes``) in windows, then
for each trajectory form: the time from "execute" (making the
:func:`lap_planner.ros.program_stream.plan_stream`, which builds the first chunk) to the
first chunk's arrival in a subscriber process (``dds_pair``: JTC's QoS),
and the time to build each later chunk (mean and max; the stream needs one per 10 s).
``--model`` also runs the whole stream (replace scheme) through the controller model of
``test/support/jtc_model.py`` at 100 Hz and prints the largest deviation from the plan.
"""
import argparse
import os
import time

import numpy as np

from dds_pair import DdsPair  # noqa: E402  (bench/ is the script's path)


def planned(minutes, workers):
    from make_program import make_program, program_contour

    from lap_planner.optimizer import PlanOptions
    from lap_planner.optimizer.windows import plan_program
    from lap_planner.paths import config_dir
    from lap_planner.robots import load_robot
    robot = load_robot(config_dir() / 'stewart.yaml')
    contour = program_contour(make_program(minutes=minutes))
    t0 = time.perf_counter()
    result = plan_program(robot, contour, PlanOptions(problem='p2'), workers=workers)
    print(f'planned {contour.duration:.0f} s of program in {time.perf_counter() - t0:.1f} s: '
          f'{"ok" if result.success else result.error}')
    return robot, contour, result


def first_chunk(pair, robot, contour, result, form):
    from lap_planner.ros.program_stream import chunk_messages, plan_stream
    asked = time.time()
    st = plan_stream(robot, contour, result, asked, form=form)
    (slot, msgs), = st.due(time.time())
    pair.publish(msgs['joint_trajectory'])
    arrived, _ = pair.receive()
    builds = []
    for slot in st.slots[1:]:
        t0 = time.perf_counter()
        chunk_messages(robot, contour, result, slot, st.start, form=form)
        builds.append(time.perf_counter() - t0)
    return arrived - asked, np.mean(builds), np.max(builds), len(st.slots)


def through_model(robot, contour, result):
    from support.jtc_model import JTCModel
    from lap_planner.ros import messages as rm
    from lap_planner.ros.program_stream import plan_stream
    st = plan_stream(robot, contour, result, 1000.0, form='split')
    q0 = rm.samples_at(robot, contour, result, np.zeros(1))['q'][0]
    jtc = JTCModel(rm.ACTUATOR_JOINTS, activate=1000.0037, initial_positions=q0)
    worst = np.zeros(2)
    while not st.done:
        t = st.next_time()
        for _, msgs in st.due(t):
            out = jtc.run([(t + 0.2, msgs['joint_trajectory'])], t + 0.2 + 9.99)
            prog = out.t - st.start
            k = (prog >= 0) & (prog <= contour.duration)
            if k.any():
                s = rm.samples_at(robot, contour, result, prog[k])
                worst = np.maximum(worst, [np.abs(out.desired[0][k] - s['q']).max(),
                                           np.abs(out.desired[1][k] - s['q_dot']).max()])
    refused = [v.reason for v in jtc.verdicts if not v.accepted]
    print(f'model (replace, 100 Hz): {len(jtc.verdicts)} chunks, {len(refused)} refused, '
          f'max |q - plan| {worst[0]:.2e} m, max |q_dot - plan| {worst[1]:.2e} m/s')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=20.0)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--model', action='store_true')
    a = ap.parse_args(argv)
    robot, contour, result = planned(a.minutes, a.workers)
    with DdsPair('bench_first_chunk') as pair:
        print(f'load average {os.getloadavg()[0]:.1f}')
        for form in ('combined', 'split'):
            first, mean, worst, n = first_chunk(pair, robot, contour, result, form)
            print(f'{form}: execute to first chunk received {first:.2f} s; {n} chunks, '
                  f'each built in {mean:.2f} s (max {worst:.2f} s)')
    if a.model:
        through_model(robot, contour, result)


if __name__ == '__main__':
    main()
