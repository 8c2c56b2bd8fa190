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
State estimation of the crane from the potentiometers and the applied voltages (no rclpy).

:class:`CraneObserver` is a steady-state Kalman filter per axis
(:func:`~transelevator_ros.core.control_design.kalman_gain`) whose prediction is the
model's own exact step with end stops
(:class:`~transelevator_ros.core.discrete.DiscreteModel`, eq. 53 with the inelastic stops of
section 3.1), driven by the voltages actually applied plus the estimated input disturbance.
So an axis at a stop is predicted as held there exactly as the simulator holds it (net
force outward), and while it is held its estimate is the stop itself (``v = 0``) and the
current follows the held dynamics; a measurement that leaves the stop by more than
:data:`HELD_GATE` standard deviations frees it again.

Inputs are a stamped history (the simulator's ``applied_voltages``: every change, with the
simulated time from which it applies).  Samples are processed in stamp order; an input
change stamped before the latest processed sample (it arrived late) rewinds the filter to
the sample before it and replays the stored measurements, so the estimate does not depend
on the order in which the two topics arrive.  Times are integer nanoseconds.
"""

import bisect
from collections import deque
from typing import List, NamedTuple, Optional, Tuple

import numpy as np

from .control_design import kalman_gain, kalman_model, measurement_variance, ObserverTuning
from .discrete import DiscreteModel
from .model import FREE, TranselevatorModel

HELD_GATE = 5.0
"""Standard deviations of measurement by which a held axis may read off its stop."""

STARTUP_SPREAD = [0.1 ** 2, 0.1 ** 2, 1.0 ** 2]
"""Start-up variances of v (m/s)^2, i A^2 and d V^2 (the position's is the sensor's)."""

INPUT_RECORDS = 256
"""Input changes kept beyond the replay history (older ones are dropped in batches)."""

RESET_JUMP = 0.025
"""m: an innovation this large (and over 50 standard deviations) ..."""

RESET_SAMPLES = 5
"""... in this many samples in a row is a reset of the machine: re-initialise.  (One such
sample is more likely an input record still on its way: the replay will correct it.)"""


class Estimate(NamedTuple):
    """The filter's state at ``stamp`` (ns): positions m, velocities m/s, forces N, ..."""

    stamp: int
    position: np.ndarray
    velocity: np.ndarray
    current: np.ndarray
    effort: np.ndarray
    disturbance: np.ndarray
    modes: Tuple[int, int, int]


