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

"""Recordings from arrays, CSV and rosbag2 bags, and every malformed one rejected."""

from ident_helpers import record
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from transelevator_ros.core.excitation import design_schedule
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.core.recording_io import (from_arrays, from_events, read_bag,
                                                 read_csv, read_recording, RecordingError)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
VECTOR = 'geometry_msgs/msg/Vector3Stamped'
FLOAT = 'std_msgs/msg/Float64'


def vector_message(stamp_ns, values):
    types = TYPESTORE.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=int(stamp_ns // 10 ** 9),
                                                   nanosec=int(stamp_ns % 10 ** 9)),
        frame_id='')
    x, z, y = values   # U1/Y1 on x, U2/Y2 on z, U3/Y3 on y (the package's mapping)
    vector = types['geometry_msgs/msg/Vector3'](x=float(x), y=float(y), z=float(z))
    return TYPESTORE.serialize_cdr(types[VECTOR](header=header, vector=vector), VECTOR)


def float_message(value):
    return TYPESTORE.serialize_cdr(TYPESTORE.types[FLOAT](data=float(value)), FLOAT)


def write_bag(path, u_stamps, u_values, y_stamps, y_values, stamped=True, namespace=''):
    """Write a bag as sim_node publishes: applied_voltages at changes, outputs at samples."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        messages = []
        if stamped:
            cin = writer.add_connection(f'{namespace}/applied_voltages', VECTOR,
                                        typestore=TYPESTORE)
            cout = writer.add_connection(f'{namespace}/pot_voltages', VECTOR,
                                         typestore=TYPESTORE)
            messages += [(s, cin, vector_message(s, v)) for s, v in zip(u_stamps, u_values)]
            messages += [(s, cout, vector_message(s, v)) for s, v in zip(y_stamps, y_values)]
        else:
            for k, axis in enumerate('xzy'):
                cin = writer.add_connection(f'{namespace}/{axis}/voltage_cmd', FLOAT,
                                            typestore=TYPESTORE)
                cout = writer.add_connection(f'{namespace}/{axis}/pot_voltage', FLOAT,
                                             typestore=TYPESTORE)
                messages += [(s, cin, float_message(v[k])) for s, v in zip(u_stamps, u_values)]
                messages += [(s, cout, float_message(v[k]))
                             for s, v in zip(y_stamps, y_values)]
        for stamp, connection, raw in sorted(messages, key=lambda m: m[0]):
            writer.write(connection, int(stamp), raw)


def sim_recording(duration=2.0, every=10):
    """Return inputs on a 1 ms grid, outputs every ``every`` steps, and the truth."""
    u = design_schedule(duration, seed=2).u.copy()
    u[7:13, 0] = 5.0   # two changes off the 10 ms grid: the bag's grid is the 1 ms step
    _, clean = record(TranselevatorParams(), u)
    change = np.concatenate(([True], np.any(u[1:] != u[:-1], axis=1)))
    u_stamps = np.flatnonzero(change) * 1_000_000 + 5 * 10 ** 9   # sim time from 5 s on
    samples = np.arange(0, u.shape[0] + 1, every)
    y_stamps = samples * 1_000_000 + 5 * 10 ** 9
    return (u_stamps, u[change]), (y_stamps, clean[samples]), (u, clean, samples)


def write_validator_bag(path):
    """
    Write a bag as the validator's drive records one: an earlier run, two resets, the drive.

    The two resets are at one step (time stopped), each with a sample there and an applied
    (0, 0, 0); the first reset's sample differs here so that the test sees which one is kept.
    Log times rise with the order written.  Returns sim_recording()'s truth of the drive.
    """
    (us, uv), (ys, yv), truth = sim_recording()
    reset = int(ys[0])
    before = np.arange(100, 500) * 10_000_000          # 1 s .. 4.99 s, moving elsewhere
    messages = [('applied_voltages', before[0], (3.0, -2.0, 1.0))]
    messages += [('pot_voltages', s, (0.7, 0.8, 0.9)) for s in before]
    for y0 in ((0.9, 0.9, 0.9), yv[0]):
        messages += [('applied_voltages', reset, (0.0, 0.0, 0.0)), ('pot_voltages', reset, y0)]
    drive = [('applied_voltages', s, v) for s, v in zip(us, uv)]
    drive += [('pot_voltages', s, v) for s, v in zip(ys[1:], yv[1:])]
    messages += sorted(drive, key=lambda m: m[1])
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {name: writer.add_connection(f'/{name}', VECTOR, typestore=TYPESTORE)
                       for name in ('applied_voltages', 'pot_voltages')}
        for k, (name, stamp, values) in enumerate(messages):
            writer.write(connections[name], 10 ** 18 + k * 1000, vector_message(stamp, values))
    return truth


def test_a_validator_bag_is_read_from_its_last_reset(tmp_path):
    u, clean, samples = write_validator_bag(tmp_path / 'bag')
    recording = read_bag(tmp_path / 'bag')
    assert recording.t0 == pytest.approx(5.0) and recording.dt == pytest.approx(1e-3)
    np.testing.assert_array_equal(recording.obs_index, samples)
    np.testing.assert_array_equal(recording.u, u[:samples[-1]])
    np.testing.assert_array_equal(recording.y, clean[samples])


@pytest.mark.parametrize('stamped', [True, False], ids=['vector3stamped', 'float64'])
def test_a_bag_gives_the_inputs_per_step_and_the_outputs_at_their_steps(tmp_path, stamped):
    (us, uv), (ys, yv), (u, clean, samples) = sim_recording()
    write_bag(tmp_path / 'bag', us, uv, ys, yv, stamped)
    recording = read_bag(tmp_path / 'bag')
    assert recording.dt == pytest.approx(1e-3)
    assert recording.t0 == pytest.approx(5.0)
    np.testing.assert_array_equal(recording.obs_index, samples)
    np.testing.assert_array_equal(recording.u, u[:samples[-1]])
    np.testing.assert_array_equal(recording.y, clean[samples])


def test_inputs_that_change_only_with_the_outputs_give_the_coarser_exact_grid(tmp_path):
    u = np.repeat(np.array([[5.0, 1.0, 2.0], [-5.0, 0.2, -2.0]] * 50), 10, axis=0)
    _, clean = record(TranselevatorParams(), u)
    change = np.concatenate(([True], np.any(u[1:] != u[:-1], axis=1)))
    samples = np.arange(0, u.shape[0] + 1, 10)
    write_bag(tmp_path / 'bag', np.flatnonzero(change) * 10 ** 6, u[change],
              samples * 10 ** 6, clean[samples])
    recording = read_bag(tmp_path / 'bag')
    assert recording.dt == pytest.approx(0.01)   # ZOH is exact on any grid holding the changes
    np.testing.assert_array_equal(recording.u, u[::10])


def test_a_bare_mcap_file_is_read_as_a_bag(tmp_path):
    (us, uv), (ys, yv), (u, clean, samples) = sim_recording()
    write_bag(tmp_path / 'bag', us, uv, ys, yv)
    mcap = next((tmp_path / 'bag').glob('*.mcap'))
    recording = read_recording(mcap)
    np.testing.assert_array_equal(recording.y, clean[samples])


def test_a_bag_of_several_cranes_needs_a_namespace(tmp_path):
    (us, uv), (ys, yv), _ = sim_recording()
    bag = tmp_path / 'bag'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for ns in ('/crane1', '/crane2'):
            cin = writer.add_connection(f'{ns}/applied_voltages', VECTOR, typestore=TYPESTORE)
            cout = writer.add_connection(f'{ns}/pot_voltages', VECTOR, typestore=TYPESTORE)
            for stamp, values in sorted(zip(list(us) + list(ys), list(uv) + list(yv)),
                                        key=lambda m: m[0]):
                connection = cin if stamp in set(us.tolist()) else cout
                writer.write(connection, int(stamp), vector_message(stamp, values))
    with pytest.raises(RecordingError, match='several topics match.*--namespace'):
        read_bag(bag)
    assert read_bag(bag, namespace='/crane2').obs_index.shape[0] > 100


def test_a_bag_without_output_topics_is_rejected_naming_them(tmp_path):
    (us, uv), _, _ = sim_recording()
    with Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        c = writer.add_connection('/applied_voltages', VECTOR, typestore=TYPESTORE)
        for stamp, values in zip(us, uv):
            writer.write(c, int(stamp), vector_message(stamp, values))
    with pytest.raises(RecordingError, match='missing output topic.*pot_voltages.*'
                       'x/pot_voltage'):
        read_recording(tmp_path / 'bag')


def test_the_simulate_csv_is_read_as_is(tmp_path):
    t = np.arange(301) * 1e-3
    columns = ['t', 'U1', 'U2', 'U3'] + [f'X{i}' for i in range(1, 10)] + ['Y1', 'Y2', 'Y3']
    table = np.column_stack((t, np.ones((301, 3)), np.zeros((301, 9)),
                             np.tile([0.1, 0.2, 0.3], (301, 1))))
    path = tmp_path / 'rec.csv'
    np.savetxt(path, table, delimiter=',', header=','.join(columns), comments='')
    recording = read_csv(path)
    assert recording.steps == 300 and recording.dt == pytest.approx(1e-3)
    np.testing.assert_array_equal(recording.y[0], [0.1, 0.2, 0.3])


@pytest.mark.parametrize('mutate, message', [
    (lambda t, u, y: (t[:30], u[:30], y[:30]), 'too short'),
    (lambda t, u, y: (t, u, np.where(np.arange(y.size).reshape(y.shape) == 50, np.nan, y)),
     'Y is not finite'),
    (lambda t, u, y: (np.where(np.arange(t.size) == 40, t[38], t), u, y),
     'time is not increasing at sample 40'),
    (lambda t, u, y: (t * np.where(np.arange(t.size) > 60, 1.5, 1.0), u, y), 'not uniform'),
], ids=['too-short', 'nan', 'time-back', 'non-uniform'])
def test_malformed_arrays_are_rejected_with_one_line(mutate, message):
    t = np.arange(200) * 1e-3
    u = np.zeros((200, 3))
    y = np.tile([0.1, 0.2, 0.3], (200, 1))
    with pytest.raises(RecordingError, match=message):
        from_arrays(*mutate(t, u, y))


def test_output_stamps_that_go_back_are_rejected():
    stamps = np.arange(100) * 10_000_000
    stamps[50] = stamps[48]
    with pytest.raises(RecordingError, match='output stamps are not increasing at sample 50'):
        from_events([0], [[0.0, 0.0, 0.0]], stamps, np.zeros((100, 3)))


def test_jittery_stamps_fall_back_to_the_output_period():
    rng = np.random.default_rng(0)
    y_stamps = np.arange(300) * 10_000_000 + rng.integers(-200_000, 200_000, 300)
    y_stamps[0] = 0
    recording = from_events([0, 1_003_457_123], [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
                            y_stamps, np.zeros((300, 3)))
    assert recording.dt == pytest.approx(0.01, rel=0.01)
    np.testing.assert_array_equal(recording.obs_index, np.arange(300))
    assert recording.u[99, 0] == 1.0 and recording.u[101, 0] == 2.0
