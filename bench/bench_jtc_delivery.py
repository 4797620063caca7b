"""Benchmark: a long plan's JointTrajectory on DDS (localhost): size, build and delivery time.

    ROS_DOMAIN_ID=... ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
        .venv/bin/python bench/bench_jtc_delivery.py [--minutes 20] [--rate 100] [--repeats 3]

For one trajectory of the whole plan (``--minutes`` at ``--rate`` Hz, six actuators) and for
one 10 s chunk, in both trajectory forms (``combined``: positions, velocities, accelerations,
efforts; ``split``: no efforts), it measures: the time to build the message in Python
(:func:`lap_planner.ros.messages.joint_trajectory` on sampled arrays), its CDR size
(``rclpy.serialization``), and the time from ``publish()`` to the subscriber's callback in a
second process (``dds_pair``: reliable, volatile, keep last 1, the QoS of
joint_trajectory_controller's ``~/joint_trajectory`` subscription). Wall times depend on the
load: the load average is printed.
"""
import argparse
import os
import time

import numpy as np

from dds_pair import DdsPair  # noqa: E402  (bench/ is the script's path)


def samples(seconds, rate):
    t = np.arange(int(round(seconds * rate)) + 1) / rate
    q = 0.1 * np.sin(np.outer(t, np.arange(1, 7)) * 0.1)
    return {'t': t, 'q': q, 'q_dot': np.cos(q), 'q_ddot': -q, 'tau': 100 * q}


def measure(pair, samples_, effort, repeats):
    from rclpy.serialization import serialize_message
    from lap_planner.ros.messages import joint_trajectory
    build, delivery = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        msg = joint_trajectory(samples_, effort=effort)
        build.append(time.perf_counter() - t0)
        size = len(serialize_message(msg))
        sent = time.time()
        pair.publish(msg)
        arrived, points = pair.receive()
        delivery.append(arrived - sent)
        assert points == len(msg.points)
    return len(msg.points), size, min(build), min(delivery), max(delivery)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=20.0)
    ap.add_argument('--rate', type=float, default=100.0)
    ap.add_argument('--repeats', type=int, default=3)
    a = ap.parse_args(argv)
    with DdsPair('bench_jtc_publisher') as pair:
        print(f'load average {os.getloadavg()[0]:.1f}; rate {a.rate:g} Hz')
        print(f'{"message":26s} {"points":>8s} {"MB":>7s} {"build s":>8s} '
              f'{"delivery s (min/max)":>21s}')
        for label, seconds in ((f'{a.minutes:g}-minute plan', 60 * a.minutes),
                               ('10 s chunk', 10.0)):
            s = samples(seconds, a.rate)
            for form in ('combined', 'split'):
                n, size, b, d0, d1 = measure(pair, s, form == 'combined', a.repeats)
                print(f'{label + ", " + form:26s} {n:8d} {size / 1e6:7.2f} {b:8.2f} '
                      f'{d0:10.3f} / {d1:.3f}')

if __name__ == '__main__':
    main()
