"""The import graph: no circle (read from the source), the optimizer reads no files, and
importing the CLI and the model does not import what only some commands need
(scipy.integrate and scipy.interpolate: cutter-location contours; solvers a plan does not
use), in fresh processes."""
import ast
import json
import os
import re
import subprocess
import sys

import pytest

from support.paths import ROOT


ENV = dict(os.environ, OMP_NUM_THREADS='1')
CUTTER_LOCATION_ONLY = ('scipy.integrate', 'scipy.interpolate')


WATCH = r"""
import sys

class Watch:
    # records which modules were importing a watched one when it was first looked for;
    # it finds nothing itself (the normal finders import the module)
    chains = {}

    def find_spec(self, name, path=None, target=None):
        top = next((w for w in WATCHED if name == w or name.startswith(w + '.')), None)
        if top is not None and top not in self.chains:
            frame, chain = sys._getframe(1), []
            while frame is not None:
                mod = frame.f_globals.get('__name__', '')
                if mod and not mod.startswith(('importlib', '_frozen')) and (
                        not chain or chain[-1] != mod):
                    chain.append(mod)
                frame = frame.f_back
            self.chains[top] = chain
        return None

WATCHED = %r
sys.meta_path.insert(0, Watch())
%s
import json
print(json.dumps({m: Watch.chains.get(m) if m in sys.modules else None for m in WATCHED}))
"""


def importers(statement, modules=CUTTER_LOCATION_ONLY):
    """For each of ``modules``: ``None`` if ``statement`` in a fresh interpreter does not
    import it, else the modules that were importing it (innermost first)."""
    proc = subprocess.run([sys.executable, '-c', WATCH % (tuple(modules), statement)],
                          capture_output=True, text=True, env=ENV, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_the_model_and_contours_do_not_import_scipy_integrate_or_interpolate():
    found = importers('import lap_planner.contours.loading, lap_planner.summary, '
                      'lap_planner.dynamics, lap_planner.verification, lap_planner.robots, '
                      'lap_planner.config; '
                      'import lap_planner.contours.cutter_location')
    assert found == dict.fromkeys(CUTTER_LOCATION_ONLY), found


@pytest.mark.slow
def test_import_lap_planner_cli_does_not_import_scipy_integrate():
    chain = importers('import lap_planner.cli')['scipy.integrate']
    assert chain is None, ' <- '.join(chain)


@pytest.mark.slow
def test_a_default_method_plan_imports_no_solver_it_does_not_use():
    """cvxpy (1-3 s to import on a loaded machine) is for the paper's method only; HiGHS and
    OSQP are imported where a plan asks for them."""
    found = importers("from lap_planner.contours.paper_circle import PaperCircle\n"
                      "from lap_planner.optimizer import PlanOptions, plan\n"
                      "from lap_planner.paths import config_dir\n"
                      "from lap_planner.robots import load_robot\n"
                      "res = plan(load_robot(config_dir() / 'stewart.yaml'), PaperCircle(),\n"
                      "           PlanOptions(problem='p1', segments=30))\n"
                      "assert res.success, res.error\n", ('cvxpy', 'highspy', 'osqp'))
    assert found == {'cvxpy': None, 'highspy': None, 'osqp': None}, found


@pytest.mark.slow
def test_a_cutter_location_contour_still_integrates_its_frame(tmp_path):
    """The lazily imported solver is found where it is used (a fresh process)."""
    code = ('import sys, numpy as np\n'
            'from lap_planner.contours.cutter_location import CutterLocationContour\n'
            't = np.linspace(0, 1, 8)\n'
            'pos = np.stack([0.01 * t, 0 * t, 0.2 + 0 * t], 1)\n'
            'ax = np.tile([0.0, 0.0, 1.0], (8, 1))\n'
            'c = CutterLocationContour(t, pos, ax)\n'
            's = c.sample(np.linspace(0, 1, 5), 0.1)\n'
            'assert np.allclose(s.R0[:, :, 2], [0, 0, 1])\n'
            "print('scipy.integrate' in sys.modules)\n")
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=ENV, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == 'True'


def test_a_yaml_contour_is_read_without_the_part_program_readers():
    found = importers('from lap_planner.contours.loading import load_contour\n'
                      'from lap_planner.paths import default_contour\n'
                      'load_contour(default_contour())', ('lap_planner.programs',))
    assert found == {'lap_planner.programs': None}, found


def test_no_part_program_extension_is_taken_for_yaml_or_csv():
    from lap_planner.contours.loading import YAML_CSV
    from lap_planner.programs.reader import EXTENSIONS
    assert not set(EXTENSIONS) & set(YAML_CSV)


def import_graph(package=ROOT / 'lap_planner'):
    """Module -> the lap_planner modules it imports, from the source (every import statement,
    at module level or inside a function): ``from P import name`` counts as importing the
    submodule ``P.name`` where there is one, else ``P``."""
    modules = {}
    for path in package.rglob('*.py'):
        parts = path.relative_to(package.parent).with_suffix('').parts
        is_pkg = parts[-1] == '__init__'
        modules['.'.join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    graph = {}
    for name, (path, is_pkg) in modules.items():
        here = name.split('.') if is_pkg else name.split('.')[:-1]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = (here[:len(here) - node.level + 1] if node.level else []) + \
                    (node.module.split('.') if node.module else [])
                mod = '.'.join(base)
                subs = {f'{mod}.{a.name}' for a in node.names} & set(modules)
                found |= subs or {mod}
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def circles(graph):
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


@pytest.fixture(scope='module')
def graph():
    """The package's import graph, parsed once for the tests that read it."""
    return import_graph()


def test_the_import_graph_has_no_circle(graph):
    """No two modules import each other, directly or through others, not even inside a
    function (an import there hides a circle, it does not remove it)."""
    assert len(graph) > 50 and 'lap_planner.contours.base' in graph['lap_planner.dynamics']
    assert circles(graph) == []


def test_nothing_in_the_optimizer_reads_files(graph):
    """Contour files (and the part programs behind them) are read outside the optimizer."""
    users = sorted(m for m, deps in graph.items()
                   if m.startswith('lap_planner.optimizer') and
                   deps & {'lap_planner.contours.loading', 'lap_planner.inputs'})
    assert users == []


def test_the_architecture_lists_every_module():
    """docs/architecture.md's module table names every module of the package, and only
    those (a new module gets its line, a removed one loses it)."""
    text = (ROOT / 'docs' / 'architecture.md').read_text()
    table = text[text.index('| module | job |'):]
    table = table[:table.index('\n\n')]
    listed = set(re.findall(r'^\| `([\w./]+\.py)` \|', table, re.M))
    package = ROOT / 'lap_planner'
    modules = {str(p.relative_to(package)) for p in package.rglob('*.py')}
    assert listed == modules, (sorted(modules - listed), sorted(listed - modules))
