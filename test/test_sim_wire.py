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
Samples serialized in batches are the messages rclpy would have serialized, field for field.

Rows drawn: 1 to 30, so both ways of packing (struct up to SMALL_BATCH rows, numpy beyond) are
exercised.
"""

import array

from geometry_msgs.msg import Vector3Stamped
from hypothesis import given, reject, settings, strategies as st
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from transelevator_ros.nodes.sim_outputs import _float64_run, _vector_run, SampleOutputs
from transelevator_ros.nodes.sim_wire import CdrBatch, NS_PER_S, WireError

FINITE = st.floats(allow_nan=False, allow_infinity=True, width=64)
STAMPS = st.integers(min_value=0, max_value=(2 ** 31 - 1) * NS_PER_S + NS_PER_S - 1)


@settings(deadline=None, max_examples=50)
@given(values=st.lists(st.lists(FINITE, min_size=9, max_size=9), min_size=1, max_size=30),
       stamps=st.data(),
       # names as a ROS string parameter can hold them: UTF-8 text (no lone surrogates)
       names=st.lists(st.text(st.characters(codec='utf-8', exclude_characters='\x00'),
                              min_size=1, max_size=12), min_size=3, max_size=3, unique=True))
def test_joint_states_come_out_as_rclpy_builds_them(values, stamps, names):
    rows = np.array(values)
    ns = stamps.draw(st.lists(STAMPS, min_size=len(rows), max_size=len(rows)))
    try:
        batch = SampleOutputs._joint_batch(names)
    except WireError:   # a name happens to contain a sentinel: never seen; the node falls back
        reject()
    messages = [deserialize_message(b, JointState)
                for b in batch.messages(ns, rows[:, 0:3], rows[:, 3:6], rows[:, 6:9])]
    for message, row, stamp in zip(messages, rows, ns):
        expected = JointState(name=list(names), position=array.array('d', row[0:3]),
                              velocity=array.array('d', row[3:6]),
                              effort=array.array('d', row[6:9]))
        expected.header.stamp.sec, expected.header.stamp.nanosec = divmod(stamp, NS_PER_S)
        assert message == expected


@settings(deadline=None, max_examples=50)
@given(values=st.lists(st.lists(FINITE, min_size=3, max_size=3), min_size=1, max_size=30),
       stamp=STAMPS)
def test_vectors_and_float64s_come_out_as_rclpy_builds_them(values, stamp):
    rows = np.array(values)
    ns = [stamp] * len(rows)
    vectors = CdrBatch(Vector3Stamped(), [_vector_run], [3])
    floats = CdrBatch(Float64(), [_float64_run], [1], '')
    for blob, row in zip(vectors.messages(ns, rows), rows):
        message = deserialize_message(blob, Vector3Stamped)
        assert (message.vector.x, message.vector.y, message.vector.z) == tuple(row)
        stamped = (message.header.stamp.sec, message.header.stamp.nanosec)
        assert stamped == divmod(stamp, NS_PER_S)
    for blob, row in zip(floats.messages(ns, rows[:, :1]), rows):
        assert deserialize_message(blob, Float64).data == row[0]


def test_a_field_that_is_not_one_contiguous_run_is_refused():
    def x_and_z(message, values):
        message.vector.x, message.vector.z = values
    with pytest.raises(WireError, match='run 0 is not contiguous'):
        CdrBatch(Vector3Stamped(), [x_and_z], [2])


def test_the_node_publishes_the_same_messages_serialized_or_not():
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from ros_helpers import ros_context, spin_until

    from transelevator_ros.nodes.qos import lossless_qos

    rng = np.random.default_rng(3)
    states, volts, forces = rng.normal(size=(20, 9)), rng.normal(size=(20, 3)), rng.normal(
        size=(20, 3))
    steps = list(range(5, 205, 10))
    with ros_context() as context:
        nodes = {ns: Node('wire', namespace=ns, context=context) for ns in ('/a', '/b')}
        outputs = {ns: SampleOutputs(node, 1000.0, ['p', 'q', 'r'], False, True)
                   for ns, node in nodes.items()}
        outputs['/b']._wire = None  # the message path
        got = {(ns, topic): [] for ns in nodes for topic in ('joint_states', 'pot_voltages',
                                                             'z/pot_voltage')}
        listener = Node('listener', context=context)
        for (ns, topic), messages in got.items():
            kinds = {'joint_states': JointState, 'pot_voltages': Vector3Stamped}
            kind = kinds.get(topic, Float64)
            listener.create_subscription(kind, f'{ns}/{topic}', messages.append,
                                         lossless_qos())
        executor = SingleThreadedExecutor(context=context)
        for node in [listener, *nodes.values()]:
            executor.add_node(node)
        assert spin_until(executor, lambda: all(
            nodes['/a'].count_subscribers(f'{ns}/{topic}') for ns, topic in got), 30.0)
        for output in outputs.values():
            output.publish(steps, states, volts, forces)
        assert spin_until(executor, lambda: all(len(m) == 20 for m in got.values()), 30.0)
        for topic in ('joint_states', 'pot_voltages', 'z/pot_voltage'):
            assert got[('/a', topic)] == got[('/b', topic)]
        assert got[('/a', 'pot_voltages')][3].vector.y == volts[3, 2], 'y is Y3'
        executor.shutdown()
