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
Minimum time of a rest-to-rest move of one axis under a voltage limit (bang-bang control).

Each axis is the third-order linear system of eqs. 40-48, ``x' = A x + b U + f`` with
``x = (q, v, i)`` and ``|U| <= Ulim``.  Its eigenvalues are 0 and two real negative ones,
``-mu1`` and ``-mu2`` (Table 1, with any payload).  By Pontryagin's principle the
time-optimal control is bang-bang, and for a system of order 3 with real eigenvalues it
switches at most twice (Feldbaum's theorem).  A linear system's extremal control that
reaches the target is the optimal one, so the three-segment input found here is the
minimum-time input: no admissible input arrives earlier.

Rest at q means v = 0 and ``km i = m g_axis`` (the lift holds its weight with the current
``i_h = m g / km`` and the voltage ``U_h = R i_h``; the other axes have ``U_h = 0``).  With
``w = U - U_h`` the gravity term disappears and both rests are equilibria with ``w = 0``.
For a move ``dq = q1 - q0 > 0`` the input is ``w = a, b, a`` on
``[0, t1), [t1, t2), [t2, T)``, with ``a = Ulim - U_h`` and ``b = -Ulim - U_h`` (the bounds
swap for ``dq < 0``).  With ``tau1 = T - t1``, ``tau2 = T - t2`` (times to go) and
``rho = a / (a - b)`` the exact solution gives three conditions:

.. math::

    \int_0^T w\,dt = k_b \frac{\theta_{max}}{q_{max}}\, \Delta q
    \quad (\text{from } i' \text{ integrated, with } \textstyle\int i\,dt = 0),

    e^{-\mu_k \tau_2} - e^{-\mu_k \tau_1} = \rho \,(1 - e^{-\mu_k T}), \quad k = 1, 2
    \quad (\text{the decaying modes end at rest}).

The first gives ``tau1 - tau2 = rho (T - s)`` with ``s = kb (thmax/qmax) dq / a``; then each
mode gives ``tau2`` in closed form as a function of T, and T is the root (brentq) of the
difference of the two.  The result is checked on the exact ``expm`` solution of the axis.
"""

import math
from typing import NamedTuple, Tuple, Union

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from .model import FREE, MAX_INPUT_VOLTAGE, TranselevatorModel
from .params import AXES, TranselevatorParams
from .stability import AnalysisError

SCAN_POINTS = 400
"""Log-spaced values of T - s on which the root in T is bracketed before brentq refines it."""

PATH_SAMPLES = 1024
"""Samples per segment of the exact solution for the position range and peak velocity."""


class MinimumTime(NamedTuple):
    """The minimum-time rest-to-rest move of one axis and its bang-bang input."""

    axis: str
    q0: float
    q1: float
    voltage_limit: float
    time: float
    """T, s: the minimum time of the move."""
    switching_times: Tuple[float, ...]
    """t1, t2 (s from the start); empty for a move of zero length."""
    voltages: Tuple[float, ...]
    """U on [0, t1), [t1, t2), [t2, T) (V); after T the axis is held by ``holding_voltage``."""
    holding_voltage: float
    """U_h (V) that keeps the axis at rest: R m g / km on the lift, 0 otherwise."""
    final_state_error: Tuple[float, float, float]
    """Exact solution at T minus rest at q1: position (m), velocity (m/s), current (A)."""
    position_range: Tuple[float, float]
    """Lowest and highest position on the way (m), sampled on the exact solution."""
    peak_speed: float
    """Largest |v| on the way (m/s), sampled on the exact solution."""
    inside_travel: bool
    """Whether the path stays inside [0, qmax]: if not, the end stops would act."""

    @property
    def segments(self) -> Tuple[Tuple[float, float], ...]:
        """(duration s, voltage V) of each segment of the bang-bang input."""
        edges = (0.0,) + self.switching_times + (self.time,)
        return tuple((edges[j + 1] - edges[j], u) for j, u in enumerate(self.voltages))


def _axis_index(axis: Union[int, str]) -> int:
    if isinstance(axis, str) and axis in AXES:
        return AXES.index(axis)
    if isinstance(axis, (int, np.integer)) and not isinstance(axis, bool) and 0 <= axis < 3:
        return int(axis)
    raise AnalysisError(f'axis must be one of {", ".join(AXES)}, got {axis!r}')


def _decay_rates(model: TranselevatorModel, k: int) -> Tuple[float, float]:
    """Return mu1 < mu2, the magnitudes of the nonzero eigenvalues of axis ``k`` (real)."""
    poles = np.linalg.eigvals(model.axis_block(k))
    poles = poles[np.argsort(np.abs(poles))][1:]
    if np.any(np.abs(poles.imag) > 1e-12 * np.abs(poles)):
        raise AnalysisError(
            f'axis {AXES[k]} has complex poles {poles[0]:.6g}, {poles[1]:.6g}: its time-optimal '
            'input may switch more than twice (not computed)')
    mu1, mu2 = sorted(-poles.real)
    if not 0.0 < mu1 < mu2 * (1.0 - 1e-9):
        raise AnalysisError(f'axis {AXES[k]} needs two distinct negative poles, got '
                            f'{-mu1:.6g} and {-mu2:.6g} 1/s')
    return float(mu1), float(mu2)


def _time_to_go(mu: float, rho: float, s: float, t: float) -> float:
    """tau2 from one mode's condition, for a total time ``t`` (> s)."""
    delta = rho * (t - s)
    return (math.log(-math.expm1(-mu * delta)) - math.log(rho)
            - math.log(-math.expm1(-mu * t))) / mu


def _solve_time(mu1: float, mu2: float, rho: float, s: float) -> Tuple[float, float, float]:
    """Return (T, tau1, tau2): the root in T of the two modes' tau2, bracketed by a scan."""
    def gap(log_excess):
        t = s + math.exp(log_excess)
        return _time_to_go(mu1, rho, s, t) - _time_to_go(mu2, rho, s, t)

    grid = np.linspace(math.log(1e-12 * s), math.log(40.0 / (rho * mu1)), SCAN_POINTS)
    values = [gap(u) for u in grid]
    for j in range(SCAN_POINTS - 1):
        if values[j] < 0.0 <= values[j + 1]:
            root = brentq(gap, grid[j], grid[j + 1], xtol=1e-14, rtol=4 * np.finfo(float).eps)
            t = s + math.exp(root)
            tau2 = _time_to_go(mu1, rho, s, t)
            tau1 = tau2 + rho * (t - s)
            if -1e-12 * t <= tau2 and tau1 <= t * (1.0 + 1e-12):
                return t, tau1, max(tau2, 0.0)
    raise AnalysisError('no bang-bang input with two switches reaches rest at the target '
                        '(root finding failed)')


def _check_move(model: TranselevatorModel, k: int, q0, q1, voltage_limit
                ) -> Tuple[float, float, float]:
    values = []
    for name, value in (('q0', q0), ('q1', q1), ('voltage limit', voltage_limit)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or (
                not math.isfinite(value)):
            raise AnalysisError(f'{name} of the {AXES[k]} move must be a finite number, got '
                                f'{value!r}')
        values.append(float(value))
    travel = float(model.upper_bounds[k])
    for name, q in zip(('q0', 'q1'), values[:2]):
        if not 0.0 <= q <= travel:
            raise AnalysisError(f'{name} = {q!r} m of the {AXES[k]} move is outside its travel '
                                f'[0, {travel!r}] m')
    if not 0.0 < values[2] <= MAX_INPUT_VOLTAGE:
        raise AnalysisError(f'voltage limit of the {AXES[k]} move must be in (0, '
                            f'{MAX_INPUT_VOLTAGE:g}] V, got {values[2]!r}')
    return values[0], values[1], values[2]


def _exact_path(model: TranselevatorModel, k: int, q0: float, segments
                ) -> Tuple[np.ndarray, np.ndarray]:
    """Return the final (q, v, i) and the sampled path (n, 3) of axis ``k`` from ``q0``."""
    matrix = model.augmented_axis_matrix(k, FREE)
    start = np.array([q0, 0.0, model.balance_currents[k], 0.0, 1.0])
    path = [start[:3]]
    for duration, voltage in segments:
        start[3] = voltage
        step = expm(matrix * (duration / PATH_SAMPLES))
        z = start
        for _ in range(PATH_SAMPLES):
            z = step @ z
            path.append(z[:3])
        start = expm(matrix * duration) @ start  # the segment's end, in one exact step
    return start[:3], np.array(path)


def minimum_time(params: TranselevatorParams, axis: Union[int, str], q0: float, q1: float,
                 voltage_limit: float) -> MinimumTime:
    """
    Minimum time of the move of ``axis`` from rest at ``q0`` to rest at ``q1`` (m).

    :param params: physical parameters (the moved mass includes the payload)
    :param axis: 'x', 'z', 'y' or 0, 1, 2
    :param voltage_limit: |U| <= voltage_limit (V); on the lift it must exceed the holding
        voltage R m g / km
    :raises AnalysisError: a position outside the travel, a bad limit, a limit that cannot
        hold the lift, complex or repeated poles
    """
    k = _axis_index(axis)
    model = TranselevatorModel(params)
    q0, q1, limit = _check_move(model, k, q0, q1, voltage_limit)
    ax = model.params.axes[k]
    hold = float(ax.resistance * model.balance_currents[k])
    if abs(hold) >= limit:
        raise AnalysisError(f'axis {AXES[k]} needs {hold:.6g} V to hold its weight, more than '
                            f'the voltage limit {limit:g} V: it cannot stop at rest')
    if q0 == q1:
        return MinimumTime(AXES[k], q0, q1, limit, 0.0, (), (), hold, (0.0, 0.0, 0.0),
                           (q0, q0), 0.0, True)
    mu1, mu2 = _decay_rates(model, k)
    sign = 1.0 if q1 > q0 else -1.0
    a, b = sign * limit - hold, -sign * limit - hold
    rho = a / (a - b)
    s = (q1 - q0) * ax.back_emf_constant * ax.transmission / a
    total, tau1, tau2 = _solve_time(mu1, mu2, rho, s)
    voltages = (a + hold, b + hold, a + hold)
    switches = (total - tau1, total - tau2)
    segments = ((switches[0], voltages[0]), (tau1 - tau2, voltages[1]), (tau2, voltages[2]))
    final, path = _exact_path(model, k, q0, segments)
    error = final - np.array([q1, 0.0, model.balance_currents[k]])
    low, high = float(path[:, 0].min()), float(path[:, 0].max())
    return MinimumTime(
        AXES[k], q0, q1, limit, float(total), tuple(float(t) for t in switches),
        tuple(float(u) for u in voltages), hold, tuple(float(e) for e in error), (low, high),
        float(np.abs(path[:, 1]).max()),
        bool(low >= -1e-12 and high <= float(model.upper_bounds[k]) + 1e-12))
