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
What a viewer needs to show the crane: ``robot_description`` and a MarkerArray.

- ``robot_description`` (std_msgs/String, reliable, transient local, depth 1: the
  robot_state_publisher convention, so late subscribers get it): the URDF of
  :func:`transelevator_ros.core.description.urdf_text` for the node's current parameters.
  Republished when a parameter it depends on changes.  Off with
  ``publish_robot_description: false`` (a launch file with robot_state_publisher does that).
- ``markers`` (visualization_msgs/MarkerArray, reliable, transient local, depth 1): one cube
  per part (rail, carriage, mast, lift, fork; namespace ``crane``) at the latest output
  sample's joint positions, and the shelf rack (namespace ``rack``, which a viewer can hide),
  all in ``base_link``, stamped with that sample's simulated time.  At most ``markers_rate``
  arrays per wall second, and only when a new sample was published since the last one (a
  paused crane sends none).  Off with ``publish_markers: false``.

The three settings may change at run time (a post-set callback of this object's own).
"""

from typing import List, Sequence

from geometry_msgs.msg import Point, Quaternion, Vector3
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from ..core.description import (BASE_LINK, Box, DescriptionError, link_boxes, link_origins,
                                rack_boxes, urdf_text)
from ..core.params import flat_parameter_names, TranselevatorParams

DESCRIPTION_SETTINGS = frozenset(flat_parameter_names()) | {'joint_names', 'voltage_limit'}
"""Parameters the URDF depends on."""

OWN_SETTINGS = ('publish_robot_description', 'publish_markers', 'markers_rate')


def latched_qos() -> QoSProfile:
    """Return the QoS of robot_description and markers: reliable, transient local, depth 1."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def box_marker(box: Box, marker_id: int, namespace: str, centre) -> Marker:
    """Return a CUBE marker of ``box`` centred at ``centre`` (in base_link)."""
    marker = Marker(ns=namespace, id=marker_id, type=Marker.CUBE, action=Marker.ADD)
    marker.header.frame_id = BASE_LINK
    marker.pose.position = Point(x=float(centre[0]), y=float(centre[1]), z=float(centre[2]))
    marker.pose.orientation = Quaternion(w=1.0)
    marker.scale = Vector3(x=float(box.size[0]), y=float(box.size[1]), z=float(box.size[2]))
    marker.color = ColorRGBA(r=box.colour[0], g=box.colour[1], b=box.colour[2],
                             a=box.colour[3])
    marker.text = box.part
    return marker


def crane_markers(params: TranselevatorParams, positions: Sequence[float], stamp
                  ) -> MarkerArray:
    """Return the MarkerArray of the crane at joint ``positions`` (m, x z y), rack included."""
    origins = link_origins(params, positions)
    markers: List[Marker] = []
    for k, box in enumerate(link_boxes(params)):
        origin = origins[box.link]
        centre = [o + c for o, c in zip(origin, box.centre)]
        markers.append(box_marker(box, k, 'crane', centre))
    for k, box in enumerate(rack_boxes(params)):
        markers.append(box_marker(box, k, 'rack', box.centre))
    for marker in markers:
        marker.header.stamp = stamp
    return MarkerArray(markers=markers)


class SimVisuals:
    """
    The robot_description and markers of one sim_node (see the module docstring).

    :param node: the sim_node (its parameters are read: the physical ones, ``joint_names``,
        ``voltage_limit`` and :data:`OWN_SETTINGS`)
    :param stamp: function of a physics step returning its simulated time as a message
    """

    def __init__(self, node: Node, stamp):
        self._node = node
        self._stamp = stamp
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._description_publisher = None
        self._marker_publisher = None
        self._timer = None
        self._sample = None
        self._published_step = None
        self._params = TranselevatorParams()
        self._configure(set(OWN_SETTINGS) | DESCRIPTION_SETTINGS)
        node.add_post_set_parameters_callback(
            lambda parameters: self._configure({p.name for p in parameters}))

    def sample(self, step: int, state) -> None:
        """Note the latest published sample: its step and state (9,)."""
        self._sample = (int(step), [float(q) for q in state[0::3]])

    def _value(self, name: str):
        return self._node.get_parameter(name).value

    def _configure(self, names) -> None:
        if names & DESCRIPTION_SETTINGS:
            self._params = TranselevatorParams.from_flat(
                {name: self._value(name) for name in flat_parameter_names()})
        if 'publish_robot_description' in names:
            self._description_publisher = self._switch(
                self._description_publisher, self._value('publish_robot_description'),
                String, 'robot_description')
            names = names | DESCRIPTION_SETTINGS
        if names & DESCRIPTION_SETTINGS and self._description_publisher is not None:
            self._publish_description()
        if names & {'publish_markers', 'markers_rate'}:
            self._marker_publisher = self._switch(
                self._marker_publisher, self._value('publish_markers'), MarkerArray,
                'markers')
            if self._timer is not None:
                self._node.destroy_timer(self._timer)
                self._timer = None
            if self._marker_publisher is not None:
                self._published_step = None
                self._timer = self._node.create_timer(
                    1.0 / float(self._value('markers_rate')), self._publish_markers,
                    clock=self._steady)

    def _switch(self, publisher, wanted: bool, message_type, topic: str):
        if wanted and publisher is None:
            return self._node.create_publisher(message_type, topic, latched_qos())
        if not wanted and publisher is not None:
            self._node.destroy_publisher(publisher)
            return None
        return publisher

    def _publish_description(self) -> None:
        try:
            text = urdf_text(self._params, list(self._value('joint_names')),
                             [float(v) for v in self._value('voltage_limit')])
        except DescriptionError as exc:
            self._node.get_logger().warning(f'robot_description not published: {exc}')
            return
        self._description_publisher.publish(String(data=text))

    def _publish_markers(self) -> None:
        if self._sample is None or self._sample[0] == self._published_step:
            return
        if not self._node.context.ok():
            return
        step, positions = self._sample
        self._marker_publisher.publish(crane_markers(self._params, positions,
                                                     self._stamp(step)))
        self._published_step = step
