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
A proportional position controller of the travel axis x: the example to copy for your own.

It answers every ``joint_states`` sample with one ``voltage_cmd`` [U1, 0, 0], U1 = gain
(target - x) clamped to +-voltage_limit, so in lockstep (``lockstep: true``) it takes turns
with the crane: each answer lets the crane run one publish period on.  Run it beside a
sim_node with ``python3 proportional_controller.py --ros-args -p target:=0.2``.
"""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


class ProportionalController(Node):
    """
    U1 = gain (target - x) on the travel axis; 0 V on the lift and the fork.

    Parameters: ``target`` (m, default 0.2), ``gain`` (V/m, default 2000), ``voltage_limit``
    (V, default 24).  Topics (relative): ``joint_states`` in, ``voltage_cmd`` out.
    """

    def __init__(self, **kwargs):
        super().__init__('proportional_controller', **kwargs)
        self.declare_parameters('', [('target', 0.2), ('gain', 2000.0),
                                     ('voltage_limit', 24.0)])
        # reliable both ways: in lockstep a lost sample or a lost answer stops the turns
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.publisher = self.create_publisher(Float64MultiArray, 'voltage_cmd', qos)
        self.subscription = self.create_subscription(JointState, 'joint_states',
                                                     self.on_sample, qos)

    def on_sample(self, message: JointState) -> None:
        """Answer one sample with the command for it."""
        target = self.get_parameter('target').value
        gain = self.get_parameter('gain').value
        limit = self.get_parameter('voltage_limit').value
        u1 = max(-limit, min(limit, gain * (target - message.position[0])))
        self.publisher.publish(Float64MultiArray(data=[u1, 0.0, 0.0]))


def main(args=None) -> int:
    """Run the controller until Ctrl-C."""
    rclpy.init(args=args)
    node = None
    try:
        node = ProportionalController()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
