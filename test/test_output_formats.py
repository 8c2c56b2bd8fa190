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

"""The output formats of ``simulate``: CSV text, .npz, MCAP file and rosbag2 bag."""

import io
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.tools import simulate
from transelevator_ros.tools.bag_messages import layouts
from transelevator_ros.tools.float_text import format_table
from transelevator_ros.tools.output_formats import OUTPUT_COLUMNS, table_of


def savetxt(table):
    buffer = io.StringIO()
    np.savetxt(buffer, table, fmt='%.17g', delimiter=',')
    return buffer.getvalue().encode()


def run_cli(*args):
    return subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.simulate', *args],
                          capture_output=True, text=True, timeout=300)


def a_run(duration=0.5):
    model = TranselevatorModel()
    schedule = simulate.InputSchedule(np.array([0.0, 0.2, 0.35]),
                                      np.array([[14.0, 10.0, 4.0], [-14.0, 0.0, -4.0],
                                                [3.0, 10.0, 1.0]]))
    return model, simulate.run(model, schedule, duration, 1e-3, (0.1, 0.0, 0.05))


def test_the_csv_text_of_a_run_is_savetxt_percent_17g_byte_for_byte():
    _, result = a_run(2.0)
    table = table_of(result)
    assert format_table(table) == savetxt(table)


def test_the_csv_text_of_any_double_is_savetxt_percent_17g_byte_for_byte():
    rng = np.random.default_rng(7)
    mantissa = rng.uniform(1.0, 10.0, 40000) * rng.choice([-1.0, 1.0], 40000)
    values = mantissa * 10.0 ** rng.integers(-300, 300, 40000)
    special = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
               np.inf, -np.inf, np.nan, 1e16, 1e17, 9.999999999999999e16, 99999999999999999.0,
               0.0001, 0.00001, 123456789012345680.0, 0.5, 0.1, 14.0, 1e-290, 1e290, 1e-291,
               0.30000000000000004, 2.0 ** 60, 2.0 ** -60, 9.5, 0.25, 1e23, 8.5e22]
    values[:len(special)] = special
    # round numbers, ties of the 17th digit and numbers with few digits
    values[100:1100] = rng.integers(-10 ** 6, 10 ** 6, 1000) / 8.0
    values[1100:2100] = rng.integers(1, 10 ** 9, 1000) * 2.0 ** 30
    table = values.reshape(-1, 8)
    assert format_table(table) == savetxt(table)


def test_an_npz_output_holds_the_run_exactly(tmp_path):
    out = tmp_path / 'run.npz'
    result = run_cli('--duration', '0.2', '--output', str(out))
    assert result.returncode == 0, result.stderr
    data = np.load(out)
    model = TranselevatorModel()
    expected = simulate.run(model, simulate.constant_schedule((14.0, 10.0, 4.0)), 0.2, 1e-3)
    np.testing.assert_array_equal(data['t'], expected.times)
    np.testing.assert_array_equal(data['U'], expected.inputs)
    np.testing.assert_array_equal(data['X'], expected.states)
    np.testing.assert_array_equal(data['Y'], expected.outputs)
    assert list(data['columns']) == list(simulate.OUTPUT_COLUMNS)


