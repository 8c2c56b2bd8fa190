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

"""sim_node as a process: the console script, signals, and parameter files it refuses."""

import os
import shutil
import signal
import subprocess

import pytest
from ros_helpers import make_executor, node_process, ros_context, SimProbe, spin_until
from ros_helpers import stop_process

TIMEOUT = 60.0


def console_script(*ros_args):
    """Start the installed ``sim_node`` console script with ``--ros-args ros_args``."""
    path = shutil.which('sim_node')
    assert path is not None, 'the sim_node console script is not on PATH (pip install .)'
    command = [path] + (['--ros-args', *ros_args] if ros_args else [])
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def drive_and_stop(process, sig):
    """Check the process publishes and obeys a command, then stop it with ``sig``."""
    try:
        with ros_context() as context:
            executor = make_executor(context)
            probe = SimProbe(context, depth=100)
            executor.add_node(probe.node)
            assert probe.wait_connected(executor, TIMEOUT), 'no output from the sim_node process'
            probe.send(2, 24.0)
            assert spin_until(executor, lambda: probe.joints[-1][1].position[2] > 0.0, TIMEOUT)
            probe.destroy()
            executor.shutdown()
    finally:
        status, out, err = stop_process(process, sig, timeout=TIMEOUT)
    return status, out, err


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_the_console_script_runs_and_exits_cleanly_on_a_signal(sig):
    status, _, err = drive_and_stop(console_script('-p', 'command_timeout:=0.0'), sig)
    assert status == 0, err
    assert 'Traceback' not in err


def test_the_single_threaded_executor_also_exits_cleanly_on_sigint():
    process = node_process('sim_node', '-p', 'command_timeout:=0.0', args=('--executor',
                                                                           'single'))
    status, _, err = drive_and_stop(process, signal.SIGINT)
    assert status == 0, err
    assert 'Traceback' not in err


BAD_FILES = {
    'malformed YAML': ('transelevator_sim:\n  ros__parameters:\n    x: {mass: [1, 2}\n',
                       "Couldn't parse params file"),
    'impossible initial position': (
        'transelevator_sim:\n  ros__parameters:\n    initial_position: [0.0, 0.0, 0.5]\n',
        'initial position of axis y = 0.5 m is outside its travel'),
    'a string for a double': ('transelevator_sim:\n  ros__parameters:\n    x:\n'
                              '      mass: heavy\n', 'x.mass must be a double, got string'),
    'an unknown name': ('/**:\n  ros__parameters:\n    x:\n      mas: 2.0\n',
                        'unknown parameter(s) x.mas'),
    'a value out of range': ('transelevator_sim:\n  ros__parameters:\n    physics_rate: -5.0\n',
                             'physics_rate'),
}


@pytest.mark.parametrize('text, message', BAD_FILES.values(), ids=BAD_FILES.keys())
def test_a_bad_params_file_exits_with_status_one_and_one_line(tmp_path, text, message):
    path = tmp_path / 'params.yaml'
    path.write_text(text, encoding='utf-8')
    process = console_script('--params-file', str(path))
    try:
        out, err = process.communicate(timeout=TIMEOUT)
    finally:
        if process.poll() is None:
            process.kill()
    lines = [line for line in (out + err).splitlines() if line.strip()]
    assert process.returncode == 1
    assert len(lines) == 1, lines
    assert 'cannot start' in lines[0] and message in lines[0]


def test_an_integer_for_a_double_in_a_params_file_is_accepted(tmp_path):
    path = tmp_path / 'params.yaml'
    path.write_text('transelevator_sim:\n  ros__parameters:\n    publish_rate: 50\n'
                    '    command_timeout: 0\n    initial_position: [0, 0, 0]\n',
                    encoding='utf-8')
    status, out, err = drive_and_stop(console_script('--params-file', str(path)),
                                      signal.SIGINT)
    assert status == 0, err
    assert 'publishing at 50 Hz' in out + err
