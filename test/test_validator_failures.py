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
The validator node in this process when a write fails: never "ok" without its bag or figure.

A probe node publishes what a simulator would (stamped potentiometer voltages, joint_states
and the applied record, one tick at a time); the validator records passively; the failure is
a monkeypatched writer.
"""

import errno
import json

from geometry_msgs.msg import Vector3Stamped
import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_helpers import make_executor, ros_context, spin_until
from sensor_msgs.msg import JointState

from transelevator_ros.core import bagio, figure
from transelevator_ros.core.bagio import recover_bag
from transelevator_ros.nodes.qos import record_qos
from transelevator_ros.nodes.validator_node import ValidatorNode

TICKS = 300
NAMESPACE = '/validator_failures'
"""Away from any simulator in the test's DDS domain."""


class Simulated:
    """Publishes ticks: stamped pot_voltages and joint_states, the applied record once."""

    def __init__(self, context):
        self.node = rclpy.create_node('fake_crane', namespace=NAMESPACE, context=context)
        self.pots = self.node.create_publisher(Vector3Stamped, 'pot_voltages', record_qos())
        self.applied = self.node.create_publisher(Vector3Stamped, 'applied_voltages',
                                                  record_qos())
        self.joints = self.node.create_publisher(JointState, 'joint_states', record_qos())
        self.publishers = [self.pots, self.applied, self.joints]
        self.tick = 0

    def publish(self):
        self.tick += 1
        stamp = self.node.get_clock().now().to_msg()
        if self.tick == 1:
            applied = Vector3Stamped()
            applied.header.stamp = stamp
            applied.vector.x, applied.vector.z, applied.vector.y = 14.0, 10.0, 4.0
            self.applied.publish(applied)
        message = JointState(name=['x_travel', 'z_lift', 'y_fork'],
                             position=[0.1, 0.2, 0.3], velocity=[0.0] * 3, effort=[0.0] * 3)
        message.header.stamp = stamp
        self.joints.publish(message)
        pots = Vector3Stamped()
        pots.header.stamp = stamp
        pots.vector.x, pots.vector.z, pots.vector.y = 0.5, 1.0, 1.5
        self.pots.publish(pots)


def record(tmp_path, **overrides):
    """Record TICKS ticks passively, stop as a signal would, finish; return (status, report)."""
    params = {'output_dir': str(tmp_path / 'out'), 'duration': 0.0, 'startup_timeout': 60.0,
              **overrides}
    with ros_context() as context:
        validator = ValidatorNode(context=context, namespace=NAMESPACE, parameter_overrides=[
            Parameter(name, value=value) for name, value in params.items()])
        assert validator.setup_error is None, validator.setup_error
        crane = Simulated(context)
        executor = make_executor(context)
        for node in (validator, crane.node):
            executor.add_node(node)
        joints = validator.rec.counters['joints']
        assert spin_until(executor, lambda: validator.recording and all(
            p.get_subscription_count() > 0 for p in crane.publishers), 30.0)
        while crane.tick < TICKS:
            crane.publish()
            spin_until(executor, lambda: joints.total >= crane.tick, 10.0)
        assert spin_until(executor, lambda: validator.rec.counters['pots'].total == TICKS, 30.0)
        validator.stop_requested = True
        assert spin_until(executor, lambda: validator.finished, 30.0)
        status = validator.finish()
        executor.shutdown()
        crane.node.destroy_node()
        validator.destroy_node()
    return status, json.loads((tmp_path / 'out' / 'report.json').read_text())


def test_a_full_disk_while_recording_keeps_scoring_and_says_the_bag_is_incomplete(
        tmp_path, monkeypatch):
    calls = []
    original = bagio.BagWriter.write

    def fill_up(self, channel, log_time, data):
        calls.append(log_time)
        if len(calls) > 400:
            raise OSError(errno.ENOSPC, 'No space left on device')
        original(self, channel, log_time, data)
    monkeypatch.setattr(bagio.BagWriter, 'write', fill_up)
    monkeypatch.setattr(bagio, 'CHUNK_SIZE', 2048)  # some complete chunks before the failure
    status, report = record(tmp_path, write_figure=False)
    assert status == 2 and report['status'] == 'incomplete'
    assert 'No space left on device' in report['bag_error']
    assert any(item.startswith('bag: bag write failed') for item in report['missing'])
    assert report['messages'][NAMESPACE + '/joint_states']['received'] == TICKS
    assert report['rmse_y'] is not None  # everything received is still scored
    assert not (tmp_path / 'out' / 'bag' / 'metadata.yaml').exists()
    monkeypatch.undo()  # the disk has space again
    counts = recover_bag(tmp_path / 'out' / 'bag', tmp_path / 'recovered')
    assert 0 < sum(counts.values()) <= 400


def test_a_figure_that_cannot_be_written_makes_the_run_incomplete(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError(errno.ENOSPC, 'No space left on device')
    monkeypatch.setattr(figure, 'draw', broken)
    status, report = record(tmp_path)
    assert status == 2 and report['status'] == 'incomplete'
    assert 'No space left on device' in report['figure_error']
    assert not (tmp_path / 'out' / 'report.png').exists()
    assert report['bag_error'] is None and (tmp_path / 'out' / 'bag' / 'metadata.yaml').exists()


def test_with_bag_and_figure_written_the_same_recording_is_ok(tmp_path):
    status, report = record(tmp_path, max_rmse_y=0.0)
    assert report['missing'] == [] and report['status'] == 'ok'
    assert status == 0 and report['figure'] == str(tmp_path / 'out' / 'report.png')
    assert report['time_base'].startswith('stamps (simulated time)')
    assert report['messages'][NAMESPACE + '/pot_voltages']['in_recording'] == TICKS
    assert report['final_values_y']['Y3']['recorded'] == pytest.approx(1.5)
    assert report['rmse_u'] == pytest.approx(0.0, abs=1e-12)


def test_an_applied_record_heard_by_both_readers_is_taken_once_and_memory_is_bounded():
    from transelevator_ros.nodes.validator_topics import once_each, SEEN_APPLIED
    taken = []
    on_message = once_each(taken.append)
    for raw in (b'a', b'b', b'a', b'b', b'c'):
        on_message(raw)
    assert taken == [b'a', b'b', b'c']
    for k in range(2 * SEEN_APPLIED):
        on_message(k.to_bytes(4, 'little'))
    on_message(b'a')   # forgotten long ago: a new record
    assert taken[-1] == b'a' and len(taken) == 3 + 2 * SEEN_APPLIED + 1
