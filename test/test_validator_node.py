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
validator_node against a live sim_node subprocess (real rclpy, real DDS, no launch).

The simulator runs 5x faster than real time and publishes ``/clock``; the validator runs
with ``use_sim_time``, so a 2 s experiment takes well under a second of wall time plus
discovery.  Recorded signals are checked against the offline simulator
(:func:`transelevator_ros.tools.simulate.run`) and the RMSE against the same eq. 52 computation on
the offline output; the bag is read back with ``rosbags``.
"""

import json
import signal
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import node_process, ros_context, stop_process, write_float64_bag
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from transelevator_ros.core.metrics import make_signal, NS_PER_S, rmse, shifted, Window
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.reference import load_reference
from transelevator_ros.nodes.qos import record_qos
from transelevator_ros.tools.simulate import constant_schedule, run

# 2x real time: fast enough for short tests, slow enough that a validator on a loaded 2-core
# machine keeps its /clock current (at 5x under full load its clock lagged 0.64 s)
FAST_SIM = ('-p', 'publish_clock:=true', '-p', 'real_time_factor:=2.0',
            '-p', 'publish_rate:=100.0')
VALIDATOR_TIMEOUT = 120.0
OUTPUT_TOPICS = ('/x/pot_voltage', '/z/pot_voltage', '/y/pot_voltage')
COMMAND_TOPICS = ('/x/voltage_cmd', '/z/voltage_cmd', '/y/voltage_cmd')


def start_sim(*params):
    return node_process('sim_node', *(params or FAST_SIM))


@pytest.fixture
def sim():
    process = start_sim()
    yield process
    stop_process(process)


def run_validator(output_dir, *params, timeout=VALIDATOR_TIMEOUT):
    """Run validator_node to its end; return (exit status, combined log)."""
    args = ['-p', f'output_dir:={output_dir}']
    for param in params:
        args += ['-p', param]
    process = node_process('validator_node', *args)
    try:
        out, err = process.communicate(timeout=timeout)
    except Exception:
        process.kill()
        out, err = process.communicate()
        raise
    return process.returncode, out + err


def read_report(output_dir):
    return json.loads((output_dir / 'report.json').read_text())


def read_bag(path):
    """Messages per topic from a bag: {topic: [(log time, message), ...]}, and the counts."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    messages = {}
    with Reader(path) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for connection, stamp, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                (stamp, typestore.deserialize_cdr(raw, connection.msgtype)))
    return messages, counts


def stamp_ns(message):
    return message.header.stamp.sec * NS_PER_S + message.header.stamp.nanosec


def offline(voltages, duration):
    return run(TranselevatorModel(), constant_schedule(voltages), duration, 0.001)


def joint_samples(messages, window):
    """(stamps, positions (n, 3)) of joint_states inside the window."""
    rows = [(stamp_ns(m), list(m.position)) for _, m in messages['/joint_states']
            if window.start <= stamp_ns(m) <= window.end]
    return np.array([r[0] for r in rows], dtype=np.int64), np.array([r[1] for r in rows])


def test_drive_mode_records_what_the_offline_simulator_computes(sim, tmp_path):
    out = tmp_path / 'paper'
    code, log = run_validator(out, 'drive:=true', 'duration:=2.0', 'use_sim_time:=true',
                              'max_rmse_y:=100.0')
    assert code == 0, log
    report = read_report(out)
    assert report['status'] == 'ok', report['missing']
    t0 = report['window']['t0_ns']
    window = Window(report['window']['start_ns'], report['window']['end_ns'])
    assert 1.9 <= window.duration <= 2.0
    assert report['time_base'].startswith('simulator time')

    messages, counts = read_bag(out / 'bag')
    stamps, positions = joint_samples(messages, window)
    assert len(stamps) >= 150
    reference_run = offline((14.0, 10.0, 4.0), 2.5)
    steps = np.round((stamps - t0) / 1e6).astype(int)
    assert np.allclose((stamps - t0), steps * 1_000_000, atol=1000), 'stamps off the 1 ms grid'
    # the recorded states are the offline simulator's, step for step
    np.testing.assert_allclose(positions, reference_run.states[steps][:, [0, 3, 6]],
                               rtol=1e-9, atol=1e-9)

    # the same eq. 52 on the offline output sampled at the simulator's publish ticks
    paper = load_reference('paper')
    model_outputs = reference_run.outputs[steps]
    offline_y = [make_signal(f'Y{k + 1}', stamps, model_outputs[:, k]) for k in range(3)]
    expected = rmse([shifted(s, t0) for s in paper.outputs], offline_y, window)
    assert report['rmse_y'] == pytest.approx(expected.rmse, rel=1e-6)
    assert list(report['rmse_y_per_channel'].values()) == pytest.approx(
        expected.per_channel, rel=1e-6, abs=1e-9)
    assert list(report['final_errors_y'].values()) == pytest.approx(
        expected.final_errors, abs=1e-9)
    # the validator published the paper's inputs, so e_u is zero
    assert report['rmse_u'] == pytest.approx(0.0, abs=1e-12)
    for topic, value in zip(COMMAND_TOPICS, (14.0, 10.0, 4.0)):
        values = [m.data for _, m in messages[topic]]
        assert values[0] == value and values[-1] == 0.0  # the profile, then the stop
        assert set(values) == {value, 0.0}
    # the bag holds what the report counted, and nothing was lost
    for topic in OUTPUT_TOPICS + ('/joint_states',):
        assert counts[topic] == report['messages'][topic]['received'] > 0
        assert report['messages'][topic]['lost'] == 0
    assert report['paper']['table2'] == {'rmse_u': 0.6553, 'rmse_y': 0.008, 'where': 'Table 2'}
    assert report['parameters']['drive'] is True and report['reference']['source'] == 'paper'
    assert (out / 'report.png').stat().st_size > 10_000
    assert 'RMSE e_y (eq. 52)' in log and '0.0080' in log


