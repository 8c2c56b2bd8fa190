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

"""A test node on one sim_node's topics and services (the fleet tests' probe per crane)."""

import time

from ros_helpers import spin_until


class SimProbe:
    """
    A test node talking to one sim_node over its topics and services (records arrivals).

    :param context: the rclpy Context
    :param namespace: the sim_node's namespace ('' for the root)
    :param depth: history depth of the output subscriptions
    :param use_sim_time: run the probe's clock on /clock
    """

    def __init__(self, context, namespace='', depth=1000, use_sim_time=False):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        from std_srvs.srv import SetBool, Trigger

        from transelevator_ros.nodes.qos import command_qos

        self.node = Node('sim_probe', namespace=namespace or '/', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        reliable = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.pot = [[], [], []]
        self.joints = []
        self.clock = []
        self.diagnostics = []
        self.commands = [self.node.create_publisher(Float64, f'{axis}/voltage_cmd',
                                                    command_qos()) for axis in 'xzy']
        self._subscriptions = [
            self.node.create_subscription(
                Float64, f'{axis}/pot_voltage',
                lambda msg, k=k: self.pot[k].append((time.monotonic(), msg.data)), reliable)
            for k, axis in enumerate('xzy')]
        self._subscriptions.append(self.node.create_subscription(
            JointState, 'joint_states',
            lambda msg: self.joints.append((time.monotonic(), msg)), reliable))
        self._subscriptions.append(self.node.create_subscription(
            Clock, '/clock', lambda msg: self.clock.append((time.monotonic(), msg)),
            QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)))
        self._subscriptions.append(self.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda msg: self.diagnostics.append((time.monotonic(), msg)), 100))
        self.reset_client = self.node.create_client(Trigger, 'reset')
        self.pause_client = self.node.create_client(SetBool, 'pause')
        sim_name = (namespace.rstrip('/') if namespace else '') + '/transelevator_sim'
        self.parameters = AsyncParameterClient(self.node, sim_name)
        self._float64 = Float64
        self._trigger = Trigger
        self._set_bool = SetBool

    def clear(self):
        """Forget everything recorded so far."""
        for series in self.pot:
            series.clear()
        self.joints.clear()
        self.clock.clear()
        self.diagnostics.clear()

    def send(self, axis: int, value: float):
        """Publish ``value`` V on the command topic of ``axis`` (0 x, 1 z, 2 y)."""
        self.commands[axis].publish(self._float64(data=float(value)))

    def wait_connected(self, executor, timeout=30.0) -> bool:
        """Spin until outputs arrive and every command topic has a subscriber."""
        return spin_until(executor, lambda: (
            self.joints and all(p.get_subscription_count() > 0 for p in self.commands)
            and self.reset_client.service_is_ready() and self.pause_client.service_is_ready()),
            timeout)

    def call(self, executor, client, request, timeout=30.0):
        """Call a service and spin until it answers; return the response (None on timeout)."""
        future = client.call_async(request)
        spin_until(executor, future.done, timeout)
        return future.result() if future.done() else None

    def reset(self, executor, timeout=30.0):
        """Call the sim's reset service; return the response."""
        return self.call(executor, self.reset_client, self._trigger.Request(), timeout)

    def pause(self, executor, paused: bool, timeout=30.0):
        """Call the sim's pause service; return the response."""
        return self.call(executor, self.pause_client, self._set_bool.Request(data=paused),
                         timeout)

    def set_parameters(self, executor, parameters, atomically=False, timeout=30.0):
        """Set parameters of the sim over its parameter services; return the results."""
        if not self.parameters.wait_for_services(timeout_sec=0.0):
            spin_until(executor, lambda: self.parameters.services_are_ready(), timeout)
        call = (self.parameters.set_parameters_atomically if atomically
                else self.parameters.set_parameters)
        future = call(parameters)
        spin_until(executor, future.done, timeout)
        return future.result() if future.done() else None

    def get_parameters(self, executor, names, timeout=30.0):
        """Get parameter values of the sim; return the list of ParameterValue messages."""
        future = self.parameters.get_parameters(names)
        spin_until(executor, future.done, timeout)
        return future.result().values if future.done() else None

    def latest_diagnostics(self, name_suffix: str):
        """Return (key-value dict, level) of the latest status whose name ends in the suffix."""
        for _, message in reversed(self.diagnostics):
            for status in message.status:
                if status.name.endswith(name_suffix):
                    return {kv.key: kv.value for kv in status.values}, status.level
        return None, None

    def destroy(self):
        """Destroy the probe node."""
        self.node.destroy_node()
