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
Serialised (CDR) messages as the validator receives them, decoded with rosbags (no rclpy).

The node subscribes raw (the bytes go to the bag unchanged) and decodes with rosbags' type
store, which handles both encapsulations (little and big endian) and is about four times
faster per message than deserialising into rclpy message objects (bench: 6 vs 23 us for a
std_msgs/Float64 on this machine under load).
"""

from typing import Tuple

import numpy as np
from rosbags.typesys import get_typestore, Stores

FLOAT64 = 'std_msgs/msg/Float64'
JOINT_STATE = 'sensor_msgs/msg/JointState'
NS_PER_S = 1_000_000_000


class Decoder:
    """Decode the validator's message types from CDR bytes."""

    def __init__(self):
        self._deserialize = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr

    def float64(self, raw) -> float:
        """Return the ``data`` of a std_msgs/msg/Float64."""
        return float(self._deserialize(raw, FLOAT64).data)

    def joint_state(self, raw) -> Tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """Return (stamp in ns, position, velocity, effort) of a sensor_msgs/msg/JointState."""
        message = self._deserialize(raw, JOINT_STATE)
        stamp = message.header.stamp.sec * NS_PER_S + message.header.stamp.nanosec
        return stamp, message.position, message.velocity, message.effort