def test_a_namespaced_crane_is_driven_with_the_events_executor(tmp_path):
    namespace = ('-r', '__ns:=/aisle3')
    process = start_sim(*FAST_SIM, *namespace)
    try:
        out = tmp_path / 'aisle3'
        validator = node_process('validator_node', *namespace, '-p', f'output_dir:={out}',
                                 '-p', 'drive:=true', '-p', 'duration:=1.5', '-p',
                                 'use_sim_time:=true', '-p', 'executor:=events', '-p',
                                 'write_figure:=false')
        out_text, err_text = validator.communicate(timeout=VALIDATOR_TIMEOUT)
    finally:
        stop_process(process)
    assert validator.returncode == 0, out_text + err_text
    report = read_report(out)
    assert set(report['messages']) == {'/aisle3' + t for t in COMMAND_TOPICS + OUTPUT_TOPICS
                                       + ('/joint_states',)}
    assert report['time_base'] == 'receive time on the validator clock'
    messages, _ = read_bag(out / 'bag')
    t0 = report['window']['t0_ns']
    window = Window(report['window']['start_ns'], report['window']['end_ns'])
    stamps = np.array([stamp_ns(m) for _, m in messages['/aisle3/joint_states']
                       if window.start <= stamp_ns(m) <= window.end], dtype=np.int64)
    steps = np.round((stamps - t0) / 1e6).astype(int)
    outputs = offline((14.0, 10.0, 4.0), 2.0).outputs[steps]
    expected = rmse([shifted(s, t0) for s in load_reference('paper').outputs],
                    [make_signal(f'Y{k + 1}', stamps, outputs[:, k]) for k in range(3)],
                    window)
    # receive times on the /clock-driven clock: within a publish period of the ticks
    assert report['rmse_y'] == pytest.approx(expected.rmse, rel=0.02)


def test_the_threshold_on_e_y_sets_exit_status_one(sim, tmp_path):
    code, log = run_validator(tmp_path / 'strict', 'drive:=true', 'duration:=1.0',
                              'use_sim_time:=true', 'max_rmse_y:=0.01', 'write_figure:=false')
    assert code == 1, log
    report = read_report(tmp_path / 'strict')
    assert report['status'] == 'threshold_failed' and report['rmse_y'] > 0.01


def hold_and_offset_bound(result, duration, every=0.01, offset=0.01):
    """
    Eq. 52 of the model's outputs held over ``every`` against themselves shifted in time.

    The largest e_y over shifts up to ``offset`` s: what a rig sampled every ``every`` s
    scores against a run whose commands act up to ``offset`` s early or late.
    """
    n = int(round(duration / 0.001)) + 1
    outputs = result.outputs[:n]
    stride = int(round(every / 0.001))
    stamps = np.arange(n, dtype=np.int64) * 1_000_000
    held = [make_signal('rig', stamps[::stride], outputs[::stride, k]) for k in range(3)]
    worst = 0.0
    steps = int(round(offset / 0.001))
    for shift in range(-steps, steps + 1):
        rows = np.clip(np.arange(n) - shift, 0, n - 1)
        moved = [make_signal('model', stamps, outputs[rows, k]) for k in range(3)]
        worst = max(worst, rmse(held, moved, Window(0, int(stamps[-1]))).rmse)
    return worst


