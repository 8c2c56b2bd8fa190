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

"""The shipped URDF: generated from the defaults, three prismatic joints, Table 1 values."""

from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from transelevator_ros.core import description, paper
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / 'urdf' / 'transelevator.urdf'
JOINTS = {  # name: (parent, child, axis, Table 1 axis)
    'x_travel': ('base_link', 'carriage_link', (1.0, 0.0, 0.0), 'x'),
    'z_lift': ('carriage_link', 'lift_link', (0.0, 0.0, 1.0), 'z'),
    'y_fork': ('lift_link', 'fork_link', (0.0, 1.0, 0.0), 'y'),
}
LINK_MASSES = {  # Table 1 masses are cumulative: m13 - m23, m23 - m3, m3
    'carriage_link': paper.TABLE1['x'].mass - paper.TABLE1['z'].mass,
    'lift_link': paper.TABLE1['z'].mass - paper.TABLE1['y'].mass,
    'fork_link': paper.TABLE1['y'].mass,
}


def vector(text):
    return tuple(float(v) for v in text.split())


@pytest.fixture(scope='module')
def robot():
    return ET.parse(URDF).getroot()


def test_the_shipped_urdf_is_the_generator_output_for_the_defaults():
    assert URDF.read_text(encoding='utf-8') == description.urdf_text(), (
        'regenerate: python -m transelevator_ros.core.description > urdf/transelevator.urdf')


def test_the_urdf_carries_the_apache_header_and_says_what_it_is():
    head = URDF.read_text(encoding='utf-8').splitlines()[:20]
    assert head[0] == '<?xml version="1.0"?>'
    assert '  Copyright 2026 The transelevator_ros authors' in head
    assert '  Licensed under the Apache License, Version 2.0 (the "License");' in head
    assert any('Rubio et al. (2014)' in line for line in head)


def test_the_urdf_has_the_three_prismatic_joints_sim_node_publishes(robot):
    assert robot.tag == 'robot'
    joints = {j.get('name'): j for j in robot.iter('joint')}
    assert sorted(joints) == sorted(JOINTS)
    for name, (parent, child, axis, _) in JOINTS.items():
        joint = joints[name]
        assert joint.get('type') == 'prismatic', name
        assert joint.find('parent').get('link') == parent, name
        assert joint.find('child').get('link') == child, name
        assert vector(joint.find('axis').get('xyz')) == axis, name


def test_the_joint_limits_are_the_travels_of_table_1(robot):
    for joint in robot.iter('joint'):
        limit = joint.find('limit')
        axis = JOINTS[joint.get('name')][3]
        assert float(limit.get('lower')) == 0.0
        assert float(limit.get('upper')) == paper.TABLE1[axis].travel
    assert [float(j.find('limit').get('upper')) for j in robot.iter('joint')] == [
        0.45, 0.29, 0.23]


def test_the_link_masses_are_the_differences_of_the_cumulative_table_1_masses(robot):
    links = {link.get('name'): link for link in robot.iter('link')}
    assert set(links) == {'base_link', *LINK_MASSES}
    assert links['base_link'].find('inertial') is None, 'the rail is fixed: no mass'
    for name, mass in LINK_MASSES.items():
        inertial = links[name].find('inertial')
        assert float(inertial.find('mass').get('value')) == pytest.approx(mass, abs=1e-9)
        inertia = inertial.find('inertia')
        moments = [float(inertia.get(k)) for k in ('ixx', 'iyy', 'izz')]
        assert all(m > 0 for m in moments)
        assert 2 * max(moments) <= sum(moments) + 1e-12, 'triangle inequality of an inertia'
    assert [round(LINK_MASSES[n], 9) for n in LINK_MASSES] == [2.354, 0.398, 0.15]


