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
QoS profiles of the transelevator topics, in one place (node side: imports rclpy).

- Outputs (``*/pot_voltage``, ``joint_states``) are sensor data, but offered RELIABLE with a
  deep history: a RELIABLE offer matches both a BEST_EFFORT subscriber (a controller using
  ``qos_profile_sensor_data``, which then gets the newest samples and never stalls the
  simulator) and a RELIABLE one (the validator, which loses nothing).
- Commands (``*/voltage_cmd``) are RELIABLE, KEEP_LAST with a short queue: only the newest
  command matters, and a flood cannot build up memory or latency in the simulator.
- The validator's recording subscriptions are RELIABLE with a history deep enough for its
  executor to fall behind by a second at the simulator's highest publish rate.
"""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

OUTPUT_DEPTH = 100
COMMAND_DEPTH = 10
RECORD_DEPTH = 1000


def output_qos() -> QoSProfile:
    """Return the QoS offered by the simulator on its output topics."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=OUTPUT_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def command_qos() -> QoSProfile:
    """Return the QoS of the command topics (simulator subscriptions, command publishers)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=COMMAND_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def record_qos() -> QoSProfile:
    """Return the QoS of the validator's recording subscriptions: reliable, deep history."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
