"""The README is for users and stays true: at most 250 lines, its test command is what CI runs,
and its supervisor example is the one the DDS tests run against a live node (docs/ros.md,
``test_the_documented_supervisor_example_runs_against_the_node``)."""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def test_the_readme_is_short():
    assert len(README.splitlines()) <= 250


def test_the_readme_test_command_is_what_ci_runs():
    ci = (ROOT / '.ci' / 'run').read_text().strip().splitlines()[-1]
    block = README.split('**Test suite**', 1)[1].split('```bash\n', 1)[1].split('```', 1)[0]
    assert block.strip() == ci.strip()


def test_the_readme_supervisor_example_is_the_tested_one():
    ros = (ROOT / 'docs' / 'ros.md').read_text()
    tested = ros.split('## Supervisor example (the action)', 1)[1]
    tested = tested.split('```python\n', 1)[1].split('```', 1)[0]
    shown = README.split('```python\n', 1)[1].split('```', 1)[0]
    assert shown == tested
