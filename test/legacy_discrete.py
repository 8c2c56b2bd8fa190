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
Reference for the tests: the step-map-power ZOH with end stops as it was before issue 17.

A frozen copy of ``transelevator_ros/core/discrete.py`` at commit b51117a (13x13 augmented
powers per run of constant input, ``brentq`` on ``expm`` for stop times), kept so that the
tests can check that the per-axis block recursions give the same states.  Not installed.
"""

import math
from typing import Dict, Tuple

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from transelevator_ros.core.model import (
    FREE, HELD_LOWER, HELD_UPPER, MAX_INPUT_VOLTAGE, ModelError, N_INPUTS, N_STATES,
    TranselevatorModel)
from transelevator_ros.core.params import AXES


POSITION_TOLERANCE = 1e-12
"""m: an end of step this close outside a bound is clamped to it rather than event-located."""

MAX_EVENTS_PER_STEP = 16
"""Bound on stop/release events handled inside one step of one axis (guards zero-time loops)."""


class DiscreteModel:
    """
    Exact zero-order-hold stepping of :class:`TranselevatorModel` with end stops.

    Discretisation: between stop events the model is linear with inputs held over a step, so
    ``expm`` of the augmented matrix ``[[A, B, F], [0, 0, 0]]`` times ``dt`` gives the exact
    step map (gravity included).  It is computed once per (parameters, dt, mode of the axes);
    runs of steps with a constant input use its powers (a stack of ``Phi^j``, computed once),
    so ``n`` steps cost one matrix-vector product.

    End stops (0 <= q <= qmax, inelastic): an axis whose position is at a bound is held there
    with zero velocity while its net force ``km*i - m*g_axis`` points outward (or is zero); its
    current keeps its own dynamics (``i' = -(R/L) i + U/L``, no back emf since v = 0).  It leaves
    the bound as soon as the net force points inward.

    Events inside a step: a step whose end sample has a position outside its travel (or a held
    axis whose net force has turned inward) is redone axis by axis from the sample before it:
    the time of the crossing inside the step is found on the exact continuous solution
    (``brentq`` on ``expm(A_aug tau)``, |error in time| < 1e-14 s), the velocity is set to
    zero there, and the rest of the step is integrated in the new mode; releases are located
    in closed form (the held current is a first-order exponential).  So every event lands at
    its true time, not at the end of a step.  What is not caught: a position that leaves its
    travel and comes back inside within one step (it is only sampled at the step's end); the
    excursion missed is at most ``max|q''| dt^2 / 8`` (for Table 1 at dt = 1 ms, under 1e-6 m
    on x for voltages up to 24 V).  An end of step within :data:`POSITION_TOLERANCE` outside a
    bound is clamped to it.

    :param model: the continuous model
    :param dt: step (s), > 0
    :param chunk: longest run of steps computed by one product (memory: chunk*13*13 floats
        per combination of axis modes)
    """

    def __init__(self, model: TranselevatorModel, dt: float, chunk: int = 1024):
        if not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0.0:
            raise ModelError(f'step dt must be a positive finite number of seconds, got {dt!r}')
        if dt > 1.0:
            raise ModelError(f'step dt = {dt!r} s is longer than the 1 s this model supports')
        if int(chunk) < 1:
            raise ModelError(f'chunk must be >= 1, got {chunk!r}')
        self.model = model
        self.dt = float(dt)
        self.chunk = int(chunk)
        self._axis_step_maps: Dict[Tuple[int, int], np.ndarray] = {}
        self._powers: Dict[Tuple[int, int, int], np.ndarray] = {}
        self._lower = model.lower_bounds
        self._upper = model.upper_bounds
        self._balance = model.balance_currents
        free = self.axis_step_map
        aug = np.zeros((N_STATES + N_INPUTS + 1, N_STATES + N_INPUTS + 1))
        for k in range(N_INPUTS):
            idx = [3 * k, 3 * k + 1, 3 * k + 2, N_STATES + k, N_STATES + N_INPUTS]
            aug[np.ix_(idx[:3], idx)] = free(k, FREE)[:3]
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

    def axis_step_map(self, axis: int, mode: int) -> np.ndarray:
        """Exact 5x5 step map of one axis over ``dt`` in ``mode`` (cached)."""
        key = (axis, mode)
        if key not in self._axis_step_maps:
            self._axis_step_maps[key] = expm(
                self.model.augmented_axis_matrix(axis, mode) * self.dt)
        return self._axis_step_maps[key]

    def _power_stack(self, modes: Tuple[int, int, int]) -> np.ndarray:
        """State rows of Phi_modes^j, j = 1..chunk, as a (chunk*9, 13) array (cached per modes)."""
        if modes not in self._powers:
            size = N_STATES + N_INPUTS + 1
            phi = np.zeros((size, size))
            for k, mode in enumerate(modes):
                idx = [3 * k, 3 * k + 1, 3 * k + 2, N_STATES + k, N_STATES + N_INPUTS]
                phi[np.ix_(idx[:3], idx)] = self.axis_step_map(k, mode)[:3]
            phi[N_STATES:, N_STATES:] = np.eye(N_INPUTS + 1)
            stack = np.empty((self.chunk, size, size))
            stack[0] = phi
            filled = 1
            while filled < self.chunk:  # doubling: Phi^(filled + j) = Phi^j Phi^filled
                count = min(filled, self.chunk - filled)
                stack[filled:filled + count] = stack[:count] @ stack[filled - 1]
                filled += count
            # only the state rows: the input and constant rows of every power are identity
            self._powers[modes] = np.ascontiguousarray(
                stack[:, :N_STATES, :]).reshape(self.chunk * N_STATES, size)
        return self._powers[modes]

    # --- modes -----------------------------------------------------------------------------
    def _axis_mode(self, axis: int, q: float, v: float, i: float) -> Tuple[int, float, float]:
        """Mode of an axis from its state; returns (mode, q, v) with q, v put on the stop."""
        lower, upper, balance = self._lower[axis], self._upper[axis], self._balance[axis]
        if q <= lower:
            q = lower
            if v <= 0.0:
                v = 0.0
                if i <= balance:
                    return HELD_LOWER, q, v
        elif q >= upper:
            q = upper
            if v >= 0.0:
                v = 0.0
                if i >= balance:
                    return HELD_UPPER, q, v
        return FREE, q, v

    def modes(self, x) -> Tuple[int, int, int]:
        """Mode of each axis (FREE, HELD_LOWER or HELD_UPPER) in state ``x``."""
        return tuple(self._axis_mode(k, x[3 * k], x[3 * k + 1], x[3 * k + 2])[0]
                     for k in range(N_INPUTS))

    # --- one step of one axis, with events --------------------------------------------------
    def _axis_event_step(self, axis: int, q: float, v: float, i: float, u: float,
                         duration: float) -> Tuple[float, float, float]:
        """Advance one axis exactly over ``duration`` (<= dt), locating stops and releases."""
        model = self.model
        ax = model.params.axes[axis]
        lower, upper, balance = self._lower[axis], self._upper[axis], self._balance[axis]
        rate = ax.resistance / ax.inductance
        held_current = u / ax.resistance
        free_matrix = None
        remaining = duration
        released = False
        for _ in range(MAX_EVENTS_PER_STEP):
            if remaining <= 0.0:
                break
            if released:
                mode = FREE
            else:
                mode, q, v = self._axis_mode(axis, q, v, i)
            if mode != FREE:
                # held: i(t) = i_ss + (i0 - i_ss) exp(-rate t); release when it crosses balance
                leaves = (held_current > balance) if mode == HELD_LOWER else (
                    held_current < balance)
                t_release = math.inf
                if leaves:
                    t_release = 0.0 if i == balance else (
                        -math.log((balance - held_current) / (i - held_current)) / rate)
                if t_release >= remaining:
                    i = held_current + (i - held_current) * math.exp(-rate * remaining)
                    remaining = 0.0
                else:
                    i = balance
                    remaining -= t_release
                    released = True
                continue
            released = False
            z0 = np.array([q, v, i, u, 1.0])
            if remaining == self.dt:
                z1 = self.axis_step_map(axis, FREE) @ z0
            else:
                if free_matrix is None:
                    free_matrix = model.augmented_axis_matrix(axis, FREE)
                z1 = expm(free_matrix * remaining) @ z0
            if lower - POSITION_TOLERANCE <= z1[0] <= upper + POSITION_TOLERANCE:
                q, v, i = z1[0], z1[1], z1[2]
                if q < lower:    # within tolerance past a stop: on it, outward speed lost
                    q, v = lower, max(v, 0.0)
                elif q > upper:
                    q, v = upper, min(v, 0.0)
                remaining = 0.0
                break
            bound = lower if z1[0] < lower else upper
            if free_matrix is None:
                free_matrix = model.augmented_axis_matrix(axis, FREE)

            evaluated = {}

            def gap(tau, z0=z0, bound=bound, evaluated=evaluated):
                evaluated[tau] = expm(free_matrix * tau) @ z0
                return evaluated[tau][0] - bound

            tau = brentq(gap, 0.0, remaining, xtol=1e-15, rtol=4 * np.finfo(float).eps)
            z_hit = evaluated[tau] if tau in evaluated else expm(free_matrix * tau) @ z0
            q, v, i = bound, 0.0, z_hit[2]  # inelastic stop: velocity lost at the bound
            remaining -= tau
        if remaining > 0.0:  # event budget spent: stay on the stop for the rest of the step
            mode, q, v = self._axis_mode(axis, q, v, i)
            i = held_current + (i - held_current) * math.exp(-rate * remaining)
            if mode == FREE:
                v = 0.0
        return q, v, i

    def event_step(self, x, u) -> np.ndarray:
        """One step of ``dt`` from ``x`` under ``u``, every axis through the event solver."""
        out = np.empty(N_STATES)
        for k in range(N_INPUTS):
            out[3 * k:3 * k + 3] = self._axis_event_step(
                k, float(x[3 * k]), float(x[3 * k + 1]), float(x[3 * k + 2]), float(u[k]),
                self.dt)
        return out

    # --- runs of steps -----------------------------------------------------------------------
    def _normalise(self, x: np.ndarray) -> Tuple[np.ndarray, Tuple[int, int, int]]:
        x = x.copy()
        modes = []
        for k in range(N_INPUTS):
            mode, x[3 * k], x[3 * k + 1] = self._axis_mode(k, x[3 * k], x[3 * k + 1],
                                                           x[3 * k + 2])
            modes.append(mode)
        return x, tuple(modes)

    def _first_event(self, states: np.ndarray, modes: Tuple[int, int, int]
                     ) -> Tuple[int, Tuple[int, ...]]:
        """First sample of ``states`` (n, 9) where an axis changes mode, and those axes."""
        n = states.shape[0]
        first = n
        axes: Tuple[int, ...] = ()
        for k, mode in enumerate(modes):
            if mode == FREE:
                q = states[:, 3 * k]
                bad = (q < self._lower[k]) | (q > self._upper[k])
            elif mode == HELD_LOWER:
                bad = states[:, 3 * k + 2] > self._balance[k]
            else:
                bad = states[:, 3 * k + 2] < self._balance[k]
            if bad.any():
                index = int(bad.argmax())
                if index < first:
                    first, axes = index, (k,)
                elif index == first:
                    axes += (k,)
        return first, axes

    def _advance_constant(self, x: np.ndarray, u: np.ndarray, n: int,
                          out: np.ndarray) -> np.ndarray:
        """Write ``n`` steps under constant ``u`` from ``x`` into ``out`` (n, 9); return last."""
        z = np.empty(N_STATES + N_INPUTS + 1)
        z[N_STATES:N_STATES + N_INPUTS] = u
        z[-1] = 1.0
        done = 0
        while done < n:
            x, modes = self._normalise(x)
            count = min(self.chunk, n - done)
            z[:N_STATES] = x
            states = (self._power_stack(modes)[:count * N_STATES] @ z).reshape(
                count, N_STATES)
            first, axes = self._first_event(states, modes)
            out[done:done + first] = states[:first]
            if first == count:
                x = states[-1]
                done += count
                continue
            # redo the step of the event, for the axes that meet one, from the sample before
            before = states[first - 1] if first > 0 else x
            x = states[first].copy()
            for k in axes:
                x[3 * k:3 * k + 3] = self._axis_event_step(
                    k, float(before[3 * k]), float(before[3 * k + 1]),
                    float(before[3 * k + 2]), float(u[k]), self.dt)
            out[done + first] = x
            done += first + 1
        return x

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
        self._advance_constant(x, u, n, out)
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
        bad = ~np.all(np.isfinite(inputs) & (np.abs(inputs) <= MAX_INPUT_VOLTAGE), axis=1)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ModelError(f'input voltages must be finite and within '
                             f'+-{MAX_INPUT_VOLTAGE:g} V; row {row} is {inputs[row].tolist()}')
        steps = inputs.shape[0]
        out = np.empty((steps + 1, N_STATES))
        out[0] = x
        if steps == 0:
            return out
        changes = np.flatnonzero(np.any(inputs[1:] != inputs[:-1], axis=1)) + 1
        starts = np.concatenate(([0], changes))
        ends = np.concatenate((changes, [steps]))
        for start, end in zip(starts, ends):
            x = self._advance_constant(x, inputs[start], int(end - start),
                                       out[start + 1:end + 1])
        return out
