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
A user's view: a fresh venv with the package pip-installed, a test file outside the repository.

The venv is new (its own pip); the ROS wheels and the other third-party distributions are
linked into its site-packages from this test's environment (no network, and the same files
pip would install), everything except this package, which ``pip install .`` puts there from a
copy of the sources.  The user's pytest run finds the fixtures through the entry point, its
tests pass, and no process of theirs is left afterwards.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys
import sysconfig

import psutil
import pytest

ROOT = Path(__file__).resolve().parent.parent
OWN = ('transelevator_ros', 'pip', '__pycache__')
"""Entries of this environment's site-packages not linked into the user's venv."""

USER_TEST = """
import os

import pytest
import transelevator_ros


@pytest.mark.transelevator_sim({'lockstep': True, 'command_timeout': 0.0})
def test_my_crane_puts_the_fork_out(transelevator_sim):
    sim = transelevator_sim
    with open('sim.pid', 'w') as out:
        out.write(f'{sim.process.pid}\\n{transelevator_ros.__file__}\\n')
    last = sim.advance(0.5, (0.0, 0.0, 24.0))
    assert last.t == 0.5 and last.position[2] == 0.23
"""


def own(name: str) -> bool:
    """Whether a site-packages entry belongs to pip or to this package."""
    stem = name.split('-')[0].split('.')[0]
    return stem in OWN or name.startswith('__editable__')


def mirror(source: Path, target: Path, depth: int) -> None:
    """
    Link the entries of ``source`` into ``target``, mirroring ``depth`` directory levels.

    Mirrored levels are real directories, so that pip installing this package writes into
    the user venv and never through a link into this environment; entries of this package
    are left out.
    """
    target.mkdir(parents=True, exist_ok=True)
    for entry in source.iterdir():
        if own(entry.name) or (target / entry.name).exists():
            continue
        if depth > 0 and entry.is_dir() and not entry.is_symlink():
            mirror(entry, target / entry.name, depth - 1)
        else:
            (target / entry.name).symlink_to(entry)


def run(command, **kwargs):
    """Run a command; fail with its output if it fails."""
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, **kwargs)
    assert result.returncode == 0, f'{command}:\n{result.stdout}\n{result.stderr}'
    return result


@pytest.fixture(scope='module')
def user_venv(tmp_path_factory):
    """Build a fresh venv with only this package pip-installed beside the ROS wheels."""
    base = tmp_path_factory.mktemp('user')
    venv = base / 'venv'
    run([sys.executable, '-m', 'venv', str(venv)])
    python = venv / 'bin' / 'python'
    site = Path(run([str(python), '-c', 'import sysconfig; print(sysconfig.get_paths()'
                                        '["purelib"])']).stdout.strip())
    mirror(Path(sysconfig.get_paths()['purelib']), site, 0)
    # the ROS wheels also install shared libraries into <prefix>/lib and data into share/
    prefix = Path(sys.prefix)
    for entry in (prefix / 'lib').iterdir():
        if not entry.name.startswith('python') and not (venv / 'lib' / entry.name).exists():
            (venv / 'lib' / entry.name).symlink_to(entry)
    if (prefix / 'share').is_dir():
        mirror(prefix / 'share', venv / 'share', 3)
    source = base / 'src'
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        '.git', '.venv', 'build', 'install', 'log', '__pycache__', '*.egg-info', '.hypothesis'))
    run([str(python), '-m', 'pip', 'install', '--quiet', '--no-deps', '--no-index',
         '--no-build-isolation', str(source)], env=clean_env(), cwd=base)
    shutil.rmtree(source)
    return venv


def clean_env():
    """Return this environment less what points into it (as in the user's own shell)."""
    env = dict(os.environ)
    for name in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'PYTEST_ADDOPTS', 'LD_LIBRARY_PATH',
                 '_ROS_WHEELS_BOOTSTRAP_COMPLETE', 'VIRTUAL_ENV', 'OPENBLAS_NUM_THREADS'):
        env.pop(name, None)
    return env


def test_a_users_test_outside_the_repository_passes_and_leaves_no_process(
        user_venv, tmp_path):
    project = tmp_path / 'my_project'
    project.mkdir()
    (project / 'test_my_crane.py').write_text(USER_TEST)
    shutil.copy(ROOT / 'examples' / 'proportional_controller.py', project)
    shutil.copy(ROOT / 'examples' / 'test_proportional_controller.py', project)
    result = subprocess.run(
        [str(user_venv / 'bin' / 'python'), '-m', 'pytest', '-p', 'no:cacheprovider', '-q',
         f'--basetemp={tmp_path / "basetemp"}', 'test_my_crane.py',
         'test_proportional_controller.py::'
         'test_the_controller_brings_x_to_0_2_m_in_7_s_without_overshoot'],
        cwd=project, env=clean_env(), capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert '2 passed' in result.stdout
    pid, module = (project / 'sim.pid').read_text().split()
    assert Path(module).is_relative_to(user_venv), 'the package came from the user venv'
    assert not psutil.pid_exists(int(pid)) or psutil.Process(int(pid)).status() == \
        psutil.STATUS_ZOMBIE, 'the sim_node process is gone'
    leftovers = [p.pid for p in psutil.process_iter(['cmdline'])
                 if any(str(tmp_path) in arg or str(user_venv) in arg
                        for arg in p.info['cmdline'] or ())]
    assert not leftovers, f'processes left behind: {leftovers}'
