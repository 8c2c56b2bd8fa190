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
The validator when its peers or its own process fail (issue 6, validator side).

- The simulator restarts (a new process whose simulated time starts again at 0) while the
  validator records: the validator notices, says so in the report, exits 2, and the bag
  keeps everything received until then.
- The validator is killed with SIGKILL mid-recording.  What rosbags guarantees then, tested
  here: nothing on close (there is no close), so the bag directory has no metadata.yaml and
  the MCAP file no summary/footer, and rosbags refuses to open either.  The validator writes
  MCAP chunks of 32 KiB straight to the OS, so the chunks on disk hold everything but the
  last chunk (under a second of a 100 Hz simulator) before the kill, and ``recover_bag``
  (mcap's StreamReader) rebuilds a readable bag from them.
"""

import signal

import pytest
from ros_helpers import node_process, ros_context, stop_process
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError
from test_validator_passive import record_through_a_restart

from transelevator_ros.core.bagio import BagError, recover_bag
from transelevator_ros.core.reference import load_reference, ReferenceDataError
from validator_helpers import Output, read_bag, read_report, start_sim, Watcher

CLOCKED_SIM = ('-p', 'publish_clock:=true', '-p', 'real_time_factor:=1.0',
               '-p', 'publish_rate:=100.0')


def test_a_restarted_simulator_whose_time_starts_again_is_reported(tmp_path):
    out = tmp_path / 'restart'
    # 3 s: simulated time well past what the second simulator starts with
    code, text = record_through_a_restart(out, CLOCKED_SIM, ('-p', 'use_sim_time:=true'),
                                          before_restart=3.0)
    assert code == 2, text
    report = read_report(out)
    assert report['status'] == 'incomplete'
    reasons = ' '.join(r['reason'] for r in report['restarts'])
    assert 'stamp went back' in reasons or 'new DDS GID' in reasons
    # everything received is in the (closed, readable) bag
    _, counts = read_bag(out / 'bag')
    for topic, entry in report['messages'].items():
        assert counts[topic] == entry['received']
    assert counts['/joint_states'] >= 200
    # what was recorded before the restart is scored
    assert report['rmse_y'] is not None


def mcap_bytes(bag):
    return sum(p.stat().st_size for p in bag.glob('*.mcap')) if bag.is_dir() else 0


def test_after_sigkill_rosbags_refuses_the_bag_and_recover_bag_rebuilds_it(tmp_path):
    sim = start_sim('-p', 'publish_rate:=100.0')
    out = tmp_path / 'killed'
    validator = node_process('validator_node', '-p', f'output_dir:={out}', '-p',
                             'duration:=300.0', '-p', 'startup_timeout:=60.0')
    output = Output(validator)
    try:
        output.wait_for('first message received')
        with ros_context() as context:
            watcher = Watcher(context)
            try:  # some complete 32 KiB chunks on disk before the kill, and the watcher (a
                # late joiner: it counts from its match on) has seen more than the bound below
                assert watcher.wait(lambda w: mcap_bytes(out / 'bag') > 4 * 32 * 1024 and
                                    len(w.stamps) > 250)
                validator.send_signal(signal.SIGKILL)
                published = len(watcher.stamps)
            finally:
                watcher.close()
        assert output.stop(timeout=30) == -signal.SIGKILL
    finally:
        stop_process(sim)
    bag = out / 'bag'
    assert not (bag / 'metadata.yaml').exists()
    assert not (out / 'report.json').exists()
    with pytest.raises(FileNotFoundError):
        Reader(bag).open()
    with pytest.raises(ReaderError, match='magic is invalid'):
        Reader(bag / 'bag.mcap').open()
    with pytest.raises(ReferenceDataError):
        load_reference(str(bag))
    counts = recover_bag(bag, tmp_path / 'recovered')
    _, reread = read_bag(tmp_path / 'recovered')
    assert reread == counts
    # everything but the chunk being filled (at most about a second at 100 Hz)
    assert counts['/pot_voltages'] >= published - 150 > 0
    for topic in ('/joint_states', '/x/pot_voltage', '/z/pot_voltage', '/y/pot_voltage'):
        assert abs(counts[topic] - counts['/pot_voltages']) <= 30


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
