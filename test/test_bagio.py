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

"""The validator's bags: written with mcap, read by rosbags, rebuilt after a cut (no ROS graph)."""

import errno
import tracemalloc

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError
from rosbags.typesys import get_typestore, Stores
from transelevator_ros.core import bagio
from transelevator_ros.core.bagio import BagError, BagWriter, recover_bag
import yaml

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
FLOAT64 = 'std_msgs/msg/Float64'
JOINT_STATE = 'sensor_msgs/msg/JointState'


def float64(value):
    message = TYPESTORE.types[FLOAT64](data=float(value))
    return TYPESTORE.serialize_cdr(message, FLOAT64)


def joint_state(nanosec):
    types = TYPESTORE.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=1, nanosec=nanosec), frame_id='')
    message = types[JOINT_STATE](header=header, name=['x_travel', 'z_lift', 'y_fork'],
                                 position=np.array([0.1, 0.2, 0.3]),
                                 velocity=np.zeros(3), effort=np.array([1.0, 2.0, 3.0]))
    return TYPESTORE.serialize_cdr(message, JOINT_STATE)


def write(path, ticks, chunk_size=bagio.CHUNK_SIZE, close=True):
    writer = BagWriter(path, chunk_size=chunk_size)
    pot = writer.add_topic('/x/pot_voltage', FLOAT64)
    joints = writer.add_topic('/joint_states', JOINT_STATE)
    writer.add_topic('/x/voltage_cmd', FLOAT64)
    for tick in range(ticks):
        writer.write(pot, 1000 + tick, float64(tick))
        writer.write(joints, 1000 + tick, joint_state(tick))
    if close:
        writer.close()
    return writer


def read(path):
    with Reader(path) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        messages = [(c.topic, t, TYPESTORE.deserialize_cdr(raw, c.msgtype))
                    for c, t, raw in reader.messages()]
    return counts, messages


def test_a_bag_written_with_mcap_is_read_by_rosbags_message_for_message(tmp_path):
    write(tmp_path / 'bag', 3000)
    counts, messages = read(tmp_path / 'bag')
    assert counts == {'/x/pot_voltage': 3000, '/joint_states': 3000, '/x/voltage_cmd': 0}
    pots = [(t, m.data) for topic, t, m in messages if topic == '/x/pot_voltage']
    assert pots == [(1000 + k, float(k)) for k in range(3000)]
    joints = [m for topic, _, m in messages if topic == '/joint_states']
    assert joints[-1].header.stamp.nanosec == 2999 and list(joints[0].effort) == [1, 2, 3]
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['bag.mcap'] and info['message_count'] == 6000
    assert info['starting_time'] == {'nanoseconds_since_epoch': 1000}
    assert all(t['topic_metadata']['type_description_hash'].startswith('RIHS01_')
               for t in info['topics_with_message_count'])


def test_a_bag_is_never_written_over_an_existing_one(tmp_path):
    write(tmp_path / 'bag', 10)
    before = (tmp_path / 'bag' / 'bag.mcap').read_bytes()
    with pytest.raises(BagError, match=r'bag .*: cannot create \(File exists\)'):
        BagWriter(tmp_path / 'bag')
    assert (tmp_path / 'bag' / 'bag.mcap').read_bytes() == before


