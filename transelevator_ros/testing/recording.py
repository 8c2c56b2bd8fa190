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
What a test reads from the crane: samples as plain tuples, stamped in simulated time.

Values are in the crane's axis order x, z, y (U1 U2 U3, Y1 Y2 Y3), floats exactly as received,
so two recordings compare bit for bit with ``==``.  Reads messages by duck typing: no rclpy.
"""

from typing import NamedTuple, Optional, Sequence, Tuple

NS_PER_S = 1_000_000_000

Triple = Tuple[float, float, float]


class JointSample(NamedTuple):
    """One ``joint_states`` sample: stamp (int ns of simulated time) and the true state."""

    stamp: int
    position: Triple
    """m, x z y."""
    velocity: Triple
    """m/s, x z y."""
    effort: Triple
    """N (km i), x z y."""
    names: Tuple[str, ...] = ()

    @property
    def t(self) -> float:
        """Return the simulated time of the sample (s)."""
        return self.stamp / NS_PER_S


class VectorSample(NamedTuple):
    """A stamped x z y vector: ``pot_voltages`` (Y1 Y2 Y3) or ``applied_voltages`` (U1 U2 U3)."""

    stamp: int
    values: Triple

    @property
    def t(self) -> float:
        """Return the simulated time of the sample (s)."""
        return self.stamp / NS_PER_S


def stamp_ns(message) -> int:
    """Return a message's ``header.stamp`` (or a ``Time``) in integer nanoseconds."""
    stamp = getattr(getattr(message, 'header', None), 'stamp', message)
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def joint_sample(message) -> JointSample:
    """Return a JointState message as a :class:`JointSample`."""
    return JointSample(stamp_ns(message), tuple(message.position), tuple(message.velocity),
                       tuple(message.effort), tuple(message.name))


def vector_sample(message) -> VectorSample:
    """Return a Vector3Stamped (vector.x = axis x, .z = axis z, .y = axis y) as x z y values."""
    vector = message.vector
    return VectorSample(stamp_ns(message), (vector.x, vector.z, vector.y))


def between(samples: Sequence, since: Optional[float] = None,
            until: Optional[float] = None) -> list:
    """Return the samples stamped in [since, until] (s of simulated time; None: no bound)."""
    low = None if since is None else round(since * NS_PER_S)
    high = None if until is None else round(until * NS_PER_S)
    return [s for s in samples if (low is None or s.stamp >= low)
            and (high is None or s.stamp <= high)]


def seconds_to_ns(t: float) -> int:
    """Return ``t`` seconds as integer nanoseconds (rounded)."""
    return int(round(float(t) * NS_PER_S))
