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
Exact zero-order-hold stepping of the transelevator model, with inelastic end stops.

Pure numpy/scipy (no rclpy).  :class:`DiscreteModel` turns a
:class:`~transelevator_ros.core.model.TranselevatorModel` into a step map over ``dt``; the
simulation (:mod:`transelevator_ros.core.simulation`) and the offline tools run it.
"""

from collections import OrderedDict
import math
from typing import Dict, Optional, Tuple

import numpy as np
from scipy.linalg import expm

from .axis_parameters import axis_parameters, AxisStops
from .axis_runs import AxisRunner, run_axes
from .kernel_loader import compiled_failure, compiled_kernel, kernel_expected, preload
from .model import (FREE, HELD_LOWER, HELD_UPPER, MAX_INPUT_VOLTAGE, ModelError, N_INPUTS,
                    N_STATES, TranselevatorModel)
from .params import AXES
from .stop_events import MAX_EVENTS_PER_STEP, POSITION_TOLERANCE

__all__ = ['DiscreteModel', 'MAX_EVENTS_PER_STEP', 'POSITION_TOLERANCE']

CONTINUATIONS = 64
"""Run ends remembered per model, with their carries, so that a run from one continues it."""


class DiscreteModel:
    """
    Exact zero-order-hold stepping of :class:`TranselevatorModel` with end stops.

    Discretisation: between stop events each axis is linear with its input held over a step,
    so ``expm`` of its augmented matrix ``[[A_k, B_k, F_k], [0, 0, 0]]`` times ``dt`` gives
    the exact step map (gravity included), once per (axis, mode).  The axes are independent
    (A is block diagonal): each is run on its own by the one machine,
    :func:`~transelevator_ros.core.stop_events.run_axis` compiled by numba where it is
    installed, else by the numpy path of
    :class:`~transelevator_ros.core.axis_runs.AxisRunner` (block recursions between events,
    the same event functions interpreted at them; docs/model.md).

    End stops (0 <= q <= qmax, inelastic): an axis whose position is at a bound is held there
    with zero velocity while its net force ``km*i - m*g_axis`` points outward (or is zero); its
    current keeps its own dynamics (``i' = -(R/L) i + U/L``, no back emf since v = 0).  It leaves
    the bound as soon as the net force points inward.

    Events inside a step: a step whose end sample has a position outside its travel, or on a
    bound with an outward velocity (or a held axis whose net force has turned inward), is
    redone for that axis from the sample before it
    (:func:`~transelevator_ros.core.stop_events.event_step`): the time of the crossing inside
    the step is found on the exact continuous solution (|error in time| < 1e-14 s), the
    velocity is set to zero there, and the rest of the step is integrated in the new mode;
    releases are located in closed form (the held current is a first-order exponential).  So
    every event lands at its true time, not at the end of a step.  What is not caught: a
    position that leaves its travel and comes back inside within one step (it is only sampled
    at the step's end); the excursion missed is at most ``max|q''| dt^2 / 8`` (for Table 1 at
    dt = 1 ms, under 1e-6 m on x for voltages up to 24 V).  An end of step within
    :data:`POSITION_TOLERANCE` outside a bound is clamped to it.

    :param model: the continuous model
    :param dt: step (s), > 0
    :param chunk: longest window of steps computed at once per axis (memory: a few arrays of
        chunk*3 floats); any value >= 1 gives the same states
    :param compiled: how axes are run (the same states to rounding, docs/model.md): None
        (default) the compiled kernel where numba is installed, else the numpy path; True
        the compiled kernel (:class:`ModelError` without numba); False the numpy path.  Never
        by a run's length: on the compiled path a run of N steps is the first N steps of a
        longer one, bit for bit, and a run that starts from the exact state a run of this
        model ended in (one of its last :data:`CONTINUATIONS`) continues it with the
        position sum's carry, so K calls that continue each other equal one call
    """

    def __init__(self, model: TranselevatorModel, dt: float, chunk: int = 8192,
                 compiled: Optional[bool] = None):
        if not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0.0:
            raise ModelError(f'step dt must be a positive finite number of seconds, got {dt!r}')
        if dt > 1.0:
            raise ModelError(f'step dt = {dt!r} s is longer than the 1 s this model supports')
        if int(chunk) < 1:
            raise ModelError(f'chunk must be >= 1, got {chunk!r}')
        if compiled not in (None, True, False):
            raise ModelError(f'compiled must be None, True or False, got {compiled!r}')
        if compiled and compiled_kernel() is None:
            raise ModelError(f'compiled=True needs the compiled kernel: '
                             f'{compiled_failure()} (pip install numba, or compiled=None)')
        if compiled is None:
            compiled = kernel_expected()
            if compiled:
                preload()   # in the background: the first run waits for it
        self.compiled = compiled
        """Whether runs take the compiled kernel (else the numpy path)."""
        self.model = model
        self.dt = float(dt)
        self.chunk = int(chunk)
        self._axis_step_maps: Dict[Tuple[int, int], np.ndarray] = {}
        self._ends: 'OrderedDict[bytes, Tuple[float, ...]]' = OrderedDict()
        self._lower = model.lower_bounds
        self._upper = model.upper_bounds
        self._balance = model.balance_currents
        self._runners = []
        for k, ax in enumerate(model.params.axes):
            stops = AxisStops(axis_parameters(
                model.augmented_axis_matrix(k, FREE),
                [self.axis_step_map(k, mode) for mode in (FREE, HELD_LOWER, HELD_UPPER)],
                self._lower[k], self._upper[k], self._balance[k], ax.resistance, self.dt,
                ax.travel))
            self._runners.append(AxisRunner(
                stops, lambda mode, k=k: self.axis_step_map(k, mode), self.chunk))
        aug = np.zeros((N_STATES + N_INPUTS + 1, N_STATES + N_INPUTS + 1))
        for k in range(N_INPUTS):
            idx = [3 * k, 3 * k + 1, 3 * k + 2, N_STATES + k, N_STATES + N_INPUTS]
            aug[np.ix_(idx[:3], idx)] = self.axis_step_map(k, FREE)[:3]
        aug[N_STATES:, N_STATES:] = np.eye(N_INPUTS + 1)
        self.Phi = aug
        """Free step map on [X, U, 1] (13x13): X[k+1] = Ad X[k] + Bd U[k] + Fd."""

    @property
    def Ad(self) -> np.ndarray:
        """Discrete state matrix expm(A dt) (9x9)."""
        return self.Phi[:N_STATES, :N_STATES]

    @property
    def Bd(self) -> np.ndarray:
        """Discrete input matrix of the zero-order hold (9x3)."""
        return self.Phi[:N_STATES, N_STATES:N_STATES + N_INPUTS]

    @property
    def Fd(self) -> np.ndarray:
        """Discrete gravity term (9,)."""
        return self.Phi[:N_STATES, -1]

    @property
    def event_steps(self) -> int:
        """Return how many (axis, step) pairs went through the event solver so far."""
        return sum(runner.event_steps for runner in self._runners)

    def axis_step_map(self, axis: int, mode: int) -> np.ndarray:
        """Exact 5x5 step map of one axis over ``dt`` in ``mode`` (cached)."""
        key = (axis, mode)
        if key not in self._axis_step_maps:
            self._axis_step_maps[key] = expm(
                self.model.augmented_axis_matrix(axis, mode) * self.dt)
        return self._axis_step_maps[key]

    def _run(self, x: np.ndarray, inputs: np.ndarray, out: np.ndarray) -> None:
        """Run every axis from ``x`` into ``out``; continue the run that ended at ``x``."""
        if self.compiled and compiled_kernel() is None:   # numba failed to load: said once
            self.compiled = False
        if not self.compiled:
            run_axes(self._runners, x, inputs, out, False)
            return
        carries = self._ends.get(x.tobytes())
        carries = run_axes(self._runners, x, inputs, out, True, carries)
        self._ends[np.ascontiguousarray(out[-1]).tobytes()] = carries
        while len(self._ends) > CONTINUATIONS:
            self._ends.popitem(last=False)

    def modes(self, x) -> Tuple[int, int, int]:
        """Mode of each axis (FREE, HELD_LOWER or HELD_UPPER) in state ``x``."""
        return tuple(runner.stops.mode(x[3 * k], x[3 * k + 1], x[3 * k + 2])[0]
                     for k, runner in enumerate(self._runners))

    def settled(self, x, u, axis: int) -> bool:
        """Whether ``axis`` is at rest in state ``x`` and stays so under input ``u``."""
        k = axis
        return self._runners[k].stops.settled(float(x[3 * k]), float(x[3 * k + 1]),
                                              float(x[3 * k + 2]), float(u[k]))

    def axis_event_step(self, axis: int, q: float, v: float, i: float, u: float,
                        duration: float) -> Tuple[float, float, float]:
        """Advance one axis exactly over ``duration`` (<= dt), locating stops and releases."""
        return self._runners[axis].stops.step(q, v, i, u, duration)

    def event_step(self, x, u) -> np.ndarray:
        """One step of ``dt`` from ``x`` under ``u``, every axis through the event solver."""
        out = np.empty(N_STATES)
        for k in range(N_INPUTS):
            out[3 * k:3 * k + 3] = self.axis_event_step(
                k, float(x[3 * k]), float(x[3 * k + 1]), float(x[3 * k + 2]), float(u[k]),
                self.dt)
        return out

    def check_input(self, u) -> np.ndarray:
        """Return ``u`` as a finite (3,) float array, or raise :class:`ModelError`."""
        u = np.asarray(u, dtype=float)
        if u.shape != (N_INPUTS,):
            raise ModelError(f'input must have 3 voltages (U1 U2 U3), got shape {u.shape}')
        if not np.all(np.isfinite(u)):
            raise ModelError(f'input voltages must be finite, got {u.tolist()}')
        if np.any(np.abs(u) > MAX_INPUT_VOLTAGE):
            raise ModelError(f'input voltages must be within +-{MAX_INPUT_VOLTAGE:g} V, '
                             f'got {u.tolist()}')
        return u

    def check_state(self, x) -> np.ndarray:
        """Return ``x`` as a finite (9,) float array inside the travel, or raise."""
        x = np.asarray(x, dtype=float)
        if x.shape != (N_STATES,):
            raise ModelError(f'state must have 9 values, got shape {x.shape}')
        if not np.all(np.isfinite(x)):
            raise ModelError(f'state must be finite, got {x.tolist()}')
        q = x[0::3]
        outside = (q < self._lower) | (q > self._upper)
        if outside.any():
            k = int(outside.argmax())
            raise ModelError(f'position of axis {AXES[k]} = {float(q[k])!r} m is outside its '
                             f'travel [0, {float(self._upper[k])!r}] m')
        return x

    def step(self, x, u) -> np.ndarray:
        """Return the state one step ``dt`` after ``x`` under the held input ``u``."""
        return self.advance(x, u, 1)[-1]

    def advance(self, x, u, n: int) -> np.ndarray:
        """
        Return the states after 1..n steps from ``x`` with ``u`` held: array (n, 9).

        :raises ModelError: a non-finite or out-of-travel state, a non-finite input
        """
        x = self.check_state(x)
        u = self.check_input(u)
        n = int(n)
        if n < 0:
            raise ModelError(f'number of steps must be >= 0, got {n}')
        out = np.empty((n, N_STATES))
        if n:
            self._run(x, np.broadcast_to(u, (n, N_INPUTS)), out)
        return out

    def simulate(self, x0, inputs) -> np.ndarray:
        """
        Return the trajectory (N+1, 9) from ``x0`` under per-step inputs ``inputs`` (N, 3).

        Row k is the state at t = k*dt; ``inputs[k]`` is held from k*dt to (k+1)*dt.
        """
        x = self.check_state(x0)
        inputs = np.asarray(inputs, dtype=float)
        if inputs.ndim != 2 or inputs.shape[1] != N_INPUTS:
            raise ModelError(f'inputs must have shape (N, 3), got {inputs.shape}')
        # two passes without temporaries (a NaN makes max and min NaN), the row only if bad
        if inputs.size and not (inputs.max() <= MAX_INPUT_VOLTAGE
                                and inputs.min() >= -MAX_INPUT_VOLTAGE):
            bad = ~np.all(np.isfinite(inputs) & (np.abs(inputs) <= MAX_INPUT_VOLTAGE), axis=1)
            row = int(np.flatnonzero(bad)[0])
            raise ModelError(f'input voltages must be finite and within '
                             f'+-{MAX_INPUT_VOLTAGE:g} V; row {row} is {inputs[row].tolist()}')
        steps = inputs.shape[0]
        out = np.empty((steps + 1, N_STATES))
        out[0] = x
        if steps:
            self._run(x, inputs, out[1:])
        return out
