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
The sim_node's topics of an offline run as a rosbag2 bag (MCAP storage), CDR built in numpy.

Topics, as the sim_node publishes them under a node without namespace, one message per step
stamped with the simulated time: ``/x/pot_voltage``, ``/z/pot_voltage``, ``/y/pot_voltage``
(std_msgs/Float64, Y1..Y3), ``/pot_voltages`` (geometry_msgs/Vector3Stamped: x = Y1,
y = Y3, z = Y2), ``/joint_states`` (sensor_msgs/JointState: x_travel z_lift y_fork,
position m, velocity m/s, effort km*i N) and ``/applied_voltages`` (Vector3Stamped: x = U1,
y = U3, z = U2) at the start and at every change of the input.

Every message of one type has the same CDR layout here (fixed names, empty frame_id), so
one message is serialised by the rosbags typestore and its variable fields are found in it
by their values; the bytes of all messages are then one numpy array, written by rosbags.
"""

from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np

JOINT_NAMES = ('x_travel', 'z_lift', 'y_fork')
MARK = 1.0e10
"""Marker values MARK + k for locating fields in a template message."""


def _stamp(typestore, seconds: int = 0x1234567, nanoseconds: int = 0x7654321):
    time = typestore.types['builtin_interfaces/msg/Time']
    return time(sec=seconds, nanosec=nanoseconds)


def _header(typestore):
    return typestore.types['std_msgs/msg/Header'](stamp=_stamp(typestore), frame_id='')


def _offset(raw: bytes, value, dtype) -> int:
    found = raw.find(np.array([value], dtype=dtype).tobytes())
    if found < 0 or raw.find(np.array([value], dtype=dtype).tobytes(), found + 1) >= 0:
        raise RuntimeError(f'cannot locate {value!r} in a template message')
    return found


class Layout:
    """A CDR template of one message type and the byte offsets of its variable fields."""

    def __init__(self, typestore, msgtype: str, message, doubles: int, stamped: bool):
        self.msgtype = msgtype
        self.template = bytes(typestore.serialize_cdr(message, msgtype))
        self.doubles = [_offset(self.template, MARK + k, '<f8') for k in range(doubles)]
        self.stamp = None
        if stamped:
            self.stamp = (_offset(self.template, 0x1234567, '<i4'),
                          _offset(self.template, 0x7654321, '<u4'))

    def serialise(self, stamps: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Return the CDR bytes of n messages (n, size) from stamps (n,) ns, values (n, k)."""
        n = values.shape[0]
        out = np.tile(np.frombuffer(self.template, dtype=np.uint8), (n, 1))
        for k, offset in enumerate(self.doubles):
            out[:, offset:offset + 8] = np.ascontiguousarray(
                values[:, k], dtype='<f8').view(np.uint8).reshape(n, 8)
        if self.stamp is not None:
            seconds, nanoseconds = np.divmod(stamps, 1_000_000_000)
            for offset, part, dtype in ((self.stamp[0], seconds, '<i4'),
                                        (self.stamp[1], nanoseconds, '<u4')):
                out[:, offset:offset + 4] = part.astype(dtype).view(np.uint8).reshape(n, 4)
        return out


def layouts(typestore) -> Dict[str, Layout]:
    """Return the layouts of Float64, Vector3Stamped and JointState (keyed by short name)."""
    types = typestore.types
    float64 = types['std_msgs/msg/Float64'](data=MARK)
    vector = types['geometry_msgs/msg/Vector3Stamped'](
        header=_header(typestore),
        vector=types['geometry_msgs/msg/Vector3'](x=MARK, y=MARK + 1, z=MARK + 2))
    marks = np.arange(9) + MARK
    joints = types['sensor_msgs/msg/JointState'](
        header=_header(typestore), name=list(JOINT_NAMES), position=marks[0:3],
        velocity=marks[3:6], effort=marks[6:9])
    return {
        'float64': Layout(typestore, 'std_msgs/msg/Float64', float64, 1, False),
        'vector': Layout(typestore, 'geometry_msgs/msg/Vector3Stamped', vector, 3, True),
        'joints': Layout(typestore, 'sensor_msgs/msg/JointState', joints, 9, True),
    }


def topics(result, model) -> List[Tuple[str, str, np.ndarray, np.ndarray]]:
    """Return (topic, layout, stamps ns, values) of every topic of ``result``."""
    stamps = np.rint(result.times * 1e9).astype(np.int64)
    y, x = result.outputs, result.states
    effort = model.motor_force(x)
    joints = np.column_stack((x[:, 0::3], x[:, 1::3], effort))
    inputs = result.inputs
    changes = np.concatenate(([0], np.flatnonzero(np.any(inputs[1:] != inputs[:-1], axis=1))
                              + 1))
    return [
        ('/x/pot_voltage', 'float64', stamps, y[:, 0:1]),
        ('/z/pot_voltage', 'float64', stamps, y[:, 1:2]),
        ('/y/pot_voltage', 'float64', stamps, y[:, 2:3]),
        ('/pot_voltages', 'vector', stamps, y[:, [0, 2, 1]]),
        ('/joint_states', 'joints', stamps, joints),
        ('/applied_voltages', 'vector', stamps[changes], inputs[changes][:, [0, 2, 1]]),
    ]


def write_bag(path: Path, result, model) -> None:
    """Write the topics of ``result`` as a new rosbag2 bag (MCAP storage) at ``path``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    shapes = layouts(typestore)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        every_step, applied = [], None
        for topic, kind, stamps, values in topics(result, model):
            layout = shapes[kind]
            connection = writer.add_connection(topic, layout.msgtype, typestore=typestore)
            raw = layout.serialise(stamps, values)
            stream = (connection, raw.tobytes(), raw.shape[1], stamps.tolist())
            if topic == '/applied_voltages':
                applied = stream
            else:
                every_step.append(stream)
        write = writer.write
        changes = iter(enumerate(applied[3]))
        next_change = next(changes, None)
        for j, stamp in enumerate(every_step[0][3]):
            # in time order as a recorder would: the input applied from this step first
            while next_change is not None and next_change[1] <= stamp:
                k = next_change[0]
                write(applied[0], next_change[1], applied[1][k * applied[2]:(k + 1) * applied[2]])
                next_change = next(changes, None)
            for connection, blob, size, _ in every_step:
                write(connection, stamp, blob[j * size:(j + 1) * size])
