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
    'reference': ('paper', "reference data: 'paper' (its printed constants), a CSV file "
                  't,U1,U2,U3,Y1,Y2,Y3 or a rosbag2 bag'),
    'reference_input_topics': (list(DEFAULT_INPUT_TOPICS),
                               'input (U1..U3) std_msgs/Float64 topics in a reference bag'),
    'reference_output_topics': (list(DEFAULT_OUTPUT_TOPICS),
                                'output (Y1..Y3) std_msgs/Float64 topics in a reference bag'),
    'drive': (False, 'drive mode: stop and reset the simulator, apply the input schedule at '
              'its simulated times, record and score; false: record passively'),
    'inputs': ('', 'drive mode: the input schedule, a CSV t,U1,U2,U3 (t in s from the reset, '
               "V; each row holds until the next); '' = the reference's inputs"),
    'duration': (10.0, 's of simulated time recorded (by the stamps; by the validator clock '
                 'when only unstamped topics arrive); 0 = until stopped (passive only)'),
    'output_dir': ('', 'directory for report.json, report.png and bag/, which must hold no '
                   "earlier results ('' = ./validation_<UTC time>)"),
    'max_rmse_y': (0.0, 'V: exit status 1 when rmse_y exceeds it (0 = no threshold)'),
    'pot_voltages_topic': ('pot_voltages', 'geometry_msgs/Vector3Stamped, Y (x = Y1, z = Y2, '
                           'y = Y3) stamped with the time of the sample'),
    'applied_voltages_topic': ('applied_voltages', 'geometry_msgs/Vector3Stamped, the '
                               'voltages applied from each stamp on (x = U1, z = U2, '
                               'y = U3): the U that is scored'),
    'joint_states_topic': ('joint_states', 'sensor_msgs/JointState, the true state (stamped; '
                           'in the bag and the figure)'),
    'stamped_command_topic': ('voltage_cmd_stamped', 'geometry_msgs/Vector3Stamped commands '
                              '(stamp = the simulated time they apply from): published in '
                              'drive mode, recorded'),
    'command_topics': (list(DEFAULT_INPUT_TOPICS), 'per-axis std_msgs/Float64 commands U1..U3: '
                       'recorded; U (at receive time) when no applied record arrives'),
    'command_array_topic': ('voltage_cmd', 'std_msgs/Float64MultiArray [U1, U2, U3] commands: '
                            'recorded; U (at receive time) when no applied record arrives'),
    'output_topics': (list(DEFAULT_OUTPUT_TOPICS), 'per-axis std_msgs/Float64 potentiometer '
                      'topics Y1..Y3: recorded; Y (at receive time) when pot_voltages is '
                      'missing'),
    'reset_service': ('reset', 'std_srvs/Trigger of the simulator (drive mode)'),
    'pause_service': ('pause', 'std_srvs/SetBool of the simulator: stops its time while the '
                      "drive is set up (drive mode; '' = none, the simulator must run lockstep)"),
    'simulator_node': ('transelevator_sim', "the simulator's node (drive mode): its lockstep "
                       'and publish_rate parameters choose the protocol and size the window '
                       "('' = do not ask: schedule_window, as in lockstep)"),
    'schedule_window': (0.2, 's of simulated time: lockstep drive, how far ahead of the latest '
                        'sample received the schedule is sent (kept within 2..50 publish '
                        'periods)'),
    'schedule_lead': (1.0, 's of simulated time: paced drive, how far ahead of the latest '
                      'sample received the schedule is sent (a command that arrives after '
                      'its time is applied late, and the applied record says so)'),
    'startup_timeout': (10.0, 's (wall): longest wait for the simulator or a first message; '
                        'also the longest silence tolerated while recording'),
    'executor': ('single', "'single' (SingleThreadedExecutor) or 'events' (rclpy's "
                 'EventsExecutor: less CPU per message)'),
    'write_bag': (True, 'write the rosbag2 bag (MCAP) of every message received'),
    'write_figure': (True, 'write report.png'),
}
"""Parameter name: (default, description).  All read-only."""

NUMERIC = ('duration', 'max_rmse_y', 'startup_timeout', 'schedule_window', 'schedule_lead')
POSITIVE = ('schedule_window', 'schedule_lead')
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
    for name in POSITIVE:
        if cfg[name] <= 0:
            raise ValueError(f'parameter {name} must be > 0 s, got {cfg[name]!r}')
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


def _type(default) -> str:
    if isinstance(default, bool):
        return 'bool'
    if isinstance(default, float):
        return 'double'
    if isinstance(default, list):
        return 'string[]'
    return 'string'


def _default(default) -> str:
    if isinstance(default, bool):
        return str(default).lower()
    if isinstance(default, list):
        return ', '.join(default)
    if default == '':
        return "''"
    return f'{default:g}' if isinstance(default, float) else str(default)


def markdown_table() -> str:
    """Return the parameter table of docs/validator.md, generated from :data:`PARAMETERS`."""
    lines = ['| name | type | default | description |', '|---|---|---|---|']
    for name, (default, description) in PARAMETERS.items():
        lines.append(f'| `{name}` | {_type(default)} | {_default(default)} | '
                     f'{description.replace("|", chr(92) + "|")} |')
    return '\n'.join(lines)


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
