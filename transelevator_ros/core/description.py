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
The crane's robot description: URDF text and box geometry from the parameters (no rclpy).

One source for ``urdf/transelevator.urdf`` (the shipped file is this module's output for the
defaults; ``python -m transelevator_ros.core.description > urdf/transelevator.urdf``
regenerates it), the ``robot_description`` sim_node publishes and its markers.

Frames (REP 103): ``base_link`` is the rail, fixed; x along the aisle, z up, y into the
rack.  Joints, all prismatic, named as sim_node's JointState: ``x_travel`` (base_link ->
carriage_link, the mast carriage), ``z_lift`` (carriage_link -> lift_link), ``y_fork``
(lift_link -> fork_link).  Limits:

- position ``[0, qmax]``, the travel of each axis (Table 1: 0.45, 0.29, 0.23 m);
- effort: the stall force at the voltage limit, ``km U_lim / R`` (eq. 23 with the current of
  eqs. 16-19 at zero speed);
- velocity: the steady speed at the voltage limit, where ``i' = v' = 0`` in eqs. 40-48:
  ``(U_lim - R m g_axis / km) / (kb thmax / qmax)``.

Link masses: Table 1's masses are cumulative (m13 moved by the travel, m23 by the lift, m3 by
the fork, eqs. 12-15), so carriage = m13 - m23, lift = m23 - m3, fork = m3 plus the payload.
Inertias are those of solid boxes of the link's bounding box.  The box sizes (a lab-scale
model whose travels are the paper's) are a documented choice of this module, not the paper's.
"""

import sys
from typing import Dict, List, NamedTuple, Sequence, Tuple

from .params import TranselevatorParams

JOINT_NAMES = ('x_travel', 'z_lift', 'y_fork')
"""Default joint names, state order x z y (sim_node's ``joint_names`` default)."""

LINKS = ('carriage_link', 'lift_link', 'fork_link')
"""Child link of each joint, state order x z y."""

BASE_LINK = 'base_link'
"""The fixed frame: the rail (markers are published in it)."""

AXIS_VECTORS = ((1, 0, 0), (0, 0, 1), (0, 1, 0))
"""Joint axes in state order: travel along x, lift along z, fork along y."""

DEFAULT_VOLTAGE_LIMIT = (24.0, 24.0, 24.0)
"""V: sim_node's default ``voltage_limit`` (the URDF effort and velocity limits use it)."""

RAIL_HEIGHT = 0.02
CARRIAGE_SIZE = (0.10, 0.10, 0.02)
MAST_SIZE = 0.03
LIFT_OFFSET = 0.04
LIFT_SIZE = (0.06, 0.10, 0.02)
FORK_SIZE = (0.04, 0.12, 0.01)
LIFT_X = 0.015
RACK_GAP = 0.08
RACK_DEPTH = 0.20
SHELF_THICKNESS = 0.01
SHELF_LEVELS = 4
"""Geometry (m) of the boxes: a lab-scale crane around the paper's travels."""

JOINT_ORIGINS = ((0.0, 0.0, RAIL_HEIGHT), (LIFT_X, 0.0, LIFT_OFFSET), (0.0, 0.0, LIFT_SIZE[2]))
"""Origin of each joint in its parent link's frame (m, at joint position 0), x z y."""

COLOURS = {
    'rail': (0.35, 0.35, 0.38, 1.0),
    'carriage': (0.15, 0.35, 0.75, 1.0),
    'lift': (0.95, 0.55, 0.10, 1.0),
    'fork': (0.95, 0.85, 0.15, 1.0),
    'rack': (0.55, 0.40, 0.25, 0.6),
}
"""RGBA per part."""


class DescriptionError(ValueError):
    """Parameters that give no valid robot description (says which and why)."""


class Box(NamedTuple):
    """A box: part name, the link (frame) it belongs to, centre in that frame, size, colour."""

    part: str
    link: str
    centre: Tuple[float, float, float]
    size: Tuple[float, float, float]
    colour: Tuple[float, float, float, float]


def mast_height(params: TranselevatorParams) -> float:
    """Return the mast's height (m): lift offset, lift travel, platform, fork and a margin."""
    return LIFT_OFFSET + params.z.travel + LIFT_SIZE[2] + FORK_SIZE[2] + 0.03


def link_boxes(params: TranselevatorParams) -> List[Box]:
    """Return the visual boxes of the URDF links, each in its own link's frame."""
    travel = params.x.travel
    height = mast_height(params)
    mast_x = (MAST_SIZE - CARRIAGE_SIZE[0]) / 2
    return [
        Box('rail', BASE_LINK, (travel / 2, 0.0, RAIL_HEIGHT / 2),
            (travel + CARRIAGE_SIZE[0], CARRIAGE_SIZE[1] * 0.6, RAIL_HEIGHT),
            COLOURS['rail']),
        Box('carriage', LINKS[0], (0.0, 0.0, CARRIAGE_SIZE[2] / 2), CARRIAGE_SIZE,
            COLOURS['carriage']),
        Box('mast', LINKS[0], (mast_x, 0.0, height / 2), (MAST_SIZE, MAST_SIZE, height),
            COLOURS['carriage']),
        Box('lift', LINKS[1], (0.0, 0.0, LIFT_SIZE[2] / 2), LIFT_SIZE, COLOURS['lift']),
        Box('fork', LINKS[2], (0.0, FORK_SIZE[1] / 2 - LIFT_SIZE[1] / 2, FORK_SIZE[2] / 2),
            FORK_SIZE, COLOURS['fork']),
    ]


def rack_boxes(params: TranselevatorParams) -> List[Box]:
    """Return the shelf rack beside the aisle (markers only, in ``base_link``)."""
    length = params.x.travel + CARRIAGE_SIZE[0]
    front = LIFT_SIZE[1] / 2 + RACK_GAP
    y_centre = front + RACK_DEPTH / 2
    bottom = RAIL_HEIGHT + LIFT_OFFSET
    pitch = params.z.travel / (SHELF_LEVELS - 1)
    top = bottom + params.z.travel + SHELF_THICKNESS
    boxes = [Box(f'shelf {k}', BASE_LINK,
                 (params.x.travel / 2, y_centre, bottom + k * pitch - SHELF_THICKNESS / 2),
                 (length, RACK_DEPTH, SHELF_THICKNESS), COLOURS['rack'])
             for k in range(SHELF_LEVELS)]
    for k, x in enumerate((-CARRIAGE_SIZE[0] / 2, params.x.travel + CARRIAGE_SIZE[0] / 2)):
        boxes.append(Box(f'upright {k}', BASE_LINK, (x, y_centre, top / 2),
                         (SHELF_THICKNESS, RACK_DEPTH, top), COLOURS['rack']))
    return boxes


def link_origins(params: TranselevatorParams, positions: Sequence[float]
                 ) -> Dict[str, Tuple[float, float, float]]:
    """Return each link's origin in ``base_link`` for joint ``positions`` (m, x z y)."""
    origins = {BASE_LINK: (0.0, 0.0, 0.0)}
    parent = BASE_LINK
    for link, offset, axis, q in zip(LINKS, JOINT_ORIGINS, AXIS_VECTORS, positions):
        base = origins[parent]
        origins[link] = tuple(b + o + a * float(q) for b, o, a in zip(base, offset, axis))
        parent = link
    return origins


def link_masses(params: TranselevatorParams) -> Tuple[float, float, float]:
    """
    Return the masses (kg) of carriage, lift and fork from the cumulative moved masses.

    :raises DescriptionError: a moved mass not larger than the one it carries
    """
    moved = [params.moved_mass(k) for k in range(3)]
    masses = (moved[0] - moved[1], moved[1] - moved[2], moved[2])
    for link, mass, name in zip(LINKS, masses, ('x.mass - z.mass', 'z.mass - y.mass', 'y')):
        if mass <= 0.0:
            raise DescriptionError(f'{link} would have mass {name} = {mass!r} kg: Table 1 '
                                   'masses are cumulative (x.mass > z.mass > y.mass)')
    return masses


def joint_limits(params: TranselevatorParams, voltage_limit: Sequence[float]
                 ) -> List[Tuple[float, float, float]]:
    """Return (upper position m, effort N, velocity m/s) per joint (module docstring)."""
    limits = []
    for k, (axis, u_limit) in enumerate(zip(params.axes, voltage_limit)):
        effort = axis.torque_constant * u_limit / axis.resistance
        hold = axis.resistance * params.moved_mass(k) * params.axis_gravity(k) / (
            axis.torque_constant)
        velocity = max(u_limit - hold, 0.0) / (axis.back_emf_constant * axis.transmission)
        limits.append((axis.travel, effort, velocity))
    return limits


def _num(value: float) -> str:
    return f'{float(value):.9g}'


def _vec(values) -> str:
    return ' '.join(_num(v) for v in values)


def _box_inertia(mass: float, size: Sequence[float]) -> Tuple[float, float, float]:
    a, b, c = size
    return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12,
            mass * (a * a + b * b) / 12)


