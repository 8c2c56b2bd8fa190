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
Launch one simulated transelevator: sim_node, robot_state_publisher and (optionally) RViz.

``ros2 launch transelevator_ros sim.launch.py [namespace:=aisle7] [rviz:=false]
[params_file:=my.yaml] [robot_state_publisher:=false]``.  The simulator publishes ``/clock``
and stamps everything with simulated time, so every node runs with ``use_sim_time``
(otherwise TF lookups in RViz fail).  With robot_state_publisher (the default) it publishes
``robot_description`` and ``/tf`` from the shipped URDF and sim_node's ``joint_states``, and
sim_node's own ``robot_description`` is switched off; with ``robot_state_publisher:=false``
sim_node publishes the description of its actual parameters (tick "crane" under Markers in
RViz then: there is no TF).  Needs a full ROS 2 Jazzy (launch_ros, robot_state_publisher,
rviz2).

``ros2 launch`` exits 1 when sim_node exits non-zero before the launch is shut down (a bad
params file, say); otherwise 0 (docs/exit-codes.md).
"""

import os

from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                         PackageNotFoundError)
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from transelevator_ros.core.exit_codes import LaunchFailure, service_failure

PACKAGE = 'transelevator_ros'
SHARE = get_package_share_directory(PACKAGE)
PARAMS_FILE = os.path.join(SHARE, 'config', 'transelevator.yaml')
URDF_FILE = os.path.join(SHARE, 'urdf', 'transelevator.urdf')
RVIZ_CONFIG = os.path.join(SHARE, 'rviz', 'transelevator.rviz')

ARGUMENTS = (
    ('namespace', '', 'namespace of the crane (several cranes: one namespace each)'),
    ('params_file', PARAMS_FILE, 'sim_node parameters (--params-file YAML keyed /**:)'),
    ('urdf', URDF_FILE, 'URDF handed to robot_state_publisher'),
    ('robot_state_publisher', 'true', 'run robot_state_publisher (else sim_node publishes '
     'robot_description itself)'),
    ('rviz', 'true', 'start RViz with the package view'),
    ('rviz_config', RVIZ_CONFIG, 'RViz configuration'),
    ('use_sim_time', 'true', 'run every node on /clock (the simulator publishes it)'),
)


def truthy(context, name: str) -> bool:
    """Return whether launch argument ``name`` is true (as launch's IfCondition reads it)."""
    return IfCondition(LaunchConfiguration(name)).evaluate(context)


def require(package: str, argument: str) -> None:
    """
    Fail before any process starts when ``package`` is not installed.

    Without this, launch reports the missing package only when it reaches that node, and
    leaves the nodes already started running after it exits.
    """
    try:
        get_package_prefix(package)
    except PackageNotFoundError:
        raise RuntimeError(f"package '{package}' is not installed: install it "
                           f"(ros-jazzy-{package.replace('_', '-')}) or pass "
                           f'{argument}:=false') from None


def on_sim_exit(event, context):
    """Fail the launch (exit 1) when sim_node exits non-zero before a shutdown."""
    failure = service_failure('sim_node', event.returncode, context.is_shutdown)
    if failure is not None:
        raise LaunchFailure(failure)


def crane_nodes(context):
    """Return sim_node (and its exit handler), robot_state_publisher and RViz as asked."""
    namespace = LaunchConfiguration('namespace').perform(context)
    sim_time = truthy(context, 'use_sim_time')
    with_publisher = truthy(context, 'robot_state_publisher')
    with_rviz = truthy(context, 'rviz')
    if with_publisher:
        require('robot_state_publisher', 'robot_state_publisher')
    if with_rviz:
        require('rviz2', 'rviz')
    nodes = [Node(package=PACKAGE, executable='sim_node', namespace=namespace, output='screen',
                  parameters=[LaunchConfiguration('params_file'),
                              {'use_sim_time': sim_time,
                               'publish_robot_description': not with_publisher}])]
    nodes.append(RegisterEventHandler(OnProcessExit(target_action=nodes[0],
                                                    on_exit=on_sim_exit)))
    if with_publisher:
        with open(LaunchConfiguration('urdf').perform(context), encoding='utf-8') as handle:
            description = handle.read()
        nodes.append(Node(package='robot_state_publisher', executable='robot_state_publisher',
                          namespace=namespace, output='screen',
                          parameters=[{'robot_description': description,
                                       'use_sim_time': sim_time}]))
    if with_rviz:
        nodes.append(Node(package='rviz2', executable='rviz2', namespace=namespace,
                          arguments=['-d', LaunchConfiguration('rviz_config')],
                          parameters=[{'use_sim_time': sim_time}], output='screen'))
    return nodes


def generate_launch_description():
    """Return the launch description (arguments, then the nodes)."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, default, description in ARGUMENTS]
        + [OpaqueFunction(function=crane_nodes)])
