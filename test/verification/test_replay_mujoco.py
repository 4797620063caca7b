"""An independent check of what a plan publishes: its feed-forward forces and cutting wrench
replayed in MuJoCo's closed-chain model of the Stewart platform (bench/replay_mujoco.py, built
from the robot file alone), under a weak PD controller. Feed-forward that matches the physics
leaves the PD almost idle; feed-forward computed at another spindle speed than the program's
does not (the rotor's gyroscopic torque is missing)."""
import pytest

import replay_mujoco

pytestmark = pytest.mark.slow

TINY = ['--segments', '60', '--rate', '500', '--dt', '1e-4']
TARGET = 1e-3          # PD effort over feed-forward effort, rms


def test_the_published_feed_forward_leaves_the_replays_pd_almost_idle():
    assert replay_mujoco.main(TINY) <= TARGET


def test_feed_forward_at_the_robot_files_spindle_speed_is_caught():
    assert replay_mujoco.main(TINY + ['--file-speed']) > 10 * TARGET
