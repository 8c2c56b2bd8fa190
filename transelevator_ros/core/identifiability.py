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
What the potentiometer voltage determines: the identifiable combinations of each axis.

docs/identification.md proves it: the output of an axis (eqs. 40-48, y = Vomax q / qmax,
end stops at y = 0 and y = Vomax) depends on its physical parameters only through

============  ===============================  ==============================================
symbol        combination                      determined by
============  ===============================  ==============================================
a1            R/L                              every axis
a0            km kb (thmax/qmax) / (m L)       every axis
b0            km Vomax / (qmax m L)            every axis
c             Vomax / qmax                     the lift z (through the known g, eq. 44)
Vomax         Vomax                            an axis whose recording reaches its upper stop
============  ===============================  ==============================================

with R = Rm + Rc and m the moved mass (Table-1 mass plus payload).  Every combination is a
monomial, so ``log(combination) = E @ log(physical)`` with an integer exponent matrix E; the
tool fits the combinations and, to write a parameter file, solves that linear system for one
physical parameter per combination (:data:`SOLVE_ORDER`, skipping those held by ``--fix``),
holding every other parameter at its given value.
"""

from typing import Dict, Iterable, List, Mapping, NamedTuple, Sequence, Tuple

import numpy as np

from .axis_sim import AxisCoefficients
from .params import AXES, ParameterError, TranselevatorParams

VARIABLES = ('R', 'L', 'km', 'kb', 'm', 'thmax', 'qmax', 'Vomax')
"""Physical quantities of an axis that enter the model (R = Rm + Rc, m = moved mass)."""


class Combination(NamedTuple):
    """One identifiable combination: name, symbol, unit and exponents over VARIABLES."""

    name: str
    symbol: str
    unit: str
    exponents: Tuple[int, ...]


COMBINATIONS: Dict[str, Combination] = {c.symbol: c for c in (
    Combination('R/L', 'a1', '1/s', (1, -1, 0, 0, 0, 0, 0, 0)),
    Combination('km*kb*thmax/(qmax*m*L)', 'a0', '1/s^2', (0, -1, 1, 1, -1, 1, -1, 0)),
    Combination('km*Vomax/(qmax*m*L)', 'b0', 'V/(V s^3)', (0, -1, 1, 0, -1, 0, -1, 1)),
    Combination('Vomax/qmax', 'c', 'V/m', (0, 0, 0, 0, 0, 0, -1, 1)),
    Combination('Vomax', 'Vomax', 'V', (0, 0, 0, 0, 0, 0, 0, 1)),
)}
"""The combinations by symbol (docs/identification.md, section "What is identifiable")."""

SOLVE_ORDER = ('torque_constant', 'back_emf_constant', 'inductance', 'travel',
               'pot_max_voltage', 'motor_resistance', 'mass', 'pot_max_angle')
"""Physical parameters that absorb the fitted combinations, first choice first."""

FIELD_VARIABLE = {'motor_resistance': 'R', 'inductance': 'L', 'torque_constant': 'km',
                  'back_emf_constant': 'kb', 'mass': 'm', 'pot_max_angle': 'thmax',
                  'travel': 'qmax', 'pot_max_voltage': 'Vomax'}
"""Which VARIABLES entry each solvable field sets (R through Rm, m through the mass)."""


class SolveError(ValueError):
    """The fitted combinations cannot be turned into physical parameters (says why)."""


def axis_variables(params: TranselevatorParams, axis: int) -> np.ndarray:
    """Values of :data:`VARIABLES` for axis ``axis`` (0 = x, 1 = z, 2 = y)."""
    ax = params.axes[axis]
    return np.array([ax.resistance, ax.inductance, ax.torque_constant, ax.back_emf_constant,
                     params.moved_mass(axis), ax.pot_max_angle, ax.travel,
                     ax.pot_max_voltage])


def combination_value(symbol: str, params: TranselevatorParams, axis: int) -> float:
    """Value of combination ``symbol`` for axis ``axis`` of ``params``."""
    exponents = np.array(COMBINATIONS[symbol].exponents, dtype=float)
    return float(np.exp(exponents @ np.log(axis_variables(params, axis))))


def coefficients(params: TranselevatorParams, axis: int) -> AxisCoefficients:
    """Return the output-unit coefficients of one axis (eqs. 40-48 scaled by Vomax/qmax)."""
    ax = params.axes[axis]
    hold = params.moved_mass(axis) * params.axis_gravity(axis) * ax.resistance / (
        ax.torque_constant)
    return AxisCoefficients(combination_value('a1', params, axis),
                            combination_value('a0', params, axis),
                            combination_value('b0', params, axis), hold, ax.pot_max_voltage)


def identifiable(axis: int, gravity: float, upper_stop: bool) -> Tuple[str, ...]:
    """Symbols identifiable on ``axis`` from its pot voltage (see the module table)."""
    symbols = ['a1', 'a0', 'b0']
    if AXES[axis] == 'z' and gravity > 0.0:
        symbols.append('c')
    if upper_stop:
        symbols.append('Vomax')
    return tuple(symbols)


def choose_solved(symbols: Sequence[str], held: Iterable[str]) -> Tuple[str, ...]:
    """
    Physical fields (one per combination) that absorb ``symbols``, in :data:`SOLVE_ORDER`.

    A field is taken when its exponent column raises the rank of the system.

    :param held: field names the user holds (``--fix``): never taken
    :raises SolveError: the held fields leave a combination with nothing to absorb it
    """
    held = set(held)
    rows = np.array([COMBINATIONS[s].exponents for s in symbols], dtype=float)
    chosen: List[str] = []
    columns = np.zeros((len(symbols), 0))
    for name in SOLVE_ORDER:
        if name in held or len(chosen) == len(symbols):
            continue
        column = rows[:, VARIABLES.index(FIELD_VARIABLE[name])][:, None]
        trial = np.hstack((columns, column))
        if np.linalg.matrix_rank(trial) > columns.shape[1]:
            columns = trial
            chosen.append(name)
    if len(chosen) < len(symbols):
        raise SolveError(f'the held parameters ({", ".join(sorted(held))}) leave the fitted '
                         f'combinations {", ".join(COMBINATIONS[s].name for s in symbols)} '
                         'without enough free physical parameters to absorb them')
    return tuple(chosen)


def solve_axis(params: TranselevatorParams, axis: int, values: Mapping[str, float],
               solved: Sequence[str]) -> Dict[str, float]:
    """
    Flat parameter values of ``solved`` fields that give the combinations ``values``.

    Every other parameter keeps its value in ``params``.  Solves ``E_S log p_S = log v -
    E_rest log p_rest`` exactly (E_S square, invertible by :func:`choose_solved`).

    :raises SolveError: a solution outside the physical range (Rm or the mass <= 0, ...)
    """
    symbols = list(values)
    rows = np.array([COMBINATIONS[s].exponents for s in symbols], dtype=float)
    logs = np.log(axis_variables(params, axis))
    columns = [VARIABLES.index(FIELD_VARIABLE[name]) for name in solved]
    rest = [j for j in range(len(VARIABLES)) if j not in columns]
    rhs = np.log([values[s] for s in symbols]) - rows[:, rest] @ logs[rest]
    solution = np.exp(np.linalg.solve(rows[:, columns], rhs))
    name = AXES[axis]
    ax = params.axes[axis]
    flat = {}
    for field, value in zip(solved, solution):
        if field == 'motor_resistance':
            value -= ax.circuit_resistance
        elif field == 'mass':
            value -= params.payload_mass
        flat[f'{name}.{field}'] = float(value)
    try:
        params.with_flat(flat)
    except ParameterError as exc:
        raise SolveError(f'the fitted combinations need {exc}; hold other parameters '
                         '(--fix) so that it can stay physical') from None
    return flat
