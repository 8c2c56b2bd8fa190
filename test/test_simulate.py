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

"""The offline simulator's command-line contract, and the parameter file it shares."""

import csv
from pathlib import Path
import re
import subprocess
import sys

import numpy as np
import pytest

from transelevator_ros.core import settings
from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.tools import simulate

ROOT = Path(__file__).resolve().parent.parent


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.simulate', *args],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


def read_table(path):
    with open(path, newline='') as stream:
        rows = list(csv.reader(stream))
    return rows[0], np.array(rows[1:], dtype=float)


def test_constant_voltages_give_one_row_per_step_with_the_documented_header(tmp_path):
    out = tmp_path / 'run.csv'
    result = run_cli('--voltages', '14', '10', '4', '--duration', '0.5', '--output', str(out))
    assert result.returncode == 0, result.stderr
    header, table = read_table(out)
    assert header == list(simulate.OUTPUT_COLUMNS)
    assert table.shape == (501, 16)
    np.testing.assert_allclose(table[:, 0], np.arange(501) * 1e-3, atol=1e-12)
    np.testing.assert_array_equal(table[:, 1:4], np.tile([14.0, 10.0, 4.0], (501, 1)))
    model = TranselevatorModel()
    expected = DiscreteModel(model, 1e-3).simulate(model.initial_state((0, 0, 0)),
                                                   np.tile([14.0, 10.0, 4.0], (500, 1)))
    np.testing.assert_array_equal(table[:, 4:13], expected)   # %.17g round-trips exactly
    np.testing.assert_array_equal(table[:, 13:16], model.output(expected))


def test_the_default_run_is_the_papers_experiment_on_stdout():
    result = run_cli('--duration', '0.01')
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith('t,U1,U2,U3,X1') and len(lines) == 12
    assert [float(v) for v in lines[1].split(',')[1:4]] == [14.0, 10.0, 4.0]


def test_an_input_file_holds_each_row_until_the_next_rows_time(tmp_path):
    inputs = tmp_path / 'in.csv'
    inputs.write_text('t,U1,U2,U3\n0,1,0,0\n0.0025,2,0,-1\n0.004,3,5,0\n')
    out = tmp_path / 'run.csv'
    result = run_cli('--inputs', str(inputs), '--duration', '0.006', '--output', str(out),
                     '--initial-position', '0.1', '0', '0.1')
    assert result.returncode == 0, result.stderr
    _, table = read_table(out)
    # row k: inputs applied from t = k ms on
    np.testing.assert_array_equal(table[:, 1], [1, 1, 1, 2, 3, 3, 3])
    np.testing.assert_array_equal(table[:, 3], [0, 0, 0, -1, 0, 0, 0])
    assert table[0, 4] == 0.1 and table[0, 10] == 0.1


def test_a_params_file_changes_the_model(tmp_path):
    params = tmp_path / 'p.yaml'
    params.write_text('transelevator_sim:\n  ros__parameters:\n    y:\n      mass: 0.3\n')
    out_default, out_heavy = tmp_path / 'a.csv', tmp_path / 'b.csv'
    assert run_cli('--duration', '0.05', '--output', str(out_default)).returncode == 0
    result = run_cli('--duration', '0.05', '--params', str(params), '--output', str(out_heavy))
    assert result.returncode == 0, result.stderr
    _, light = read_table(out_default)
    _, heavy = read_table(out_heavy)
    assert heavy[-1, 11] < light[-1, 11]   # fork velocity X8: heavier fork is slower
    np.testing.assert_array_equal(heavy[:, 4:7], light[:, 4:7])   # x unchanged


def test_the_params_files_rate_and_sensor_settings_apply_unless_given_on_the_command_line(
        tmp_path):
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    physics_rate: 500.0\n'
                      '    voltage_limit: [5.0, 24.0, 24.0]\n    sensor_noise_std: 0.01\n'
                      '    seed: 3\n')
    out, out_dt = tmp_path / 'a.csv', tmp_path / 'b.csv'
    assert run_cli('--duration', '0.05', '--params', str(params), '--output',
                   str(out)).returncode == 0
    assert run_cli('--duration', '0.05', '--params', str(params), '--dt', '0.001',
                   '--voltage-limit', '24', '24', '24', '--noise-std', '0', '--output',
                   str(out_dt)).returncode == 0
    _, from_file = read_table(out)
    _, from_options = read_table(out_dt)
    assert from_file.shape[0] == 26 and from_options.shape[0] == 51   # dt 2 ms, then 1 ms
    assert np.all(from_file[:, 1] == 5.0) and np.all(from_options[:, 1] == 14.0)  # clamped
    ideal = from_file[:, 4] * 2.36 / 0.45
    assert 0.003 < np.std(from_file[:, 13] - ideal) < 0.02   # the file's noise
    np.testing.assert_allclose(from_options[:, 13], from_options[:, 4] * 2.36 / 0.45,
                               rtol=1e-12, atol=1e-15)


