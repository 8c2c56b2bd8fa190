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

"""A ROS user's view of one sim_node process: what ``ros2 topic/param`` would see and send."""

import contextlib

from ros_helpers import (make_executor, matched_by, node_process, ros_context, spin_until,
                         stop_process)

TIMEOUT = 60.0
"""s: generous deadline for every wait (2 loaded cores)."""

NS_PER_S = 1_000_000_000


def stamp_ns(message) -> int:
    """Return a message's header stamp in ns."""
    return message.header.stamp.sec * NS_PER_S + message.header.stamp.nanosec


class UserProbe:
    """
    One node on the crane's topics: stamped and per-axis outputs, commands, parameters.

    :param context: rclpy Context
    :param namespace: the crane's namespace ('/' for none)
    :param reliability: 'reliable' or 'best_effort', for the command publishers
    """

    def __init__(self, context, namespace='/', reliability='reliable'):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Vector3Stamped
        from rclpy.event_handler import PublisherEventCallbacks
        from rclpy.node import Node
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Float64MultiArray, String
        from visualization_msgs.msg import MarkerArray

        from transelevator_ros.nodes.qos import command_qos, lossless_qos
        from transelevator_ros.nodes.sim_visuals import latched_qos

        self.node = Node('ros_user', namespace=namespace, context=context)
        self.executor = make_executor(context)
        self.executor.add_node(self.node)
        self.namespace = namespace
        self.incompatible = []
        events = PublisherEventCallbacks(incompatible_qos=self.incompatible.append)
        qos = command_qos()
        qos.reliability = (ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort'
                           else ReliabilityPolicy.RELIABLE)
        self.command = self.node.create_publisher(Float64MultiArray, 'voltage_cmd', qos,
                                                  event_callbacks=events)
        self.axis_commands = [self.node.create_publisher(Float64, f'{a}/voltage_cmd', qos)
                              for a in 'xzy']
        self.pots, self.joints, self.applied, self.diagnostics = [], [], [], []
        self.markers, self.descriptions = [], []
        self.axis_pots = [[], [], []]
        lossless = lossless_qos()
        self.subscriptions = [
            self.node.create_subscription(Vector3Stamped, 'pot_voltages', self.pots.append,
                                          lossless),
            self.node.create_subscription(JointState, 'joint_states', self.joints.append,
                                          lossless),
            self.node.create_subscription(Vector3Stamped, 'applied_voltages',
                                          self.applied.append, lossless)]
        self.subscriptions += [
            self.node.create_subscription(Float64, f'{a}/pot_voltage',
                                          lambda m, k=k: self.axis_pots[k].append(m.data),
                                          lossless)
            for k, a in enumerate('xzy')]
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append,
                                      QoSProfile(depth=100))
        self.sim_name = namespace.rstrip('/') + '/transelevator_sim'
        self._sim_matched = matched_by(self.node, [self.sim_name])   # after the output readers
        self.node.create_subscription(MarkerArray, 'markers', self.markers.append,
                                      latched_qos())
        self.node.create_subscription(String, 'robot_description', self.descriptions.append,
                                      latched_qos())
        self.parameters = AsyncParameterClient(self.node, self.sim_name)
        self._array = Float64MultiArray
        self._float = Float64

    def spin_until(self, predicate, timeout=TIMEOUT) -> bool:
        """Spin until ``predicate()`` holds or ``timeout`` s pass; return it."""
        return spin_until(self.executor, predicate, timeout)

    def send(self, voltages) -> None:
        """Publish [U1, U2, U3] on voltage_cmd."""
        self.command.publish(self._array(data=[float(v) for v in voltages]))

    def send_axis(self, axis: int, value: float) -> None:
        """Publish one axis' Float64 command (0 x, 1 z, 2 y)."""
        self.axis_commands[axis].publish(self._float(data=float(value)))

    def matched(self) -> bool:
        """
        Whether the sim matched the command publisher and this probe's output readers.

        The readers: ``ros_helpers.matched_by`` (a reader's own publisher count says the
        converse).
        """
        return (self.command.get_subscription_count() > 0
                and all(s.get_publisher_count() > 0 for s in self.subscriptions)
                and self._sim_matched())

    def wait_matched(self, timeout=TIMEOUT) -> bool:
        """Spin until :meth:`matched`."""
        return self.spin_until(self.matched, timeout)

    def sim_publishers(self):
        """Return the topic names the sim node publishes, as the ROS graph shows them."""
        with contextlib.suppress(Exception):
            return {name for name, _ in self.node.get_publisher_names_and_types_by_node(
                'transelevator_sim', self.namespace)}
        return set()

    def set_parameters(self, parameters, timeout=TIMEOUT):
        """Set parameters of the sim over its service; return the SetParametersResult list."""
        assert self.spin_until(self.parameters.services_are_ready, timeout)
        future = self.parameters.set_parameters(parameters)
        assert self.spin_until(future.done, timeout)
        return future.result().results

    def get_parameters(self, names, timeout=TIMEOUT):
        """Return the ParameterValue messages of ``names``."""
        assert self.spin_until(self.parameters.services_are_ready, timeout)
        future = self.parameters.get_parameters(names)
        assert self.spin_until(future.done, timeout)
        return future.result().values

    def positions(self):
        """
        Return the latest sample's joint positions: m, x z y.

        NaN before any sample, so that a wait on a position keeps waiting (every comparison
        with NaN is false) instead of failing on a sample not in yet.
        """
        return list(self.joints[-1].position) if self.joints else [float('nan')] * 3

    def axis_status(self, axis: str):
        """Yield (stamp ns, level, message, key/values) of every status of ``axis`` so far."""
        for array in self.diagnostics:
            for status in array.status:
                if status.name.endswith(f': axis {axis}'):
                    yield (stamp_ns(array), status.level, status.message,
                           {kv.key: kv.value for kv in status.values})


@contextlib.contextmanager
def crane(*ros_args, namespace='/', reliability='reliable'):
    """
    Start a sim_node process with ``ros_args``; yield a :class:`UserProbe` in its namespace.

    The process is ``probe.process``; it is stopped with SIGINT at the end and its
    (returncode, stdout, stderr) are then ``probe.result``.
    """
    process = node_process('sim_node', *ros_args)
    probe = None
    try:
        with ros_context() as context:
            probe = UserProbe(context, namespace, reliability)
            probe.process = process
            try:
                yield probe
            finally:
                probe.node.destroy_node()
                probe.executor.shutdown()
    finally:
        result = stop_process(process, timeout=TIMEOUT)
        if probe is not None:
            probe.result = result
