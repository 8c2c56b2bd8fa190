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
The simulator's ROS parameters: declarations with descriptors, type coercion, validation.

Declared from one table (:func:`parameter_table`: the physical parameters of
:mod:`transelevator_ros.core.params`, then the settings of
:data:`transelevator_ros.core.settings.SIM_SETTINGS`), so the docs and the shipped params file
are generated from the same source.  Everything here uses rclpy's public API:

- the node is created with ``automatically_declare_parameters_from_overrides``, so every value
  given at start (``-p``, ``--params-file``) is visible; an unknown name (a typo in a file)
  fails the start with the name, and a known one is re-declared with its descriptor and the
  given value, an integer accepted for a double;
- a pre-set callback converts an integer to a double at run time too
  (``ros2 param set ... x.mass 3``), so start and run time accept the same values.
"""

import math
from typing import Dict, List, NamedTuple, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.faults import Fault, FaultError, parse_faults
from ..core.model import ModelError, OUTPUT_MAPS, TranselevatorModel
from ..core.parameter_names import unknown_message
from ..core.params import (flat_parameter_names, flat_parameter_spec, ParameterError,
                           TranselevatorParams)
from ..core.settings import RCL_PARAMETERS, SIM_SETTINGS

READ_ONLY_SETTINGS = ('physics_rate', 'seed', 'publish_clock', 'diagnostics_rate', 'lockstep',
                      'command_reliability', 'publish_axis_topics')
"""Settings fixed at start (the step grid, the noise stream, the publishers and timers)."""

CONSTRAINTS = {
    'output_map': "one of 'sensor', 'printed'",
    'initial_position': '3 values (x z y), each in [0, travel] m',
    'voltage_limit': '3 values (x z y), each in [0, 1000] V',
    'joint_names': '3 distinct non-empty names (x z y)',
    'publish_rate': 'at most physics_rate',
    'command_reliability': "'reliable' or 'best_effort'",
}
"""additional_constraints of the settings whose rules a range cannot express."""

RELIABILITIES = ('reliable', 'best_effort')


class StartupError(Exception):
    """The node cannot start with its parameters (one line saying which and why)."""


class Declaration(NamedTuple):
    """One parameter: name, default, descriptor."""

    name: str
    default: object
    descriptor: ParameterDescriptor


def _describe(description: str, unit: str, read_only: bool = False, lower=None, upper=None,
              integer: bool = False, constraints: str = '') -> ParameterDescriptor:
    text = f'{description} [{unit}]' if unit else description
    descriptor = ParameterDescriptor(description=text, read_only=read_only,
                                     additional_constraints=constraints)
    if lower is not None and upper is not None:
        if integer:
            descriptor.integer_range = [IntegerRange(from_value=int(lower), to_value=int(upper),
                                                     step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(lower), to_value=float(upper), step=0.0)]
    return descriptor


def parameter_table() -> List[Declaration]:
    """Every parameter of sim_node, in declaration order: physical, then settings."""
    table = []
    physical = TranselevatorParams().to_flat()
    for name in flat_parameter_names():
        spec = flat_parameter_spec(name)
        table.append(Declaration(name, physical[name], _describe(
            f'{spec.symbol}: {spec.description}', spec.unit, lower=spec.lower,
            upper=spec.upper)))
    for name, setting in SIM_SETTINGS.items():
        integer = isinstance(setting.default, int) and not isinstance(setting.default, bool)
        scalar = isinstance(setting.default, (int, float)) and not isinstance(
            setting.default, bool)
        table.append(Declaration(name, setting.default, _describe(
            setting.description, setting.unit, name in READ_ONLY_SETTINGS,
            setting.lower if scalar else None, setting.upper if scalar else None, integer,
            CONSTRAINTS.get(name, ''))))
    table.extend(brake_table())
    return table


# --- lift holding brake (docs/sim_node.md, "Lift holding brake") --------------------------
LIFT_BRAKE = 'lift_brake'
"""Parameter: the lift's holding brake, engaged at 0 V after a watchdog cut-off."""


