"""Where the installed configuration files are (ROS share dir, pip prefix, or the source tree)."""
import sys
from pathlib import Path

PACKAGE = 'lap_planner'


def config_dir():
    """The ``config/`` directory holding ``stewart.yaml``, ``hexaglide.yaml``, ``contours/``."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config')
    except Exception:   # noqa: BLE001 - ament index absent or package not registered
        pass
    candidates += [Path(__file__).resolve().parents[1] / 'config',
                   Path(sys.prefix) / 'share' / PACKAGE / 'config']
    for path in candidates:
        if (path / 'stewart.yaml').is_file():
            return path
    return candidates[-1]


def default_robot():
    return config_dir() / 'stewart.yaml'


def default_contour():
    return config_dir() / 'contours' / 'paper_circle.yaml'
