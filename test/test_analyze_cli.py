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

"""The analysis tool as a command: its JSON and text reports, its params file, its errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
from test_analyze import close_sets, quadratic_roots, TABLE1

from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import AXES
from transelevator_ros.tools import analyze


def test_main_writes_the_report_as_json(tmp_path, capsys):
    out = tmp_path / 'analysis.json'
    assert analyze.main(['--json', str(out), '--windows', '1', '--quiet']) == 0
    assert capsys.readouterr().out == ''
    data = json.loads(out.read_text())
    for key in ('matrices', 'eigenvalues', 'characteristic_polynomial', 'paper_roots',
                'paper_forensics', 'stability', 'controllability', 'observability',
                'static_gains', 'step_response', 'paper_experiment', 'paper'):
        assert key in data
    model = TranselevatorModel()
    np.testing.assert_array_equal(np.array(data['matrices']['A']), model.A)
    np.testing.assert_array_equal(np.array(data['matrices']['C_printed']),
                                  model.output_matrix('printed'))
    assert data['stability']['verdict'] == 'marginally stable'
    assert data['controllability']['rank'] == 9
    assert data['parameters']['z.torque_constant'] == 1000.0
    for k, name in enumerate(AXES):
        expected = quadratic_roots(TABLE1.axes[k])
        got = [complex(e['value']['re'], e['value']['im'])
               for e in data['eigenvalues']['per_axis'][name]]
        close_sets(got, expected, np.linalg.norm(model.A, 2))
    z = data['eigenvalues']['per_axis']['z']
    assert z[0] == {'value': {'re': 0.0, 'im': 0.0}, 'time_constant': None,
                    'meaning': 'integrator'}
    assert z[1]['meaning'] == 'decaying mode'
    assert z[1]['time_constant'] == pytest.approx(1.0 / 30.2296, rel=1e-5)
    assert data['paper_roots']['printed'][2] == {'re': 103.34, 'im': 167.10}
    assert data['static_gains']['z']['can_hold_own_weight'] is True
    assert data['fig6']['z']['final_output'] == pytest.approx(2.3)
    assert data['paper_experiment']['windows'][0]['T'] == 1.0
    assert data['voltage_limit'] == [24.0, 24.0, 24.0]


def test_the_text_report_states_the_verdict_and_the_papers_numbers(capsys):
    assert analyze.main(['--windows']) == 0
    text = capsys.readouterr().out
    assert 'Stability of A: MARGINALLY STABLE' in text
    assert 'km2 = 1000 N/A' in text
    assert '-30.2296 (tau 0.03308 s)' in text
    assert '103.34+167.1i' in text
    assert 'CAN hold its own weight' in text
    assert 'paper 2.2796 V; ours ends at 2.3 V (+0.0204 V)' in text
    assert 'passes it at 0.0951' in text


def test_the_voltage_limit_comes_from_the_params_file(tmp_path):
    path = tmp_path / 'p.yaml'
    head = 'transelevator_sim:\n  ros__parameters:\n    z: {torque_constant: 1.0}\n'
    path.write_text(head + '    voltage_limit: [24.0, 1.0e+6, 24.0]\n')
    # 1e6 V is out of the setting's range: rejected
    with pytest.raises(SystemExit) as exit_info:
        analyze.main(['--params', str(path), '--windows', '--quiet'])
    assert exit_info.value.code == 2
    path.write_text(head + '    voltage_limit: [24.0, 800.0, 24.0]\n')
    out = tmp_path / 'a.json'
    assert analyze.main(['--params', str(path), '--json', str(out), '--windows', '--quiet']) == 0
    z = json.loads(out.read_text())['static_gains']['z']
    assert z['voltage_limit'] == 800.0
    assert z['max_force_at_limit'] == pytest.approx(1.0 * 800.0 / 126.5)
    assert z['can_hold_own_weight'] is True


@pytest.mark.parametrize('content, message', [
    ('transelevator_sim: [unclosed', 'not valid YAML'),
    ('transelevator_sim:\n  ros__parameters:\n    x: {mass: -1.0}\n', 'x.mass'),
    ('transelevator_sim:\n  ros__parameters:\n    no_such_parameter: 1\n', 'unknown parameter'),
    ('transelevator_sim:\n  ros__parameters:\n    voltage_limit: [1, 2]\n', 'voltage_limit'),
    ('other_node:\n  ros__parameters: {}\n', 'no section'),
], ids=['bad-yaml', 'negative-mass', 'unknown-name', 'short-voltage-limit', 'no-section'])
def test_a_malformed_params_file_exits_2_with_one_line(tmp_path, capsys, content, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(content)
    with pytest.raises(SystemExit) as exit_info:
        analyze.main(['--params', str(path), '--windows'])
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('analyze: error: ')
    assert message in lines[0]


def test_bad_options_exit_2(tmp_path, capsys):
    for argv in (['--tol', '0', '--windows'], ['--windows', '0.0005'],
                 ['--json', str(tmp_path / 'missing' / 'a.json'), '--windows']):
        with pytest.raises(SystemExit) as exit_info:
            analyze.main(argv)
        assert exit_info.value.code == 2, argv
        assert len(capsys.readouterr().err.splitlines()) == 1


def test_the_module_runs_as_a_script(tmp_path):
    out = tmp_path / 'a.json'
    result = subprocess.run(
        [sys.executable, '-m', 'transelevator_ros.tools.analyze', '--windows', '--json', str(out)],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'MARGINALLY STABLE' in result.stdout
    assert json.loads(out.read_text())['output_map'] == 'sensor'


def test_the_printed_output_map_cannot_reach_the_papers_outputs(tmp_path):
    path = tmp_path / 'printed.yaml'
    path.write_text('transelevator_sim:\n  ros__parameters:\n    output_map: printed\n'
                    '    voltage_limit: [0.0, 0.0, 0.0]\n')
    out = tmp_path / 'a.json'
    assert analyze.main(['--params', str(path), '--json', str(out), '--windows', '--quiet']) == 0
    data = json.loads(out.read_text())
    model = TranselevatorModel(output_map='printed')
    np.testing.assert_array_equal(np.array(data['matrices']['C']), model.C)
    for k, name in enumerate(AXES):
        step = data['step_response'][name]
        assert step['full_travel_output'] == pytest.approx(
            TABLE1.axes[k].pot_max_voltage * TABLE1.axes[k].travel
            / TABLE1.axes[k].pot_max_angle)
        assert step['time_to_paper_output']['time'] is None
        assert 'above the full-travel output' in step['time_to_paper_output']['reason']
    assert data['static_gains']['z']['torque_constant_to_hold_at_limit'] is None
    assert data['observability']['printed']['rank'] == 9
