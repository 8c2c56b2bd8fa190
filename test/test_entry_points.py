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
Every entry point tells the truth (issue 26): typos, params files, tracebacks, overwrites.

Each class at the lowest tier that shows it: the pure name and section rules in process;
nodes built in process on their own context; ``main()`` of the tools and nodes called in
process; a process only where a signal must be delivered to one.
"""

import json
from pathlib import Path
import signal
import sys

import pytest
from rclpy.parameter import Parameter

from ros_helpers import node_process, ros_context, stop_process
from transelevator_ros.core import outdir, report
from transelevator_ros.core.parameter_names import (read_sections, section_applies,
                                                    unknown_message, unknown_names,
                                                    unmatched_warning)
from transelevator_ros.core.report import RunFacts
from transelevator_ros.nodes import fleet_node, parameter_check, sim_node
from transelevator_ros.nodes.sim_parameters import StartupError
from transelevator_ros.tools import analyze, excite, identify, simulate

TIMEOUT = 120.0


# --- unknown names and sections: the pure rules ------------------------------------------
def test_an_unknown_name_is_refused_with_the_closest_known_one():
    assert unknown_message(['duraton'], ['duration', 'drive', 'reference']) == (
        'unknown parameter(s) duraton (did you mean duration?)')
    assert unknown_message(['zzz', 'publish_rat'], ['publish_rate']) == (
        'unknown parameter(s) publish_rat (did you mean publish_rate?), zzz')


@pytest.mark.parametrize('key, fqn, applies', [
    ('transelevator_sim', '/transelevator_sim', True),
    ('transelevator_sim', '/aisle2/transelevator_sim', False),
    ('/aisle2/transelevator_sim', '/aisle2/transelevator_sim', True),
    ('aisle2/transelevator_sim', '/aisle2/transelevator_sim', True),
    ('transelevator_simm', '/transelevator_sim', False),
    ('/**', '/aisle2/transelevator_sim', True),
    ('/**/transelevator_sim', '/aisle2/transelevator_sim', True),
    ('/**/transelevator_sim', '/transelevator_sim', True),
    ('/*/transelevator_sim', '/transelevator_sim', False),
    ('/*/transelevator_sim', '/aisle2/transelevator_sim', True),
])
def test_a_section_applies_as_rcl_decides(key, fqn, applies):
    assert section_applies(key, fqn) is applies


def test_a_params_file_meant_for_no_node_gives_one_warning_naming_all(tmp_path):
    path = tmp_path / 'simm.yaml'
    path.write_text('transelevator_simm:\n  ros__parameters:\n    publish_rate: 5.0\n'
                    'aisle2:\n  transelevator_sim:\n    ros__parameters: {x: {mass: 3.0}}\n')
    sections = read_sections(path)
    assert sections == {'transelevator_simm': {'publish_rate'},
                        'aisle2/transelevator_sim': {'x.mass'}}
    warning = unmatched_warning(path, list(sections), ['/transelevator_sim'])
    assert warning == (f'parameter file {path}: no section applies to /transelevator_sim '
                       '(sections found: transelevator_simm, aisle2/transelevator_sim); none '
                       'of its values was used')
    assert unmatched_warning(path, list(sections), ['/aisle2/transelevator_sim']) is None


def test_a_binary_params_file_is_one_line():
    from transelevator_ros.core.parameter_names import ParamsFileError
    with pytest.raises(ParamsFileError, match='not a text file'):
        read_sections(sys.executable)


def test_a_shared_name_is_unknown_only_when_no_one_it_may_be_for_knows_it():
    rule = {'known': {'duration'}, 'process_known': {'duration'},
            'family': {'duration', 'x.mass'}}
    assert unknown_names({'duraton'}, wildcard=set(), command_line=set(), **rule) == ['duraton']
    # a /** file shared with sim_node: its names are another node's, not typos
    assert unknown_names({'x.mass'}, wildcard={'x.mass'}, command_line=set(), **rule) == []
    # a -p in a one-node process is for this node
    assert unknown_names({'x.mass'}, wildcard=set(), command_line={'x.mass'}, **rule) == [
        'x.mass']
    assert unknown_names({'use_sim_time', 'qos_overrides./clock.publisher.depth'},
                         wildcard=set(), command_line=set(), **rule) == []


# --- nodes, built in process ---------------------------------------------------------------
def test_the_validator_refuses_a_typo_before_it_writes_anything(tmp_path):
    from transelevator_ros.nodes.validator_node import ValidatorNode
    with ros_context() as context:
        node = ValidatorNode(context=context, parameter_overrides=[
            Parameter('duraton', value=5.0), Parameter('output_dir', value=str(tmp_path / 'o'))])
        try:
            assert node.setup_error == 'unknown parameter(s) duraton (did you mean duration?)'
        finally:
            node.destroy_node()
    assert not (tmp_path / 'o' / 'bag').exists()


@pytest.mark.parametrize('module, name', [('controller_node', 'TranselevatorController'),
                                          ('observer_node', 'TranselevatorObserver')])
def test_the_controller_and_the_observer_refuse_a_typo(module, name):
    import importlib
    node_class = getattr(importlib.import_module(f'transelevator_ros.nodes.{module}'), name)
    with ros_context() as context:
        node = node_class(context=context, parameter_overrides=[
            Parameter('follow_simm', value=False)])
        try:
            with pytest.raises(StartupError, match=r'follow_simm \(did you mean follow_sim\?\)'):
                parameter_check.refuse_unknown([node], [])
            shared = ['x', '--ros-args', '-p', 'follow_simm:=false']
            with pytest.raises(StartupError, match='follow_simm'):
                parameter_check.refuse_unknown([node], shared)
        finally:
            node.destroy_node()


def test_a_shared_params_file_of_sim_node_settings_is_not_refused_by_the_controller(tmp_path):
    from transelevator_ros.nodes.controller_node import TranselevatorController
    path = tmp_path / 'shared.yaml'
    path.write_text('/**:\n  ros__parameters:\n    command_timeout: 0.2\n    duraton: 1.0\n')
    with ros_context() as context:
        node = TranselevatorController(context=context, parameter_overrides=[
            Parameter('command_timeout', value=0.2), Parameter('duraton', value=1.0)])
        try:
            args = ['controller_node', '--ros-args', '--params-file', str(path)]
            assert parameter_check.unknown_in(node, args) == ['duraton']
            assert parameter_check.applying_files([node], [str(path)], warn=False) == [
                str(path)]
        finally:
            node.destroy_node()


def test_a_params_file_for_another_namespace_is_not_named_as_read(tmp_path):
    from rclpy.node import Node
    path = tmp_path / 'root.yaml'
    path.write_text('transelevator_sim:\n  ros__parameters:\n    publish_rate: 50.0\n')
    with ros_context() as context:
        node = Node('transelevator_sim', namespace='/aisle2', context=context)
        try:
            assert parameter_check.applying_files([node], [str(path)]) == []
        finally:
            node.destroy_node()


# --- node executables, main() in process ---------------------------------------------------
@pytest.mark.parametrize('value', ['0', '-3', '2.5', 'true'])
def test_fleet_node_refuses_an_impossible_number_of_cranes_in_one_line(value, capfd):
    status = fleet_node.main(['fleet_node', '--ros-args', '-p', f'cranes:={value}'])
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 1 and len(lines) == 1, err
    assert 'cannot start: cranes must be an integer in [1, 1000], got' in lines[0]


def test_sim_node_interrupted_during_start_up_ends_quietly(monkeypatch, capfd):
    def interrupted(self):
        raise KeyboardInterrupt
    monkeypatch.setattr(sim_node.TranselevatorSimulator, '_start', interrupted)
    assert sim_node.main(['sim_node']) == 0
    assert 'Traceback' not in capfd.readouterr().err


def test_storage_cycle_says_what_it_waits_for_and_times_out_in_one_line(capfd):
    from transelevator_ros.nodes import storage_cycle
    assert storage_cycle.main(['storage_cycle', '--timeout', '3']) == 1
    err = capfd.readouterr().err
    assert 'storage_cycle: waiting for the controller /transelevator_controller' in err
    assert err.strip().splitlines()[-1].startswith(
        'storage_cycle: timed out waiting for the controller')
    assert 'Traceback' not in err


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_storage_cycle_ends_cleanly_on_a_signal_while_it_waits(sig):
    process = node_process('storage_cycle')
    lines = []
    for line in process.stderr:  # the signal once it waits (its handlers are in place)
        lines.append(line)
        if 'waiting for' in line:
            break
    code, _, err = stop_process(process, sig, timeout=TIMEOUT)
    assert code == 3, ''.join(lines) + err
    assert err.strip() == 'storage_cycle: interrupted (the crane keeps its last goal)'


# --- the validator's report ----------------------------------------------------------------
def test_an_interrupted_run_says_so_in_its_status_and_exit_code():
    facts = RunFacts(mode='drive', interrupted=True, cut_short=True)
    scored = {'rmse_y': 0.001, 'rmse_u': 0.0, 'interrupted': True,
              'window': {'duration_s': 6.32}, 'parameters': {'duration': 30.0}}
    assert report.settle(scored, facts, 0.0) == report.EXIT_INTERRUPTED == 3
    assert scored['status'] == 'interrupted'
    line = [x for x in report.table(scored, 'out').splitlines() if x.startswith('status')]
    assert line == ['status: interrupted (exit 3); interrupted by a signal after 6.32 of 30.0 '
                    's; report in out']
    missing = RunFacts(mode='drive', interrupted=True, cut_short=True,
                       missing=['no messages on /x'])
    assert report.settle({'rmse_y': None, 'rmse_u': None}, missing, 0.0) == 2
    # duration 0 records until stopped: a signal is its normal end
    until_stopped = {'rmse_y': 0.0, 'rmse_u': 0.0, 'interrupted': True,
                     'parameters': {'duration': 0.0}}
    assert report.settle(until_stopped, RunFacts(mode='passive', interrupted=True), 0.0) == 0
    assert 'interrupted by' not in report.table(until_stopped, 'out')


def test_a_report_that_was_not_written_is_not_said_written():
    facts = RunFacts(mode='passive')
    scored = {'rmse_y': 0.0, 'rmse_u': 0.0}
    report.settle(scored, facts, 0.0)
    text = report.table(scored, 'full_disk', written=False)
    assert 'report in' not in text and 'report.json NOT written in full_disk' in text


# --- the tools: one line, nothing overwritten unasked, checked before the work -------------
def test_analyze_refuses_a_binary_params_file_in_one_line(tmp_path, capsys):
    binary = tmp_path / 'model.bin'
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(SystemExit) as exit_:
        analyze.main(['--params', str(binary), '--quiet'])
    assert exit_.value.code == 2
    assert capsys.readouterr().err == (f'analyze: error: parameter file {binary}: not a text '
                                       'file (not UTF-8)\n')


def test_a_tool_params_file_meant_for_another_node_names_the_sections(tmp_path, capsys):
    path = tmp_path / 'simm.yaml'
    path.write_text('transelevator_simm:\n  ros__parameters:\n    publish_rate: 5.0\n')
    with pytest.raises(SystemExit):
        simulate.main(['--params', str(path), '--duration', '0.01', '--output',
                       str(tmp_path / 'run.csv')])
    assert '(sections found: transelevator_simm)' in capsys.readouterr().err


def test_simulate_refuses_to_overwrite_unless_asked(tmp_path, capsys):
    out = tmp_path / 'run.csv'
    out.write_text('keep me\n')
    with pytest.raises(SystemExit) as exit_:
        simulate.main(['--duration', '0.01', '--output', str(out)])
    assert exit_.value.code == 2 and out.read_text() == 'keep me\n'
    assert capsys.readouterr().err == (f'simulate: error: {out} exists: not overwriting (pass '
                                       '--overwrite to replace it, or choose another name)\n')
    assert simulate.main(['--duration', '0.01', '--output', str(out), '--overwrite']) == 0
    assert out.read_text().startswith('t,U1')


def test_identify_refuses_existing_or_unwritable_outputs_before_the_fit(
        tmp_path, monkeypatch, capsys):
    def no_fit(*args, **kwargs):
        raise AssertionError('the recording was read: the check came after the work')
    monkeypatch.setattr(identify, 'read_recording', no_fit)
    (tmp_path / 'fit.yaml').write_text('keep: me\n')
    cases = [(['--output', str(tmp_path / 'fit.yaml')], 'exists: not overwriting'),
             (['--output', str(tmp_path / 'new.yaml'), '--json',
               str(tmp_path / 'no_dir' / 'fit.json')], 'does not exist'),
             (['--output', str(tmp_path / 'fit.yaml' / 'x.yaml')], 'does not exist')]
    for args, message in cases:
        with pytest.raises(SystemExit) as exit_:
            identify.main(['--data', 'rec.csv', *args])
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and len(err.splitlines()) == 1 and message in err, err
    assert (tmp_path / 'fit.yaml').read_text() == 'keep: me\n'
    assert not (tmp_path / 'new.yaml').exists()


def test_excite_refuses_an_existing_or_unwritable_output(tmp_path, capsys):
    existing = tmp_path / 'u.csv'
    existing.write_text('keep\n')
    for path, message in ((existing, 'exists: not overwriting'),
                          (existing / 'u.csv', 'does not exist')):
        with pytest.raises(SystemExit) as exit_:
            excite.main(['--output', str(path)])
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and message in err and len(err.splitlines()) == 1, err
    assert existing.read_text() == 'keep\n'
    assert excite.main(['--output', str(existing), '--overwrite', '--duration', '1']) == 0
    assert existing.read_text().startswith('t,U1,U2,U3')


def test_every_tool_has_the_same_overwrite_flag():
    for module in (simulate, identify, excite, analyze):
        assert outdir.OVERWRITE_FLAG in module.build_parser().format_help(), module.__name__


def test_the_install_doc_and_the_extras_agree_on_pytest():
    text = (Path(__file__).resolve().parent.parent / 'docs' / 'install.md').read_text()
    assert "pip install '.[test]'" in text or 'pip install ".[test]"' in text
    assert 'brings pytest' not in text
    json.dumps(text)  # plain text


@pytest.mark.parametrize('executable', ['sim_node', 'storage_cycle'])
def test_an_executable_stopped_while_it_imports_ends_without_a_traceback(executable):
    import subprocess
    import time
    script = Path(sys.executable).parent / executable
    process = subprocess.Popen([str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    time.sleep(0.3)  # numpy, scipy and rclpy take seconds to import on this machine
    code, out, err = stop_process(process, signal.SIGINT, timeout=TIMEOUT)
    assert 'Traceback' not in err, err
    assert code in (0, 3), (code, err)