def test_the_urdf_is_one_tree_rooted_at_the_fixed_rail(robot):
    children = {j.find('child').get('link') for j in robot.iter('joint')}
    roots = [link.get('name') for link in robot.iter('link')
             if link.get('name') not in children]
    assert roots == [description.BASE_LINK]
    for link in robot.iter('link'):
        for visual in link.iter('visual'):
            size = vector(visual.find('geometry/box').get('size'))
            assert len(size) == 3 and min(size) > 0
            rgba = vector(visual.find('material/color').get('rgba'))
            assert len(rgba) == 4 and all(0 <= c <= 1 for c in rgba)


@pytest.mark.parametrize('k', range(3), ids=['x', 'z', 'y'])
def test_the_effort_limit_is_the_stall_force_at_the_voltage_limit(robot, k):
    model = TranselevatorModel()
    u_limit = description.DEFAULT_VOLTAGE_LIMIT[k]
    joint = list(robot.iter('joint'))[k]
    effort = float(joint.find('limit').get('effort'))
    state = np.zeros(9)
    state[3 * k + 2] = effort / model.params.axes[k].torque_constant  # i = F / km
    u = np.zeros(3)
    u[k] = u_limit
    di = model.dynamics(0.0, state, u)[3 * k + 2]
    scale = u_limit / model.params.axes[k].inductance  # A/s: di/dt at i = 0 (9 digits kept)
    assert abs(di) < 1e-8 * scale, 'at zero speed, that current is the steady one under U_lim'


@pytest.mark.parametrize('k', range(3), ids=['x', 'z', 'y'])
def test_the_velocity_limit_is_the_steady_speed_at_the_voltage_limit(robot, k):
    model = TranselevatorModel()
    params = model.params
    joint = list(robot.iter('joint'))[k]
    velocity = float(joint.find('limit').get('velocity'))
    state = np.zeros(9)
    state[3 * k + 1] = velocity
    state[3 * k + 2] = params.moved_mass(k) * params.axis_gravity(k) / (
        params.axes[k].torque_constant)
    u = np.zeros(3)
    u[k] = description.DEFAULT_VOLTAGE_LIMIT[k]
    derivative = model.dynamics(0.0, state, u)
    scale = u[k] / params.axes[k].inductance  # A/s: di/dt at rest (9 digits kept)
    assert abs(derivative[3 * k + 1]) < 1e-9 and abs(derivative[3 * k + 2]) < 1e-8 * scale


def test_the_generator_follows_the_parameters():
    params = TranselevatorParams().with_flat({'x.travel': 1.5, 'payload_mass': 0.5})
    robot = ET.fromstring(description.urdf_text(params, ('a', 'b', 'c'), (12.0, 12.0, 12.0)))
    joints = list(robot.iter('joint'))
    assert [j.get('name') for j in joints] == ['a', 'b', 'c']
    assert float(joints[0].find('limit').get('upper')) == 1.5
    fork = [link for link in robot.iter('link') if link.get('name') == 'fork_link'][0]
    assert float(fork.find('inertial/mass').get('value')) == pytest.approx(0.65)
    assert float(joints[0].find('limit').get('effort')) == pytest.approx(10.0 * 12.0 / 23.8)


def test_masses_that_are_not_cumulative_are_refused_naming_the_link():
    params = TranselevatorParams().with_flat({'z.mass': 3.0})
    with pytest.raises(description.DescriptionError, match='carriage_link would have mass'):
        description.urdf_text(params)


def test_link_origins_follow_the_joint_positions():
    origins = description.link_origins(TranselevatorParams(), (0.1, 0.2, 0.05))
    base = np.array(origins['carriage_link'])
    assert np.allclose(base, np.array(description.JOINT_ORIGINS[0]) + (0.1, 0.0, 0.0))
    assert np.allclose(np.array(origins['lift_link']) - base,
                       np.array(description.JOINT_ORIGINS[1]) + (0.0, 0.0, 0.2))
    assert np.allclose(np.array(origins['fork_link']) - np.array(origins['lift_link']),
                       np.array(description.JOINT_ORIGINS[2]) + (0.0, 0.05, 0.0))
