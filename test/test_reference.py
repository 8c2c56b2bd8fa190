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

"""Loading the validator's reference data: the paper's file, CSV series and rosbag2 bags."""

import numpy as np
import pytest
from ros_helpers import write_float64_bag
from test_recording_io import write_validator_bag

from transelevator_ros.core.metrics import NS_PER_S
from transelevator_ros.core.reference import (
    DEFAULT_INPUT_TOPICS, DEFAULT_OUTPUT_TOPICS, load_bag, load_csv,
    load_reference, ReferenceDataError)

S = NS_PER_S
TOPICS = ['/' + t for t in DEFAULT_INPUT_TOPICS + DEFAULT_OUTPUT_TOPICS]


def test_the_paper_reference_holds_the_printed_constants_and_their_sources():
    ref = load_reference('paper')
    assert ref.kind == 'paper' and ref.constant
    assert [float(s.values[0]) for s in ref.inputs] == [14.0, 10.0, 4.0]
    assert [float(s.values[0]) for s in ref.outputs] == [2.0216, 2.2796, 1.4921]
    assert ref.table2 == {'e_u': 0.6553, 'e_y': 0.0080}
    assert 'Table 1' in ref.sources['inputs'] and 'Fig. 6' in ref.sources['inputs']
    assert 'Fig. 6' in ref.sources['outputs_final']
    assert 'Table 2' in ref.sources['rmse']
    assert ref.input_at(123 * S) == (14.0, 10.0, 4.0)
    assert all(s.stamps.tolist() == [0] for s in ref.inputs + ref.outputs)


