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

"""Lockstep: a change applied at a horizon off the publish grid is published at once."""

from ros_helpers import matched_by, node_process, ros_context, spin_until, stop_process


def test_a_change_at_a_horizon_between_samples_is_on_applied_voltages_while_the_sim_waits():
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from transelevator_ros.nodes.qos import lossless_qos, schedule_qos
    from transelevator_ros.nodes.sim_outputs import time_msg, vector_msg

    sim = node_process('sim_node', '-p', 'lockstep:=true', '-p', 'publish_rate:=100.0',
                       '-p', 'command_timeout:=0.0')
    try:
        with ros_context() as context:
            node = Node('applied_probe', context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            applied = []
            node.create_subscription(Vector3Stamped, 'applied_voltages', applied.append,
                                     lossless_qos())
            commands = node.create_publisher(Vector3Stamped, 'voltage_cmd_stamped',
                                             schedule_qos())
            matched = matched_by(node, ['/transelevator_sim'])
            assert spin_until(executor, lambda: commands.get_subscription_count() > 0
                              and matched(), 60.0)
            # 5 ms: between the samples at 0 and 10 ms; the horizon moves there and stops
            commands.publish(vector_msg(time_msg(5_000_000), (1.0, 2.0, 3.0)))
            assert spin_until(executor, lambda: any(
                m.header.stamp.nanosec == 5_000_000 for m in applied), 30.0), \
                'the change applied at 5 ms is published while the simulator waits'
            executor.shutdown()
    finally:
        stop_process(sim)