def test_the_numpy_built_cdr_equals_the_typestores_serialisation():
    typestore = get_typestore(Stores.ROS2_JAZZY)
    shapes = layouts(typestore)
    types = typestore.types
    stamps = np.array([0, 1_500_000_000, 7_000_000_123])
    values = np.random.default_rng(1).normal(size=(3, 9))
    raw = shapes['joints'].serialise(stamps, values)
    for k, stamp in enumerate(stamps):
        header = types['std_msgs/msg/Header'](stamp=types['builtin_interfaces/msg/Time'](
            sec=int(stamp // 10 ** 9), nanosec=int(stamp % 10 ** 9)), frame_id='')
        message = types['sensor_msgs/msg/JointState'](
            header=header, name=['x_travel', 'z_lift', 'y_fork'], position=values[k, 0:3],
            velocity=values[k, 3:6], effort=values[k, 6:9])
        expected = typestore.serialize_cdr(message, 'sensor_msgs/msg/JointState')
        assert raw[k].tobytes() == bytes(expected)
    vector = shapes['vector'].serialise(stamps, values[:, :3])
    message = types['geometry_msgs/msg/Vector3Stamped'](
        header=types['std_msgs/msg/Header'](stamp=types['builtin_interfaces/msg/Time'](
            sec=7, nanosec=123), frame_id=''),
        vector=types['geometry_msgs/msg/Vector3'](*values[2, :3]))
    assert vector[2].tobytes() == bytes(typestore.serialize_cdr(
        message, 'geometry_msgs/msg/Vector3Stamped'))


def read_bag(path):
    typestore = get_typestore(Stores.ROS2_JAZZY)
    messages = {}
    with Reader(path) as reader:
        for connection, stamp, raw in reader.messages():
            message = typestore.deserialize_cdr(raw, connection.msgtype)
            messages.setdefault(connection.topic, []).append((stamp, message))
    return messages


@pytest.mark.parametrize('name', ['run.mcap', 'bag'], ids=['mcap file', 'bag directory'])
def test_a_bag_output_holds_the_sim_nodes_topics_with_the_runs_values(tmp_path, name):
    model, expected = a_run()
    out = tmp_path / name
    args = ['--inputs', str(tmp_path / 'in.csv'), '--duration', '0.5',
            '--initial-position', '0.1', '0', '0.05', '--output', str(out)]
    (tmp_path / 'in.csv').write_text('t,U1,U2,U3\n0,14,10,4\n0.2,-14,0,-4\n0.35,3,10,1\n')
    result = run_cli(*args)
    assert result.returncode == 0, result.stderr
    bag = out if name == 'bag' else tmp_path / 'copy'
    if name != 'bag':   # a lone .mcap file: give it the directory rosbags reads
        bag.mkdir()
        (bag / 'run.mcap').write_bytes(out.read_bytes())
        bag = bag / 'run.mcap'
    messages = read_bag(bag)
    assert sorted(messages) == ['/applied_voltages', '/joint_states', '/pot_voltages',
                                '/x/pot_voltage', '/y/pot_voltage', '/z/pot_voltage']
    n = expected.times.size
    assert all(len(messages[t]) == n for t in messages if t != '/applied_voltages')
    stamps = [stamp for stamp, _ in messages['/joint_states']]
    assert stamps == [round(t * 1e9) for t in expected.times]
    for k in (0, 1, 250, n - 1):
        joints = messages['/joint_states'][k][1]
        assert list(joints.name) == ['x_travel', 'z_lift', 'y_fork']
        np.testing.assert_array_equal(joints.position, expected.states[k, 0::3])
        np.testing.assert_array_equal(joints.velocity, expected.states[k, 1::3])
        np.testing.assert_array_equal(joints.effort, model.motor_force(expected.states[k]))
        assert joints.header.stamp.sec * 10 ** 9 + joints.header.stamp.nanosec == stamps[k]
        assert messages['/z/pot_voltage'][k][1].data == expected.outputs[k, 1]
        vector = messages['/pot_voltages'][k][1].vector
        assert (vector.x, vector.y, vector.z) == tuple(expected.outputs[k, [0, 2, 1]])
    applied = messages['/applied_voltages']
    assert [stamp for stamp, _ in applied] == [0, 200_000_000, 350_000_000]
    assert (applied[1][1].vector.x, applied[1][1].vector.y, applied[1][1].vector.z) == (
        -14.0, -4.0, 0.0)


@pytest.mark.parametrize('target, message', [
    ('run.xlsx', r"unknown suffix '\.xlsx'"),
    ('missing/run.csv', 'does not exist'),
    ('existing', 'exists; a bag directory must be a new path'),
], ids=['unknown suffix', 'missing directory', 'existing bag directory'])
def test_a_bad_output_path_exits_2_with_one_line_and_writes_nothing(tmp_path, target, message):
    (tmp_path / 'existing').mkdir()
    before = sorted(p.name for p in tmp_path.rglob('*'))
    result = run_cli('--duration', '0.01', '--output', str(tmp_path / target))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('simulate: error:')
    assert message.split(r'\.')[0].replace('\\', '') in lines[0] or message in lines[0]
    assert sorted(p.name for p in tmp_path.rglob('*')) == before


def test_help_says_which_format_to_use_when():
    result = run_cli('--help')
    assert result.returncode == 0
    for suffix, use in (('.csv', 'spreadsheets'), ('.npz', 'fastest'), ('.mcap', 'Foxglove'),
                        ('(none)', 'ros2 bag')):
        line = next(line for line in result.stdout.splitlines() if line.strip().startswith(
            suffix))
        assert use in line


def test_csv_from_polars_and_from_numpy_read_back_to_the_same_doubles_and_parquet_too(tmp_path):
    import polars

    from transelevator_ros.tools.output_formats import write_csv, write_parquet
    from transelevator_ros.tools.simulate import Run

    rng = np.random.default_rng(5)
    table = rng.standard_normal((300, 16)) * 10.0 ** rng.integers(-300, 300, (300, 16))
    table[0, :4] = (0.0, 5e-324, 14.0, 0.1 + 0.2)
    result = Run(table[:, 0], table[:, 1:4], table[:, 4:13], table[:, 13:])
    texts = {}
    for engine in ('polars', 'numpy'):
        path = tmp_path / f'{engine}.csv'
        with open(path, 'wb') as stream:
            write_csv(result, stream, engine=engine)
        texts[engine] = path.read_text()
        back = np.loadtxt(path, delimiter=',', skiprows=1)
        np.testing.assert_array_equal(back, table)
        assert texts[engine].splitlines()[0] == ','.join(OUTPUT_COLUMNS)
        write_csv(result, tmp_path / f'{engine}-by-path.csv', engine=engine)
        assert (tmp_path / f'{engine}-by-path.csv').read_text() == texts[engine], (
            'a path gets the same text as a stream')
    assert texts['polars'] != texts['numpy'], 'two different engines were really used'
    with open(tmp_path / 'run.parquet', 'wb') as stream:
        write_parquet(result, stream)
    frame = polars.read_parquet(tmp_path / 'run.parquet')
    assert frame.columns == list(OUTPUT_COLUMNS)
    np.testing.assert_array_equal(frame.to_numpy(), table)


def test_a_full_disk_while_writing_csv_exits_2_with_one_line_and_leaves_no_file(
        tmp_path, monkeypatch, capsys):
    import polars

    (tmp_path / 'run.csv').write_text('an earlier result\n')

    def full(self, file, **kwargs):
        with open(file, 'wb') as stream:
            stream.write(b't,U1\n0,')
        raise OSError('No space left on device (os error 28)')
    monkeypatch.setattr(polars.DataFrame, 'write_csv', full)
    with pytest.raises(SystemExit) as exited:
        simulate.main(['--duration', '0.01', '--output', str(tmp_path / 'run.csv'),
                       '--overwrite'])   # replacing is asked for: the failed write keeps it
    lines = capsys.readouterr().err.strip().splitlines()
    assert exited.value.code == 2 and len(lines) == 1, lines
    assert 'No space left on device' in lines[0], lines
    assert [p.name for p in tmp_path.iterdir()] == ['run.csv'], 'no partial file left'
    assert (tmp_path / 'run.csv').read_text() == 'an earlier result\n', 'not replaced'
