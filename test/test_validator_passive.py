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
validator_node recording passively: a live sim_node, and rigs without an applied record.

A rig is a node in this process that publishes what a real machine's driver might: stamped
``pot_voltages`` and per-axis commands but no ``applied_voltages`` (the validator then takes
U from the commands at their receive time, and says so), or only unstamped per-axis topics
(everything at its receive time).
"""

import signal

from geometry_msgs.msg import Vector3Stamped
import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_helpers import make_executor, node_process, ros_context, spin_until, stop_process
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from transelevator_ros.core.metrics import NS_PER_S
from transelevator_ros.nodes.qos import record_qos
from transelevator_ros.nodes.validator_node import ValidatorNode
from validator_helpers import Output, read_bag, read_report, stamp_ns, start_sim, Watcher

NAMESPACE = '/validator_passive'
"""Away from any simulator in the test's DDS domain."""
TICKS = 200


def test_the_bag_holds_every_message_the_simulator_published_and_survives_sigint(tmp_path):
    out = tmp_path / 'passive'
    validator = node_process('validator_node', '-p', f'output_dir:={out}', '-p',
                             'duration:=300.0', '-p', 'startup_timeout:=60.0')
    output = Output(validator)
    with ros_context() as context:
        watcher = Watcher(context)
        try:
            output.wait_for('passive mode')  # its subscriptions exist
            # both recorders in the graph before the simulator starts
            assert watcher.wait(lambda w: w.subscribers('/pot_voltages') >= 2, 60.0)
            simulator = start_sim('-p', 'publish_rate:=200.0')
            # each recorder matches the new publisher in its own time (a sample published
            # before that is not delivered to it, VOLATILE): run long enough that the later
            # one still has seconds of samples
            assert watcher.wait(lambda w: len(w.stamps) > 1200, 180.0)
            assert stop_process(simulator)[0] == 0
            assert watcher.wait_quiet()
        finally:
            watcher.close()
    assert validator.poll() is None, 'the validator ended before SIGINT'
    code = output.stop(signal.SIGINT)
    report = read_report(out)
    assert report['interrupted'] is True
    messages, counts = read_bag(out / 'bag')
    # nobody commanded: the simulator's one applied record (0 V at its start, VOLATILE)
    # reaches the validator only if it matched that publisher before the record went out, a
    # matter of discovery time (it did beside two busy loops). With the record e_u is
    # scored (exit 3, interrupted: issue 26); without it e_u is missing (exit 2)
    applied = messages.get('/applied_voltages', [])
    if applied:
        assert code == 3, output.text()
        assert report['status'] == 'interrupted'
        assert [(m.vector.x, m.vector.y, m.vector.z) for _, m in applied] == [(0.0, 0.0, 0.0)]
        assert report['rmse_u'] is not None and report['missing'] == []
    else:
        assert code == 2, output.text()
        assert 'no messages on /applied_voltages U1' in report['missing']
    stamps = [stamp_ns(m) for _, m in messages['/pot_voltages']]
    assert stamps[-1] == watcher.stamps[-1], "it got the simulator's last sample"
    assert stamps == sorted(set(stamps)), 'in order, each once'
    assert all(b - a == NS_PER_S // 200 for a, b in zip(stamps, stamps[1:])), 'no gap'
    assert len(stamps) >= 400, 'the validator matched the simulator seconds late'
    # from the later of the two recorders' first samples (either may match the new
    # publisher first; under load the validator did, 2.1 s before the watcher)
    start = max(stamps[0], watcher.stamps[0])
    published_since = [s for s in watcher.stamps if s >= start]
    assert [s for s in stamps if s >= start] == published_since, 'every sample from then on'
    for topic in ('/pot_voltages', '/joint_states', '/x/pot_voltage'):
        entry = report['messages'][topic]
        assert counts[topic] == entry['received'] >= len(published_since) - 1
    assert report['messages']['/pot_voltages']['lost'] == 0
    assert report['rmse_y'] is not None  # what was recorded is still scored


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
        with ros_context() as context:
            watcher = Watcher(context)
            try:
                output.wait_for('first message received')
                assert watcher.wait(lambda w: w.stamps and w.stamps[-1] - w.stamps[0]
                                    >= before_restart * NS_PER_S)
            finally:
                watcher.close()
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


class Rig:
    """A machine's driver without an applied record: what it publishes is chosen."""

    def __init__(self, context, stamped: bool):
        self.node = rclpy.create_node('fake_rig', namespace=NAMESPACE, context=context)
        qos = record_qos()
        self.stamped = stamped
        self.pots = self.node.create_publisher(Vector3Stamped, 'pot_voltages', qos)
        self.joints = self.node.create_publisher(JointState, 'joint_states', qos)
        self.axis_pots = [self.node.create_publisher(Float64, f'{a}/pot_voltage', qos)
                          for a in 'xzy']
        self.commands = [self.node.create_publisher(Float64, f'{a}/voltage_cmd', qos)
                         for a in 'xzy']
        self.tick = 0

    @property
    def publishers(self):
        own = self.axis_pots + self.commands
        return own + [self.pots, self.joints] if self.stamped else own

    def publish(self):
        """One sample: stamped on the rig's clock (the validator's), and 1 V commands."""
        self.tick += 1
        stamp = self.node.get_clock().now().to_msg()
        if self.stamped:
            message = Vector3Stamped()
            message.header.stamp = stamp
            message.vector.x, message.vector.z, message.vector.y = 0.5, 1.0, 1.5
            self.pots.publish(message)
            joints = JointState(name=['x', 'z', 'y'], position=[0.1] * 3, velocity=[0.0] * 3,
                                effort=[0.0] * 3)
            joints.header.stamp = stamp
            self.joints.publish(joints)
        for k, publisher in enumerate(self.axis_pots):
            publisher.publish(Float64(data=0.5 * (k + 1)))
        if self.tick % 10 == 1:
            for publisher in self.commands:
                publisher.publish(Float64(data=1.0))


def record_rig(tmp_path, stamped):
    """Record TICKS samples of a rig, stop as a signal would; return (status, report)."""
    params = {'output_dir': str(tmp_path / 'out'), 'duration': 0.0, 'startup_timeout': 60.0,
              'write_figure': False, 'reference': 'paper'}
    with ros_context() as context:
        validator = ValidatorNode(context=context, namespace=NAMESPACE, parameter_overrides=[
            Parameter(name, value=value) for name, value in params.items()])
        assert validator.setup_error is None, validator.setup_error
        rig = Rig(context, stamped)
        executor = make_executor(context)
        for node in (validator, rig.node):
            executor.add_node(node)
        counter = validator.rec.counters['axis_pots'][2]
        assert spin_until(executor, lambda: validator.recording and all(
            p.get_subscription_count() > 0 for p in rig.publishers), 30.0)
        while rig.tick < TICKS:
            rig.publish()
            spin_until(executor, lambda: counter.total >= rig.tick, 10.0)
        assert spin_until(executor, lambda: counter.total == TICKS, 30.0)
        validator.stop_requested = True
        assert spin_until(executor, lambda: validator.finished, 30.0)
        status = validator.finish()
        executor.shutdown()
        rig.node.destroy_node()
        validator.destroy_node()
    return status, read_report(tmp_path / 'out')


def test_a_rig_with_stamped_outputs_and_no_applied_record_is_scored_with_its_commands(
        tmp_path):
    status, report = record_rig(tmp_path, stamped=True)
    assert status == 0, report['missing']
    assert report['time_base_kind'] == 'mixed'
    assert any('no applied record' in w and 'receive time' in w for w in report['warnings'])
    # U = 1 V from the first command on, against the paper's 14, 10, 4 V
    assert list(report['rmse_u_per_channel'].values()) == pytest.approx([13.0, 9.0, 3.0])
    assert report['final_values_y']['Y3']['recorded'] == pytest.approx(1.5)
    assert report['messages'][NAMESPACE + '/pot_voltages']['in_recording'] == TICKS


def test_a_rig_with_unstamped_topics_only_is_scored_on_receive_times(tmp_path):
    status, report = record_rig(tmp_path, stamped=False)
    assert status == 0, report['missing']
    assert report['time_base_kind'] == 'received'
    assert report['time_base'].startswith('receive time on the validator clock')
    assert list(report['rmse_u_per_channel'].values()) == pytest.approx([13.0, 9.0, 3.0])
    assert report['final_values_y']['Y3']['recorded'] == pytest.approx(1.5)
    assert report['window']['t0_source'].startswith('receive time of the first message')