def brake_table() -> List[Declaration]:
    """Return the brake's declaration (a block of its own, read at start and run time)."""
    return [Declaration(LIFT_BRAKE, False, _describe(
        'a holding brake on the lift: engaged when the watchdog cuts the lift to 0 V (it '
        'then stays where it is instead of sinking), released by its next command; off: '
        "the paper's machine", ''))]


def _kind(value) -> str:
    if isinstance(value, bool):
        return 'boolean'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, (list, tuple)) or hasattr(value, 'typecode'):
        kinds = {_kind(v) for v in value}
        return f'{kinds.pop()} array' if len(kinds) == 1 else 'array'
    return type(value).__name__


def coerce(name: str, default, given):
    """
    Return ``given`` for a parameter declared with ``default``, type-checked.

    An integer (array) is accepted for a double (array) and converted: a params file may say
    ``mass: 3``.  Any other mismatch raises :class:`StartupError`.
    """
    expected, got = _kind(default), _kind(given)
    if expected == got:
        return list(given) if isinstance(default, list) else given
    if expected == 'double' and got == 'integer':
        return float(given)
    if expected == 'double array' and got in ('integer array', 'array') and all(
            _kind(v) in ('integer', 'double') for v in given):
        return [float(v) for v in given]
    raise StartupError(f'parameter {name} must be a {expected}, got {got} {given!r}')


def declare_all(node: Node, foreign: Sequence[str] = ()) -> None:
    """
    Declare every parameter on ``node`` (created with automatic declaration of overrides).

    :param foreign: names given to the process for another node (the fleet's own settings,
        which ``-p`` or a ``/**`` section hands to every node): undeclared, not unknown
    :raises StartupError: an unknown parameter given at start, or a value of the wrong type
    """
    for name in foreign:
        if node.has_parameter(name):
            node.undeclare_parameter(name)
    given = {name: node.get_parameter(name).value
             for name in node.list_parameters([], 0).names}
    table = parameter_table()
    known = {entry.name for entry in table}
    unknown = sorted(name for name in given if name not in known and name not in RCL_PARAMETERS
                     and not name.startswith('qos_overrides.'))
    if unknown:
        raise StartupError(unknown_message(unknown, known) + ' (sim_node --help lists them)')
    for entry in table:
        value = entry.default
        if entry.name in given:
            value = coerce(entry.name, entry.default, given[entry.name])
            node.undeclare_parameter(entry.name)
        try:
            node.declare_parameter(entry.name, value, entry.descriptor, ignore_override=True)
        except ParameterException as exc:
            raise StartupError(f'parameter {entry.name}: {exc}') from None


def integers_as_doubles(node: Node):
    """Return a pre-set callback that turns an integer for a double parameter into a double."""
    def convert(parameters: List[Parameter]) -> List[Parameter]:
        converted = []
        for parameter in parameters:
            if node.has_parameter(parameter.name):
                current = node.get_parameter(parameter.name).type_
                value = parameter.value
                if (current == Parameter.Type.DOUBLE
                        and parameter.type_ == Parameter.Type.INTEGER):
                    parameter = Parameter(parameter.name, Parameter.Type.DOUBLE, float(value))
                elif (current == Parameter.Type.DOUBLE_ARRAY
                        and parameter.type_ == Parameter.Type.INTEGER_ARRAY):
                    parameter = Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                                          [float(v) for v in value])
            converted.append(parameter)
        return converted
    return convert


def current_values(node: Node) -> Dict[str, object]:
    """Return every sim_node parameter's current value."""
    names = list(flat_parameter_names()) + list(SIM_SETTINGS)
    return {name: node.get_parameter(name).value for name in names}


class Built(NamedTuple):
    """What the node is built from, after validation."""

    model: TranselevatorModel
    position: List[float]
    limits: List[float]
    names: List[str]
    faults: Sequence[Fault] = ()


