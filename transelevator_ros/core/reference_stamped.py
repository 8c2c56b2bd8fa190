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

"""A reference from a bag of stamped topics (sim_node's, the validator's), from its reset on."""

from typing import Dict, Sequence, Tuple

import numpy as np

from .metrics import make_signal, Signal
from .recording_io import read_bag

STAMPED_TOPICS = ('applied_voltages', 'pot_voltages')
"""U and Y as sim_node publishes them: Vector3Stamped on simulated-time stamps."""
VECTOR = 'geometry_msgs/msg/Vector3Stamped'


def has_stamped_topics(topics: Dict[str, str]) -> bool:
    """Whether a bag's {topic: type} holds one ``applied_voltages`` and one ``pot_voltages``."""
    def matches(name):
        return [t for t, kind in topics.items()
                if kind == VECTOR and (t == '/' + name or t.endswith('/' + name))]
    return all(len(matches(name)) == 1 for name in STAMPED_TOPICS)


def stamped_signals(path, input_names: Sequence[str], output_names: Sequence[str]
                    ) -> Tuple[Tuple[Signal, ...], Tuple[Signal, ...]]:
    """
    Return (U1..U3 at their changes, Y1..Y3 at their samples), ns from the bag's last reset.

    The inputs end with the last one held at the last output sample, so that both span the
    recording (a time-series reference ends the scored window at its end).

    The recording is read as ``transelevator identify`` reads it
    (:func:`~transelevator_ros.core.recording_io.read_bag`): header stamps, from the last
    reset (a repeated ``pot_voltages`` stamp) or the first input on, on the step grid that
    holds every stamp.

    :raises RecordingError: one line (no messages, stamps going back, too short)
    """
    recording = read_bag(path)
    step = int(round(recording.dt * 1e9))
    u = recording.u
    change = np.flatnonzero(np.concatenate(([True], np.any(u[1:] != u[:-1], axis=1))))
    change = np.append(change, recording.steps - 1)   # the last input, held to the end
    u_stamps = change.astype(np.int64) * step
    u_stamps[-1] = recording.steps * step
    y_stamps = recording.obs_index.astype(np.int64) * step
    inputs = tuple(make_signal(name, u_stamps, u[change, k])
                   for k, name in enumerate(input_names))
    outputs = tuple(make_signal(name, y_stamps, recording.y[:, k])
                    for k, name in enumerate(output_names))
    return inputs, outputs