BAD_INPUTS = {
    'missing column': ('t,U1,U2\n0,1,2\n', r'missing column\(s\) U3'),
    'non-numeric cell': ('t,U1,U2,U3\n0,1,2,3\n0.1,1,abc,3\n', r'line 3, column U2: .abc.'),
    'times not increasing': ('t,U1,U2,U3\n0,1,2,3\n0.2,1,2,3\n0.1,1,2,3\n',
                             r'line 4: time 0\.1 does not increase'),
    'nan': ('t,U1,U2,U3\n0,1,nan,3\n', r'line 2, column U2: .nan. is not finite'),
    'first time after zero': ('t,U1,U2,U3\n0.5,1,2,3\n', 'first time must be <= 0'),
    'empty': ('', 'empty file'),
}


@pytest.mark.parametrize('text, message', BAD_INPUTS.values(), ids=BAD_INPUTS)
def test_a_malformed_input_file_exits_2_with_one_line_and_leaves_no_output(
        tmp_path, text, message):
    inputs = tmp_path / 'in.csv'
    inputs.write_text(text)
    out = tmp_path / 'run.csv'
    result = run_cli('--inputs', str(inputs), '--duration', '0.01', '--output', str(out))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('simulate: error:')
    assert re.search(message, lines[0]), lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [inputs], 'a temporary file was left behind'


@pytest.mark.parametrize('args, message', [
    (('--initial-position', '0', '0.3', '0'), r'axis z = 0\.3 m is outside'),
    (('--voltages', 'nan', '0', '0'), 'must be finite'),
    (('--duration', '0.0105'), 'not a whole number of steps'),
    (('--dt', '0'), r'--dt must be in \(0, 1\]'),
    (('--params', '/nonexistent/p.yaml'), 'cannot read parameter file'),
], ids=['initial position above zmax', 'nan voltage', 'duration off the grid', 'zero dt',
        'missing params file'])
def test_a_bad_argument_exits_2_with_one_line(tmp_path, args, message):
    out = tmp_path / 'run.csv'
    result = run_cli('--duration', '0.01', *args, '--output', str(out)) if '--duration' not in \
        args else run_cli(*args, '--output', str(out))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert re.search(message, lines[0]), lines[0]
    assert not out.exists()


@pytest.mark.parametrize('text, message', [
    ('transelevator_sim:\n  ros__parameters:\n    x:\n      weight: 3.0\n',
     r"unknown parameter 'x\.weight'"),
    ('transelevator_sim:\n  ros__parameters:\n    z:\n      inductance: -1.0\n',
     r'z\.inductance = -1\.0 H is outside'),
    ('transelevator_sim:\n  ros__parameters: [1, 2\n', 'not valid YAML'),
    ('other_node:\n  ros__parameters:\n    gravity: 9.8\n', 'no section for node'),
], ids=['unknown name', 'impossible value', 'bad yaml', 'no section'])
def test_a_bad_params_file_exits_2_naming_the_problem(tmp_path, text, message):
    params = tmp_path / 'p.yaml'
    params.write_text(text)
    result = run_cli('--duration', '0.01', '--params', str(params))
    assert result.returncode == 2 and result.stdout == ''
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert re.search(message, lines[0]), lines[0]


def test_the_shipped_params_file_is_table_1_and_every_sim_node_default():
    path = settings.share_file(settings.DEFAULT_PARAMS_FILE)
    assert path == ROOT / 'config' / 'transelevator.yaml'
    assert path.read_text() == settings.default_params_yaml()
    params, output_map, flat = settings.load_params_file(path)
    assert params == settings.TranselevatorParams() and output_map == 'sensor'
    for name, setting in settings.SIM_SETTINGS.items():
        assert flat[name] == setting.default


def test_installed_data_is_found_in_a_venv_prefix_without_ament(tmp_path, monkeypatch):
    share = tmp_path / 'share' / 'transelevator_ros' / 'config'
    share.mkdir(parents=True)
    (share / 'transelevator.yaml').write_text(settings.default_params_yaml())
    monkeypatch.setattr(settings, 'source_root', lambda: None)
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    monkeypatch.setattr(sys, 'prefix', str(tmp_path))
    assert settings.share_file('config/transelevator.yaml') == share / 'transelevator.yaml'


def test_installed_data_is_found_through_the_ament_index(tmp_path, monkeypatch):
    prefix = tmp_path / 'install'
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    marker.mkdir(parents=True)
    (marker / 'transelevator_ros').write_text('')
    (prefix / 'share' / 'transelevator_ros' / 'config').mkdir(parents=True)
    (prefix / 'share' / 'transelevator_ros' / 'config' / 'transelevator.yaml').write_text('x')
    monkeypatch.setattr(settings, 'source_root', lambda: None)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    monkeypatch.setattr(sys, 'prefix', str(tmp_path / 'elsewhere'))
    assert settings.share_directory() == prefix / 'share' / 'transelevator_ros'
