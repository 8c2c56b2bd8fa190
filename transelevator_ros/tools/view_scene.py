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
What ``transelevator view`` shows: crane messages turned into Rerun entities (no rclpy).

One :class:`CraneScene` per Rerun recording stream.  It takes messages by their ROS type
name and duck-typed fields, so an rclpy message (live) and a rosbags one (replay) are the
same to it; every entity is logged on the timeline :data:`TIMELINE`, the message's header
stamp (simulated time, exact in ns).  Entities:

- ``world/<crane>``: the crane in 3D, from :mod:`transelevator_ros.core.description` (the
  boxes the URDF and the markers come from): ``rail`` and ``rack`` fixed, and the links
  ``carriage_link``, ``carriage_link/lift_link``, ``carriage_link/lift_link/fork_link``,
  each a Transform3D (its joint's origin plus position along its axis, from
  ``joint_states``) with its boxes under ``parts``.  ``<crane>`` is the namespace of the
  ``joint_states`` topic (``crane`` for the root namespace); a fleet's cranes stand side by
  side, :data:`FLEET_PITCH` apart along y, in the order they were first seen.
- ``signals/<topic leaf>/<namespace>``: every ``geometry_msgs/Vector3Stamped`` topic, as
  three series in the package's axis order (x = travel, z = lift, y = fork):
  ``pot_voltages`` Y1..Y3 (V), ``applied_voltages`` U1..U3 (V), any other (a monitor's
  residuals, say) its x, z and y; and ``signals/joint_states/{position,velocity,effort}/
  <namespace>`` of every ``sensor_msgs/JointState`` (m, m/s, N).
- ``diagnostics/<status name>``: every ``diagnostic_msgs/DiagnosticStatus`` of every
  DiagnosticArray topic, as a TextLog (level, message, key = value pairs), and each value
  that reads as a finite number as a series under it.

Other message types are not shown (:meth:`CraneScene.take` says so by returning False).
"""

import math
from typing import Dict, Iterable, Sequence, Tuple

import numpy as np

from ..core.description import (AXIS_VECTORS, BASE_LINK, Box, JOINT_NAMES, JOINT_ORIGINS,
                                link_boxes, LINKS, rack_boxes, RACK_DEPTH, RACK_GAP)
from ..core.params import TranselevatorParams

TIMELINE = 'sim_time'
"""The Rerun timeline: the header stamps (simulated time)."""

ROOT_CRANE = 'crane'
"""The crane's name in entity paths when its topics are in the root namespace."""

FLEET_PITCH = 2 * (RACK_GAP + RACK_DEPTH) + 0.2
"""m along y between the cranes of a fleet (each with its rack, and an aisle between)."""

VECTOR_FIELDS = ('x', 'z', 'y')
"""A Vector3Stamped's fields in axis order: travel, lift, fork."""

CHANNEL_NAMES = {'pot_voltages': ('Y1', 'Y2', 'Y3'),
                 'applied_voltages': ('U1', 'U2', 'U3')}
"""Series names of the sim_node's vectors; any other vector is named by its fields."""

HELD = frozenset({'applied_voltages'})
"""Vectors published at changes only: drawn as held steps (the validator's zero-order hold)."""

JOINT_FIELDS = (('position', 'm'), ('velocity', 'm/s'), ('effort', 'N'))

LEVELS = {0: 'INFO', 1: 'WARN', 2: 'ERROR', 3: 'DEBUG'}
"""DiagnosticStatus level to a Rerun TextLog level (3, STALE, shown as DEBUG)."""

SHOWN_TYPES = ('sensor_msgs/msg/JointState', 'geometry_msgs/msg/Vector3Stamped',
               'diagnostic_msgs/msg/DiagnosticArray')
"""The ROS message types the view shows."""

EYE, LOOK_AT = (-0.05, -0.6, 0.42), (0.25, 0.12, 0.17)
"""m: the 3D view's first camera, from the aisle in front of the (first) crane and its rack."""

MAX_DIAGNOSTIC_SERIES = 32
"""Numeric values of one status shown as series (the rest only in its text)."""


def stamp_ns(stamp) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def split_topic(topic: str) -> Tuple[str, str]:
    """Return (namespace without slashes at the ends, leaf) of a topic name."""
    parts = [p for p in topic.split('/') if p]
    return '/'.join(parts[:-1]), (parts[-1] if parts else '')


