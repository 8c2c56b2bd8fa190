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
Parameter files and installed data, shared by the nodes and the command-line tools (no rclpy).

A parameter file is a ROS 2 ``--params-file`` YAML: ``<node name or /**>: ros__parameters:``
with nested keys flattened by dots (``x: {mass: 2.9}`` is ``x.mass``), exactly as rcl reads it.
"""

import os
from pathlib import Path
from typing import Any, Dict, Mapping, NamedTuple, Optional, Tuple

import yaml

from .model import OUTPUT_MAPS
from .parameter_names import suggestion
from .params import flat_parameter_names, ParameterError, TranselevatorParams

PACKAGE_NAME = 'transelevator_ros'
SIM_NODE_NAME = 'transelevator_sim'
VALIDATOR_NODE_NAME = 'transelevator_validator'
DEFAULT_PARAMS_FILE = 'config/transelevator.yaml'


class ConfigError(ValueError):
    """A parameter file or installed data file is missing or malformed (says which and why)."""


class Setting(NamedTuple):
    """A non-physical node parameter: default, unit, description and allowed range."""

    default: Any
    unit: str
    description: str
    lower: Optional[float] = None
    upper: Optional[float] = None


SIM_SETTINGS: Dict[str, Setting] = {
    'output_map': Setting(
        'sensor', '', "potentiometer map: 'sensor' Vo = Vomax q/qmax (eqs. 24-26, 30) or "
        "'printed' Vo = Vomax q/thmax (eq. 54, misprint kept for reproduction)"),
    'initial_position': Setting(
        [0.0, 0.0, 0.0], 'm', 'initial positions x z y, at rest, inside 0..qmax'),
    'physics_rate': Setting(1000.0, 'Hz', 'fixed physics step rate (dt = 1/physics_rate)',
                            1.0, 100000.0),
    'publish_rate': Setting(100.0, 'Hz', 'rate of the output topics, in simulated time; '
                            'at most physics_rate', 0.1, 100000.0),
    'command_timeout': Setting(0.5, 's', 'an axis with no new command for this long gets 0 V '
                               '(0 disables the watchdog)', 0.0, 3600.0),
    'voltage_limit': Setting([24.0, 24.0, 24.0], 'V', 'per-axis |U| limit; larger commands '
                             'are clamped', 0.0, 1000.0),
    'sensor_noise_std': Setting(0.0, 'V', 'std of Gaussian noise added to the potentiometer '
                                'voltages (0 = ideal)', 0.0, 10.0),
    'adc_bits': Setting(0, 'bit', 'quantisation of the potentiometer over 0..Vomax '
                        '(0 = off)', 0, 32),
    'seed': Setting(0, '', 'seed of the sensor-noise generator', 0, 2 ** 31 - 1),
    'real_time_factor': Setting(1.0, '', 'simulated seconds per wall second (1 = real time, '
                                '0 = as fast as possible)', 0.0, 1000.0),
    'publish_clock': Setting(True, '', 'publish rosgraph_msgs/Clock on /clock (the stamps are '
                             'simulated time either way)'),
    'lockstep': Setting(False, '', 'advance only as far as commands allow: a voltage_cmd '
                        'message moves the horizon one publish period on, a '
                        'voltage_cmd_stamped message up to its stamp (deterministic '
                        'turn-taking; real_time_factor is then ignored)'),
    'command_reliability': Setting('reliable', '', 'QoS reliability of the command '
                                   'subscriptions: reliable or best_effort (matches any '
                                   'publisher, but a reliable one then may lose commands)'),
    'publish_axis_topics': Setting(True, '', 'also publish the per-axis std_msgs/Float64 '
                                   '{x,z,y}/pot_voltage (off saves time in fast mode)'),
    'joint_names': Setting(['x_travel', 'z_lift', 'y_fork'], '', 'JointState names x z y'),
    'diagnostics_rate': Setting(1.0, 'Hz', 'rate of /diagnostics (wall clock)', 0.01, 100.0),
    'max_lag': Setting(1.0, 's', 'paced modes: longest backlog of simulated time that is caught '
                       'up; beyond it the excess is dropped (a slip, counted in /diagnostics)',
                       0.001, 3600.0),
    'max_lookahead': Setting(3600.0, 's', 'latest stamp of a voltage_cmd_stamped accepted, in '
                             'simulated s after the current time; a later one is refused '
                             '(counted in /diagnostics; 0 = no bound)', 0.0, 1.0e9),
    'stall_warning': Setting(10.0, 's', 'lockstep: wall seconds waiting at the horizon for a '
                             'command before /diagnostics says WARN (logged once per wait)',
                             0.1, 86400.0),
    'publish_robot_description': Setting(True, '', 'publish the URDF on robot_description '
                                         '(std_msgs/String, transient local); off when a '
                                         'robot_state_publisher publishes it'),
    'publish_markers': Setting(True, '', 'publish visualization_msgs/MarkerArray on markers: '
                               'the crane (and its rack) in base_link, at the latest sample'),
    'markers_rate': Setting(10.0, 'Hz', 'highest rate of markers (wall clock), each stamped '
                            'with the simulated time of its sample', 0.1, 100.0),
    'faults': Setting('', '', 'fault schedule: a YAML list of {kind, axis, start, end, '
                      'magnitude} (docs/faults.md); empty = healthy; the ground truth, shown '
                      'on /diagnostics'),
}
"""Non-physical parameters of sim_node, with Table-1-independent defaults."""

RCL_PARAMETERS = ('use_sim_time', 'start_type_description_service')
"""Parameters every rclpy node declares; accepted in a file and ignored by the tools."""


def source_root() -> Optional[Path]:
    """Return the source tree this module runs from, if it is one (package.xml beside it)."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / 'package.xml').is_file() else None


def share_directory() -> Path:
    """
    Directory holding this package's installed data (config/, data/).

    Order: the source tree the code runs from; the ament index (a colcon install, with
    AMENT_PREFIX_PATH set); ``<sys.prefix>/share/transelevator_ros`` (a pip install into a
    plain venv).  :raises ConfigError: when none holds the data.
    """
    root = source_root()
    if root is not None:
        return root
    if os.environ.get('AMENT_PREFIX_PATH'):
        try:
            from ament_index_python.packages import get_package_share_directory
            return Path(get_package_share_directory(PACKAGE_NAME))
        except (ImportError, LookupError, ValueError):
            pass
    import sys
    for prefix in (sys.prefix, sys.base_prefix):
        candidate = Path(prefix) / 'share' / PACKAGE_NAME
        if candidate.is_dir():
            return candidate
    raise ConfigError(f'cannot find the installed data of {PACKAGE_NAME} (no source tree, '
                      'no ament index entry, nothing under sys.prefix/share)')


def share_file(relative: str) -> Path:
    """Return the path of an installed data file such as ``config/transelevator.yaml``."""
    path = share_directory() / relative
    if not path.is_file():
        raise ConfigError(f'installed data file {relative} not found under {path.parent}')
    return path


def _flatten(tree: Mapping, prefix: str = '') -> Dict[str, Any]:
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def read_params_file(path, node_name: str = SIM_NODE_NAME) -> Dict[str, Any]:
    """
    Read the flat ``ros__parameters`` of ``node_name`` (or of ``/**``) from a params file.

    Sections for ``/**`` apply first, then the node's own (``name`` or ``/ns/name``).
    :raises ConfigError: unreadable or binary file, bad YAML, no section for the node (the
        sections found named)
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except UnicodeDecodeError:
        raise ConfigError(f'parameter file {path}: not a text file (not UTF-8)') from None
    except OSError as exc:
        raise ConfigError(f'cannot read parameter file {path}: {exc.strerror}') from None
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, 'problem_mark', None)
        line = f' line {where.line + 1}' if where is not None else ''
        raise ConfigError(f'parameter file {path}{line}: not valid YAML') from None
    if not isinstance(tree, Mapping):
        raise ConfigError(f'parameter file {path}: top level must be a mapping of node names')
    flat: Dict[str, Any] = {}
    found = False
    for key in sorted(tree, key=lambda k: 0 if str(k) == '/**' else 1):
        name = str(key)
        if name != '/**' and name.rsplit('/', 1)[-1] != node_name:
            continue
        section = tree[key]
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            raise ConfigError(f'parameter file {path}: section {name!r} has no ros__parameters')
        params = section['ros__parameters']
        if not isinstance(params, Mapping):
            raise ConfigError(f'parameter file {path}: {name}.ros__parameters is not a mapping')
        flat.update(_flatten(params))
        found = True
    if not found:
        listed = ', '.join(str(key) for key in tree) or 'none'
        raise ConfigError(f'parameter file {path}: no section for node {node_name!r} or /** '
                          f'(sections found: {listed})')
    return flat


def physical_params_from(flat: Mapping[str, Any], source: str = ''
                         ) -> Tuple[TranselevatorParams, str]:
    """
    Build (params, output_map) from flat sim_node parameters; other known names are skipped.

    :raises ConfigError: an unknown name, an impossible value or an unknown output map
    """
    physical = {}
    known = set(flat_parameter_names())
    where = f'{source}: ' if source else ''
    for name, value in flat.items():
        if name in known:
            physical[name] = value
        elif name not in SIM_SETTINGS and name not in RCL_PARAMETERS:
            close = suggestion(name, known | set(SIM_SETTINGS))
            raise ConfigError(f'{where}unknown parameter {name!r}'
                              + (f' (did you mean {close}?)' if close else ''))
    output_map = flat.get('output_map', SIM_SETTINGS['output_map'].default)
    if output_map not in OUTPUT_MAPS:
        raise ConfigError(f'{where}output_map must be one of {OUTPUT_MAPS}, got {output_map!r}')
    try:
        return TranselevatorParams.from_flat(physical), output_map
    except ParameterError as exc:
        raise ConfigError(f'{where}{exc}') from None


def load_params_file(path=None) -> Tuple[TranselevatorParams, str, Dict[str, Any]]:
    """
    Load a sim_node parameter file: (physical params, output map, all flat values).

    ``path`` None reads the installed ``config/transelevator.yaml`` (Table 1).
    """
    if path is None:
        path = share_file(DEFAULT_PARAMS_FILE)
    flat = read_params_file(path)
    params, output_map = physical_params_from(flat, str(path))
    return params, output_map, flat


def default_params_yaml() -> str:
    """Return the text of ``config/transelevator.yaml``: every sim_node default."""
    tree: Dict[str, Any] = {}
    for name, value in TranselevatorParams().to_flat().items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    for name, setting in SIM_SETTINGS.items():
        tree[name] = setting.default
    return yaml.safe_dump({'/**': {'ros__parameters': tree}}, sort_keys=False)