def _bounds(boxes: Sequence[Box]) -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
    low = [min(b.centre[i] - b.size[i] / 2 for b in boxes) for i in range(3)]
    high = [max(b.centre[i] + b.size[i] / 2 for b in boxes) for i in range(3)]
    return tuple((lo + hi) / 2 for lo, hi in zip(low, high)), tuple(
        hi - lo for lo, hi in zip(low, high))


HEADER = """<?xml version="1.0"?>
<!--
  Copyright 2026 The transelevator_ros authors

  Licensed under the Apache License, Version 2.0 (the "License");
  you may not use this file except in compliance with the License.
  You may obtain a copy of the License at

      http://www.apache.org/licenses/LICENSE-2.0

  Unless required by applicable law or agreed to in writing, software
  distributed under the License is distributed on an "AS IS" BASIS,
  WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
  See the License for the specific language governing permissions and
  limitations under the License.
-->
<!--
  The transelevator of Rubio et al. (2014) as a URDF: three prismatic joints.
  Generated by transelevator_ros/core/description.py from sim_node's parameters;
  urdf/transelevator.urdf is its output for the defaults (Table 1), made with
  python -m transelevator_ros.core.description > urdf/transelevator.urdf
-->
"""


def _link_xml(name: str, boxes: Sequence[Box], mass: float = 0.0) -> List[str]:
    lines = [f'  <link name="{name}">']
    for box in boxes:
        lines += [f'    <visual name="{box.part}">',
                  f'      <origin xyz="{_vec(box.centre)}" rpy="0 0 0"/>',
                  f'      <geometry><box size="{_vec(box.size)}"/></geometry>',
                  f'      <material name="{box.part}_colour">'
                  f'<color rgba="{_vec(box.colour)}"/></material>',
                  '    </visual>',
                  '    <collision>',
                  f'      <origin xyz="{_vec(box.centre)}" rpy="0 0 0"/>',
                  f'      <geometry><box size="{_vec(box.size)}"/></geometry>',
                  '    </collision>']
    if mass > 0.0:
        centre, size = _bounds(boxes)
        ixx, iyy, izz = _box_inertia(mass, size)
        lines += ['    <inertial>',
                  f'      <origin xyz="{_vec(centre)}" rpy="0 0 0"/>',
                  f'      <mass value="{_num(mass)}"/>',
                  f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" '
                  f'iyz="0" izz="{_num(izz)}"/>',
                  '    </inertial>']
    lines.append('  </link>')
    return lines


