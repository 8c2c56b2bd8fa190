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

r"""
The motor-actuator-structure model of the transelevator (Rubio et al. 2014), pure numpy.

This module never imports rclpy: the nodes translate messages to and from its arrays.

State, input and output vectors (eq. 39), SI units except the paper's volts:

=====  ======  ===========================================  ======
index  symbol  meaning                                      unit
=====  ======  ===========================================  ======
X1     x1      travel position along the aisle (link 1)     m
X2     x1'     travel velocity                              m/s
X3     im1     travel motor current                         A
X4     z2      lift height (link 2, gravity acts)           m
X5     z2'     lift velocity                                m/s
X6     im2     lift motor current                           A
X7     y3      fork position (link 3)                       m
X8     y3'     fork velocity                                m/s
X9     im3     fork motor current                           A
U1-U3  Vf1-3   actuator supply voltages                     V
Y1-Y3  Vo1-3   potentiometer voltages                       V
=====  ======  ===========================================  ======

Per axis, with moved mass m, R = Rm + Rc and g_axis = g on z only (eqs. 40-48):

.. math::

    \dot q = v, \qquad
    \dot v = \frac{k_m}{m} i - g_{axis}, \qquad
    \dot i = -\frac{k_b \theta_{max}}{L q_{max}} v - \frac{R}{L} i + \frac{U}{L}

Compact form (eq. 53): ``X' = A X + B U + F``.  Outputs, by default the sensor's physics of
eqs. 24-26 and 30: ``Y = Vomax * q / qmax``; the C printed in eqs. 49-51/54,
``Y = (Vomax / thmax) * q``, is available as ``output_map='printed'`` for reproduction
(docs/model.md explains why it is taken as a misprint).

Travel limits 0 <= q <= qmax (section 3.1) are an inelastic end stop, see
:class:`transelevator_ros.core.discrete.DiscreteModel`.  The moved mass m of each axis is its
Table-1 mass plus the payload on the fork (:meth:`TranselevatorParams.moved_mass`).
"""

import math

import numpy as np

from .params import AXES, TranselevatorParams

N_STATES = 9
N_INPUTS = 3
N_OUTPUTS = 3

OUTPUT_MAPS = ('sensor', 'printed')
"""``sensor``: Y = Vomax q / qmax (eqs. 24-26, 30); ``printed``: Y = Vomax q / thmax (eq. 54)."""

FREE, HELD_LOWER, HELD_UPPER = 0, -1, 1
"""Mode of an axis: moving freely, or held at its lower or upper end stop."""

MAX_INPUT_VOLTAGE = 1e4
"""V: the model refuses inputs beyond this (no actuator circuit of this kind sees 10 kV)."""


class ModelError(ValueError):
    """An invalid state, input or step for the model (names what and where)."""


def _position_index(axis: int) -> int:
    return 3 * axis


