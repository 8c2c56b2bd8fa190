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
A smoke test of the installed package: its executables, and one short run of its sim_node.

Wherever the package is installed: in a colcon workspace (``ros2 run`` looks in
``<prefix>/lib/transelevator_ros``; ``.ci/run`` runs this file with ``colcon test``) or in a
venv (``bin/``).  Quick: the whole suite checks the behaviour.
"""

import importlib.metadata
import os
from pathlib import Path
import subprocess
import sys

import pytest

PACKAGE = 'transelevator_ros'
REQUIRED = {'sim_node', 'validator_node', 'transelevator'}


def console_scripts():
    """Names of the installed package's console scripts (its entry points)."""
    return sorted(ep.name for ep in importlib.metadata.distribution(PACKAGE).entry_points
                  if ep.group == 'console_scripts')


def executable(name: str) -> Path:
    """Where the installed executable ``name`` is: the colcon prefix's lib/, else bin/."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = Path(prefix) / 'lib' / PACKAGE / name
        if prefix and candidate.is_file():
            return candidate
    return Path(sys.prefix) / 'bin' / name


def test_the_package_installs_its_executables():
    names = console_scripts()
    assert REQUIRED <= set(names), names
    for name in names:
        path = executable(name)
        assert path.is_file() and os.access(path, os.X_OK), path


@pytest.mark.parametrize('name', ['sim_node', 'transelevator'])
def test_the_executable_answers_help(name, tmp_path):
    result = subprocess.run([str(executable(name)), '--help'], cwd=tmp_path,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: {name}')
    assert list(tmp_path.iterdir()) == [], 'no side effects'


def test_the_installed_sim_node_runs_a_short_lockstep_schedule(transelevator_sim_factory):
    sim = transelevator_sim_factory({'lockstep': True, 'command_timeout': 0.0},
                                    executable=[str(executable('sim_node'))])
    last = sim.advance(0.5, (0.0, 0.0, 24.0))
    assert last.t == 0.5 and last.position[2] == 0.23, 'the fork is out on its stop'
    assert [s.stamp for s in sim.states] == [k * 10_000_000 for k in range(51)]
    assert sim.stop() == 0
