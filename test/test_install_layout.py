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
installed data.  A pip user's venv (only the ROS wheels, then the package's wheel with the
dependencies pip resolves from install_requires) runs every feature, and says at start what
is missing when a dependency is removed.
"""

import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXECUTABLES = ('sim_node', 'validator_node', 'transelevator')
FIND_DATA = ('from transelevator_ros.core import settings; '
             'print(settings.share_directory()); print(settings.load_params_file()[0].x.mass)')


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


# --- a pip user's install: only the ROS wheels beside it, the package's wheel with its deps ---
SIM_ARGS = ('--ros-args', '-p', 'publish_clock:=true', '-p', 'real_time_factor:=2.0',
            '-p', 'publish_rate:=100.0')
READ_BAG = ('import sys; from rosbags.rosbag2 import Reader\n'
            'with Reader(sys.argv[1]) as reader:\n'
            '    print(sum(1 for _ in reader.messages()), '
            'sum(c.msgcount for c in reader.connections))\n')


def plain_env(venv: Path) -> dict:
    """Return this environment less what would show the venv other packages."""
    env = dict(os.environ)
    for name in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'VIRTUAL_ENV', 'PYTHONHOME'):
        env.pop(name, None)
    env['PATH'] = str(venv / 'bin') + os.pathsep + env.get('PATH', '')
    env['PYTHONUNBUFFERED'] = '1'
    return env


@pytest.fixture(scope='module')
def ros_venv(tmp_path_factory):
    """
    Build a fresh venv with only the ROS wheels, then pip-install the package's wheel.

    The ROS wheels come from requirements/ros-pypi.txt; the package's dependencies are what
    pip resolves from its install_requires.  Built once per module (about a minute).
    """
    work = tmp_path_factory.mktemp('pip_user')
    source = copy_package(work / 'src')
    result = subprocess.run([sys.executable, '-m', 'pip', 'wheel', '--quiet', '--no-deps',
                             '--no-build-isolation', '-w', str(work / 'dist'), str(source)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    wheel = next((work / 'dist').glob('transelevator_ros-*.whl'))
    venv = work / 'venv'
    subprocess.run([sys.executable, '-m', 'venv', str(venv)], check=True, timeout=120)
    env = plain_env(venv)
    for what in (['-r', str(ROOT / 'requirements' / 'ros-pypi.txt')], [str(wheel)]):
        result = subprocess.run([str(venv / 'bin' / 'python'), '-m', 'pip', 'install',
                                 '--quiet', *what], capture_output=True, text=True,
                                timeout=1800, env=env)
        assert result.returncode == 0, result.stdout + result.stderr
    return venv, env


def run_in(ros_venv, *command, cwd, timeout=300):
    venv, env = ros_venv
    return subprocess.run([str(venv / 'bin' / command[0]), *command[1:]], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def validator_in(ros_venv, out: Path, cwd):
    return run_in(ros_venv, 'validator_node', '--ros-args', '-p', f'output_dir:={out}', '-p',
                  'drive:=true', '-p', 'duration:=1.0', '-p', 'use_sim_time:=true', '-p',
                  'startup_timeout:=60.0', cwd=cwd)


def test_the_transelevator_tools_work_in_a_pip_users_venv(ros_venv, tmp_path):
    result = run_in(ros_venv, 'transelevator', 'simulate', '--voltages', '14', '10', '4',
                    '--duration', '0.2', '--output', str(tmp_path / 'run.csv'), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    lines = (tmp_path / 'run.csv').read_text().splitlines()
    assert lines[0].startswith('t,') and len(lines) > 100
    result = run_in(ros_venv, 'transelevator', 'analyze', '--quiet', '--json',
                    str(tmp_path / 'analysis.json'), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'eigenvalues' in (tmp_path / 'analysis.json').read_text()


def test_validator_drive_mode_runs_end_to_end_in_a_pip_users_venv(ros_venv, tmp_path):
    venv, env = ros_venv
    sim = subprocess.Popen([str(venv / 'bin' / 'sim_node'), *SIM_ARGS], cwd=tmp_path, env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        result = validator_in(ros_venv, tmp_path / 'out', tmp_path)
    finally:
        sim.send_signal(signal.SIGINT)
        sim.communicate(timeout=30)
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads((tmp_path / 'out' / 'report.json').read_text())
    assert report['status'] == 'ok' and report['rmse_y'] is not None
    assert report['figure'] == str(tmp_path / 'out' / 'report.png')
    assert (tmp_path / 'out' / 'report.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    read = run_in(ros_venv, 'python', '-c', READ_BAG, str(tmp_path / 'out' / 'bag'),
                  cwd=tmp_path)
    assert read.returncode == 0, read.stderr
    read_back, counted = (int(v) for v in read.stdout.split())
    received = sum(m['received'] for m in report['messages'].values())
    assert read_back == counted == received > 100


def test_without_matplotlib_the_validator_stops_at_start_naming_it(ros_venv, tmp_path):
    # the last test of the module: it changes the venv
    result = run_in(ros_venv, 'python', '-m', 'pip', 'uninstall', '--yes', 'matplotlib',
                    cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    result = validator_in(ros_venv, tmp_path / 'out', tmp_path)
    log = result.stdout + result.stderr
    assert result.returncode == 2, log
    assert 'needs the Python package matplotlib' in log and 'pip install matplotlib' in log
    assert 'Traceback' not in log
    assert not (tmp_path / 'out' / 'bag').exists()  # stopped before recording anything
    report = json.loads((tmp_path / 'out' / 'report.json').read_text())
    assert report['status'] == 'error' and 'matplotlib' in report['error']