class TranselevatorModel:
    """
    Continuous-time model of eqs. 40-53 for given parameters.

    :param params: physical parameters, Table 1 by default
    :param output_map: ``'sensor'`` (default, eqs. 24-26/30) or ``'printed'`` (eq. 54)
    """

    def __init__(self, params: TranselevatorParams = None, output_map: str = 'sensor'):
        if params is None:
            params = TranselevatorParams()
        if not isinstance(params, TranselevatorParams):
            raise ModelError(f'params must be TranselevatorParams, got {type(params).__name__}')
        if output_map not in OUTPUT_MAPS:
            raise ModelError(f'output_map must be one of {OUTPUT_MAPS}, got {output_map!r}')
        self.params = params
        self.output_map = output_map
        self.A = self._build_a()
        self.B = self._build_b()
        self.F = self._build_f()
        self.C = self.output_matrix(output_map)
        self.lower_bounds = np.zeros(N_INPUTS)
        self.upper_bounds = np.array([ax.travel for ax in params.axes])
        # current that balances gravity: the net force km*i - m*g changes sign there
        self.balance_currents = np.array([
            params.moved_mass(k) * params.axis_gravity(k) / ax.torque_constant
            for k, ax in enumerate(params.axes)])

    # --- matrices (eq. 53, 54) -------------------------------------------------------------
    def axis_block(self, axis: int) -> np.ndarray:
        """Return the 3x3 block of A for axis ``axis`` (0 = x, 1 = z, 2 = y), eqs. 40-48."""
        ax = self.params.axes[axis]
        return np.array([
            [0.0, 1.0, 0.0],
            [0.0, 0.0, ax.torque_constant / self.params.moved_mass(axis)],
            [0.0, -ax.back_emf_constant * ax.transmission / ax.inductance,
             -ax.resistance / ax.inductance],
        ])

    def _build_a(self) -> np.ndarray:
        a = np.zeros((N_STATES, N_STATES))
        for k in range(N_INPUTS):
            a[3 * k:3 * k + 3, 3 * k:3 * k + 3] = self.axis_block(k)
        return a

    def _build_b(self) -> np.ndarray:
        b = np.zeros((N_STATES, N_INPUTS))
        for k, ax in enumerate(self.params.axes):
            b[3 * k + 2, k] = 1.0 / ax.inductance
        return b

    def _build_f(self) -> np.ndarray:
        f = np.zeros(N_STATES)
        for k in range(N_INPUTS):
            f[3 * k + 1] = -self.params.axis_gravity(k)
        return f

    def output_matrix(self, output_map: str = 'sensor') -> np.ndarray:
        """
        Return C (3x9) for ``output_map``.

        ``'sensor'``: Vomax/qmax on each position (eqs. 24-26, 30);
        ``'printed'``: Vomax/thmax (eqs. 49-51, 54, a misprint kept for reproduction).
        """
        if output_map not in OUTPUT_MAPS:
            raise ModelError(f'output_map must be one of {OUTPUT_MAPS}, got {output_map!r}')
        c = np.zeros((N_OUTPUTS, N_STATES))
        for k, ax in enumerate(self.params.axes):
            scale = ax.travel if output_map == 'sensor' else ax.pot_max_angle
            c[k, _position_index(k)] = ax.pot_max_voltage / scale
        return c

    # --- evaluation ------------------------------------------------------------------------
    def dynamics(self, t: float, x, u) -> np.ndarray:
        """Free dynamics X' = A X + B U + F (eq. 53, no end stops), for ODE solvers."""
        del t
        return self.A @ np.asarray(x, dtype=float) + self.B @ np.asarray(u, dtype=float) + self.F

    def output(self, x) -> np.ndarray:
        """Return the outputs Y = C X (V) of a state (9,) or a trajectory (n, 9)."""
        return np.asarray(x, dtype=float) @ self.C.T

    def motor_force(self, x) -> np.ndarray:
        """Motor force on each link km*i (N), eq. 23; ``x`` (9,) or (n, 9)."""
        x = np.asarray(x, dtype=float)
        km = np.array([ax.torque_constant for ax in self.params.axes])
        return x[..., 2::3] * km

    def positions(self, x) -> np.ndarray:
        """Positions (x1, z2, y3) in m of a state (9,) or trajectory (n, 9)."""
        return np.asarray(x, dtype=float)[..., 0::3]

    def initial_state(self, position=(0.0, 0.0, 0.0)) -> np.ndarray:
        """
        State at rest at ``position`` (m, x z y), zero velocity and current.

        :raises ModelError: a non-finite position or one outside [0, qmax]
        """
        position = np.asarray(position, dtype=float)
        if position.shape != (N_INPUTS,):
            raise ModelError(f'initial position must have 3 values (x z y), got {position.shape}')
        for k, q in enumerate(position):
            if not math.isfinite(q) or q < 0.0 or q > self.upper_bounds[k]:
                raise ModelError(
                    f'initial position of axis {AXES[k]} = {float(q)!r} m is outside its travel '
                    f'[0, {float(self.upper_bounds[k])!r}] m')
        x = np.zeros(N_STATES)
        x[0::3] = position
        return x

    def augmented_axis_matrix(self, axis: int, mode: int) -> np.ndarray:
        """
        Continuous 5x5 matrix of axis ``axis`` acting on ``[q, v, i, U, 1]``.

        ``mode`` FREE gives eqs. 40-48 with gravity as the constant column; a held mode gives
        the end-stop dynamics: q and v frozen (v = 0, so no back emf), the current's own
        first-order dynamics ``i' = -(R/L) i + U/L``.
        """
        ax = self.params.axes[axis]
        m = np.zeros((5, 5))
        m[2, 2] = -ax.resistance / ax.inductance
        m[2, 3] = 1.0 / ax.inductance
        if mode == FREE:
            m[:3, :3] = self.axis_block(axis)
            m[1, 4] = -self.params.axis_gravity(axis)
        return m
