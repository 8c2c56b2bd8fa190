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
Physical parameters of the transelevator, with Table 1 of Rubio et al. (2014) as defaults.

One field per physical quantity per axis; everything derived (R = Rm + Rc, the transmission
thmax/qmax, the matrices) is computed by a property or by :mod:`transelevator_ros.model`,
never stored.  Values are validated at construction and every error names the parameter,
the axis and the value.

The flat names (``x.motor_resistance``, ``gravity``, ...) are the ROS parameter names of the
nodes and the keys of ``config/transelevator.yaml``.
"""

from dataclasses import dataclass, fields, replace
import math
from typing import Dict, Mapping, NamedTuple, Tuple

from . import paper

AXES = ('x', 'z', 'y')
"""Axis names in state order: travel (link 1), lift (link 2), fork (link 3)."""


class ParameterError(ValueError):
    """A physical parameter is non-finite, out of its physical range, or unknown."""


class FieldSpec(NamedTuple):
    """Metadata of one per-axis physical parameter."""

    symbol: str
    unit: str
    description: str
    lower: float
    lower_inclusive: bool
    upper: float


AXIS_FIELDS: Dict[str, FieldSpec] = {
    'motor_resistance': FieldSpec(
        'Rm', 'ohm', 'motor armature resistance Rm (eq. 16, Table 1)', 1e-3, True, 1e4),
    'circuit_resistance': FieldSpec(
        'Rc', 'ohm', 'actuator circuit series resistance Rc (eq. 19, Table 1)', 0.0, True, 1e4),
    'inductance': FieldSpec(
        'L', 'H', 'motor armature inductance L (eq. 16, Table 1)', 1e-6, True, 10.0),
    'torque_constant': FieldSpec(
        'km', 'N/A', 'motor constant km, force on the link per ampere (eq. 23, Table 1)',
        1e-6, True, 1e5),
    'back_emf_constant': FieldSpec(
        'kb', 'V s/rad', 'back-emf constant kb (eq. 17, Table 1)', 1e-6, True, 1e3),
    'mass': FieldSpec(
        'm', 'kg', 'moved mass (x: m13, z: m23, y: m3; eqs. 13-15, Table 1)', 1e-3, True, 1e4),
    'pot_max_angle': FieldSpec(
        'thmax', 'rad', 'potentiometer (motor) angle at full travel thmax (eq. 24, Table 1)',
        1e-2, True, 1e3),
    'travel': FieldSpec(
        'qmax', 'm', 'travel of the link, 0 <= q <= qmax (xmax, zmax, ymax; Table 1)',
        1e-3, True, 100.0),
    'pot_max_voltage': FieldSpec(
        'Vomax', 'V', 'potentiometer voltage at full travel Vomax (eq. 26, Table 1)',
        1e-3, True, 1e3),
}
"""
Per-axis fields: symbol, unit, description and the accepted range (lower, upper).