def test_a_csv_series_is_read_with_its_origin_at_the_first_row(tmp_path):
    path = tmp_path / 'rig.csv'
    path.write_text('t,U1,U2,U3,Y1,Y2,Y3,extra\n'
                    '1.0,14,10,4,0,0,0,x\n'
                    '1.5,14,10,4,0.1,0,0.5,y\n'
                    '\n'
                    '3.0,0,0,0,0.2,0,1.0,z\n')
    ref = load_csv(path)
    assert ref.kind == 'csv' and not ref.constant
    assert ref.inputs[0].stamps.tolist() == [0, S // 2, 2 * S]
    assert ref.outputs[2].values.tolist() == [0.0, 0.5, 1.0]
    assert ref.input_at(S) == (14.0, 10.0, 4.0)
    assert ref.input_at(2 * S) == (0.0, 0.0, 0.0)
    assert ref.end == 2 * S


def test_a_single_row_csv_is_a_constant_reference(tmp_path):
    path = tmp_path / 'final.csv'
    path.write_text('t,U1,U2,U3,Y1,Y2,Y3\n0,14,10,4,2.0216,2.2796,1.4921\n')
    ref = load_reference(str(path))
    assert ref.constant
    assert float(ref.outputs[1].values[0]) == 2.2796


@pytest.mark.parametrize('text, match', [
    ('', r'empty file, expected header t,U1,U2,U3,Y1,Y2,Y3'),
    ('t,U1,U2,U3,Y1,Y2\n0,1,2,3,4,5\n', r'missing column\(s\) Y3 in header'),
    ('t,U1,U2,U3,Y1,Y2,Y3\n', r'no data rows'),
    ('t,U1,U2,U3,Y1,Y2,Y3\n0,1,2,3,4,5,abc\n', r"line 2, column Y3: 'abc' is not a number"),
    ('t,U1,U2,U3,Y1,Y2,Y3\n0,1,2,3,4,5\n', r"line 2, column Y3: '' is not a number"),
    ('t,U1,U2,U3,Y1,Y2,Y3\n0,1,2,inf,4,5,6\n', r"line 2, column U3: 'inf' is not finite"),
    ('t,U1,U2,U3,Y1,Y2,Y3\n0,1,2,3,4,5,6\n0,1,2,3,4,5,6\n',
     r'line 3: time 0.0 does not increase \(previous 0.0\)'),
], ids=['empty', 'missing-column', 'no-rows', 'text-cell', 'short-row', 'inf', 'repeated-t'])
def test_a_malformed_csv_is_rejected_naming_the_line_and_column(tmp_path, text, match):
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(ReferenceDataError, match=match):
        load_reference(str(path))


def test_a_missing_or_binary_csv_is_rejected(tmp_path):
    with pytest.raises(ReferenceDataError, match=r'missing.csv: cannot read'):
        load_reference(str(tmp_path / 'missing.csv'))
    binary = tmp_path / 'binary.csv'
    binary.write_bytes(b'\xff\xfe\x00t,U1')
    with pytest.raises(ReferenceDataError, match='not a UTF-8 text file'):
        load_reference(str(binary))


def rig_series(start=5 * S):
    series = {}
    for k, topic in enumerate(TOPICS):
        series[topic] = [(start + j * S // 10 + k, float(k + j)) for j in range(5)]
    return series


def test_a_bag_reference_reads_the_named_topics_from_their_earliest_message(tmp_path):
    write_float64_bag(tmp_path / 'rig', rig_series())
    ref = load_reference(str(tmp_path / 'rig'))
    assert ref.kind == 'bag' and not ref.constant
    assert ref.inputs[0].stamps.tolist() == [j * S // 10 for j in range(5)]
    assert ref.outputs[2].stamps[0] == 5  # sixth topic was written 5 ns after the first
    assert ref.outputs[2].values.tolist() == [5.0, 6.0, 7.0, 8.0, 9.0]


def test_a_bag_of_stamped_topics_is_read_on_its_stamps_from_its_last_reset(tmp_path):
    """The validator's own bag: applied_voltages and pot_voltages, no Float64 commands."""
    u, clean, samples = write_validator_bag(tmp_path / 'bag')
    ref = load_reference(str(tmp_path / 'bag'))
    assert ref.kind == 'bag' and not ref.constant and 'last reset' in ref.sources['stamps']
    for k in range(3):
        np.testing.assert_array_equal(ref.outputs[k].stamps, samples * 1_000_000)
        np.testing.assert_array_equal(ref.outputs[k].values, clean[samples, k])
        held = [ref.input_at(step * 1_000_000)[k] for step in range(samples[-1])]
        np.testing.assert_array_equal(held, u[:samples[-1], k])
        assert ref.inputs[k].stamps[-1] == ref.outputs[k].stamps[-1] == ref.end
    assert ref.end == samples[-1] * 1_000_000


def test_a_bag_reference_takes_topic_names_as_given(tmp_path):
    series = {'/rig/u1': [(0, 1.0)], '/rig/u2': [(0, 2.0)], '/rig/u3': [(0, 3.0)],
              '/rig/y1': [(S, 4.0)], '/rig/y2': [(S, 5.0)], '/rig/y3': [(S, 6.0)]}
    write_float64_bag(tmp_path / 'b', series, storage='sqlite3')
    ref = load_bag(tmp_path / 'b', ['rig/u1', 'rig/u2', 'rig/u3'],
                   ['/rig/y1', '/rig/y2', '/rig/y3'])
    assert ref.input_at(0) == (1.0, 2.0, 3.0)
    assert ref.outputs[0].stamps.tolist() == [S]


def test_a_bag_without_the_named_topics_is_rejected_listing_what_it_has(tmp_path):
    series = rig_series()
    del series['/y/pot_voltage']
    write_float64_bag(tmp_path / 'rig', series)
    with pytest.raises(ReferenceDataError,
                       match=r'bag has no topic\(s\) /y/pot_voltage \(it has: /x/pot_voltage'):
        load_reference(str(tmp_path / 'rig'))


def test_a_bag_with_an_empty_named_topic_is_rejected(tmp_path):
    series = rig_series()
    series['/z/pot_voltage'] = []
    write_float64_bag(tmp_path / 'rig', series)
    with pytest.raises(ReferenceDataError, match=r'no messages on topic\(s\) /z/pot_voltage'):
        load_reference(str(tmp_path / 'rig'))


def test_a_bag_topic_without_numeric_data_is_rejected(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / 'rig', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        string = typestore.types['std_msgs/msg/String']
        float64 = typestore.types['std_msgs/msg/Float64']
        for topic in TOPICS[:5]:
            c = writer.add_connection(topic, float64.__msgtype__, typestore=typestore)
            writer.write(c, 0, typestore.serialize_cdr(float64(data=1.0), float64.__msgtype__))
        c = writer.add_connection(TOPICS[5], string.__msgtype__, typestore=typestore)
        writer.write(c, 0, typestore.serialize_cdr(string(data='high'), string.__msgtype__))
    with pytest.raises(ReferenceDataError,
                       match=r'topic /y/pot_voltage \(std_msgs/msg/String\): no numeric data'):
        load_reference(str(tmp_path / 'rig'))


def test_a_directory_that_is_not_a_bag_is_rejected(tmp_path):
    (tmp_path / 'notabag').mkdir()
    with pytest.raises(ReferenceDataError, match=r'notabag: no such bag \(expected a rosbag2'):
        load_reference(str(tmp_path / 'notabag'))


def test_a_truncated_mcap_file_is_rejected(tmp_path):
    write_float64_bag(tmp_path / 'rig', rig_series())
    mcap = tmp_path / 'rig' / 'rig.mcap'
    mcap.write_bytes(mcap.read_bytes()[:-40])
    with pytest.raises(ReferenceDataError, match=r'not a readable rosbag2 bag'):
        load_reference(str(tmp_path / 'rig'))


@pytest.mark.parametrize('source, match', [
    ('', r"reference must be 'paper', a CSV path or a bag directory"),
    ('/nonexistent/file', r'/nonexistent/file: no such file or directory'),
], ids=['empty', 'missing'])
def test_a_reference_that_names_nothing_is_rejected(source, match):
    with pytest.raises(ReferenceDataError, match=match):
        load_reference(source)
