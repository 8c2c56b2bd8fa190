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

"""sim_node as a process: the console script, executors, signals, exit codes, params files."""

import shutil
import signal

import psutil
import pytest

from transelevator_ros.testing import SimProcess, SimStartError

LOCKSTEP = {'lockstep': True, 'command_timeout': 0.0}


def console_script():
    """Return the installed ``sim_node`` console script as a command."""
    path = shutil.which('sim_node')
    assert path is not None, 'the sim_node console script is not on PATH (pip install .)'
    return [path]


def processes_mentioning(text: str):
    """Return the live processes whose command line contains ``text`` (a process listing)."""
    found = []
    for process in psutil.process_iter(['cmdline', 'status']):
        cmdline = ' '.join(process.info['cmdline'] or ())
        if text in cmdline and process.info['status'] != psutil.STATUS_ZOMBIE:
            found.append(process)
    return found


def drive(sim):
    """Check the crane obeys a command (one turn of the fork at 24 V)."""
    assert sim.step((0.0, 0.0, 24.0)).velocity[2] > 0.0


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_the_console_script_runs_and_exits_cleanly_on_a_signal(transelevator_sim_factory, sig):
    sim = transelevator_sim_factory(LOCKSTEP, executable=console_script())
    drive(sim)
    assert sim.stop(sig) == 0, sim.process.output()
    assert 'Traceback' not in sim.process.output()
    assert not sim.process.group_alive()
    assert not processes_mentioning(str(sim.process.log_dir))


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_both_executors_run_and_exit_cleanly_on_sigint(transelevator_sim_factory, executor):
    sim = transelevator_sim_factory(LOCKSTEP, arguments=['--executor', executor])
    drive(sim)
    assert sim.stop(signal.SIGINT) == 0, sim.process.output()
    assert 'Traceback' not in sim.process.output()


def test_help_exits_zero_and_unknown_arguments_exit_two(tmp_path, ros_domain):
    shown = SimProcess(ros_domain, executable=console_script(), arguments=['--help'],
                       log_dir=tmp_path / 'help').start()
    assert shown.wait() == 0
    assert shown.output().startswith('usage: sim_node') and 'lockstep' in shown.output()
    wrong = SimProcess(ros_domain, arguments=['--frobnicate'], log_dir=tmp_path / 'bad').start()
    assert wrong.wait() == 2
    assert 'unknown arguments' in wrong.output()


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
def test_a_bad_params_file_exits_with_status_one_and_one_line(transelevator_sim_factory,
                                                              tmp_path, text, message):
    path = tmp_path / 'params.yaml'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(SimStartError) as failure:
        transelevator_sim_factory(params_file=path, executable=console_script(),
                                  wall_timeout=60.0)
    lines = [line for line in failure.value.output.splitlines() if line.strip()]
    assert failure.value.returncode == 1
    assert len(lines) == 1, lines
    assert 'cannot start' in lines[0] and message in lines[0]
    assert message in str(failure.value)
    assert not processes_mentioning(str(path)), 'nothing left running'


def test_an_impossible_parameter_fails_the_start_with_its_reason(transelevator_sim_factory):
    with pytest.raises(SimStartError, match='initial position of axis y = 0.3 m is outside'):
        transelevator_sim_factory({'initial_position': [0.0, 0.0, 0.3]})


def test_an_integer_for_a_double_in_a_params_file_is_accepted(transelevator_sim_factory,
                                                              tmp_path):
    path = tmp_path / 'params.yaml'
    path.write_text('transelevator_sim:\n  ros__parameters:\n    publish_rate: 50\n'
                    '    command_timeout: 0\n    initial_position: [0, 0, 0]\n'
                    '    lockstep: true\n', encoding='utf-8')
    sim = transelevator_sim_factory(params_file=path, executable=console_script())
    assert sim.get_parameters('publish_rate', 'command_timeout') == {
        'publish_rate': 50.0, 'command_timeout': 0.0}
    assert sim.step().t == 0.02, 'a sample every 20 ms'
    assert '50 Hz samples' in sim.process.output()
