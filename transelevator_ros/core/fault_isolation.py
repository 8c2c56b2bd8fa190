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
Isolation of a detected fault: a bank of hypotheses fitted by maximum likelihood (no rclpy).

Over the buffered samples of one axis around a detection, each hypothesis is a fault kind
with its onset (a few candidate samples around the change point of the residual) and its
magnitude, fitted so that its predicted reading explains the samples best.  The actuator and
load kinds are predicted by the one machine with that fault
(:class:`~transelevator_ros.core.faulted_machine.FaultedPlant`) from the shadow's state at
the onset; the sensor kinds in closed form from the shadow's reading ``s``:
``pot_offset`` ``s + c``, ``pot_gain`` ``g s``, ``pot_stuck`` the reading at the onset,
``pot_open`` 0 and ``pot_noise`` ``s`` with a larger std.  The score is the Gaussian
log-likelihood of the window less ``(k/2) log n`` for ``k`` fitted magnitudes (BIC); the
best hypothesis names the kind and gives the magnitude estimate.
"""

import math
from typing import List, NamedTuple

import numpy as np

from .faulted_machine import FaultedPlant
from .faults import Fault, FaultSchedule

ACTUATOR_RANGES = {'torque_loss': (0.3, 0.999), 'winding_resistance': (0.3, 6.0)}
"""Search ranges of the factors fitted (the fault's factor)."""

FRICTION_RANGE = (0.05, 20.0)
"""Friction is searched over these multiples of the axis's own back-emf damping km kb n / R."""


EXACT = 1e-6
"""V: the std given to a reading that is exactly what a stuck or open pot predicts."""


class Hypothesis(NamedTuple):
    """A fitted hypothesis: kind, magnitude (NaN if the kind has none), onset step, score."""

    kind: str
    magnitude: float
    onset: int
    score: float


def _loglik(residual: np.ndarray, sigma: float) -> float:
    return float(-0.5 * np.sum((residual / sigma) ** 2) - len(residual) * math.log(sigma))


def _white(residual: np.ndarray) -> bool:
    """Tell whether ``residual`` may be extra sensor noise: zero mean, uncorrelated in time."""
    n = len(residual)
    if n < 8:
        return False
    spread = float(np.std(residual))
    if spread == 0.0:
        return False
    centred = residual - np.mean(residual)
    correlation = float(np.dot(centred[1:], centred[:-1]) / np.dot(centred, centred))
    return abs(float(np.mean(residual))) < 4.0 * spread / math.sqrt(n) and \
        correlation < 4.0 / math.sqrt(n)


def change_point(e: np.ndarray) -> int:
    """Return the most likely start of a mean shift of ``e`` (the GLR of a step)."""
    tail = np.cumsum(e[::-1])[::-1]
    counts = np.arange(len(e), 0, -1)
    return int(np.argmax(np.abs(tail) / np.sqrt(counts)))


def departure_point(e: np.ndarray, last: int) -> int:
    """
    Return the most likely onset of a drift of ``e`` (a ramp and a parabola from it on).

    An actuator fault changes a force: the residual departs from 0 smoothly, like
    ``a (k - j) + b (k - j)^2`` after its onset j, rather than as a step.
    """
    n = len(e)
    k = np.arange(n, dtype=float)
    best, where = math.inf, 1
    for j in range(1, last + 1):
        after = np.maximum(k - j, 0.0)
        basis = np.column_stack([after, after * after])
        coefficients, *_ = np.linalg.lstsq(basis, e, rcond=None)
        rss = float(np.sum((e - basis @ coefficients) ** 2))
        if rss < best:
            best, where = rss, j
    return where


FINE = range(-12, 3)
"""Onsets tried for the kinds without magnitude: samples around the change point."""

COARSE = (-40, -25)
"""... and these earlier ones (a slow drift departs long before its change point)."""

FITTED_ONSETS = (-25,)
"""Onsets scanned for the kinds with a fitted magnitude: from the change point, ..."""

FITTED_NEAR_HINT = tuple(range(-6, 1))
"""... from the start of the window of the test that fired, ..."""

DEPARTURE_ONSETS = (-1, 0)
"""... and from the drift's onset (:func:`departure_point`)."""

GRID = 7
"""Magnitudes tried per fitted kind and onset before the search is refined."""

PARABOLIC = 3
"""Parabolic steps of the magnitude's search at the first onset."""


class _Window:
    """The samples of one axis around a detection, and the hypotheses scored on them."""

    def __init__(self, monitor, axis: int, rows: np.ndarray, detected_step: int, first: int):
        self.monitor, self.axis = monitor, axis
        self.steps = monitor.steps[rows]
        self.y = monitor.readings[rows, axis]
        self.states = monitor.states[rows]
        self.scale = monitor.scale[axis]
        self.shadow = self.states[:, 3 * axis] * self.scale
        self.sigma = float(monitor.sigma[axis])
        self.r = self.y - self.shadow
        self.n = len(rows)
        self.penalty = 0.5 * math.log(max(self.n, 2))
        last = min(int(np.searchsorted(self.steps, detected_step)), self.n - 1)
        self.cp = change_point(self.r[:last + 1] / self.sigma)
        self.hint = int(np.searchsorted(self.steps, first))
        self.departure = departure_point(self.r / self.sigma, last)
        self.scores: List[Hypothesis] = []
        self._plants = {}

    def onsets(self, offsets, near_hint=(0,), near_departure=()) -> List[int]:
        """Return candidate onsets: ``offsets`` from the change point, the hint's, the drift's."""
        chosen = [self.cp + b for b in offsets] + [self.hint + b for b in near_hint] + [
            self.departure + b for b in near_departure]
        return sorted({min(max(1, j), self.n - 1) for j in chosen})

    def predicted(self, kind: str, magnitude: float, j0: int, lead: float = 0.0) -> np.ndarray:
        """Return the readings from sample j0 on with the fault from ``lead`` sample before."""
        steps, rate = self.steps, self.monitor.rate
        start = int(steps[j0 - 1])
        delay = int(round((1.0 - lead) * (int(steps[j0]) - start)))
        key = (kind, magnitude, delay)
        if key not in self._plants:
            fault = Fault(kind, None if kind == 'payload_drop' else self.axis, delay / rate,
                          math.inf, magnitude)
            self._plants[key] = FaultedPlant(self.monitor.model, FaultSchedule([fault], rate),
                                             1.0 / rate)
        trajectory = self._plants[key].simulate(self.states[j0 - 1],
                                                self.monitor.inputs(start, int(steps[-1])))
        return trajectory[steps[j0:] - start, 3 * self.axis] * self.scale

    def add(self, kind, magnitude, j0, residual, std=None, k=1) -> None:
        """Score a hypothesis: its residual from sample j0 on, with ``k`` fitted magnitudes."""
        std = self.sigma if std is None else std
        score = _loglik(self.r[:j0], self.sigma) + _loglik(residual, std) - k * self.penalty
        self.scores.append(Hypothesis(kind, magnitude, int(self.steps[j0]), score))

    def sensor_kinds(self, j0: int) -> None:
        """Score the healthy machine and the sensor kinds (closed forms) from sample j0."""
        after_y, after_s = self.y[j0:], self.shadow[j0:]
        self.add('healthy', math.nan, j0, after_y - after_s, k=0)
        offset = float(np.mean(after_y - after_s))
        self.add('pot_offset', offset, j0, after_y - after_s - offset)
        energy = float(np.dot(after_s, after_s))
        if energy > 0.0:
            gain = float(np.dot(after_y, after_s) / energy)
            self.add('pot_gain', gain, j0, after_y - gain * after_s)
        if _white(after_y - after_s):
            spread = max(float(np.sqrt(np.mean((after_y - after_s) ** 2))), self.sigma)
            self.add('pot_noise', math.sqrt(max(spread ** 2 - self.sigma ** 2, 0.0)), j0,
                     after_y - after_s, spread)
        # a frozen or open reading has no noise: it is exact, or it is not this fault
        if np.all(after_y == 0.0):
            self.add('pot_open', math.nan, j0, after_y, EXACT, k=0)
        elif np.all(after_y == after_y[0]):
            self.add('pot_stuck', math.nan, j0, after_y - after_y[0], EXACT, k=0)

    def machine_kinds(self, j0: int) -> None:
        """Score the kinds without magnitude that the machine predicts, from sample j0."""
        after_y = self.y[j0:]
        for kind in ('driver_open', 'jam'):
            for lead in (0.0, 0.5):
                self.add(kind, math.nan, j0, after_y - self.predicted(kind, math.nan, j0, lead),
                         k=0)
        payload = self.monitor.model.params.payload_mass
        if payload > 0.0:
            self.add('payload_drop', payload, j0,
                     after_y - self.predicted('payload_drop', math.nan, j0), k=0)

    def fitted_kind(self, kind: str, low: float, high: float) -> None:
        """
        Fit the onset and magnitude of ``kind`` together (the magnitude on a log scale).

        Onset and magnitude trade off along a narrow ridge (a later onset and a larger fault
        explain the same drift), so the magnitude is fitted at every candidate onset: a grid
        of :data:`GRID` magnitudes and parabolic steps at the drift's onset, then from one
        onset to the next, parabolic steps from the neighbour's optimum (the ridge is
        smooth in the onset).
        """
        bounds = (math.log(low), math.log(high))
        grid = np.linspace(bounds[0], bounds[1], GRID)

        def cost(z, j0):
            z = min(max(z, bounds[0]), bounds[1])
            return float(np.sum((self.y[j0:] - self.predicted(kind, math.exp(z), j0)) ** 2)
                         + np.sum(self.r[:j0] ** 2)), z

        def parabolic(z, step, j0, steps):
            best = cost(z, j0)
            for _ in range(steps):
                (low_c, low_z), (high_c, high_z) = cost(z - step, j0), cost(z + step, j0)
                curvature = low_c + high_c - 2.0 * best[0]
                move = 0.5 * step * (low_c - high_c) / curvature if curvature > 0 else (
                    step if high_c < low_c else -step)
                trial = cost(z + max(-2.0 * step, min(2.0 * step, move)), j0)
                best = min(best, (low_c, low_z), (high_c, high_z), trial)
                z, step = best[1], step * 0.3
            return best
        candidates = self.onsets(FITTED_ONSETS, FITTED_NEAR_HINT, DEPARTURE_ONSETS)
        start = min(candidates, key=lambda j: abs(j - self.departure))
        coarse = min(cost(z, start) for z in grid)
        results = {start: parabolic(coarse[1], grid[1] - grid[0], start, PARABOLIC)}
        for j0 in sorted(candidates, key=lambda j: abs(j - start))[1:]:
            nearest = min(results, key=lambda j: abs(j - j0))
            results[j0] = parabolic(results[nearest][1], 0.05, j0, 2)
        j0 = min(results, key=lambda j: results[j][0])
        theta = math.exp(results[j0][1])
        self.add(kind, theta, j0, self.y[j0:] - self.predicted(kind, theta, j0))


def isolate(monitor, axis: int, rows: np.ndarray, detected_step: int,
            first: int) -> Hypothesis:
    """
    Return the most likely fault of ``axis`` over the buffered samples ``rows``.

    :param monitor: the :class:`~transelevator_ros.core.monitor.ShadowMonitor`
    :param rows: indices into its buffers (increasing)
    :param detected_step: the step of the detection (the onset is looked for before it)
    :param first: the step at which the window of the test that fired began
    """
    window = _Window(monitor, axis, rows, detected_step, first)
    for j0 in window.onsets(tuple(FINE) + COARSE, (-1, 0, 1)):
        window.sensor_kinds(j0)
        window.machine_kinds(j0)
    ax = monitor.model.params.axes[axis]
    natural = ax.torque_constant * ax.back_emf_constant * ax.transmission / ax.resistance
    friction = (FRICTION_RANGE[0] * natural, FRICTION_RANGE[1] * natural)
    for kind, (low, high) in dict(ACTUATOR_RANGES, friction=friction).items():
        window.fitted_kind(kind, low, high)
    return max(window.scores, key=lambda h: h.score)
