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
Closed forms of one axis of the model: its polynomial, poles, static gains, step response.

Each axis is the 3x3 block of eqs. 40-48 (position, velocity, current) with its moved mass
(Table 1 plus the payload) and, on the lift, gravity (eq. 44).  Times come from the exact
``expm`` solution of the axis with its lower end stop, crossings located by brentq.
"""

import math
from typing import Any, Dict, Optional

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from .model import FREE, TranselevatorModel
from .params import AxisParams

RISE_LOW, RISE_HIGH = 0.1, 0.9
"""Fractions of the final velocity that define the rise time."""

CROSSING_SAMPLES = 4096
"""Grid points on which a first crossing is bracketed before brentq refines it."""


def axis_characteristic_polynomial(axis: AxisParams, mass: Optional[float] = None
                                   ) -> np.ndarray:
    """
    det(sI - A_axis) in closed form: s (s^2 + (R/L) s + km kb thmax / (m L qmax)).

    Coefficients of s^3 .. s^0; ``mass`` is the moved mass m (default: the axis' own).
    """
    mass = axis.mass if mass is None else mass
    damping = axis.resistance / axis.inductance
    stiffness = (axis.torque_constant * axis.back_emf_constant * axis.pot_max_angle
                 / (mass * axis.inductance * axis.travel))
    return np.array([1.0, damping, stiffness, 0.0])


def axis_closed_form_eigenvalues(axis: AxisParams, mass: Optional[float] = None
                                 ) -> np.ndarray:
    """Roots of :func:`axis_characteristic_polynomial` by the quadratic formula, and 0."""
    _, b, c, _ = axis_characteristic_polynomial(axis, mass)
    root = np.sqrt(complex(b * b - 4.0 * c))
    # the numerically stable pair: the larger root first, the smaller from the product c
    big = -(b + root) / 2.0 if b >= 0 else -(b - root) / 2.0
    small = c / big if big != 0 else 0j
    return np.array([0j, big, small])


def first_crossing(matrix: np.ndarray, z0: np.ndarray, index: int, level: float,
                   horizon: float) -> Optional[float]:
    """First t in (0, horizon] where (expm(matrix t) z0)[index] reaches ``level`` from below."""
    if z0[index] >= level:
        return 0.0
    h = horizon / CROSSING_SAMPLES
    phi = expm(matrix * h)
    z = z0.copy()
    for k in range(1, CROSSING_SAMPLES + 1):
        previous = z
        z = phi @ z
        if z[index] >= level:
            def gap(t, previous=previous):
                return (expm(matrix * t) @ previous)[index] - level
            return (k - 1) * h + brentq(gap, 0.0, h, xtol=1e-12 * max(1.0, horizon),
                                        rtol=4 * np.finfo(float).eps)
    return None


def velocity_rise_time(axis: AxisParams, mass: Optional[float] = None) -> Dict[str, Any]:
    """
    10-90 % rise time of the velocity's step response to the voltage (gravity excluded).

    Closed form: the exact solution ``expm`` of the (v, i) subsystem from rest, crossings
    located by brentq.  Gravity only adds a constant force, so by superposition it does not
    change the input-to-velocity response.  ``mass``: the moved mass (default: the axis').
    """
    mass = axis.mass if mass is None else mass
    a = axis.torque_constant / mass
    b = axis.back_emf_constant * axis.transmission / axis.inductance
    r = axis.resistance / axis.inductance
    matrix = np.array([[0.0, a, 0.0], [-b, -r, 1.0 / axis.inductance], [0.0, 0.0, 0.0]])
    final = axis.travel / (axis.back_emf_constant * axis.pot_max_angle)
    poles = np.linalg.eigvals(matrix[:2, :2])
    slowest = 1.0 / float(np.min(np.abs(poles.real)))
    z0 = np.array([0.0, 0.0, 1.0])
    horizon = 20.0 * slowest
    t_low = first_crossing(matrix, z0, 0, RISE_LOW * final, horizon)
    t_high = first_crossing(matrix, z0, 0, RISE_HIGH * final, horizon)
    return {
        'final_velocity_per_volt': final,
        'poles': [complex(p) for p in sorted(poles, key=lambda p: -p.real)],
        't10': t_low, 't90': t_high,
        'rise_time': None if t_low is None or t_high is None else t_high - t_low,
        'ramp_lag': r / (a * b),
        'method': 'closed form: expm of the (v, i) subsystem from rest, brentq on 10/90 %',
    }


def time_to_position(model: TranselevatorModel, axis: int, voltage: float,
                     target: float) -> Dict[str, Any]:
    """
    Time for axis ``axis`` to reach position ``target`` from rest at its lower bound.

    Closed form, with gravity and the lower end stop: the axis is held while its net force
    ``km i - m g`` is <= 0 (held current ``i = (U/R)(1 - exp(-R t / L))``, released in closed
    form when it reaches ``m g / km``); after release the free motion is the exact ``expm``
    solution of the axis, and the first crossing of ``target`` is located by brentq.
    ``time`` None means never (with the reason).
    """
    ax = model.params.axes[axis]
    balance = float(model.balance_currents[axis])
    held = voltage / ax.resistance
    if target <= 0.0:
        return {'time': 0.0, 'release_time': 0.0, 'reason': 'already there'}
    if not held > balance:
        return {'time': None, 'release_time': None,
                'reason': f'held at the lower stop: held current U/R = {held:.6g} A does not '
                          f'exceed the current m g / km = {balance:.6g} A needed to move'}
    release = 0.0 if balance <= 0.0 else (
        -ax.inductance / ax.resistance * math.log(1.0 - balance / held))
    matrix = model.augmented_axis_matrix(axis, FREE)
    z0 = np.array([0.0, 0.0, balance, voltage, 1.0])
    speed = (voltage - ax.resistance * balance) * ax.travel / (
        ax.back_emf_constant * ax.pot_max_angle)
    poles = np.linalg.eigvals(model.axis_block(axis))
    nonzero = np.abs(poles) > 0.0
    slowest = 1.0 / float(np.min(np.abs(poles[nonzero].real))) if nonzero.any() else 0.0
    horizon = min(2.0 * target / speed + 20.0 * slowest, 1e12)
    hit = first_crossing(matrix, z0, 0, target, horizon)
    if hit is None:
        return {'time': None, 'release_time': release,
                'reason': f'not reached within {horizon:.6g} s'}
    grid = np.linspace(0.0, hit, 257)[1:-1]
    if any((expm(matrix * t) @ z0)[0] < 0.0 for t in grid):
        return {'time': None, 'release_time': release,
                'reason': 'falls back to the lower stop before reaching it (not closed form)'}
    return {'time': release + hit, 'release_time': release, 'reason': ''}


def static_gains(model: TranselevatorModel, k: int, limit: float,
                 voltage: float) -> Dict[str, Any]:
    """
    Steady-state facts of axis ``k``: terminal velocity, held current and force per volt.

    On the gravity axis also the weight of the moved mass, the current and voltage that hold
    it, the force and payload the voltage ``limit`` can hold, and the steady velocity the
    step ``voltage`` would give without the lower stop (eqs. 40-48 at v' = i' = 0).
    """
    ax = model.params.axes[k]
    g = model.params.axis_gravity(k)
    mass = model.params.moved_mass(k)
    per_volt = ax.travel / (ax.back_emf_constant * ax.pot_max_angle)
    gains = {
        'terminal_velocity_per_volt': per_volt,
        'output_rate_per_volt': model.C[k, 3 * k] * per_volt,
        'held_current_per_volt': 1.0 / ax.resistance,
        'held_force_per_volt': ax.torque_constant / ax.resistance,
        'gravity': g,
        'voltage_limit': limit,
    }
    if g > 0.0:
        weight = mass * g
        current = weight / ax.torque_constant
        max_force = ax.torque_constant * limit / ax.resistance
        gains.update({
            'moved_mass': mass,
            'weight': weight,
            'current_to_hold': current,
            'voltage_to_hold': ax.resistance * current,
            'max_force_at_limit': max_force,
            'can_hold_own_weight': max_force >= weight,
            'max_payload_at_limit': max_force / g - ax.mass,
            'torque_constant_to_hold_at_limit': (
                weight * ax.resistance / limit if limit > 0.0 else None),
            'free_steady_velocity_at_input': (voltage - ax.resistance * current) * per_volt,
            'velocity_damping_rate': (ax.torque_constant * ax.back_emf_constant
                                      * ax.transmission / (mass * ax.resistance)),
        })
    return gains
