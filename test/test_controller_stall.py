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

"""Over DDS: the controller process stopped (SIGSTOP) mid-move, paced, then continued."""

import os
import signal
import time

import numpy as np
from ros_helpers import make_executor, matched_by, node_process, ros_context, spin_until, \
    stop_process

from transelevator_ros.core.cycle import stops_met

GOAL = (0.30, 0.20, 0.02)
UPPER = (0.45, 0.29, 0.23)
DEADLINE = 240.0
STALL = 0.6
"""s of wall time the controller process is stopped (the issue: 0.3-1.0 s)."""

SLAMMED = 0.02
"""m/s: twice the creep speed.  A lift just off its lower stop when a loaded machine makes
the loop late falls back onto it at a few mm/s (the abort stops it): met, not slammed."""


def struck(states):
    """Return the speeds (m/s) of the stops met faster than :data:`SLAMMED`."""
    speeds = [abs(states[row - 1, 3 * k + 1]) for k, _, row in stops_met(states, UPPER)]
    return [v for v in speeds if v > SLAMMED]


class Probe:
    """True joint states, the controller's goal status; a trajectory publisher."""

    def __init__(self, context):
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from transelevator_ros.nodes.qos import lossless_qos

        self.node = Node('stall_probe', context=context)
        self.rows = []
        self.statuses = []
        self.node.create_subscription(JointState, 'joint_states', self._on_joints,
                                      lossless_qos())
        self.node.create_subscription(
            DiagnosticStatus, 'goal_status', self._on_status,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.trajectory = self.node.create_publisher(JointTrajectory, 'joint_trajectory', 10)
        self.matched = matched_by(self.node, ['/transelevator_sim'])
        self._message = JointTrajectory

    def _on_joints(self, message):
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        state = np.empty(9)
        state[0::3], state[1::3], state[2::3] = message.position, message.velocity, 0.0
        self.rows.append((stamp, state))

    def _on_status(self, message):
        self.statuses.append({kv.key: kv.value for kv in message.values})

    @property
    def status(self) -> dict:
        return self.statuses[-1] if self.statuses else {}

    def now(self) -> float:
        return self.rows[-1][0] if self.rows else -1.0

    def states(self, since: float) -> np.ndarray:
        return np.array([s for t, s in self.rows if t >= since])

    def send(self, positions):
        from trajectory_msgs.msg import JointTrajectoryPoint
        message = self._message(joint_names=['x_travel', 'z_lift', 'y_fork'])
        message.points = [JointTrajectoryPoint(positions=[float(q) for q in positions])]
        self.trajectory.publish(message)


def test_a_controller_stopped_mid_move_comes_back_to_an_aborted_goal_and_no_stop_is_met():
    sim = node_process('sim_node', '-p', 'publish_rate:=250.0', '-p', 'command_timeout:=0.02',
                       '-p', 'lift_brake:=true', args=('--executor', 'events'))
    controller = node_process('controller_node')
    try:
        with ros_context() as context:
            executor = make_executor(context)
            probe = Probe(context)
            executor.add_node(probe.node)
            assert spin_until(executor, lambda: probe.matched() and probe.status.get('state')
                              == 'idle' and probe.trajectory.get_subscription_count() > 0,
                              DEADLINE), f'the controller never reported idle: {probe.status}'
            start = probe.now()
            probe.send(GOAL)
            assert spin_until(executor, lambda: probe.status.get('goal') == '1', DEADLINE)
            begin = float(probe.status['goal start [s]'])
            # the lift and the fork are there after 1 s; the travel moves for 10 s
            assert spin_until(executor, lambda: probe.now() >= begin + 1.0
                              or probe.status.get('state') == 'aborted', DEADLINE)
            os.kill(controller.pid, signal.SIGSTOP)
            time.sleep(STALL)  # the stall itself is wall time: the process is stopped
            os.kill(controller.pid, signal.SIGCONT)
            assert spin_until(executor, lambda: probe.status.get('state') == 'aborted',
                              DEADLINE), f'no abort after the stall: {probe.status}'
            status = probe.status
            reason = status['abort reason']
            assert reason.startswith(('stalled:', 'late:')), status
            # the stall is seen as a gap between answered samples, in simulated time (the
            # goal may have been aborted before it already: a loaded machine is late too)
            assert spin_until(executor, lambda: float(probe.status.get(
                'longest sample gap [ms]', '0')) >= 300.0, DEADLINE), probe.status
            aborted = float(status['abort time [s]'])
            assert spin_until(executor, lambda: probe.now() >= aborted + 2.5, DEADLINE)
            states = probe.states(start)
            assert not struck(states), 'an axis struck a stop it was not sent to'
            # an axis cut to 0 V coasts to rest on its own damping (the fork's speed falls
            # tenfold in about 0.5 s): from a fast move under load it needs up to 2 s
            assert np.all(np.abs(probe.states(aborted + 2.0)[:, 1::3]) < 1e-3), \
                'the crane is not at rest after the abort'
            assert spin_until(executor, lambda: probe.status.get('axis modes', '').count(
                'stopped') >= 1, DEADLINE), probe.status
            # the next goal is taken from where the crane is
            probe.send(GOAL)
            assert spin_until(executor, lambda: probe.status.get('goal') == '2'
                              and probe.status.get('state') in ('arrived', 'aborted'),
                              DEADLINE), probe.status
            assert not struck(probe.states(start))
            if probe.status['state'] == 'arrived':
                last = probe.states(probe.now() - 0.1)[-1, 0::3]
                assert np.all(np.abs(last - GOAL) < 0.5e-3), last
            else:
                assert probe.status['abort reason'], probe.status
            probe.node.destroy_node()
            executor.shutdown()
    finally:
        if controller.poll() is None:
            os.kill(controller.pid, signal.SIGCONT)
        results = [stop_process(p) for p in (controller, sim)]
    for _, _, err in results:
        assert 'Traceback' not in err, err
