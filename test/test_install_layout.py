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
The two installed layouts are real: a colcon workspace and a pip install into a venv.

The colcon layout is what ``ros2 run`` relies on; in both, the installed code finds its
installed data.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXECUTABLES = ('sim_node', 'validator_node', 'transelevator')
FIND_DATA = ('from transelevator_ros.core import settings; '
             'print(config.share_directory()); print(config.load_params_file()[0].x.mass)')


def copy_package(destination: Path) -> Path:
    """Copy the package sources (what git tracks, less caches) to ``destination``."""
    ignore = shutil.ignore_patterns('.git', '.venv', 'build', 'install', 'log', '__pycache__',
                                    '*.egg-info', '.pytest_cache', '.hypothesis', 'out')
    shutil.copytree(ROOT, destination, ignore=ignore)
    return destination


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    colcon = shutil.which('colcon')
    assert colcon, 'colcon must be installed (requirements/test.txt)'
    workspace = tmp_path_factory.mktemp('ws')
    copy_package(workspace / 'src' / 'transelevator_ros')
    env = dict(os.environ)
    env.pop('AMENT_PREFIX_PATH', None)
    result = subprocess.run([colcon, 'build', '--event-handlers', 'console_direct-'],
                            cwd=workspace, capture_output=True, text=True, env=env,
                            timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return workspace / 'install'


def test_colcon_installs_the_executables_where_ros2_run_looks(colcon_install):
    lib = colcon_install / 'transelevator_ros' / 'lib' / 'transelevator_ros'
    for name in EXECUTABLES:
        assert (lib / name).is_file() and os.access(lib / name, os.X_OK), name
        assert f"'console_scripts', '{name}'" in (lib / name).read_text()


def test_colcon_installs_the_ament_marker_package_xml_and_config(colcon_install):
    prefix = colcon_install / 'transelevator_ros'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'transelevator_ros').is_file()
    share = prefix / 'share' / 'transelevator_ros'
    assert (share / 'package.xml').read_text() == (ROOT / 'package.xml').read_text()
    assert (share / 'config' / 'transelevator.yaml').read_text() == (
        ROOT / 'config' / 'transelevator.yaml').read_text()
    shipped = sorted(p.name for p in (ROOT / 'data').iterdir())
    assert sorted(p.name for p in (share / 'data').iterdir()) == shipped


def test_the_colcon_installed_code_finds_its_data_through_the_ament_index(
        colcon_install, tmp_path):
    prefix = colcon_install / 'transelevator_ros'
    site = next(prefix.glob('lib/python3*/site-packages'))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=str(site))
    result = subprocess.run([sys.executable, '-c', FIND_DATA], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    share, mass = result.stdout.split()
    assert Path(share) == prefix / 'share' / 'transelevator_ros'
    assert float(mass) == 2.902


def test_a_pip_install_into_a_plain_venv_finds_its_data_without_ament(tmp_path):
    source = copy_package(tmp_path / 'src')
    result = subprocess.run([sys.executable, '-m', 'pip', 'wheel', '--quiet', '--no-deps',
                             '--no-build-isolation', '-w', str(tmp_path / 'dist'), str(source)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    venv = tmp_path / 'venv'
    subprocess.run([sys.executable, '-m', 'venv', str(venv)], check=True, timeout=120)
    python = venv / 'bin' / 'python'
    wheel = next((tmp_path / 'dist').glob('transelevator_ros-*.whl'))
    # a plain venv: nothing of this environment on its path (under `colcon test`, PYTHONPATH
    # holds the colcon install, and pip would call the package already satisfied)
    env = dict(os.environ)
    env.pop('AMENT_PREFIX_PATH', None)
    env.pop('PYTHONPATH', None)
    result = subprocess.run([str(python), '-m', 'pip', 'install', '--quiet', '--no-deps',
                             '--no-index', str(wheel)], capture_output=True, text=True,
                            timeout=300, env=env)
    assert result.returncode == 0, result.stderr
    for name in EXECUTABLES:
        assert (venv / 'bin' / name).is_file(), f'console script {name} not in the venv'
    # numpy & co. from this test's environment, after the venv's own site-packages
    site = next(venv.glob('lib/python3*/site-packages'))
    outer = [p for p in sys.path if p.endswith('site-packages')]
    (site / 'outer_environment.pth').write_text('\n'.join(outer) + '\n')
    result = subprocess.run([str(python), '-c', FIND_DATA], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    share, mass = result.stdout.split()
    assert Path(share) == venv / 'share' / 'transelevator_ros'
    assert float(mass) == 2.902
