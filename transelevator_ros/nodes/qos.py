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

- Outputs (``*/pot_voltage``, ``pot_voltages``, ``joint_states``) are sensor data, but offered
  RELIABLE: a RELIABLE offer matches both a BEST_EFFORT subscriber (a controller using
  ``qos_profile_sensor_data``, which then gets the newest samples and never stalls the
  simulator) and a RELIABLE one (the validator, which loses nothing).  The depth
  (:data:`OUTPUT_DEPTH`) is the writer's repair window, and the simulator never has more than
  :data:`ACK_WINDOW` samples per topic unacknowledged: past it, it waits until every reliable
  reader acknowledged (``wait_for_all_acked``), so the window never overflows (lossless) and
  the history stays small (bounded memory; :class:`~.sim_outputs.SampleOutputs`).
- Commands (``*/voltage_cmd``, ``voltage_cmd``) are KEEP_LAST with a short queue: only the
  newest command matters, and a flood cannot build up memory or latency in the simulator.
  RELIABLE by default; ``command_reliability: best_effort`` makes the subscriptions
  BEST_EFFORT, which matches best-effort publishers too (reliable ones then may lose).
- Stamped commands (``voltage_cmd_stamped``) are a schedule: every one matters, so they are
  kept with a deep history (a driver sending a whole schedule ahead loses none).
- ``applied_voltages``, the record of the inputs, is RELIABLE with a deep history, and
  TRANSIENT_LOCAL: a reader that asks for it (:func:`late_applied_qos`, the validator's) gets
  the latest :data:`RECORD_DEPTH` records when it joins, the input applied now among them; a
  VOLATILE reader matches too and gets the records from its joining on (DDS: a
  transient-local writer serves volatile readers live only).
- ``/clock`` follows the usual clock QoS (depth 1; a RELIABLE offer matches rclpy's
  BEST_EFFORT time-source subscription).
- The validator's recording subscriptions are RELIABLE with a history deep enough for its
  executor to fall behind by a second at the simulator's highest publish rate.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

ACK_WINDOW = 2000
"""Samples per output topic published before the simulator waits for acknowledgements."""
OUTPUT_DEPTH = 3000
"""Writer history of the outputs: the window and the samples of a catch-up beyond it."""
COMMAND_DEPTH = 10
SCHEDULE_DEPTH = 10000
RECORD_DEPTH = 1000

RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
               'best_effort': ReliabilityPolicy.BEST_EFFORT}


def output_qos() -> QoSProfile:
    """Return the QoS offered by the simulator on its output topics."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=OUTPUT_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def command_qos(reliability: str = 'reliable') -> QoSProfile:
    """Return the QoS of the command topics (simulator subscriptions, command publishers)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=COMMAND_DEPTH,
                      reliability=RELIABILITY[reliability],
                      durability=DurabilityPolicy.VOLATILE)


def schedule_qos(reliability: str = 'reliable') -> QoSProfile:
    """Return the QoS of ``voltage_cmd_stamped`` (a schedule: a deep history)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SCHEDULE_DEPTH,
                      reliability=RELIABILITY[reliability],
                      durability=DurabilityPolicy.VOLATILE)


def applied_qos() -> QoSProfile:
    """Return the QoS of an ``applied_voltages`` reader that wants records from now on."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def applied_offer_qos() -> QoSProfile:
    """Return the QoS the simulator offers on ``applied_voltages``: transient local, deep."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def late_applied_qos() -> QoSProfile:
    """Return the QoS of an ``applied_voltages`` reader that also wants the latest records."""
    return applied_offer_qos()


def clock_qos() -> QoSProfile:
    """Return the /clock QoS: reliable, depth 1 (matches rclpy's best-effort time source)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def lossless_qos() -> QoSProfile:
    """
    Return the QoS of a subscriber that must lose no sample: reliable, KEEP_ALL.

    Its middleware keeps every sample received until the callback takes it.  Fast mode loses
    nothing for
    it: the simulator waits for its acknowledgements beyond :data:`ACK_WINDOW` samples, and
    Fast DDS bounds its history (KEEP_ALL keeps at most 5,000 samples; beyond, it does not
    acknowledge, so the simulator waits for its callback: docs/sim_node.md).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def record_qos() -> QoSProfile:
    """Return the QoS of the validator's recording subscriptions: reliable, deep history."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
