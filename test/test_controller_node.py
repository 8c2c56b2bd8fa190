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
sim_node + controller_node + observer_node over real DDS, the simulator in lockstep.

Lockstep makes the run the same on a quiet or a loaded machine: the crane waits for each
command.  Every wait is on a condition (stamps of simulated time, the controller's status),
with deadlines generous enough for a machine shared by several test runs.
"""

import numpy as np
import pytest
from ros_helpers import make_executor, node_process, ros_context, spin_until, stop_process

DEADLINE = 900.0
"""s of wall time for one condition (the 10 s move takes 10-30 s of wall time)."""

TARGET = (0.30, 0.20, 0.02)
TOLERANCE = 0.5e-3


class Probe:
    """Joint states, estimates, the controller's goal status; a trajectory publisher."""

    def __init__(self, context):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from transelevator_ros.nodes.qos import lossless_qos

        self.node = Node('controller_probe', context=context)
        self.joints = {}
        self.observed = {}
        self.goal = {}
        self.node.create_subscription(JointState, 'joint_states',
                                      lambda m: self._keep(self.joints, m), lossless_qos())
        self.node.create_subscription(JointState, 'observer/estimated_joint_states',
                                      lambda m: self._keep(self.observed, m), lossless_qos())
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 100)
        self.trajectory = self.node.create_publisher(JointTrajectory, 'joint_trajectory', 10)
        self._message = JointTrajectory

    @staticmethod
    def _keep(store, message):
        stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        store[stamp] = np.array(message.position, dtype=float)

    def _on_diagnostics(self, message):
        for status in message.status:
            if status.name == '/transelevator_controller: goal':
                self.goal = {kv.key: kv.value for kv in status.values}

    def latest(self) -> int:
        """Latest simulated time seen on joint_states (ns)."""
        return max(self.joints) if self.joints else -1

    def send(self, names, positions):
        from trajectory_msgs.msg import JointTrajectoryPoint
        message = self._message(joint_names=list(names))
        message.points = [JointTrajectoryPoint(positions=[float(q) for q in positions])]
        self.trajectory.publish(message)

    def window(self, start: int, seconds: float) -> np.ndarray:
        """Return the true positions (n, 3) stamped in ``[start, start + seconds]``."""
        end = start + int(seconds * 1e9)
        return np.array([q for t, q in sorted(self.joints.items()) if start <= t <= end])


@pytest.fixture(scope='module')
def crane():
    """Start a lockstep sim_node at 1 kHz, controller_node, observer_node; yield a probe."""
    sim = node_process('sim_node', '-p', 'lockstep:=true', '-p', 'publish_rate:=1000.0',
                       '-p', 'command_timeout:=0.5', '-p', 'sensor_noise_std:=0.002',
                       args=('--executor', 'events'))
    controller = node_process('controller_node')
    observer = node_process('observer_node', '-r',
                            'estimated_joint_states:=observer/estimated_joint_states')
    try:
        with ros_context() as context:
            executor = make_executor(context)
            probe = Probe(context)
            executor.add_node(probe.node)
            assert spin_until(executor, lambda: probe.goal.get('state') == 'idle'
                              and probe.trajectory.get_subscription_count() > 0, DEADLINE), \
                'the controller never reported idle'
            yield executor, probe
            probe.node.destroy_node()
            executor.shutdown()
    finally:
        results = [stop_process(p) for p in (controller, observer, sim)]
    for status, _, err in results:
        assert 'Traceback' not in err, err


def test_a_target_outside_the_travel_is_refused_and_the_crane_does_not_move(crane):
    executor, probe = crane
    probe.send(['x_travel', 'z_lift', 'y_fork'], (0.5, 0.20, 0.02))
    assert spin_until(executor, lambda: probe.goal.get('goals refused') == '1', DEADLINE)
    assert 'x_travel: target 0.5 m is outside the allowed range' in probe.goal['last refusal']
    assert probe.goal['goal'] == '0'
    since = probe.latest()
    assert spin_until(executor, lambda: probe.latest() >= since + 500_000_000, DEADLINE)
    window = probe.window(since, 0.5)
    assert np.all(window == 0.0), (
        f'the crane is not at rest at 0: first {window[0]}, last {window[-1]} m; controller '
        f'status {probe.goal}')


def test_one_point_is_reached_within_half_a_millimetre_and_held(crane):
    executor, probe = crane
    probe.send(['x_travel', 'z_lift', 'y_fork'], TARGET)
    assert spin_until(executor, lambda: probe.goal.get('goal') == '1'
                      and probe.goal.get('state') == 'arrived', DEADLINE), probe.goal
    arrival = int(float(probe.goal['arrival [s]']) * 1e9)
    assert spin_until(executor, lambda: probe.latest() >= arrival + 1_000_000_000, DEADLINE)
    held = probe.window(arrival, 1.0)
    assert len(held) > 900  # lockstep at 1 kHz: every sample of the second is there
    assert np.all(np.abs(held.mean(axis=0) - TARGET) < TOLERANCE)
    assert np.all(np.abs(held - TARGET) < TOLERANCE)  # every sample: it stays there


def test_the_observer_node_estimates_the_positions_it_never_reads(crane):
    executor, probe = crane
    assert spin_until(executor, lambda: len(probe.observed) > 1000, DEADLINE)
    common = sorted(set(probe.observed) & set(probe.joints))[200:]
    errors = np.array([probe.observed[t] - probe.joints[t] for t in common])
    # 2 mV of sensor noise is 0.38, 0.25 and 0.23 mm of raw position noise (x z y)
    from transelevator_ros.core.model import TranselevatorModel
    model = TranselevatorModel()
    raw = 0.002 / np.array([model.C[k, 3 * k] for k in range(3)])
    assert np.all(np.sqrt(np.mean(errors ** 2, axis=0)) < 0.4 * raw)


def test_an_external_estimate_is_read_by_name_and_a_still_axis_on_a_stop_counts_as_held():
    from sensor_msgs.msg import JointState

    from transelevator_ros.core.controller import CraneController
    from transelevator_ros.core.model import FREE, HELD_LOWER, HELD_UPPER, TranselevatorModel
    from transelevator_ros.nodes.controller_report import estimate_of

    controller = CraneController(TranselevatorModel())
    message = JointState(name=['y_fork', 'x_travel', 'z_lift'], position=[0.23, 0.0, 0.1],
                         velocity=[0.0, 0.0, 0.2], effort=[0.5, 0.0, 100.0])
    message.header.stamp.sec, message.header.stamp.nanosec = 3, 500
    estimate = estimate_of(message, controller)
    assert estimate.stamp == 3_000_000_500
    assert list(estimate.position) == [0.0, 0.1, 0.23]
    assert estimate.modes == (HELD_LOWER, FREE, HELD_UPPER)
    assert estimate.current[1] == pytest.approx(100.0 / 1e3)
    with pytest.raises(ValueError, match='lacks'):
        estimate_of(JointState(name=['x_travel'], position=[0.0], velocity=[0.0]), controller)
