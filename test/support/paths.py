"""The repository's files the tests read."""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config'
ROBOT_FILES = {'stewart': CONFIG / 'stewart.yaml', 'hexaglide': CONFIG / 'hexaglide.yaml'}
CIRCLE = CONFIG / 'contours' / 'paper_circle.yaml'
JOBS = CONFIG / 'jobs'
