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

"""The package's shape: an rclpy-free core, small modules, docs that match the code."""

import ast
from pathlib import Path
import re
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / 'transelevator_ros'
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80


def modules():
    """Every Python module of the package."""
    return sorted(PACKAGE.rglob('*.py'))


def test_the_core_imports_without_rclpy_or_any_ros_package():
    # a meta-path finder that refuses rclpy and every ROS message package
    code = """
import importlib.abc, sys
ROS = ('rclpy', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'std_srvs',
       'rosgraph_msgs', 'diagnostic_msgs', 'builtin_interfaces', 'visualization_msgs',
       'trajectory_msgs', 'rosidl_runtime_py')
class Hide(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ROS:
            raise ImportError(f'{name} is hidden from the core')
        return None
sys.meta_path.insert(0, Hide())
import pkgutil
import transelevator_ros.core as core
for info in pkgutil.iter_modules(core.__path__):
    __import__(f'transelevator_ros.core.{info.name}')
print('ok', len(list(pkgutil.iter_modules(core.__path__))))
"""
    result = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith('ok')
    assert int(result.stdout.split()[1]) >= 10


def test_the_hidden_import_check_can_fail():
    code = ('import importlib.abc, sys\n'
            'class Hide(importlib.abc.MetaPathFinder):\n'
            '    def find_spec(self, name, path=None, target=None):\n'
            '        if name.split(".")[0] == "rclpy":\n'
            '            raise ImportError("hidden")\n'
            'sys.meta_path.insert(0, Hide())\n'
            'import transelevator_ros.nodes.sim_node\n')
    result = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode != 0 and 'hidden' in result.stderr


@pytest.mark.parametrize('path', modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_is_too_long_and_each_opens_with_what_it_is_for(path):
    text = path.read_text()
    assert text.count('\n') <= MAX_MODULE_LINES
    tree = ast.parse(text)
    docstring = ast.get_docstring(tree)
    assert docstring, 'the module opens with a docstring saying what it is for'
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = node.end_lineno - node.lineno + 1
            assert length <= MAX_FUNCTION_LINES, f'{node.name} has {length} lines'


def test_the_papers_numbers_are_typed_once_in_the_source():
    sources = modules() + sorted((ROOT / 'bench').glob('*.py')) + sorted(
        (ROOT / 'scripts').glob('*'))
    for number in ('0.6553', '2.2796', '2.0216', '1.4921', '7056e12', '337.37'):
        found = [str(p.relative_to(ROOT)) for p in sources if number in p.read_text()]
        assert found == ['transelevator_ros/core/paper.py'], (number, found)


def test_nothing_points_at_files_outside_the_repository():
    tracked = subprocess.run(['git', 'ls-files'], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
    offenders = [name for name in tracked if Path(ROOT / name).is_file()
                 and name != 'test/test_structure.py'
                 and re.search(r'MODEL\.md|\.\./shared', (ROOT / name).read_text(
                     errors='replace'))]
    assert offenders == []


def test_the_parameter_table_of_the_docs_is_the_one_the_node_declares():
    from transelevator_ros.nodes.sim_parameters import markdown_table

    text = (ROOT / 'docs' / 'sim_node.md').read_text()
    begin = '<!-- BEGIN generated parameter table -->\n'
    end = '\n<!-- END generated parameter table -->'
    assert text[text.index(begin) + len(begin):text.index(end)] == markdown_table()


def test_the_readme_is_short_and_every_link_in_it_and_the_docs_resolves():
    readme = ROOT / 'README.md'
    assert len(readme.read_bytes()) < 10_000
    for page in [readme, *sorted((ROOT / 'docs').glob('*.md'))]:
        for target in re.findall(r'\]\(([^)#\s]+)(?:#[^)]*)?\)', page.read_text()):
            if '://' in target:
                continue
            assert (page.parent / target).exists(), f'{page.name} links to missing {target}'