def urdf_text(params: TranselevatorParams = None, joint_names: Sequence[str] = JOINT_NAMES,
              voltage_limit: Sequence[float] = DEFAULT_VOLTAGE_LIMIT) -> str:
    """
    Return the URDF of the crane for ``params`` (Table 1 by default).

    :param joint_names: the three joint names, state order x z y
    :param voltage_limit: V per axis, for the effort and velocity limits
    :raises DescriptionError: inconsistent masses (:func:`link_masses`)
    """
    params = TranselevatorParams() if params is None else params
    masses = link_masses(params)
    boxes = link_boxes(params)
    lines = [HEADER.rstrip('\n'), '<robot name="transelevator">']
    lines += _link_xml(BASE_LINK, [b for b in boxes if b.link == BASE_LINK])
    parent = BASE_LINK
    limits = joint_limits(params, voltage_limit)
    for k, link in enumerate(LINKS):
        lines += _link_xml(link, [b for b in boxes if b.link == link], masses[k])
        upper, effort, velocity = limits[k]
        lines += [f'  <joint name="{joint_names[k]}" type="prismatic">',
                  f'    <parent link="{parent}"/>',
                  f'    <child link="{link}"/>',
                  f'    <origin xyz="{_vec(JOINT_ORIGINS[k])}" rpy="0 0 0"/>',
                  f'    <axis xyz="{_vec(AXIS_VECTORS[k])}"/>',
                  f'    <limit lower="0" upper="{_num(upper)}" effort="{_num(effort)}" '
                  f'velocity="{_num(velocity)}"/>',
                  '  </joint>']
        parent = link
    lines.append('</robot>')
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    sys.stdout.write(urdf_text())
