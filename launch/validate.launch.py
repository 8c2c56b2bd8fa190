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
Launch the paper's experiment: sim_node driven and scored by validator_node (eq. 52).

``ros2 launch transelevator_ros validate.launch.py [output_dir:=run1] [reference:=rig.csv]
[drive:=false] [duration:=10.0] [namespace:=aisle7] [params_file:=my.yaml]``.  The
validator (drive mode by default: reset the simulator, apply the reference's inputs) records
``duration`` seconds of simulated time, writes its report, and the launch ends with it.
Every node runs with ``use_sim_time`` (the simulator publishes ``/clock``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from transelevator_ros.core.exit_codes import LaunchFailure, result_failure, service_failure

PACKAGE = 'transelevator_ros'
PARAMS_FILE = os.path.join(get_package_share_directory(PACKAGE), 'config',
                           'transelevator.yaml')

ARGUMENTS = (
    ('namespace', '', 'namespace of the crane'),
    ('params_file', PARAMS_FILE, 'sim_node parameters (--params-file YAML keyed /**:)'),
    ('use_sim_time', 'true', 'run both nodes on /clock (the simulator publishes it)'),
    ('drive', 'true', 'validator resets the simulator and applies the reference inputs'),
    ('reference', 'paper', "'paper', a CSV file or a rosbag2 bag"),
    ('duration', '10.0', 's of simulated time recorded'),
    ('output_dir', '', 'report directory (empty: ./validation_<UTC time>)'),
    ('max_rmse_y', '0.0', 'V: the validator fails above it (0 = no threshold)'),
)


def exit_handlers(sim, validator):
    """
    Return the handlers that end the launch with the validator, failing as it fails.

    launch returns 1 only when a handler raises (:mod:`transelevator_ros.core.exit_codes`).
    """
    validator_ended = []

    def on_validator_exit(event, context):
        validator_ended.append(event.returncode)
        failure = result_failure('validator_node', event.returncode)
        if failure is not None:
            raise LaunchFailure(failure)
        return [EmitEvent(event=Shutdown(reason='the validator finished'))]

    def on_sim_exit(event, context):
        failure = service_failure('sim_node', event.returncode, context.is_shutdown,
                                  needed=not validator_ended)
        if failure is not None:
            raise LaunchFailure(failure)
        return None

    return [RegisterEventHandler(OnProcessExit(target_action=validator,
                                               on_exit=on_validator_exit)),
            RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=on_sim_exit))]


def generate_launch_description():
    """Return the launch description: arguments, the two nodes, shutdown with the validator."""
    sim_time = ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool)
    namespace = LaunchConfiguration('namespace')
    sim = Node(package=PACKAGE, executable='sim_node', namespace=namespace, output='screen',
               parameters=[LaunchConfiguration('params_file'),
                           {'use_sim_time': sim_time, 'publish_robot_description': False,
                            'publish_markers': False}])
    validator = Node(
        package=PACKAGE, executable='validator_node', namespace=namespace, output='screen',
        parameters=[{
            'use_sim_time': sim_time,
            'drive': ParameterValue(LaunchConfiguration('drive'), value_type=bool),
            'reference': ParameterValue(LaunchConfiguration('reference'), value_type=str),
            'duration': ParameterValue(LaunchConfiguration('duration'), value_type=float),
            'output_dir': ParameterValue(LaunchConfiguration('output_dir'), value_type=str),
            'max_rmse_y': ParameterValue(LaunchConfiguration('max_rmse_y'), value_type=float),
        }])
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, default, description in ARGUMENTS]
        + [sim, validator] + exit_handlers(sim, validator))