def entity(*parts: str) -> str:
    """Return an entity path of ``parts`` (each may hold '/' as a path; others escaped)."""
    import rerun as rr
    out = []
    for part in parts:
        out += [rr.escape_entity_path_part(p) for p in part.split('/') if p]
    return '/'.join(out)


def crane_name(namespace: str) -> str:
    """Return the crane's name in entity paths for a namespace ('' is the root)."""
    return namespace or ROOT_CRANE


def link_paths() -> Dict[str, str]:
    """Return each link's entity path below ``world/<crane>`` (nested: parent/child)."""
    paths, parent = {}, ''
    for link in LINKS:
        parent = f'{parent}/{link}' if parent else link
        paths[link] = parent
    return paths


def link_translation(k: int, position: float) -> Tuple[float, float, float]:
    """Return joint ``k``'s child link origin in its parent's frame at ``position`` (m)."""
    return tuple(float(o + a * position) for o, a in zip(JOINT_ORIGINS[k], AXIS_VECTORS[k]))


def _boxes(rr, boxes: Sequence[Box]):
    return rr.Boxes3D(centers=[b.centre for b in boxes], sizes=[b.size for b in boxes],
                      colors=[[round(255 * c) for c in b.colour] for b in boxes],
                      labels=[b.part for b in boxes], fill_mode='solid')


def _number(text: str):
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