def test_every_complete_chunk_of_a_cut_file_is_recovered_and_no_more(tmp_path):
    writer = write(tmp_path / 'bag', 4000, chunk_size=8192, close=False)
    writer.abort()  # what a SIGKILL leaves: chunks on disk, no summary, no metadata.yaml
    with pytest.raises(FileNotFoundError):
        Reader(tmp_path / 'bag').open()
    with pytest.raises(ReaderError, match='magic is invalid'):
        Reader(tmp_path / 'bag' / 'bag.mcap').open()
    data = (tmp_path / 'bag' / 'bag.mcap').read_bytes()
    recovered = []
    for k, cut in enumerate(range(len(data) // 3, len(data) + 1, len(data) // 9)):
        (tmp_path / f'cut{k}.mcap').write_bytes(data[:cut])
        counts = recover_bag(tmp_path / f'cut{k}.mcap', tmp_path / f'out{k}')
        assert read(tmp_path / f'out{k}')[0] == counts
        recovered.append(counts['/joint_states'])
        assert counts['/x/voltage_cmd'] == 0
        assert abs(counts['/x/pot_voltage'] - counts['/joint_states']) <= 1
    assert recovered == sorted(recovered) and 0 < recovered[0] < recovered[-1]
    # the whole file: everything but the chunk still being filled when it was killed
    assert 4000 - recovered[-1] < 8192 // 100


def test_recover_bag_refuses_what_is_not_an_mcap_recording(tmp_path):
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='no .mcap file to recover'):
        recover_bag(tmp_path / 'empty', tmp_path / 'out1')
    (tmp_path / 'text.mcap').write_text('hello')
    with pytest.raises(BagError, match='not an MCAP file'):
        recover_bag(tmp_path / 'text.mcap', tmp_path / 'out2')
    (tmp_path / 'head.mcap').write_bytes(b'\x89MCAP0\r\n\x01' + bytes(8))
    with pytest.raises(BagError, match='no complete chunk'):
        recover_bag(tmp_path / 'head.mcap', tmp_path / 'out3')
    assert not any((tmp_path / name).exists() for name in ('out1', 'out2', 'out3'))


def test_a_full_disk_fails_the_write_and_leaves_a_recoverable_bag(tmp_path, monkeypatch):
    writer = write(tmp_path / 'bag', 500, chunk_size=4096, close=False)
    written = writer.file.stat().st_size

    def full(self, data):
        raise OSError(errno.ENOSPC, 'No space left on device')
    monkeypatch.setattr(bagio._WriteThrough, 'write', full)
    pot = 1
    with pytest.raises(OSError, match='No space left'):
        for tick in range(10_000):
            writer.write(pot, 10_000 + tick, float64(tick))
    writer.abort()
    monkeypatch.undo()
    assert writer.file.stat().st_size == written
    counts = recover_bag(tmp_path / 'bag', tmp_path / 'recovered')
    assert 0 < counts['/joint_states'] <= 500


def test_a_long_recording_is_split_into_files_that_rosbags_reads_as_one_bag(tmp_path):
    writer = BagWriter(tmp_path / 'split', chunk_size=2048, max_file_size=50_000)
    pot = writer.add_topic('/x/pot_voltage', FLOAT64)
    for tick in range(20_000):
        writer.write(pot, tick, float64(tick))
    writer.close()
    files = sorted(p.name for p in (tmp_path / 'split').glob('*.mcap'))
    assert len(files) > 5 and 'split.mcap' in files and 'split_1.mcap' in files
    counts, messages = read(tmp_path / 'split')
    assert counts == {'/x/pot_voltage': 20_000}
    assert [m.data for _, _, m in messages] == [float(k) for k in range(20_000)]
    # killed while writing the last file: every earlier file, and the last one's chunks
    last = max((tmp_path / 'split').glob('*.mcap'), key=lambda p: p.stat().st_mtime)
    data = last.read_bytes()
    (tmp_path / 'split' / 'metadata.yaml').unlink()
    last.write_bytes(data[:len(data) // 2])
    counts = recover_bag(tmp_path / 'split', tmp_path / 'recovered')
    assert 20_000 - 50_000 // 43 < counts['/x/pot_voltage'] < 20_000
    assert [m.data for _, _, m in read(tmp_path / 'recovered')[1]] == [
        float(k) for k in range(counts['/x/pot_voltage'])]


def test_the_bag_writers_memory_stays_bounded_over_many_files(tmp_path):
    writer = BagWriter(tmp_path / 'long', chunk_size=1024, max_file_size=200_000)
    pot = writer.add_topic('/x/pot_voltage', FLOAT64)
    data = float64(1.0)
    tracemalloc.start()
    for tick in range(20_000):
        writer.write(pot, tick, data)
    before = tracemalloc.get_traced_memory()[0]
    for tick in range(20_000, 120_000):
        writer.write(pot, tick, data)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    writer.close()
    assert len(writer.files) > 20
    assert grown < 100_000, f'{grown} bytes more after 100k more messages'