def csv_reference(path, voltages, duration, every=0.01):
    result = offline(voltages, duration)
    stride = int(round(every / 0.001))
    rows = ['t,U1,U2,U3,Y1,Y2,Y3']
    for k in range(0, result.times.shape[0], stride):
        rows.append(','.join(repr(float(v)) for v in (
            result.times[k], *voltages, *result.outputs[k])))
    path.write_text('\n'.join(rows) + '\n')
    return result


def test_a_csv_reference_drives_its_profile_and_scores_near_zero(sim, tmp_path):
    voltages = (12.0, 10.0, 3.0)
    result = csv_reference(tmp_path / 'rig.csv', voltages, 1.5)
    out = tmp_path / 'csv'
    code, log = run_validator(out, f'reference:={tmp_path / "rig.csv"}', 'drive:=true',
                              'duration:=1.5', 'use_sim_time:=true', 'write_figure:=false')
    assert code == 0, log
    report = read_report(out)
    assert report['reference']['kind'] == 'csv'
    assert report['rmse_u'] == pytest.approx(0.0, abs=1e-12)
    # the rig's outputs are the model's, held over a 10 ms grid: e_y is bounded by that hold
    # plus one 10 ms sample of timing offset (the lift reaches its stop within 0.1 s)
    bound = hold_and_offset_bound(result, 1.5)
    assert 0.0 < report['rmse_y'] < bound < 0.1
    messages, _ = read_bag(out / 'bag')
    assert messages['/y/voltage_cmd'][0][1].data == 3.0


def test_a_bag_reference_from_a_rig_is_scored(sim, tmp_path):
    voltages = (14.0, 10.0, 4.0)
    result = offline(voltages, 1.5)
    series = {}
    for topic, value in zip(COMMAND_TOPICS, voltages):
        series[topic] = [(0, value)]
    for k, topic in enumerate(OUTPUT_TOPICS):
        series[topic] = [(int(j * 1_000_000), result.outputs[j, k])
                         for j in range(0, result.times.shape[0], 10)]
    write_float64_bag(tmp_path / 'rig', series)
    out = tmp_path / 'bagref'
    code, log = run_validator(out, f'reference:={tmp_path / "rig"}', 'drive:=true',
                              'duration:=1.5', 'use_sim_time:=true', 'write_figure:=false')
    assert code == 0, log
    report = read_report(out)
    assert report['reference']['kind'] == 'bag'
    assert report['rmse_y'] < hold_and_offset_bound(result, 1.5) < 0.1
    assert report['rmse_u'] == pytest.approx(0.0, abs=1e-12)


