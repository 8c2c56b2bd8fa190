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
One axis's parameter vector from the model (its kind of motion chosen), and its Python face.

:func:`axis_parameters` builds the vector the machine's functions (:mod:`.stop_events`) take;
:class:`AxisStops` runs them by the interpreter for one axis (mode, rest, one event step).
"""

import math
from typing import Dict

import numpy as np
from scipy.linalg import expm

from .model import HELD_LOWER, HELD_UPPER
from .stop_events import (A0, axis_mode, BALANCE, C4, CHECK_FRACTIONS, CLOSED_FORM,
                          CLOSED_FORM_TOLERANCE, closed_state, DT, event_step, F0, KIND, L1, L2,
                          LOWER, LOWER_DECAY, LOWER_GAIN, MA, MB, MC, MG, MR, N_PARAMETERS,
                          POSITION_TOLERANCE, RATE, REFERENCE_VOLTAGE, RESISTANCE, SERIES,
                          TOLERANCE, UPPER, UPPER_DECAY, UPPER_GAIN)


def _closed_form_agrees(p, matrix, dt: float, travel: float) -> bool:
    """Whether :func:`closed_state` is within CLOSED_FORM_TOLERANCE of ``expm`` up to dt."""
    l1, l2 = p[L1], p[L2]
    if l1 == 0 or l2 == 0 or not abs(l2 - l1) > 1e-6 * abs(l2):
        return False
    # natural sizes of q, v, i, U, 1: travel, and the terminal speed and held current
    # under REFERENCE_VOLTAGE; errors are compared with the size of the row's state
    scale = np.array([travel, REFERENCE_VOLTAGE * p[MB] / p[MC],
                      REFERENCE_VOLTAGE * p[MB] / p[MR], REFERENCE_VOLTAGE, 1.0])
    unforced = list(p)
    unforced[MG] = 0.0   # the columns of q, v, i, U: no gravity (the constant column's)
    for fraction in CHECK_FRACTIONS:
        t = dt * fraction
        exact = expm(matrix * t)[:3]
        try:
            columns = [closed_state(unforced, *unit[:4], t) for unit in np.eye(4)]
            columns.append(closed_state(p, 0.0, 0.0, 0.0, 0.0, t))
        except (OverflowError, ZeroDivisionError, ValueError):
            return False
        error = np.abs(np.array(columns).T - exact) * scale[None, :] / scale[:3, None]
        if not np.all(error <= CLOSED_FORM_TOLERANCE):
            return False
    return True


def axis_parameters(matrix: np.ndarray, maps, lower: float, upper: float, balance: float,
                    resistance: float, dt: float, travel: float,
                    tolerance: float = POSITION_TOLERANCE) -> np.ndarray:
    """
    Return the parameter vector of one axis (slots above), its kind of motion chosen.

    :param matrix: the continuous 5x5 free matrix on ``[q, v, i, U, 1]``
        (:meth:`~transelevator_ros.core.model.TranselevatorModel.augmented_axis_matrix`)
    :param maps: the exact 5x5 step maps over dt: (free, held lower, held upper)
    :param lower: lower stop; ``upper``: upper stop (m); ``balance``: the current whose force
        balances gravity (A); ``resistance``: R (ohm); ``dt``: the step (s)
    :param travel: the natural size of the position (m)
    :param tolerance: an end of step this close outside a bound is clamped to it
    """
    matrix = np.asarray(matrix, dtype=float)
    free_map, lower_map, upper_map = (np.asarray(m, dtype=float) for m in maps)
    key = (matrix.tobytes(), free_map.tobytes(), lower_map.tobytes(), upper_map.tobytes(),
           float(lower), float(upper), float(balance), float(resistance), float(dt),
           float(travel), float(tolerance))
    if key not in _BUILT:
        _BUILT[key] = _build(matrix, free_map, lower_map, upper_map, lower, upper, balance,
                             resistance, dt, travel, tolerance)
        while len(_BUILT) > BUILT_KEPT:
            _BUILT.pop(next(iter(_BUILT)))
    return _BUILT[key].copy()


BUILT_KEPT = 64
"""Parameter vectors kept (a model rebuilt with the same parameters skips the check)."""

_BUILT: Dict[tuple, np.ndarray] = {}


def _build(matrix, free_map, lower_map, upper_map, lower, upper, balance, resistance, dt,
           travel, tolerance) -> np.ndarray:
    """:func:`axis_parameters` without its cache."""
    p = np.zeros(N_PARAMETERS)
    p[A0:C4 + 1] = free_map[:3, :5].ravel()
    p[LOWER_DECAY], p[LOWER_GAIN] = lower_map[2, 2], lower_map[2, 3]
    p[UPPER_DECAY], p[UPPER_GAIN] = upper_map[2, 2], upper_map[2, 3]
    p[LOWER], p[UPPER], p[BALANCE] = lower, upper, balance
    p[RATE], p[RESISTANCE], p[DT], p[TOLERANCE] = -matrix[2, 2], resistance, dt, tolerance
    p[F0:F0 + 15] = matrix[:3, :5].ravel()
    p[MA], p[MC], p[MR], p[MB], p[MG] = (matrix[1, 2], -matrix[2, 1], -matrix[2, 2],
                                         matrix[2, 3], -matrix[1, 4])
    p[KIND] = SERIES
    r, ac = p[MR], p[MA] * p[MC]
    if r * r - 4.0 * ac >= 0.0:   # real poles, the larger in modulus without cancellation
        big = -0.5 * (r + math.sqrt(r * r - 4.0 * ac))
        p[L1], p[L2] = (ac / big if big != 0 else 0.0), big
        if _closed_form_agrees(p, matrix, dt, travel):
            p[KIND] = CLOSED_FORM
    return p


REST_SPEED = 1e-9
"""m/s: a free axis this slow counts as at rest (far below what a potentiometer resolves)."""
REST_CURRENT = 1e-9
"""A: and its current this close to the balancing current."""


class AxisStops:
    """
    One axis's parameters, with its mode, rest test and event step run by the interpreter.

    :param parameters: the axis's parameter vector (:func:`axis_parameters`)
    """

    def __init__(self, parameters: np.ndarray):
        self.parameters = np.array(parameters, dtype=float)
        self.scalars = self.parameters.tolist()
        """The vector as Python floats (what the interpreted functions index fastest)."""
        p = self.scalars
        self.lower, self.upper, self.balance = p[LOWER], p[UPPER], p[BALANCE]
        self.rate, self.resistance, self.dt = p[RATE], p[RESISTANCE], p[DT]

    @property
    def closed_form(self) -> bool:
        """Whether free motion inside a step takes the real-pole closed form (else series)."""
        return self.scalars[KIND] == CLOSED_FORM

    def mode(self, q: float, v: float, i: float):
        """:func:`axis_mode`: (mode, q, v) with q, v put on the stop."""
        return axis_mode(self.scalars, q, v, i)

    def settled(self, q: float, v: float, i: float, u: float) -> bool:
        """
        Whether the axis is at rest and stays at rest under a constant input ``u`` (V).

        Held at a stop: its current tends to ``u/R``, so the hold lasts for good if ``u/R``
        keeps the net force outward (a lift cut to 0 V on its upper stop rests there for a
        few ms while its current decays, then falls: not settled).  Free: still within
        :data:`REST_SPEED` and :data:`REST_CURRENT` of a balance that ``u`` keeps.
        """
        mode = self.mode(q, v, i)[0]
        steady = u / self.resistance
        if mode == HELD_LOWER:
            return steady <= self.balance
        if mode == HELD_UPPER:
            return steady >= self.balance
        return (abs(v) <= REST_SPEED and abs(i - self.balance) <= REST_CURRENT
                and steady == self.balance)

    def step(self, q: float, v: float, i: float, u: float, duration: float):
        """:func:`event_step`: (q, v, i) after ``duration`` (<= dt), events located."""
        return event_step(self.scalars, float(q), float(v), float(i), float(u),
                          float(duration))
