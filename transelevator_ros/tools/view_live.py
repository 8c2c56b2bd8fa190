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
The live side of ``transelevator view``: rclpy subscriptions feeding a :class:`CraneScene`.

A node ``transelevator_view`` looks at the graph every :data:`DISCOVERY_PERIOD` s (wall
time) and subscribes to every new topic of a shown type (JointState, Vector3Stamped,
DiagnosticArray) in the chosen namespaces, or in all: a crane started later, every crane of a
fleet, a monitor's stamped topics appear as they are found.  Readers are reliable with the
validator's deep, bounded history (:func:`transelevator_ros.nodes.qos.record_qos`): they
match a reliable or best-effort writer and never hold a simulator back (nothing waits for a
viewer; a viewer that falls behind loses the oldest samples).
"""

import os
import sys
import time
from typing import Dict, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from .view import wanted_topic
from .view_scene import CraneScene
from ..nodes.qos import record_qos

DISCOVERY_PERIOD = 0.5
"""s of wall time between two looks at the graph for new topics."""

MESSAGE_CLASSES = {'sensor_msgs/msg/JointState': JointState,
                   'geometry_msgs/msg/Vector3Stamped': Vector3Stamped,
                   'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray}


class ViewNode(Node):
    """
    Subscribes to every shown topic it finds and hands each message to the scene.

    :param scene: where messages go
    :param namespaces: only these (None or empty: every namespace)
    """

    def __init__(self, scene: CraneScene, namespaces: Optional[Sequence[str]] = None,
                 **kwargs):
        super().__init__('transelevator_view', **kwargs)
        self.scene = scene
        self.namespaces = list(namespaces or [])
        self.topics: Dict[str, str] = {}
        """Topic: the type it is shown as."""
        self._readers: List = []
        self.discover()
        self.create_timer(DISCOVERY_PERIOD, self.discover)

    def discover(self) -> List[str]:
        """Subscribe to the new shown topics of the graph; return them."""
        new = []
        for topic, types in self.get_topic_names_and_types():
            if topic in self.topics:
                continue
            for msgtype in types:
                if msgtype in MESSAGE_CLASSES and wanted_topic(topic, msgtype, self.namespaces):
                    self._subscribe(topic, msgtype)
                    new.append(topic)
                    break
        return new

    def _subscribe(self, topic: str, msgtype: str) -> None:
        take = self.scene.take

        def callback(message):
            take(topic, msgtype, message)
        self._readers.append(self.create_subscription(
            MESSAGE_CLASSES[msgtype], topic, callback, record_qos()))
        self.topics[topic] = msgtype


def run_live(scene: CraneScene, namespaces: Optional[Sequence[str]], duration: Optional[float],
             ros_args: Sequence[str] = ()) -> bool:
    """Show the graph's cranes until Ctrl-C or ``duration`` s; return True if interrupted."""
    rclpy.init(args=['transelevator_view', *ros_args])
    node = ViewNode(scene, namespaces)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print(f'view: live on ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")} '
          f'({os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "default")} discovery); cranes '
          'appear as their topics are found; Ctrl-C ends', file=sys.stderr)
    interrupted = False
    end = None if duration is None else time.monotonic() + duration
    try:
        while rclpy.ok() and (end is None or time.monotonic() < end):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    finally:
        print(f'view: {sum(scene.counts.values())} messages from {len(node.topics)} topics',
              file=sys.stderr)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return interrupted