class Counter:
    """Counts what the simulator publishes: the highest publication sequence number seen."""

    def __init__(self, context):
        self.node = rclpy.create_node('publication_counter', context=context)
        self.highest = dict.fromkeys(OUTPUT_TOPICS + ('/joint_states',), 0)
        for topic in self.highest:
            kind = JointState if topic == '/joint_states' else Float64
            self.node.create_subscription(kind, topic, self._callback(topic), record_qos(),
                                          raw=True)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.last_message = time.monotonic()
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _callback(self, topic):
        def count(raw, info):
            self.highest[topic] = max(self.highest[topic], info['publication_sequence_number'])
            self.last_message = time.monotonic()
        return count

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def wait_quiet(self, seconds=1.0, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if time.monotonic() - self.last_message > seconds:
                return True
            time.sleep(0.05)
        return False

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()


class Output:
    """Collects a child's stdout and stderr lines in background threads."""

    def __init__(self, process):
        self.process = process
        self.lines = []
        self.threads = [threading.Thread(target=self._read, args=(stream,), daemon=True)
                        for stream in (process.stdout, process.stderr) if stream is not None]
        for thread in self.threads:
            thread.start()

    def _read(self, stream):
        for line in iter(stream.readline, ''):
            self.lines.append(line)

    def text(self):
        return ''.join(self.lines)

    def wait_for(self, text, timeout=60.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in list(self.lines)):
                return
            if self.process.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'{text!r} not seen in: {self.text()}')

    def wait(self, timeout=60.0):
        """Wait for the process to end by itself; return the exit status."""
        self.process.wait(timeout=timeout)
        for thread in self.threads:
            thread.join(timeout=5)
        return self.process.returncode

    def stop(self, sig=signal.SIGINT, timeout=60.0):
        """Send ``sig`` (unless it ended), wait; return the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
        try:
            self.process.wait(timeout=timeout)
        except Exception:
            self.process.kill()
            self.process.wait()
            raise
        for thread in self.threads:
            thread.join(timeout=5)
        return self.process.returncode


def test_the_bag_holds_every_message_the_simulator_published_and_survives_sigint(tmp_path):
    out = tmp_path / 'passive'
    validator = node_process('validator_node', '-p', f'output_dir:={out}', '-p',
                             'duration:=300.0', '-p', 'startup_timeout:=60.0')
    output = Output(validator)
    with ros_context() as context:
        counter = Counter(context)
        try:
            output.wait_for('passive mode')  # its subscriptions exist
            deadline = time.monotonic() + 60.0  # both recorders in the graph before the sim
            while counter.node.count_subscribers('/joint_states') < 2 and \
                    time.monotonic() < deadline:
                time.sleep(0.05)
            simulator = start_sim('-p', 'publish_rate:=200.0')
            deadline = time.monotonic() + 120.0  # some hundreds of ticks, whatever the load
            while min(counter.highest.values()) <= 600 and time.monotonic() < deadline:
                time.sleep(0.05)
            code, _, _ = stop_process(simulator)
            assert code == 0
            assert counter.wait_quiet()
        finally:
            counter.close()
        published = dict(counter.highest)
    assert validator.poll() is None, 'the validator ended before SIGINT'
    code = output.stop(signal.SIGINT)
    assert code == 2, output.text()  # passive, nobody commanded: e_u is missing
    report = read_report(out)
    assert report['interrupted'] is True
    assert 'no messages on /x/voltage_cmd' in report['missing']
    messages, counts = read_bag(out / 'bag')
    for topic, highest in published.items():
        entry = report['messages'][topic]
        assert highest > 500
        assert entry['last_sequence'] == highest, topic  # it got the simulator's last one
        assert counts[topic] == entry['received'] == highest - entry['first_sequence'] + 1
        assert entry['lost'] == 0
    assert report['rmse_y'] is not None  # what was recorded is still scored


def test_sigterm_while_driving_closes_the_bag_and_reports_what_was_recorded(sim, tmp_path):
    out = tmp_path / 'term'
    validator = node_process('validator_node', '-p', f'output_dir:={out}', '-p', 'drive:=true',
                             '-p', 'duration:=600.0', '-p', 'use_sim_time:=true',
                             '-p', 'write_figure:=false')
    output = Output(validator)
    output.wait_for('driving: publishing')
    time.sleep(1.0)
    code = output.stop(signal.SIGTERM)
    assert code == 0, output.text()
    report = read_report(out)
    assert report['interrupted'] is True and report['status'] == 'ok'
    assert 0.5 < report['window']['duration_s'] < 600.0
    messages, counts = read_bag(out / 'bag')
    assert counts['/joint_states'] == report['messages']['/joint_states']['received'] > 0
    assert [m.data for _, m in messages['/x/voltage_cmd']][-1] == 0.0


@pytest.mark.parametrize('params, match', [
    (('reference:=/nonexistent/rig.csv',), 'reference: /nonexistent/rig.csv: cannot read'),
    (('duration:=-1.0',), 'parameter duration must be a finite number >= 0'),
    (('executor:=fast',), 'parameter executor must be one of'),
    (('drive:=true', 'duration:=0.0'), 'parameter duration must be > 0 s in drive mode'),
    (('duration:=fast',), 'parameter duration must be a finite number >= 0'),
    (("command_topics:=['a', 'b']",), 'parameter command_topics must list 3 topic names'),
    (("output_topics:=['x/pot_voltage', 'z//pot', 'y/pot_voltage']",),
     'topic or service names:'),
], ids=['missing-reference', 'negative-duration', 'unknown-executor', 'drive-forever',
        'text-duration', 'two-topics', 'invalid-topic'])
def test_bad_parameters_give_one_line_and_status_two_without_a_bag(tmp_path, params, match):
    out = tmp_path / 'bad'
    code, log = run_validator(out, *params, timeout=60)
    assert code == 2
    assert match in log and 'Traceback' not in log
    assert not (out / 'bag').exists()
    report = read_report(out)
    assert report['status'] == 'error' and match in report['error']


def test_a_malformed_csv_or_a_bag_without_the_topics_is_refused(tmp_path):
    bad_csv = tmp_path / 'bad.csv'
    bad_csv.write_text('t,U1,U2,U3,Y1,Y2,Y3\n0,1,2,3,4,5,x\n')
    code, log = run_validator(tmp_path / 'a', f'reference:={bad_csv}', timeout=60)
    assert code == 2 and "line 2, column Y3: 'x' is not a number" in log
    assert 'Traceback' not in log
    write_float64_bag(tmp_path / 'rig', {'/other': [(0, 1.0)]})
    code, log = run_validator(tmp_path / 'b', f'reference:={tmp_path / "rig"}', timeout=60)
    assert code == 2 and 'bag has no topic(s) /x/voltage_cmd' in log
    assert 'Traceback' not in log


def test_an_output_dir_with_a_bag_is_not_overwritten(tmp_path):
    (tmp_path / 'used' / 'bag').mkdir(parents=True)
    code, log = run_validator(tmp_path / 'used', timeout=60)
    assert code == 2 and 'already holds bag/ from an earlier run' in log


def test_no_messages_gives_a_report_saying_so_and_an_empty_readable_bag(tmp_path):
    out = tmp_path / 'silent'
    code, log = run_validator(out, 'duration:=1.0', 'startup_timeout:=1.0', timeout=60)
    assert code == 2 and 'Traceback' not in log
    report = read_report(out)
    assert report['status'] == 'incomplete'
    assert report['missing'] == ['no messages on any recorded topic within startup_timeout '
                                 '1.0 s']
    _, counts = read_bag(out / 'bag')
    assert counts and all(v == 0 for v in counts.values())


def test_drive_mode_without_a_simulator_says_it_was_not_found(tmp_path):
    out = tmp_path / 'nosim'
    code, log = run_validator(out, 'drive:=true', 'duration:=1.0', 'startup_timeout:=1.0',
                              timeout=60)
    assert code == 2 and 'simulator not found: no service /reset' in log
    assert 'Traceback' not in log


def record_through_a_restart(out, sim_args, validator_args=(), before_restart=1.0):
    """
    Record passively, stop the simulator and start a new one; return (exit code, log text).

    The validator must notice the restart and end by itself.
    """
    first = start_sim(*sim_args)
    validator = node_process('validator_node', '-p', f'output_dir:={out}', '-p',
                             'duration:=300.0', '-p', 'startup_timeout:=60.0',
                             '-p', 'write_figure:=false', *validator_args)
    output = Output(validator)
    second = None
    try:
        output.wait_for('first message received')
        time.sleep(before_restart)
        assert stop_process(first)[0] == 0
        second = start_sim(*sim_args)
        output.wait_for('simulator restart detected')
        code = output.wait(timeout=60)
    finally:
        for process in (first, second):
            if process is not None:
                stop_process(process)
        if validator.poll() is None:
            validator.kill()
    return code, output.text()


def test_a_simulator_restart_while_recording_is_detected_and_reported(tmp_path):
    out = tmp_path / 'restart'
    code, text = record_through_a_restart(out, ('-p', 'publish_rate:=100.0'))
    assert code == 2, text
    report = read_report(out)
    assert report['restarts'], report
    assert report['status'] == 'incomplete'
    _, counts = read_bag(out / 'bag')
    assert counts['/joint_states'] > 0


def snapshot(directory):
    """Every file and directory under ``directory``, with the bytes of each file."""
    return {str(p.relative_to(directory)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(directory.rglob('*'))}


def test_a_rerun_into_the_same_output_dir_refuses_before_writing_anything(tmp_path):
    out = tmp_path / 'run'
    code, log = run_validator(out, 'duration:=1.0', 'startup_timeout:=1.0', timeout=60)
    assert code == 2, log
    assert (out / 'report.json').is_file() and (out / 'bag' / 'metadata.yaml').is_file()
    (out / 'report.png').write_bytes(b'\x89PNG an earlier figure')
    before = snapshot(out)
    for params in ((), ('drive:=true', 'duration:=1.0'), ('write_bag:=false',),
                   ('write_bag:=false', 'write_figure:=false'), ('duration:=-1.0',)):
        code, log = run_validator(out, 'startup_timeout:=1.0', *params, timeout=60)
        assert code == 2, log
        assert 'Traceback' not in log
        assert ('already holds report.json, report.png, bag/ from an earlier run: not '
                'overwriting' in log) or 'parameter duration must be' in log, log
        assert snapshot(out) == before, params  # byte for byte, and nothing added


def test_an_output_dir_that_cannot_be_created_gives_one_line_and_writes_nothing(tmp_path):
    (tmp_path / 'file').write_text('not a directory')
    code, log = run_validator(tmp_path / 'file' / 'out', timeout=60)
    assert code == 2 and 'Traceback' not in log
    assert f'output_dir {tmp_path / "file" / "out"}: cannot create (Not a directory)' in log
    assert snapshot(tmp_path) == {'file': b'not a directory'}
