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
A timed goal's reference: cubic Hermite through its points, evaluated on demand.

Pure numpy.  Segments through timed points (positions, and velocities if given), the model
inverted for the current and voltage: ``i = m (a + g) / km``, ``U = R i + L di/dt + kb' v``
(eqs. 40-48 solved for U, ``kb' = kb thmax/qmax``).  Nothing is sampled ahead: memory and
planning cost are per point, whatever the duration; the number of points and the duration
have documented limits (:data:`MAX_TIMED_POINTS`, :data:`MAX_TIMED_DURATION`).
"""

import math
from typing import Tuple

import numpy as np

from .trajectory import axis_constants, AxisReference, TrajectoryError

MAX_TIMED_POINTS = 10_000
"""Most points a timed reference takes (a goal with more is refused: its cost is per point)."""

MAX_TIMED_DURATION = 3600.0
"""s: the longest timed reference (a goal lasting longer is refused; a storage cycle takes
25 s).  The reference is evaluated lazily, so neither its memory nor its planning time grows
with the duration: this limit only keeps a typo (2^31 - 1 s) from being taken as meant."""


class TimedReference(AxisReference):
    """
    A cubic Hermite reference evaluated on demand, model-inverted for current and voltage.

    It answers :meth:`at` like a sampled :class:`AxisReference` (the grid point nearest to
    ``t``, the end state after the last one) but stores only the points, so its memory and
    its planning cost are proportional to the number of points, not to the duration.  Per
    segment the voltage ``U = R m (a + g)/km + L m j/km + kb' v`` is a quadratic in the
    segment's time, so its peak (:meth:`peak_voltage`) is found exactly from the ends and
    the vertex, without sampling.
    """

    def __init__(self, model, axis: int, start: float, period: float, times, positions,
                 velocities):
        c = axis_constants(model, axis)
        self._c = c
        self._times = np.asarray(times, dtype=float)
        self._p = np.asarray(positions, dtype=float)
        self._m = np.asarray(velocities, dtype=float)
        n = int(math.ceil(self._times[-1] / period - 1e-9)) + 1
        final = [float(self._p[-1]), float(self._m[-1]), c.balance]
        super().__init__(start, period, [final], [c.steady_voltage(final[1])],
                         c.steady_voltage(final[1]), 'timed')
        self._samples = n
        self._final = np.array(final)

    @property
    def end(self) -> float:
        """Time of the last sample (s)."""
        return self.start + (self._samples - 1) * self.period

    def index(self, t: float) -> int:
        """Sample index of time ``t`` (nearest, clamped to the reference)."""
        k = math.floor((t - self.start) / self.period + 0.5)
        return int(min(max(k, 0), self._samples - 1))

    def _evaluate(self, t: float) -> Tuple[np.ndarray, float]:
        times, c = self._times, self._c
        j = int(min(max(np.searchsorted(times, t, side='right') - 1, 0), times.size - 2))
        h = times[j + 1] - times[j]
        s = (t - times[j]) / h
        p0, p1 = self._p[j], self._p[j + 1]
        m0, m1 = self._m[j] * h, self._m[j + 1] * h
        q = ((2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * m0
             + (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * m1)
        v = ((6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * m0
             + (-6 * s**2 + 6 * s) * p1 + (3 * s**2 - 2 * s) * m1) / h
        a = ((12 * s - 6) * p0 + (6 * s - 4) * m0 + (-12 * s + 6) * p1
             + (6 * s - 2) * m1) / h**2
        jerk = (12 * p0 + 6 * m0 - 12 * p1 + 6 * m1) / h**3
        current = c.mass * (a + c.gravity) / c.km
        voltage = c.resistance * current + c.inductance * c.mass * jerk / c.km + c.emf * v
        return np.array([q, v, current]), float(voltage)

    def at(self, t: float) -> Tuple[np.ndarray, float, bool]:
        """Return (state (3,), feed-forward V, finished) at time ``t``."""
        k = self.index(t)
        if k >= self._samples - 1:
            return self._final, self.final_voltage, t >= self.end - 0.5 * self.period
        state, voltage = self._evaluate(min(k * self.period, float(self._times[-1])))
        return state, voltage, False

    def peak_voltage(self) -> float:
        """Return the largest |U| (V) over the whole reference (exact per segment)."""
        times, c = self._times, self._c
        h = np.diff(times)
        p0, p1 = self._p[:-1], self._p[1:]
        m0, m1 = self._m[:-1] * h, self._m[1:] * h
        cm = c.mass / c.km
        # v = (v2 s^2 + v1 s + v0)/h, a = (a1 s + a0)/h^2, jerk constant per segment
        v2, v1, v0 = 6 * p0 + 3 * m0 - 6 * p1 + 3 * m1, -6 * p0 - 4 * m0 + 6 * p1 - 2 * m1, m0
        a1, a0 = 12 * p0 + 6 * m0 - 12 * p1 + 6 * m1, -6 * p0 - 4 * m0 + 6 * p1 - 2 * m1
        jerk = a1 / h**3
        gamma = c.emf * v2 / h
        beta = c.emf * v1 / h + c.resistance * cm * a1 / h**2
        alpha = (c.emf * v0 / h + c.resistance * cm * (a0 / h**2 + c.gravity)
                 + c.inductance * cm * jerk)
        with np.errstate(divide='ignore', invalid='ignore'):
            vertex = np.where(gamma != 0.0, -beta / (2.0 * gamma), 0.0)
        vertex = np.clip(np.nan_to_num(vertex), 0.0, 1.0)
        peak = 0.0
        for s in (np.zeros_like(h), np.ones_like(h), vertex):
            peak = max(peak, float(np.max(np.abs(alpha + beta * s + gamma * s**2))))
        return max(peak, abs(self.final_voltage))


def hermite_reference(model, axis: int, start: float, period: float, times, positions,
                      velocities) -> TimedReference:
    """
    Cubic Hermite reference through timed points, model-inverted for current and voltage.

    ``times[0]`` is 0 (the current state), positions and velocities per point (m, m/s).
    Its cost is per point (:class:`TimedReference`), whatever the duration.

    :raises TrajectoryError: times not strictly increasing or not finite, too many points,
        longer than :data:`MAX_TIMED_DURATION`, or non-finite positions or velocities
    """
    times = np.asarray(times, dtype=float)
    if times.size > MAX_TIMED_POINTS + 1:
        raise TrajectoryError(f'{times.size - 1} points: at most {MAX_TIMED_POINTS} are taken')
    if times.size < 2 or not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0.0):
        raise TrajectoryError('trajectory times must be finite and strictly increasing')
    if times[-1] > MAX_TIMED_DURATION:
        raise TrajectoryError(f'the trajectory lasts {times[-1]:.6g} s: at most '
                              f'{MAX_TIMED_DURATION:g} s are taken')
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))):
        raise TrajectoryError('trajectory positions and velocities must be finite')
    return TimedReference(model, axis, start, period, times, positions, velocities)
