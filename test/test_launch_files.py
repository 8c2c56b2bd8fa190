# Copyright 2026 The transelevator_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The launch files and the RViz view: they compile, name what is installed, and get installed.

``launch`` and ``launch_ros`` are not on PyPI, so the files are not run here: they are read
(ast) for what they reference, which must be files this package installs and executables it
provides; a colcon build shows them in ``share/transelevator_ros/``.
"""

import ast
import fnmatch
import os
from pathlib import Path
import py_compile
import shutil
import subprocess

import pytest

from transelevator_ros.core import description
from transelevator_ros.nodes import sim_visuals

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILES = sorted((ROOT / 'launch').glob('*.launch.py'))
SHARED = ('launch/sim.launch.py', 'launch/validate.launch.py', 'urdf/transelevator.urdf',
          'rviz/transelevator.rviz', 'config/transelevator.yaml')
HEADER = ('Copyright 2026 The transelevator_ros authors',
          'Licensed under the Apache License, Version 2.0')


def setup_tree():
    return ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))


def data_files():
    """Return the (destination, pattern) entries of setup.py's data_files."""
    for node in ast.walk(setup_tree()):
        if isinstance(node, ast.keyword) and node.arg == 'data_files':
            for entry in node.value.elts:
                destination, files = entry.elts
                pattern = files.args[0].value if isinstance(files, ast.Call) else None
                yield ast.unparse(destination), pattern


def console_scripts():
    for node in ast.walk(setup_tree()):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and ' = ' in \
                node.value and ':main' in node.value:
            yield node.value.split(' = ')[0]


def calls(tree, name):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and (
        getattr(n.func, 'id', None) == name or getattr(n.func, 'attr', None) == name)]


def share_paths(tree):
    """Return the relative paths the file joins onto the package's share directory."""
    paths = []
    for call in calls(tree, 'join'):
        parts = [a.value for a in call.args[1:] if isinstance(a, ast.Constant)]
        if len(parts) == len(call.args) - 1 and parts:
            paths.append('/'.join(parts))
    return paths


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=[p.name for p in LAUNCH_FILES])
def test_the_launch_file_compiles_and_defines_generate_launch_description(path, tmp_path):
    py_compile.compile(str(path), cfile=str(tmp_path / 'out.pyc'), doraise=True)
    tree = ast.parse(path.read_text(encoding='utf-8'))
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    assert ast.get_docstring(tree), 'a module docstring saying what it launches'


def test_both_launch_files_exist():
    assert [p.name for p in LAUNCH_FILES] == ['sim.launch.py', 'validate.launch.py']


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=[p.name for p in LAUNCH_FILES])
def test_the_launch_file_references_only_files_this_package_installs(path):
    tree = ast.parse(path.read_text(encoding='utf-8'))
    referenced = share_paths(tree)
    assert referenced, 'it reads the installed params file at least'
    patterns = [pattern for _, pattern in data_files() if pattern]
    for relative in referenced:
        assert (ROOT / relative).is_file(), relative
        assert any(fnmatch.fnmatch(relative, p) for p in patterns), (
            f'{relative} is not in setup.py data_files')


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=[p.name for p in LAUNCH_FILES])
def test_every_node_of_the_launch_file_runs_on_sim_time(path):
    tree = ast.parse(path.read_text(encoding='utf-8'))
    nodes = calls(tree, 'Node')
    assert nodes
    for node in nodes:
        keywords = {k.arg: k.value for k in node.keywords}
        source = ast.unparse(keywords['parameters'])
        assert "'use_sim_time'" in source, ast.unparse(node)
        if ast.unparse(keywords['package']) == 'PACKAGE':
            assert ast.literal_eval(keywords['executable']) in set(console_scripts())


def test_sim_launch_starts_robot_state_publisher_and_rviz_with_the_package_view():
    tree = ast.parse((ROOT / 'launch' / 'sim.launch.py').read_text(encoding='utf-8'))
    packages = {ast.unparse(k.value) for n in calls(tree, 'Node') for k in n.keywords
                if k.arg == 'package'}
    assert packages == {'PACKAGE', "'robot_state_publisher'", "'rviz2'"}
    assert {'urdf/transelevator.urdf', 'rviz/transelevator.rviz',
            'config/transelevator.yaml'} <= set(share_paths(tree))
    arguments = [a.elts[0].value for n in ast.walk(tree)
                 if isinstance(n, ast.Assign) and getattr(n.targets[0], 'id', '') == 'ARGUMENTS'
                 for a in n.value.elts]
    assert {'namespace', 'rviz', 'use_sim_time', 'robot_state_publisher'} <= set(arguments)


@pytest.mark.parametrize('relative', SHARED[:4])
def test_the_shipped_file_carries_the_apache_header(relative):
    head = '\n'.join((ROOT / relative).read_text(encoding='utf-8').splitlines()[:20])
    assert all(line in head for line in HEADER), relative


def test_the_launch_files_pass_the_package_flake8_configuration():
    from ament_flake8.main import main_with_errors
    rc, errors = main_with_errors(argv=[str(p) for p in LAUNCH_FILES])
    assert rc == 0, '\n'.join(errors)


def test_the_rviz_view_shows_the_robot_model_and_the_markers_in_base_link():
    import yaml
    config = yaml.safe_load((ROOT / 'rviz' / 'transelevator.rviz').read_text())
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == description.BASE_LINK
    displays = {d['Class']: d for d in manager['Displays']}
    model = displays['rviz_default_plugins/RobotModel']
    assert model['Description Topic']['Value'] == 'robot_description'
    assert model['Description Topic']['Durability Policy'] == 'Transient Local'
    markers = displays['rviz_default_plugins/MarkerArray']
    assert markers['Topic']['Value'] == 'markers'
    assert markers['Topic']['Durability Policy'] == 'Transient Local'
    assert set(markers['Namespaces']) == {'crane', 'rack'}
    assert sim_visuals.latched_qos().depth == model['Description Topic']['Depth']


@pytest.fixture(scope='module')
def colcon_share(tmp_path_factory):
    colcon = shutil.which('colcon')
    assert colcon, 'colcon must be installed (requirements/test.txt)'
    workspace = tmp_path_factory.mktemp('ws')
    ignore = shutil.ignore_patterns('.git', '.venv', 'build', 'install', 'log', '__pycache__',
                                    '*.egg-info', '.hypothesis', 'validation_*')
    shutil.copytree(ROOT, workspace / 'src' / 'transelevator_ros', ignore=ignore)
    env = dict(os.environ)
    env.pop('AMENT_PREFIX_PATH', None)
    result = subprocess.run([colcon, 'build', '--event-handlers', 'console_direct-'],
                            cwd=workspace, capture_output=True, text=True, env=env,
                            timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return workspace / 'install' / 'transelevator_ros'


def test_a_colcon_install_puts_launch_urdf_and_rviz_in_share(colcon_share):
    share = colcon_share / 'share' / 'transelevator_ros'
    for relative in SHARED:
        assert (share / relative).read_bytes() == (ROOT / relative).read_bytes(), relative


def test_a_colcon_install_has_the_executables_the_launch_files_start(colcon_share):
    lib = colcon_share / 'lib' / 'transelevator_ros'
    for name in ('sim_node', 'validator_node'):
        assert (lib / name).is_file() and os.access(lib / name, os.X_OK), name
