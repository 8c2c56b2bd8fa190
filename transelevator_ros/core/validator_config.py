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
The validator's parameters: names, defaults, descriptions and their checks (no rclpy).

The node declares each of :data:`PARAMETERS` read-only (``NUMERIC`` ones accept an int or a
float) and passes the values to :func:`check_parameters`.
"""

import math
from typing import Dict

from .reference import DEFAULT_INPUT_TOPICS, DEFAULT_OUTPUT_TOPICS

EXECUTORS = ('single', 'events')

PARAMETERS = {
    'reference': ('paper', "'paper', a CSV file t,U1,U2,U3,Y1,Y2,Y3 or a rosbag2 bag"),
    'reference_input_topics': (list(DEFAULT_INPUT_TOPICS),
                               'input (U1..U3) topics in a reference bag'),
    'reference_output_topics': (list(DEFAULT_OUTPUT_TOPICS),
                                'output (Y1..Y3) topics in a reference bag'),
    'drive': (False, 'reset the simulator and publish the reference inputs'),
    'duration': (10.0, 's of recording (ROS clock); 0 = until stopped (passive only)'),
    'output_dir': ('', 'directory for report.json, report.png and bag/ (empty: '
                   './validation_<UTC time>)'),
    'max_rmse_y': (0.0, 'V: exit status 1 when rmse_y exceeds it (0 = no threshold)'),
    'command_topics': (list(DEFAULT_INPUT_TOPICS), 'command topics U1..U3 (Float64, V)'),
    'output_topics': (list(DEFAULT_OUTPUT_TOPICS), 'potentiometer topics Y1..Y3 (Float64, V)'),
    'joint_states_topic': ('joint_states', 'sensor_msgs/JointState of the simulator'),
    'reset_service': ('reset', 'std_srvs/Trigger of the simulator (drive mode)'),
    'pause_service': ('pause', "std_srvs/SetBool of the simulator (drive mode; '' = none)"),
    'command_rate': (20.0, 'Hz (ROS clock): rate of the command messages in drive mode'),
    'startup_timeout': (10.0, 's (wall): wait for the simulator or a first message; also '
                        'the longest silence tolerated while recording'),
    'executor': ('single', '"single" (SingleThreadedExecutor: sequence numbers, exact '
                 'stamps) or "events" (EventsExecutor: higher rates, receive-time stamps)'),
    'write_bag': (True, 'write the rosbag2 bag'),
    'write_figure': (True, 'write report.png'),
}
"""Parameter name: (default, description).  All read-only."""

NUMERIC = ('duration', 'max_rmse_y', 'command_rate', 'startup_timeout')
TOPIC_LISTS = ('command_topics', 'output_topics', 'reference_input_topics',
               'reference_output_topics')


def check_parameters(cfg: Dict) -> Dict:
    """
    Return the parameter values checked and normalised (floats, lists of 3 names).

    :raises ValueError: one line naming the parameter, what it must be and what it got
    """
    cfg = dict(cfg)
    for name in NUMERIC:
        value = cfg[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value) or value < 0:
            raise ValueError(f'parameter {name} must be a finite number >= 0, got '
                             f'{value!r}')
        cfg[name] = float(value)
    if cfg['command_rate'] <= 0:
        raise ValueError('parameter command_rate must be > 0 Hz')
    if cfg['drive'] and cfg['duration'] <= 0:
        raise ValueError('parameter duration must be > 0 s in drive mode')
    if cfg['executor'] not in EXECUTORS:
        raise ValueError(f'parameter executor must be one of {EXECUTORS}, got '
                         f'{cfg["executor"]!r}')
    for name in TOPIC_LISTS:
        value = list(cfg[name])
        if len(value) != 3 or not all(isinstance(v, str) and v for v in value):
            raise ValueError(f'parameter {name} must list 3 topic names, got {value!r}')
        cfg[name] = value
    return cfg


def usage() -> str:
    """Return the text of ``validator_node --help``: usage and every parameter."""
    lines = ['usage: validator_node [--ros-args -p NAME:=VALUE ... -r __ns:=/NAMESPACE]', '',
             'Records the topics of one crane and scores them with eq. 52 of Rubio et al. '
             '(2014) against a reference (docs/validator.md); exit status 0 scored, 1 above '
             'max_rmse_y, 2 incomplete.', '',
             'parameters (all read-only; -p name:=value):']
    for name, (default, description) in PARAMETERS.items():
        lines += [f'  {name} = {default!r}', f'      {description}']
    return '\n'.join(lines)