def validate(values: Dict[str, object]) -> Built:
    """
    Check a complete set of parameter values; return what the node is built from.

    :raises ParameterError: the first impossible value, with the reason
    """
    physical = {name: values[name] for name in flat_parameter_names()}
    params = TranselevatorParams.from_flat(physical)
    if values['output_map'] not in OUTPUT_MAPS:
        raise ParameterError(f'output_map must be one of {OUTPUT_MAPS}, '
                             f'got {values["output_map"]!r}')
    if values['command_reliability'] not in RELIABILITIES:
        raise ParameterError(f'command_reliability must be one of {RELIABILITIES}, '
                             f'got {values["command_reliability"]!r}')
    model = TranselevatorModel(params, values['output_map'])
    position = [float(v) for v in values['initial_position']]
    if len(position) != 3:
        raise ParameterError(f'initial_position must have 3 values (x z y), got {position}')
    try:
        model.initial_state(position)
    except ModelError as exc:
        raise ParameterError(f'initial_position: {exc}') from None
    for name in ('physics_rate', 'publish_rate', 'command_timeout', 'sensor_noise_std',
                 'real_time_factor', 'diagnostics_rate', 'max_lag'):
        value = values[name]
        setting = SIM_SETTINGS[name]
        if not math.isfinite(value) or not setting.lower <= value <= setting.upper:
            raise ParameterError(f'{name} = {value!r} {setting.unit} is outside '
                                 f'[{setting.lower}, {setting.upper}]')
    if values['publish_rate'] > values['physics_rate']:
        raise ParameterError(f'publish_rate = {values["publish_rate"]!r} Hz exceeds '
                             f'physics_rate = {values["physics_rate"]!r} Hz')
    limits = [float(v) for v in values['voltage_limit']]
    low, high = SIM_SETTINGS['voltage_limit'].lower, SIM_SETTINGS['voltage_limit'].upper
    if len(limits) != 3 or not all(math.isfinite(v) and low <= v <= high for v in limits):
        raise ParameterError(f'voltage_limit must be 3 values in [{low}, {high}] V, '
                             f'got {limits}')
    names = list(values['joint_names'])
    if len(names) != 3 or not all(names) or len(set(names)) != 3:
        raise ParameterError(f'joint_names must be 3 distinct non-empty names, got {names}')
    try:
        faults = parse_faults(values['faults'])
    except FaultError as exc:
        raise ParameterError(str(exc)) from None
    return Built(model, position, limits, names, faults)


def _type_name(value) -> str:
    kind = _kind(value)
    return {'double array': 'double[]', 'string array': 'string[]'}.get(kind, kind)


def markdown_table() -> str:
    """Return the parameter reference of docs/sim_node.md (kept equal by a test)."""
    lines = ['| name | type | default | range | run time | description |',
             '|---|---|---|---|---|---|']
    for entry in parameter_table():
        descriptor = entry.descriptor
        span = ''
        if descriptor.floating_point_range:
            r = descriptor.floating_point_range[0]
            span = f'[{r.from_value:g}, {r.to_value:g}]'
        elif descriptor.integer_range:
            r = descriptor.integer_range[0]
            span = f'[{r.from_value}, {r.to_value}]'
        if descriptor.additional_constraints:
            span = f'{span} {descriptor.additional_constraints}'.strip()
        default = entry.default
        shown = ', '.join(f'{v:g}' if isinstance(v, float) else str(v) for v in default) \
            if isinstance(default, list) else (
                f'{default:g}' if isinstance(default, float) else str(default).lower()
                if isinstance(default, bool) else str(default))
        changeable = 'read-only' if descriptor.read_only else 'yes'
        text = descriptor.description.replace('|', '\\|')
        lines.append(f'| `{entry.name}` | {_type_name(default)} | {shown} | {span} | '
                     f'{changeable} | {text} |')
    return '\n'.join(lines)


def help_text() -> str:
    """Return the parameter list printed by ``sim_node --help``."""
    lines = ['parameters (--ros-args -p name:=value, or --params-file FILE.yaml keyed /**:):']
    for entry in parameter_table():
        flag = ' (read-only)' if entry.descriptor.read_only else ''
        lines.append(f'  {entry.name} = {entry.default!r}{flag}')
        lines.append(f'      {entry.descriptor.description}')
    return '\n'.join(lines)
