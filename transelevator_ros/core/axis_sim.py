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
One axis of the model in output units: the one machine, its states and parameters scaled.

The identification simulates each axis hundreds of times in output units
(docs/identification.md).  An axis of eqs. 40-48 with ``y = (Vomax/qmax) q`` is

.. math::

    \dot y = w, \qquad \dot w = a, \qquad
    \dot a = -a_0 w - a_1 a + b_0 (U - U_h)

with ``a`` the net acceleration in V/s^2 (motor force minus weight), ``a1 = R/L``,
``a0 = km kb (thmax/qmax)/(m L)``, ``b0 = km Vomax/(qmax m L)`` and the holding voltage
``U_h = m g R / km`` (zero off the lift).  That is the machine's axis
(:mod:`~transelevator_ros.core.stop_events`) with ``q = y``, ``v = w`` and ``i = a + g``
(a map, not a second simulator): ``km/m = 1``, ``kb thmax/(L qmax) = a0``, ``R/L = a1``,
``1/L = b0``, gravity ``g = U_h b0 / a1`` (so the held current ``i' = -a1 i + b0 U`` is
``a' = -a1 a + b0 (U - U_h)``), ``R = a1 / b0``, stops at ``y = 0`` and ``y = Vomax``.  It is
run by the compiled kernel where numba is installed, else by the numpy path
(:mod:`.axis_runs`), as :class:`~transelevator_ros.core.discrete.DiscreteModel` runs its
axes, so both give the same outputs to rounding.
"""

from typing import NamedTuple, Tuple

import numpy as np
from scipy.linalg import expm

from .axis_parameters import axis_parameters, AxisStops
from .axis_runs import AxisRunner
from .kernel_loader import compiled_kernel
from .model import FREE

POSITION_TOLERANCE = 1e-12
"""Relative (to Vomax) distance past a stop that is clamped instead of event-located."""


class AxisCoefficients(NamedTuple):
    """The identifiable coefficients of one axis (output units, SI time)."""

    a1: float
    """R/L, 1/s."""
    a0: float
    """km kb (thmax/qmax)/(m L), 1/s^2."""
    b0: float
    """km Vomax/(qmax m L), V/(V s^3)."""
    hold: float
    """Holding voltage m g R / km, V (0 off the lift)."""
    vmax: float
    """Vomax, V: the output at the upper stop."""


class AxisSimulator:
    """
    Exact ZOH simulation of one axis in output units, with its two end stops.

    :param coefficients: :class:`AxisCoefficients`
    :param dt: step, s
    :param chunk: longest window of the numpy path (steps; without numba)
    """

    def __init__(self, coefficients: AxisCoefficients, dt: float, chunk: int = 8192):
        self.c = AxisCoefficients(*(float(v) for v in coefficients))
        self.dt = float(dt)
        a1, a0, b0 = self.c.a1, self.c.a0, self.c.b0
        self.matrix = np.array([[0.0, 1.0, 0.0, 0.0],
                                [0.0, 0.0, 1.0, 0.0],
                                [0.0, -a0, -a1, b0],
                                [0.0, 0.0, 0.0, 0.0]])
        self.phi = expm(self.matrix * self.dt)
        """The free step map on (y, w, a, U - U_h) (4x4; a prediction without stops)."""
        self.gravity = self.c.hold * b0 / a1
        """The machine's gravity in these units: ``i = a + gravity``."""
        free = np.zeros((5, 5))
        free[0, 1], free[1, 2], free[1, 4] = 1.0, 1.0, -self.gravity
        free[2, 1], free[2, 2], free[2, 3] = -a0, -a1, b0
        held = np.zeros((5, 5))
        held[2, 2], held[2, 3] = -a1, b0
        free_map, held_map = expm(free * self.dt), expm(held * self.dt)
        self.stops = AxisStops(axis_parameters(
            free, (free_map, held_map, held_map), 0.0, self.c.vmax, self.gravity, a1 / b0,
            self.dt, self.c.vmax, POSITION_TOLERANCE * self.c.vmax))
        self._runner = AxisRunner(self.stops, lambda mode: free_map if mode == FREE
                                  else held_map, chunk)

    # --- initial state -----------------------------------------------------------------
    def rest_state(self, y0: float) -> Tuple[float, float, float]:
        """State at rest at ``y0`` with zero motor current: (y0, 0, -g in output units)."""
        return (float(y0), 0.0, -self.c.hold * self.c.b0 / self.c.a1)

    # --- modes -------------------------------------------------------------------------
    def mode(self, y: float, w: float, a: float) -> Tuple[int, float, float]:
        """Mode from a state; returns (mode, y, w) put on the stop (DiscreteModel rules)."""
        return self.stops.mode(y, w, a + self.gravity)

    def event_step(self, y: float, w: float, a: float, u: float) -> Tuple[float, float, float]:
        """Advance one step of ``dt`` from (y, w, a) under the net input ``u = U - U_h``."""
        y, w, i = self.stops.step(y, w, a + self.gravity, u + self.c.hold, self.dt)
        return y, w, i - self.gravity

    # --- runs --------------------------------------------------------------------------
    def simulate(self, u, state=None, y0: float = 0.0) -> np.ndarray:
        """
        Return the outputs y (V) at steps 0..N under per-step inputs ``u`` (N,).

        Each input is held over its step.

        :param state: initial (y, w, a); default :meth:`rest_state` at ``y0``
        """
        inputs = np.ascontiguousarray(u, dtype=float)
        y, w, a = self.rest_state(y0) if state is None else (float(v) for v in state)
        y = min(max(y, 0.0), self.c.vmax)
        x0 = (y, w, a + self.gravity)
        states = np.empty((inputs.shape[0], 3))
        if compiled_kernel() is not None:
            self._runner.run_compiled(x0, inputs, states)
        else:
            self._runner.run(x0, inputs, states)
        out = np.empty(inputs.shape[0] + 1)
        out[0] = y
        out[1:] = states[:, 0]
        return out