The ranges are wide (Table 1 sits well inside each) but finite and away from zero, so that
every parameter set inside them gives a model whose stepping stays finite (property-tested in
``test/test_model_properties.py``).
"""

GRAVITY_SPEC = FieldSpec(
    'g', 'm/s^2', 'gravitational acceleration, acting on the lift z only (eq. 44)',
    0.0, True, 100.0)

PAYLOAD_SPEC = FieldSpec(
    'mp', 'kg', 'payload on the fork, added to the moved mass of every axis (eqs. 12-15)',
    0.0, True, 1e3)

GLOBAL_FIELDS: Dict[str, FieldSpec] = {'gravity': GRAVITY_SPEC, 'payload_mass': PAYLOAD_SPEC}
"""Parameters that are not per axis, under their flat names."""


@dataclass(frozen=True)
class AxisParams:
    """
    Parameters of one axis: DC motor, actuator circuit, moved mass and potentiometer.

    Fields are SI (the motor constant km is used as a force per ampere, N/A, as the paper
    does with its prismatic links).  See :data:`AXIS_FIELDS` for symbols and ranges.
    """

    motor_resistance: float
    circuit_resistance: float
    inductance: float
    torque_constant: float
    back_emf_constant: float
    mass: float
    pot_max_angle: float
    travel: float
    pot_max_voltage: float

    @property
    def resistance(self) -> float:
        """Total loop resistance R = Rm + Rc (ohm), eqs. 28-29."""
        return self.motor_resistance + self.circuit_resistance

    @property
    def transmission(self) -> float:
        """Motor angle per metre of travel thmax/qmax (rad/m), eq. 24."""
        return self.pot_max_angle / self.travel


TABLE1_AXES: Dict[str, AxisParams] = {
    axis: AxisParams(*values) for axis, values in paper.TABLE1.items()}
"""Table 1 of the paper, per axis (:data:`transelevator_ros.core.paper.TABLE1`)."""

TABLE1_GRAVITY = paper.GRAVITY
"""Gravity used on the lift (eq. 44), m/s^2."""


def check_value(name: str, spec: FieldSpec, value, axis: str = '') -> float:
    """
    Return ``value`` as a float, or raise :class:`ParameterError` naming it.

    :param name: the parameter's field name
    :param spec: its physical range
    :param value: the candidate value
    :param axis: the axis name, empty for a global parameter
    """
    where = f'{axis}.{name}' if axis else name
    if isinstance(value, bool):
        raise ParameterError(f'parameter {where} must be a number, got {value!r}')
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(
            f'parameter {where} must be a number, got {value!r}') from None
    if not math.isfinite(number):
        raise ParameterError(f'parameter {where} must be finite, got {number!r}')
    too_low = number < spec.lower if spec.lower_inclusive else number <= spec.lower
    if too_low or number > spec.upper:
        low = '[' if spec.lower_inclusive else '('
        raise ParameterError(
            f'parameter {where} = {number!r} {spec.unit} is outside its physical range '
            f'{low}{spec.lower!r}, {spec.upper!r}]')
    return number


@dataclass(frozen=True)
class TranselevatorParams:
    """
    All physical parameters of the machine: one :class:`AxisParams` per axis, gravity, payload.

    The payload (kg on the fork) is carried by every axis: the fork moves it, the lift lifts it
    and the travel carries it, so it adds to each moved mass as m3 adds to m23 and m13
    (eqs. 12-15).  Validated at construction: a non-finite value, or one outside its physical
    range (:data:`AXIS_FIELDS`, :data:`GLOBAL_FIELDS`), raises :class:`ParameterError` naming
    parameter, axis and value.
    """

    x: AxisParams = TABLE1_AXES['x']
    z: AxisParams = TABLE1_AXES['z']
    y: AxisParams = TABLE1_AXES['y']
    gravity: float = TABLE1_GRAVITY
    payload_mass: float = 0.0

    def __post_init__(self):
        for axis in AXES:
            axis_params = getattr(self, axis)
            if not isinstance(axis_params, AxisParams):
                raise ParameterError(
                    f'axis {axis} must be AxisParams, got {type(axis_params).__name__}')
            checked = {
                f.name: check_value(f.name, AXIS_FIELDS[f.name],
                                    getattr(axis_params, f.name), axis)
                for f in fields(AxisParams)}
            object.__setattr__(self, axis, AxisParams(**checked))
        for name, spec in GLOBAL_FIELDS.items():
            object.__setattr__(self, name, check_value(name, spec, getattr(self, name)))

    @property
    def axes(self) -> Tuple[AxisParams, AxisParams, AxisParams]:
        """Return the three axes in state order (x, z, y)."""
        return (self.x, self.z, self.y)

    def axis_gravity(self, index: int) -> float:
        """Gravitational acceleration acting on axis ``index`` (only the lift z, eq. 44)."""
        return self.gravity if AXES[index] == 'z' else 0.0

    def moved_mass(self, index: int) -> float:
        """Mass moved by axis ``index`` (kg): its Table-1 mass plus the payload."""
        return self.axes[index].mass + self.payload_mass

    def to_flat(self) -> Dict[str, float]:
        """Return the parameters under their flat names (``x.motor_resistance``, ...)."""
        flat = {}
        for axis in AXES:
            for f in fields(AxisParams):
                flat[f'{axis}.{f.name}'] = getattr(getattr(self, axis), f.name)
        for name in GLOBAL_FIELDS:
            flat[name] = getattr(self, name)
        return flat

    def with_flat(self, values: Mapping[str, object]) -> 'TranselevatorParams':
        """
        Return a copy with the flat-named ``values`` changed, validated all together.

        :raises ParameterError: an unknown name, or any invalid value (nothing is applied)
        """
        per_axis = {axis: {} for axis in AXES}
        globals_ = {name: getattr(self, name) for name in GLOBAL_FIELDS}
        for name, value in values.items():
            if name in GLOBAL_FIELDS:
                globals_[name] = value
                continue
            axis, _, field_name = name.partition('.')
            if axis not in per_axis or field_name not in AXIS_FIELDS:
                raise ParameterError(
                    f'unknown parameter {name!r}; known: {", ".join(flat_parameter_names())}')
            per_axis[axis][field_name] = value
        return TranselevatorParams(
            **{axis: replace(getattr(self, axis), **per_axis[axis]) for axis in AXES},
            **globals_)

    @classmethod
    def from_flat(cls, values: Mapping[str, object]) -> 'TranselevatorParams':
        """Table 1 with the flat-named ``values`` applied (see :meth:`with_flat`)."""
        return cls().with_flat(values)


def flat_parameter_names() -> Tuple[str, ...]:
    """All flat physical parameter names, in a stable order."""
    return tuple(f'{axis}.{name}' for axis in AXES for name in AXIS_FIELDS) + tuple(
        GLOBAL_FIELDS)


def flat_parameter_spec(name: str) -> FieldSpec:
    """Return the :class:`FieldSpec` of a flat parameter name."""
    if name in GLOBAL_FIELDS:
        return GLOBAL_FIELDS[name]
    axis, _, field_name = name.partition('.')
    if axis not in AXES or field_name not in AXIS_FIELDS:
        raise ParameterError(f'unknown parameter {name!r}')
    return AXIS_FIELDS[field_name]
