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
The simulator's output topics: samples stamped with simulated time, and the applied inputs.

Samples are published in batches (the samples due at one tick; 1 in paced mode at the usual
rates, up to :data:`~transelevator_ros.nodes.sim_node.BATCH` in fast mode and lockstep):
first ``/clock`` at the time of the batch's last sample (when enabled; so a node on simulated
time never receives a sample from its future), then per output sample (a physics step on the
publish grid), in this order: ``{x,z,y}/pot_voltage`` (std_msgs/Float64, when enabled),
``pot_voltages`` (geometry_msgs/Vector3Stamped: x = Y1, y = Y3, z = Y2, the crane's own x/y/z
axes), ``joint_states`` (sensor_msgs/JointState, the true state).  Every stamp is the
simulated time of the sample, ``step / physics_rate``.  ``applied_voltages``
(Vector3Stamped, same axis mapping: x = U1, y = U3, z = U2) is published at every change of
the applied input.  The samples go out as bytes serialized in batches (:mod:`.sim_wire`):
the same messages, about four times cheaper to publish.

Flow control (:meth:`SampleOutputs.room`): the stamped outputs have at most
:data:`~.qos.ACK_WINDOW` samples per topic not known to be acknowledged; past it the
simulator publishes nothing more (and computes nothing more) until ``wait_for_all_acked``
says every reliable reader has them all, polled every :data:`ACK_POLL` s.  A reader's
middleware that is full does not acknowledge, so a slow lossless reader slows the simulator
to its pace instead of the writer's history growing; one that stops entirely (SIGSTOP) stops
the simulator until DDS drops it (its lease; the wait is on /diagnostics).
"""

import array
import time
from typing import Callable, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Vector3Stamped
import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from .qos import ACK_WINDOW, applied_offer_qos, clock_qos, output_qos
from .sim_wire import CdrBatch, WireError
from ..core.params import AXES

NS_PER_S = 1_000_000_000
ACK_POLL = 0.002
"""s between two asks whether every reader acknowledged, while the window is full."""
NOW = Duration(nanoseconds=0)


def time_msg(nanoseconds: int) -> TimeMsg:
    """Return a builtin_interfaces/Time of ``nanoseconds``."""
    sec, nanosec = divmod(int(nanoseconds), NS_PER_S)
    return TimeMsg(sec=sec, nanosec=nanosec)


def vector_msg(stamp: TimeMsg, values: Sequence[float]) -> Vector3Stamped:
    """Return a Vector3Stamped of per-axis values in state order (x, z, y)."""
    message = Vector3Stamped()
    message.header.stamp = stamp
    message.vector.x, message.vector.z, message.vector.y = (float(v) for v in values)
    return message


def vector_values(message: Vector3Stamped) -> Tuple[float, float, float]:
    """Per-axis values (x, z, y) of a Vector3Stamped (the inverse of :func:`vector_msg`)."""
    return (message.vector.x, message.vector.z, message.vector.y)


def _vector_run(message: Vector3Stamped, values: Sequence[float]) -> None:
    message.vector.x, message.vector.y, message.vector.z = values


def _float64_run(message: Float64, values: Sequence[float]) -> None:
    message.data = values[0]


def _joint_run(field: str) -> Callable:
    def setter(message: JointState, values: Sequence[float]) -> None:
        setattr(message, field, array.array('d', values))
    return setter


class SampleOutputs:
    """
    The publishers of one crane's output samples.

    Samples are published as serialized bytes made in batches (:mod:`.sim_wire`), or as
    messages if the middleware's serialization is not the CDR expected (never seen: a
    warning says so).

    :param node: the node that owns the publishers (relative names)
    :param physics_rate: Hz, for the stamps
    :param joint_names: the JointState names (x z y)
    :param publish_clock: also publish ``/clock``
    :param axis_topics: also publish the per-axis Float64 ``pot_voltage`` topics
    """

    def __init__(self, node: Node, physics_rate: float, joint_names: Sequence[str],
                 publish_clock: bool, axis_topics: bool):
        self._ns_per_step = NS_PER_S / float(physics_rate)
        qos = output_qos()
        self._pot_publishers = ([node.create_publisher(Float64, f'{axis}/pot_voltage', qos)
                                 for axis in AXES] if axis_topics else [])
        self._pots_publisher = node.create_publisher(Vector3Stamped, 'pot_voltages', qos)
        self._joint_publisher = node.create_publisher(JointState, 'joint_states', qos)
        self._applied_publisher = node.create_publisher(Vector3Stamped, 'applied_voltages',
                                                        applied_offer_qos())
        self._clock_publisher = (node.create_publisher(ClockMsg, '/clock', clock_qos())
                                 if publish_clock else None)
        self.clock_published = self._clock_publisher is not None
        self._pot_messages = [Float64() for _ in self._pot_publishers]
        self._pots = Vector3Stamped()
        self._joint = JointState()
        self._joint.name = list(joint_names)
        self._clock = ClockMsg()
        self.samples = 0
        self._unconfirmed = 0
        self._next_poll = 0.0
        self.waiting_since: Optional[float] = None
        """Monotonic time since which the window is full and not acknowledged (or None)."""
        self.waits = 0
        """How many times the simulator waited for its readers' acknowledgements."""
        self.last_wait = 0.0
        """s the latest finished wait lasted."""
        try:
            self._wire = (CdrBatch(Float64(), [_float64_run], [1], ''),
                          CdrBatch(Vector3Stamped(), [_vector_run], [3]))
            self._joint_wire = self._joint_batch(joint_names)
        except WireError as exc:
            node.get_logger().warning(f'publishing messages, not serialized samples: {exc}')
            self._wire = self._joint_wire = None

    @staticmethod
    def _joint_batch(names: Sequence[str]) -> CdrBatch:
        return CdrBatch(JointState(name=list(names)),
                        [_joint_run(f) for f in ('position', 'velocity', 'effort')], [3, 3, 3])

    def set_joint_names(self, names: Sequence[str]) -> None:
        """Use ``names`` in the JointState messages from now on."""
        self._joint.name = list(names)
        if self._wire is not None:
            self._joint_wire = self._joint_batch(names)

    def stamp(self, step: int) -> TimeMsg:
        """Return the simulated time of ``step`` as a message."""
        return time_msg(round(step * self._ns_per_step))

    def room(self) -> int:
        """
        Return how many samples may be published now without overrunning the window.

        0 while :data:`~.qos.ACK_WINDOW` samples per topic are not known to be acknowledged
        by every reliable reader.  From a quarter of the window on, whether they are is asked
        at most every :data:`ACK_POLL` s, so that a steady publisher (paced mode) finds a
        moment where all is acknowledged and never has to wait.
        """
        if self._unconfirmed < ACK_WINDOW // 4:
            return ACK_WINDOW - self._unconfirmed
        now = time.monotonic()  # from a quarter of the window on: ask (paced mode resets here)
        if now < self._next_poll:
            return max(0, ACK_WINDOW - self._unconfirmed)
        self._next_poll = now + ACK_POLL
        publishers = self._pot_publishers + [self._pots_publisher, self._joint_publisher]
        if all(publisher.wait_for_all_acked(NOW) for publisher in publishers):
            if self.waiting_since is not None:
                self.last_wait = now - self.waiting_since
            self._unconfirmed = 0
            self.waiting_since = None
            return ACK_WINDOW
        if self._unconfirmed < ACK_WINDOW:
            return ACK_WINDOW - self._unconfirmed
        if self.waiting_since is None:
            self.waiting_since = now
            self.waits += 1
        return 0

    def publish(self, steps: Sequence[int], states: np.ndarray, volts: np.ndarray,
                forces: np.ndarray) -> None:
        """Publish the samples of ``steps``: states (n, 9), pot volts (n, 3), forces (n, 3)."""
        if not len(steps):
            return
        if self._clock_publisher is not None:
            self._clock.clock = self.stamp(steps[-1])
            self._clock_publisher.publish(self._clock)
        if self._wire is None:
            self._publish_messages(steps, states, volts, forces)
        else:
            self._publish_serialized(steps, states, volts, forces)
        self.samples += len(steps)
        self._unconfirmed += len(steps)

    def _publish_serialized(self, steps, states, volts, forces) -> None:
        ns = [round(step * self._ns_per_step) for step in steps]
        float_wire, vector_wire = self._wire
        axes = [float_wire.messages(ns, volts[:, k:k + 1])
                for k in range(len(self._pot_publishers))]
        pots = vector_wire.messages(ns, volts[:, (0, 2, 1)])
        joints = self._joint_wire.messages(ns, states[:, 0::3], states[:, 1::3], forces)
        publishers = self._pot_publishers
        pots_publisher, joint_publisher = self._pots_publisher, self._joint_publisher
        for i, (pot, joint) in enumerate(zip(pots, joints)):
            for publisher, axis in zip(publishers, axes):
                publisher.publish(axis[i])
            pots_publisher.publish(pot)
            joint_publisher.publish(joint)

    def _publish_messages(self, steps, states, volts, forces) -> None:
        rows = zip(steps, volts.tolist(), states[:, 0::3].tolist(), states[:, 1::3].tolist(),
                   forces.tolist())
        pots, joint = self._pots, self._joint
        axis_pots = list(zip(self._pot_messages, self._pot_publishers))
        for step, pot, position, velocity, effort in rows:
            stamp = self.stamp(step)
            for (message, publisher), value in zip(axis_pots, pot):
                message.data = value
                publisher.publish(message)
            pots.header.stamp = stamp
            pots.vector.x, pots.vector.z, pots.vector.y = pot
            self._pots_publisher.publish(pots)
            joint.header.stamp = stamp
            joint.position = array.array('d', position)
            joint.velocity = array.array('d', velocity)
            joint.effort = array.array('d', effort)
            self._joint_publisher.publish(joint)

    def publish_applied(self, changes: Sequence[Tuple[int, Sequence[float]]]) -> None:
        """Publish each change of the applied input: (step, (U1, U2, U3))."""
        for step, values in changes:
            self._applied_publisher.publish(vector_msg(self.stamp(step), values))