class CraneObserver:
    """
    Kalman filter of the three axes on the exact ZOH model with end stops.

    :param model: the continuous model (parameters as told, payload included)
    :param sample_period: s between potentiometer samples (the sim's 1/publish_rate)
    :param physics_period: s of the simulator's step (inputs change on its grid)
    :param noise_std: sensor noise std (V), the sim's ``sensor_noise_std``
    :param adc_bits: the sim's ``adc_bits`` (0 = no quantisation)
    :param tuning: process-noise choices
    :param history: samples kept for replay when an input arrives late
    """

    def __init__(self, model: TranselevatorModel, sample_period: float,
                 physics_period: float, noise_std: float = 0.0, adc_bits: int = 0,
                 tuning: ObserverTuning = ObserverTuning(), history: int = 200):
        self.sample_period = float(sample_period)
        self.physics_ns = int(round(physics_period * 1e9))
        self.noise_std = float(noise_std)
        self.adc_bits = int(adc_bits)
        self.tuning = tuning
        self._history: deque = deque(maxlen=int(history))
        self._input_times: List[int] = []
        self._inputs: List[np.ndarray] = []
        self.x = np.zeros(9)
        self.d = np.zeros(3)
        self.stamp: Optional[int] = None
        self._startup: List[Optional[np.ndarray]] = [None, None, None]
        self._pending_model = None
        self.modes: Tuple[int, int, int] = (FREE, FREE, FREE)
        self.replays = 0
        self.resets = 0
        self.late_inputs = 0
        self._jumps = 0
        self.set_model(model)

    # --- configuration -----------------------------------------------------------------------
    def set_model(self, model: TranselevatorModel, stamp: Optional[int] = None) -> None:
        """
        Use new parameters (payload told, ...): rebuild the step and the gains, keep state.

        :param stamp: ns from which the machine has them; the prediction up to a sample
            at or before it still uses the old ones (None: at once)
        """
        if stamp is not None and self.stamp is not None and stamp > self.stamp:
            self._pending_model = (stamp, model)
            return
        self._pending_model = None
        self.model = model
        self.discrete = DiscreteModel(model, self.physics_ns * 1e-9, chunk=8)
        self.variance = np.array([
            measurement_variance(model, k, self.noise_std, self.adc_bits,
                                 self.tuning.noise_floor) for k in range(3)])
        self.gains = np.array([kalman_gain(model, k, self.sample_period, self.variance[k],
                                           self.tuning) for k in range(3)])
        self._filter_models = [kalman_model(model, k, self.sample_period, self.tuning)
                               for k in range(3)]
        self.scale = np.array([ax.pot_max_voltage / ax.travel for ax in model.params.axes])
        self.km = np.array([ax.torque_constant for ax in model.params.axes])

    # --- inputs --------------------------------------------------------------------------------
    def add_input(self, stamp: int, voltages) -> None:
        """Record the voltages applied from ``stamp`` (ns) on; replay if it arrived late."""
        u = np.array(voltages, dtype=float).reshape(3)
        times = self._input_times
        index = bisect.bisect_right(times, stamp)
        if index > 0 and times[index - 1] == stamp:
            self._inputs[index - 1] = u
        else:
            times.insert(index, stamp)
            self._inputs.insert(index, u)
        if len(times) > 2 * INPUT_RECORDS:
            oldest = self._history[0][0] if self._history else stamp
            drop = max(bisect.bisect_right(times, oldest) - 1, 0)
            del times[:drop], self._inputs[:drop]
        if self.stamp is not None and stamp < self.stamp:
            self._replay_from(stamp)

    def input_at(self, stamp: int) -> np.ndarray:
        """Voltages applied at ``stamp`` (zeros before the first record)."""
        index = bisect.bisect_right(self._input_times, stamp)
        return self._inputs[index - 1] if index else np.zeros(3)

    def _changes(self, start: int, end: int) -> List[Tuple[int, np.ndarray]]:
        """Input pieces over ``[start, end)``: (physics steps, voltages)."""
        n = max(int(round((end - start) / self.physics_ns)), 0)
        times = self._input_times
        first = bisect.bisect_right(times, start)
        last = bisect.bisect_left(times, end)
        if first >= last:
            return [(n, self.input_at(start))] if n else []
        cuts = [(0, self.input_at(start))]
        for j in range(first, last):
            step = min(max(int(round((times[j] - start) / self.physics_ns)), 0), n)
            cuts.append((step, self._inputs[j]))
        pieces = []
        for (s0, u), (s1, _) in zip(cuts, cuts[1:] + [(n, None)]):
            if s1 > s0:
                pieces.append((s1 - s0, u))
        return pieces

    def _replay_from(self, stamp: int) -> None:
        entries = list(self._history)
        keep = [e for e in entries if e[0] <= stamp]
        if not keep:
            self.late_inputs += 1
            return
        self.replays += 1
        base = keep[-1]
        self._history.clear()
        for entry in keep:
            self._history.append(entry)
        self.stamp, self.x, self.d, self.modes = base[0], base[2].copy(), base[3].copy(), \
            base[4]
        self._startup = [None if p is None else p.copy() for p in base[5]]
        for entry in entries[len(keep):]:
            self._process(entry[0], entry[1])

    # --- measurements --------------------------------------------------------------------------
    def update(self, stamp: int, voltages) -> Estimate:
        """Process the potentiometer sample ``voltages`` (Y1, Y2, Y3 in V) taken at ``stamp``."""
        y = np.asarray(voltages, dtype=float).reshape(3)
        if self.stamp is not None and stamp <= self.stamp:
            return self.estimate()  # a repeated or older sample changes nothing
        self._process(stamp, y)
        return self.estimate()

    def initialise(self, stamp: int, y: np.ndarray) -> None:
        """
        Start at rest at the measured positions (the simulator starts at rest, i = 0).

        A position within the gate of a stop (:data:`HELD_GATE` standard deviations) is put
        on the stop, where the model then holds it.
        """
        self.x = np.zeros(9)
        q = np.clip(y / self.scale, 0.0, self.model.upper_bounds)
        gate = HELD_GATE * np.sqrt(self.variance) / self.scale
        q = np.where(q <= gate, 0.0, q)  # within the noise of a stop: on it
        top = self.model.upper_bounds
        self.x[0::3] = np.where(q >= top - gate, top, q)
        self.d = np.zeros(3)
        self.stamp = stamp
        self.modes = self.discrete.modes(self.x)
        self._startup = [np.diag([self.variance[k] / self.scale[k] ** 2] + STARTUP_SPREAD)
                         for k in range(3)]

    def _gain(self, axis: int) -> np.ndarray:
        """
        Return the gain of a free axis.

        The Riccati recursion from the start-up spread until it is within 1 % of the
        steady-state gain (solve_discrete_are), then that gain.
        """
        prior = self._startup[axis]
        if prior is None:
            return self.gains[axis]
        a, h, q = self._filter_models[axis]
        gain = (prior @ h.T / (h @ prior @ h.T + self.variance[axis])).reshape(4)
        steady = self.gains[axis]
        if np.all(np.abs(gain - steady) <= 0.01 * np.abs(steady) + 1e-12):
            self._startup[axis] = None
            return steady
        posterior = prior - np.outer(gain, h @ prior)
        self._startup[axis] = a @ posterior @ a.T + q
        return gain

    def _predict(self, stamp: int) -> np.ndarray:
        x = self.x.copy()
        x[0::3] = np.clip(x[0::3], 0.0, self.model.upper_bounds)
        for steps, u in self._changes(self.stamp, stamp):
            x = self.discrete.advance(x, u + self.d, steps)[-1]
        if self._pending_model is not None and self._pending_model[0] <= stamp:
            self.set_model(self._pending_model[1])
        return x

    def _process(self, stamp: int, y: np.ndarray) -> None:
        if self.stamp is None:
            self.initialise(stamp, y)
        else:
            x = self._predict(stamp)
            innovation = y - self.scale * x[0::3]
            sigma = np.sqrt(self.variance)
            jump = np.any((np.abs(innovation) > 50.0 * sigma)
                          & (np.abs(innovation) / self.scale > RESET_JUMP))
            self._jumps = self._jumps + 1 if jump else 0
            if self._jumps >= RESET_SAMPLES:
                self.resets += 1
                self.initialise(stamp, y)
            else:
                self._correct(x, innovation, sigma)
                self.stamp = stamp
        self._history.append((stamp, y, self.x.copy(), self.d.copy(), self.modes,
                              [None if p is None else p.copy() for p in self._startup]))

    def _correct(self, x: np.ndarray, innovation: np.ndarray, sigma: np.ndarray) -> None:
        modes = list(self.discrete.modes(x))
        for k in range(3):
            if modes[k] != FREE and abs(innovation[k]) <= HELD_GATE * sigma[k]:
                self._startup[k] = None  # the stop is known exactly
                continue  # held at its stop: q = bound, v = 0, i by the held dynamics
            modes[k] = FREE
            z = np.append(x[3 * k:3 * k + 3], self.d[k]) + self._gain(k) * innovation[k]
            bound = self.model.upper_bounds[k]
            if z[0] <= 0.0:
                z[0], z[1] = 0.0, max(z[1], 0.0)
            elif z[0] >= bound:
                z[0], z[1] = bound, min(z[1], 0.0)
            x[3 * k:3 * k + 3] = z[:3]
            self.d[k] = z[3]
        self.x = x
        self.modes = tuple(modes)

    def estimate(self) -> Estimate:
        """Return the latest state estimate, zeros before the first sample."""
        current = self.x[2::3].copy()
        return Estimate(self.stamp or 0, self.x[0::3].copy(), self.x[1::3].copy(), current,
                        current * self.km, self.d.copy(), self.modes)

    def at_stop(self, axis: int) -> int:
        """Mode of ``axis``: FREE, HELD_LOWER or HELD_UPPER (as estimated)."""
        return self.modes[axis]