class CraneScene:
    """
    The view's entities in one Rerun recording stream (see the module docstring).

    :param stream: a ``rerun.RecordingStream``
    :param params: the machine whose description is drawn (Table 1 by default): the same
        parameters the simulator runs with
    :param joint_names: the simulator's ``joint_names`` (x z y)
    """

    def __init__(self, stream, params: TranselevatorParams = None,
                 joint_names: Sequence[str] = JOINT_NAMES):
        import rerun as rr
        self._rr = rr
        self.stream = stream
        stream.set_log_time_enabled(False)   # one timeline: the stamps
        stream.set_log_tick_enabled(False)
        self.params = TranselevatorParams() if params is None else params
        self.joint_names = tuple(joint_names)
        self.cranes: Dict[str, int] = {}
        """Crane name: its place in the fleet (order of first sight)."""
        self._named = set()
        self.counts: Dict[str, int] = {}
        """Messages shown, per topic."""
        self.latest: Dict[str, int] = {}
        """The newest stamp shown, per topic (ns)."""

    # --- the 3D crane -------------------------------------------------------------------
    def crane(self, namespace: str) -> str:
        """Return the crane's root entity, drawing its fixed parts when first seen."""
        name = crane_name(namespace)
        root = entity('world', name)
        if name in self.cranes:
            return root
        rr, log = self._rr, self.stream.log
        if not self.cranes:
            log('world', rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)   # REP 103
        self.cranes[name] = len(self.cranes)
        log(root, rr.Transform3D(translation=(0.0, FLEET_PITCH * self.cranes[name], 0.0)),
            static=True)
        boxes = link_boxes(self.params)
        log(f'{root}/rail', _boxes(rr, [b for b in boxes if b.link == BASE_LINK]),
            static=True)
        log(f'{root}/rack', _boxes(rr, rack_boxes(self.params)), static=True)
        for link, path in link_paths().items():
            log(f'{root}/{path}/parts', _boxes(rr, [b for b in boxes if b.link == link]),
                static=True)
        return root

    def _time(self, stamp: int) -> None:
        self.stream.set_time(TIMELINE, duration=np.timedelta64(int(stamp), 'ns'))

    def _series(self, path: str, names: Sequence[str], values: Sequence[float],
                held: bool = False) -> None:
        rr = self._rr
        if path not in self._named:
            self.stream.log(path, rr.SeriesLines(
                names=list(names), interpolation_mode='StepAfter' if held else 'Linear'),
                static=True)
            self._named.add(path)
        self.stream.log(path, rr.Scalars([float(v) for v in values]))

    # --- messages ---------------------------------------------------------------------
    def joint_state(self, topic: str, stamp: int, names: Sequence[str], fields) -> None:
        """
        Show a JointState: series of each field, and the crane's links if it is one.

        :param fields: {'position': values, 'velocity': ..., 'effort': ...} (any may be
            empty), in the order of ``names``
        """
        namespace, _ = split_topic(topic)
        self._time(stamp)
        names = list(names)
        for field, _unit in JOINT_FIELDS:
            values = list(fields.get(field, ()))
            if values and len(values) == len(names):
                self._series(entity('signals', 'joint_states', field, crane_name(namespace)),
                             names, values)
        positions = list(fields.get('position', ()))
        if len(positions) != len(names) or not set(self.joint_names) <= set(names):
            return
        root = self.crane(namespace)
        rr = self._rr
        for k, path in enumerate(link_paths().values()):
            q = positions[names.index(self.joint_names[k])]
            self.stream.log(f'{root}/{path}', rr.Transform3D(
                translation=link_translation(k, float(q))))

    def vector(self, topic: str, stamp: int, vector) -> None:
        """Show the vector of a Vector3Stamped (its x, y, z fields) as three series."""
        namespace, leaf = split_topic(topic)
        self._time(stamp)
        names = CHANNEL_NAMES.get(leaf, VECTOR_FIELDS)
        self._series(entity('signals', leaf, crane_name(namespace)), names,
                     [getattr(vector, f) for f in VECTOR_FIELDS], held=leaf in HELD)

    def diagnostics(self, stamp: int, statuses: Iterable) -> None:
        """Show DiagnosticStatus entries (name, level, message, values of key and value)."""
        rr = self._rr
        self._time(stamp)
        for status in statuses:
            level = status.level
            level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
            pairs = [(v.key, v.value) for v in status.values]
            path = entity('diagnostics', status.name or 'unnamed')
            text = f'{LEVELS.get(level, level)}: {status.message}'
            if pairs:
                text += ' | ' + ', '.join(f'{k} = {v}' for k, v in pairs)
            self.stream.log(path, rr.TextLog(text, level=LEVELS.get(level, 'INFO')))
            numeric = [(k, _number(v)) for k, v in pairs]
            for key, value in [kv for kv in numeric if kv[1] is not None][
                    :MAX_DIAGNOSTIC_SERIES]:
                self.stream.log(f'{path}/{entity(key.replace("/", " "))}',
                                rr.Scalars(value))

    def take(self, topic: str, msgtype: str, message) -> bool:
        """Show one message of ``msgtype`` (a ROS type name); return False if not shown."""
        if msgtype not in SHOWN_TYPES:
            return False
        stamp = stamp_ns(message.header.stamp)
        if msgtype == 'sensor_msgs/msg/JointState':
            self.joint_state(topic, stamp, message.name,
                             {f: getattr(message, f) for f, _ in JOINT_FIELDS})
        elif msgtype == 'geometry_msgs/msg/Vector3Stamped':
            self.vector(topic, stamp, message.vector)
        else:
            self.diagnostics(stamp, message.status)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.latest[topic] = max(stamp, self.latest.get(topic, stamp))
        return True


def blueprint():
    """Return the viewer's layout: the cranes in 3D beside Y, U, joints and diagnostics."""
    import rerun.blueprint as rrb
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                origin='world', name='cranes (3D)',
                eye_controls=rrb.EyeControls3D(position=EYE, look_target=LOOK_AT,
                                               eye_up=(0.0, 0.0, 1.0))),
            rrb.Vertical(
                rrb.TimeSeriesView(origin='signals/pot_voltages',
                                   name='Y: potentiometer voltages (V)'),
                rrb.TimeSeriesView(origin='signals/applied_voltages',
                                   name='U: applied voltages (V)'),
                rrb.Tabs(
                    rrb.TimeSeriesView(origin='signals/joint_states/position',
                                       name='joint positions (m)'),
                    rrb.TimeSeriesView(origin='signals/joint_states/velocity',
                                       name='joint velocities (m/s)'),
                    rrb.TimeSeriesView(origin='signals/joint_states/effort',
                                       name='joint efforts (N)'),
                    rrb.TimeSeriesView(origin='signals', name='every stamped signal'),
                    rrb.TimeSeriesView(origin='diagnostics', name='diagnostic values'),
                ),
                rrb.TextLogView(origin='diagnostics', name='/diagnostics'),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, play_state='following', state='collapsed'),
        collapse_panels=True,
    )
