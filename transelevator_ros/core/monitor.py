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
A shadow-mode fault monitor: the model beside the machine, its residuals, detection (no rclpy).

:class:`ShadowMonitor` reads only what a real crane gives: the potentiometer samples and the
applied voltages.  It runs the healthy machine (the one
:class:`~transelevator_ros.core.discrete.DiscreteModel`, stops included, with the parameters
as told) open loop beside them, from the positions it estimates during a warm-up, and
computes the residual ``r = y - C x_shadow`` of each sample, in V.  Healthy, the residual
is the sensor's noise (std ``sigma``).  Per axis, on the normalised residual ``e = r/sigma``:

- **mean tests**: ``|sum of e over the last W samples| / sqrt(W) > threshold`` for each W of
  :attr:`MonitorSettings.windows`;
- **variance test**: ``sum of e^2`` over the last ``variance_window`` samples above the chi^2
  quantile of probability ``1 - variance_alpha``;
- **frozen-reading test** (only with noise and without ADC): the reading repeats exactly
  ``stuck_run`` times in a row, which a noisy sensor never does.

The first test that fires is a **detection** (status WARN).  After ``isolation_delay`` more
seconds the **isolation** (:mod:`transelevator_ros.core.fault_isolation`) fits every fault
hypothesis to the buffered samples and reports the most likely kind and magnitude (status
ERROR; the axis then stays latched until :meth:`ShadowMonitor.restart`).
"""

import math
from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from scipy.stats import chi2

from .discrete import DiscreteModel
from .fault_isolation import Hypothesis, isolate
from .model import TranselevatorModel
from .params import AXES

OK, WARN, ERROR = 0, 1, 2
"""Status levels (those of diagnostic_msgs/DiagnosticStatus)."""


class MonitorSettings(NamedTuple):
    """What the monitor is told about the sensor, and its tests (docs/faults.md)."""

    noise_std: float = 0.0
    """V: the sensor's noise std (sim_node's ``sensor_noise_std``)."""
    adc_bits: int = 0
    physics_rate: float = 1000.0
    """Hz: the step grid on which inputs change (sim_node's ``physics_rate``)."""
    model_error_std: float = 0.0
    """V: an allowance for model error, added in quadrature to the noise."""
    warmup: int = 50
    """Samples used to estimate the start positions (no detection before)."""
    windows: Tuple[int, ...] = (3, 10, 30, 100)
    threshold: float = 6.5
    variance_window: int = 100
    variance_alpha: float = 1e-12
    stuck_run: int = 4
    isolation_delay: float = 1.5
    """s of data after the detection before the fault is isolated."""
    isolation_back: float = 1.0
    """s of data before the detection the isolation looks at."""


class Detection(NamedTuple):
    """A fault found on one axis: what, how large, from when, and when it was seen."""

    axis: int
    kind: str
    magnitude: float
    onset: float
    detected: float
    isolated: float
    test: str

    def describe(self) -> str:
        """Return one line: ``x: torque_loss factor 0.71 (onset 2.03 s, detected 2.21 s)``."""
        size = '' if math.isnan(self.magnitude) else f' {self.magnitude:.4g}'
        return (f'{AXES[self.axis]}: {self.kind}{size} (onset {self.onset:.3f} s, detected '
                f'{self.detected:.3f} s by {self.test}, isolated {self.isolated:.3f} s)')


MIN_SIGMA = 1e-6
"""V: the smallest noise std the tests assume (a noise-free simulation still rounds)."""

BUFFER = 4000
"""Samples kept for isolation and for the windows."""

MAX_GAP = 600.0
"""s: a sample this far after the previous one restarts the monitor (no hours of shadow)."""


class ShadowMonitor:
    """
    Residuals, detection and isolation of faults from pot samples and applied voltages.

    Feed inputs (:meth:`add_input`) before the samples they precede (:meth:`feed`); an input
    stamped before a sample already fed is applied from the next sample on (counted late).

    :param model: the machine as told (payload included); never the faults
    :param settings: sensor and test settings
    """

    def __init__(self, model: TranselevatorModel, settings: MonitorSettings = MonitorSettings()):
        self.settings = settings
        self.rate = float(settings.physics_rate)
        variance = settings.noise_std ** 2 + settings.model_error_std ** 2
        if settings.adc_bits:
            vomax = np.array([ax.pot_max_voltage for ax in model.params.axes])
            variance = variance + (vomax / (2 ** settings.adc_bits - 1)) ** 2 / 12.0
        self.sigma = np.maximum(np.sqrt(np.broadcast_to(variance, (3,))), MIN_SIGMA)
        self._variance_limit = float(chi2.isf(settings.variance_alpha,
                                              settings.variance_window))
        self._frozen_test = settings.noise_std > 0.0 and settings.adc_bits == 0
        self.late_inputs = 0
        self.invalid_samples = 0
        self.gaps = 0
        self._input_steps: List[int] = [0]
        self._input_values: List[np.ndarray] = [np.zeros(3)]
        self.set_model(model)
        self.restart()

    # --- configuration -----------------------------------------------------------------------
    def set_model(self, model: TranselevatorModel) -> None:
        """Use new told parameters (a payload announced) from the next sample on."""
        self.model = model
        self.discrete = DiscreteModel(model, 1.0 / self.rate)
        self.scale = np.array([model.C[k, 3 * k] for k in range(3)])

    def restart(self) -> None:
        """Forget everything but the inputs: warm up again (after a reset of the machine)."""
        self.x: Optional[np.ndarray] = None
        self.step: Optional[int] = None
        self._warm: List[Tuple[int, np.ndarray]] = []
        self.steps = np.zeros(0, dtype=np.int64)
        self.readings = np.zeros((0, 3))
        self.states = np.zeros((0, 9))
        self.residuals = np.zeros((0, 3))
        self.detections: List[Optional[Detection]] = [None, None, None]
        self.suspected: List[Optional[Tuple[int, str, int]]] = [None, None, None]
        """Per axis: (step of the detection, the test, the step its window began)."""
        self._repeats = np.zeros(3, dtype=np.int64)

    def add_input(self, step: int, voltages: Sequence[float]) -> None:
        """Record that ``voltages`` (U1 U2 U3) apply from physics ``step`` on."""
        step = int(step)
        values = np.asarray(voltages, dtype=float).reshape(3)
        if not np.all(np.isfinite(values)):
            return
        if self.step is not None and step < self.step:
            self.late_inputs += 1
            step = self.step
        index = int(np.searchsorted(self._input_steps, step, side='right'))
        self._input_steps.insert(index, step)
        self._input_values.insert(index, values)
        if len(self._input_steps) > 4 * BUFFER:   # keep what the buffer may still need
            keep = max(0, int(np.searchsorted(
                self._input_steps, self.steps[0] if len(self.steps) else step)) - 1)
            del self._input_steps[:keep], self._input_values[:keep]

    def inputs(self, start: int, end: int) -> np.ndarray:
        """Return the applied voltages of the steps ``start .. end - 1``: array (n, 3)."""
        steps = np.arange(start, end)
        rows = np.searchsorted(self._input_steps, steps, side='right') - 1
        return np.asarray(self._input_values)[np.maximum(rows, 0)]

    # --- the shadow --------------------------------------------------------------------------
    def run(self, discrete: DiscreteModel, x: np.ndarray, start: int,
            steps: np.ndarray) -> np.ndarray:
        """Return the states at ``steps`` (>= start) of ``discrete`` from ``x`` at ``start``."""
        out = np.empty((len(steps), 9))
        chunk_end, k = start, 0
        while k < len(steps):
            last = min(int(steps[-1]), chunk_end + 1_000_000)
            j = int(np.searchsorted(steps, last, side='right'))
            if j == k:
                last, j = int(steps[k]), k + 1
            states = discrete.simulate(x, self.inputs(chunk_end, last))
            out[k:j] = states[steps[k:j] - chunk_end]
            x, chunk_end, k = states[-1], last, j
        return out

    def _warm_up(self, steps: np.ndarray, y: np.ndarray) -> int:
        """Take warm-up samples; at the last one start the shadow; return samples used."""
        need = self.settings.warmup - len(self._warm)
        used = min(need, len(steps))
        self._warm.extend(zip(steps[:used], y[:used]))
        if len(self._warm) < self.settings.warmup:
            return used
        w_steps = np.array([s for s, _ in self._warm], dtype=np.int64)
        w_y = np.array([v for _, v in self._warm])
        top = self.model.upper_bounds
        q = np.clip(w_y[0] / self.scale, 0.0, top)
        for _ in range(2):   # at rest at q at the first sample; then the mean displacement
            x0 = self.model.initial_state(q)
            states = self.run(self.discrete, x0, int(w_steps[0]), w_steps)
            offset = np.mean(w_y - states[:, 0::3] * self.scale, axis=0) / self.scale
            q = np.clip(q + offset, 0.0, top)
            gate = 5.0 * self.sigma / self.scale / math.sqrt(len(w_steps))
            q = np.where(q <= gate, 0.0, np.where(q >= top - gate, top, q))
        x0 = self.model.initial_state(q)
        states = self.run(self.discrete, x0, int(w_steps[0]), w_steps)
        self.x, self.step = states[-1], int(w_steps[-1])
        self._append(w_steps, w_y, states)
        return used

    def _append(self, steps, y, states) -> None:
        self.steps = np.concatenate([self.steps, steps])[-BUFFER:]
        self.readings = np.concatenate([self.readings, y])[-BUFFER:]
        self.states = np.concatenate([self.states, states])[-BUFFER:]
        residual = y - states[:, 0::3] * self.scale
        self.residuals = np.concatenate([self.residuals, residual])[-BUFFER:]

    # --- samples -----------------------------------------------------------------------------
    def feed(self, steps: Sequence[int], readings) -> np.ndarray:
        """
        Process pot samples ``readings`` (n, 3, V) taken at physics ``steps`` (increasing).

        :return: their residuals (n, 3), NaN during the warm-up
        """
        steps = np.asarray(steps, dtype=np.int64).reshape(-1)
        y = np.asarray(readings, dtype=float).reshape(-1, 3)
        out = np.full((len(steps), 3), np.nan)
        finite = np.all(np.isfinite(y), axis=1)
        if not finite.all():   # a broken sample says nothing: left out, counted
            self.invalid_samples += int((~finite).sum())
            keep = np.flatnonzero(finite)
            out[keep] = self.feed(steps[keep], y[keep])
            return out
        if self.step is not None and len(steps) and steps[-1] - self.step > MAX_GAP * self.rate:
            self.gaps += 1   # a jump far ahead (a reset, a far-future stamp): start again
            self.restart()
        if self.step is not None:
            fresh = steps > self.step
            steps, y, out_index = steps[fresh], y[fresh], np.flatnonzero(fresh)
        else:
            out_index = np.arange(len(steps))
        if not len(steps):
            return out
        first = 0
        if self.x is None:
            first = self._warm_up(steps, y)
            if self.x is None or first == len(steps):
                return out
        steps, y, out_index = steps[first:], y[first:], out_index[first:]
        states = self.run(self.discrete, self.x, self.step, steps)
        self.x, self.step = states[-1], int(steps[-1])
        self._append(steps, y, states)
        n = len(steps)
        out[out_index] = self.residuals[-n:]
        self._test(n)
        return out

    # --- tests -------------------------------------------------------------------------------
    def _test(self, n: int) -> None:
        """Run the tests on the ``n`` newest samples; detect, then isolate when due."""
        s = self.settings
        e = self.residuals / self.sigma
        total = len(e)
        cs = np.vstack([np.zeros((1, 3)), np.cumsum(e, axis=0)])
        cs2 = np.vstack([np.zeros((1, 3)), np.cumsum(e * e, axis=0)])
        new = np.arange(total - n, total)
        fired = np.zeros((n, 3), dtype=bool)
        label = np.full((n, 3), '', dtype=object)
        span = np.zeros((n, 3), dtype=np.int64)   # samples of the window that fired
        for w in s.windows:
            lo = np.maximum(new + 1 - w, 0)
            stat = np.abs(cs[new + 1] - cs[lo]) / np.sqrt(np.maximum(new + 1 - lo, 1))[:, None]
            hit = (stat > s.threshold) & (new + 1 - lo == w)[:, None] & ~fired
            label[hit] = f'mean over {w} samples'
            span[hit] = w
            fired |= hit
        lo = np.maximum(new + 1 - s.variance_window, 0)
        var_stat = cs2[new + 1] - cs2[lo]
        hit = (var_stat > self._variance_limit) & (
            new + 1 - lo == s.variance_window)[:, None] & ~fired
        label[hit] = f'variance over {s.variance_window} samples'
        span[hit] = s.variance_window
        fired |= hit
        if self._frozen_test:
            y = self.readings
            same = np.zeros((total, 3), dtype=bool)
            same[1:] = y[1:] == y[:-1]
            for k in range(n):
                row = total - n + k
                self._repeats = np.where(same[row], self._repeats + 1, 0)
                hit = (self._repeats + 1 >= s.stuck_run) & ~fired[k]
                label[k][hit] = 'frozen reading'
                span[k][hit] = self._repeats[hit] + 1
                fired[k] |= hit
        for axis in range(3):
            if self.detections[axis] is None and self.suspected[axis] is None:
                rows = np.flatnonzero(fired[:, axis])
                if len(rows):
                    k = int(rows[0])
                    first = max(0, total - n + k - int(span[k, axis]) + 1)
                    self.suspected[axis] = (int(self.steps[total - n + k]),
                                            str(label[k, axis]), int(self.steps[first]))
            if self.suspected[axis] is not None and self.detections[axis] is None:
                detected_step = self.suspected[axis][0]
                if self.step - detected_step >= s.isolation_delay * self.rate:
                    self.detections[axis] = self._isolate(axis, *self.suspected[axis])

    def _isolate(self, axis: int, detected_step: int, test: str, first: int) -> Detection:
        s = self.settings
        begin = detected_step - int(s.isolation_back * self.rate)
        end = detected_step + int(round(s.isolation_delay * self.rate))
        rows = np.flatnonzero((self.steps >= begin) & (self.steps <= end))
        best: Hypothesis = isolate(self, axis, rows, detected_step, first)
        return Detection(axis, best.kind, best.magnitude, best.onset / self.rate,
                         detected_step / self.rate, end / self.rate, test)

    # --- status ------------------------------------------------------------------------------
    def status(self, axis: int) -> Tuple[int, str]:
        """Return (level, message) of ``axis``: OK, WARN while isolating, ERROR once isolated."""
        found = self.detections[axis]
        if found is not None:
            size = '' if math.isnan(found.magnitude) else f', magnitude {found.magnitude:.4g}'
            return ERROR, (f'fault: {found.kind}{size} (onset {found.onset:.3f} s, detected '
                           f'{found.detected:.3f} s)')
        if self.suspected[axis] is not None:
            step, test, _ = self.suspected[axis]
            return WARN, f'fault suspected at {step / self.rate:.3f} s ({test}); isolating'
        if self.x is None:
            return OK, f'warming up ({len(self._warm)}/{self.settings.warmup} samples)'
        return OK, 'healthy: residual within the noise'
