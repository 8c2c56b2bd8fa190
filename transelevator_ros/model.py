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
The motor-actuator-structure model of the transelevator (Rubio et al. 2014), pure numpy.

This module never imports rclpy: the nodes translate messages to and from its arrays.

State, input and output vectors (eq. 39), SI units except the paper's volts:

=====  ======  ===========================================  ======
index  symbol  meaning                                      unit
=====  ======  ===========================================  ======
X1     x1      travel position along the aisle (link 1)     m
X2     x1'     travel velocity                              m/s
X3     im1     travel motor current                         A
X4     z2      lift height (link 2, gravity acts)           m
X5     z2'     lift velocity                                m/s
X6     im2     lift motor current                           A
X7     y3      fork position (link 3)                       m
X8     y3'     fork velocity                                m/s
X9     im3     fork motor current                           A
U1-U3  Vf1-3   actuator supply voltages                     V
Y1-Y3  Vo1-3   potentiometer voltages                       V
=====  ======  ===========================================  ======

Per axis, with moved mass m, R = Rm + Rc and g_axis = g on z only (eqs. 40-48):

.. math::

    \dot q = v, \qquad
    \dot v = \frac{k_m}{m} i - g_{axis}, \qquad
    \dot i = -\frac{k_b \theta_{max}}{L q_{max}} v - \frac{R}{L} i + \frac{U}{L}

Compact form (eq. 53): ``X' = A X + B U + F``.  Outputs, by default the sensor's physics of
eqs. 24-26 and 30: ``Y = Vomax * q / qmax``; the C printed in eqs. 49-51/54,
``Y = (Vomax / thmax) * q``, is available as ``output_map='printed'`` for reproduction
(MODEL.md explains why it is taken as a misprint).

Travel limits 0 <= q <= qmax (section 3.1) are an inelastic end stop, see
:class:`DiscreteModel`.
"""

import math
from typing import Dict, Tuple

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from .params import AXES, TranselevatorParams

N_STATES = 9
N_INPUTS = 3
N_OUTPUTS = 3

OUTPUT_MAPS = ('sensor', 'printed')
"""``sensor``: Y = Vomax q / qmax (eqs. 24-26, 30); ``printed``: Y = Vomax q / thmax (eq. 54)."""

FREE, HELD_LOWER, HELD_UPPER = 0, -1, 1
"""Mode of an axis: moving freely, or held at its lower or upper end stop."""

POSITION_TOLERANCE = 1e-12
"""m: an end of step this close outside a bound is clamped to it rather than event-located."""

MAX_INPUT_VOLTAGE = 1e4
"""V: the model refuses inputs beyond this (no actuator circuit of this kind sees 10 kV)."""

MAX_EVENTS_PER_STEP = 16
"""Bound on stop/release events handled inside one step of one axis (guards zero-time loops)."""


class ModelError(ValueError):
    """An invalid state, input or step for the model (names what and where)."""


def _position_index(axis: int) -> int:
    return 3 * axis


class TranselevatorModel:
    """
    Continuous-time model of eqs. 40-53 for given parameters.

    :param params: physical parameters, Table 1 by default
    :param output_map: ``'sensor'`` (default, eqs. 24-26/30) or ``'printed'`` (eq. 54)
    """

    def __init__(self, params: TranselevatorParams = None, output_map: str = 'sensor'):
        if params is None:
            params = TranselevatorParams()
        if not isinstance(params, TranselevatorParams):
            raise ModelError(f'params must be TranselevatorParams, got {type(params).__name__}')
        if output_map not in OUTPUT_MAPS:
            raise ModelError(f'output_map must be one of {OUTPUT_MAPS}, got {output_map!r}')
        self.params = params
        self.output_map = output_map
        self.A = self._build_a()
        self.B = self._build_b()
        self.F = self._build_f()
        self.C = self.output_matrix(output_map)
        self.lower_bounds = np.zeros(N_INPUTS)
        self.upper_bounds = np.array([ax.travel for ax in params.axes])
        # current that balances gravity: the net force km*i - m*g changes sign there
        self.balance_currents = np.array([
            ax.mass * params.axis_gravity(k) / ax.torque_constant
            for k, ax in enumerate(params.axes)])

    # --- matrices (eq. 53, 54) -------------------------------------------------------------
    def axis_block(self, axis: int) -> np.ndarray:
        """Return the 3x3 block of A for axis ``axis`` (0 = x, 1 = z, 2 = y), eqs. 40-48."""
        ax = self.params.axes[axis]
        return np.array([
            [0.0, 1.0, 0.0],
            [0.0, 0.0, ax.torque_constant / ax.mass],
            [0.0, -ax.back_emf_constant * ax.transmission / ax.inductance,
             -ax.resistance / ax.inductance],
        ])

    def _build_a(self) -> np.ndarray:
        a = np.zeros((N_STATES, N_STATES))
        for k in range(N_INPUTS):
            a[3 * k:3 * k + 3, 3 * k:3 * k + 3] = self.axis_block(k)
        return a

    def _build_b(self) -> np.ndarray:
        b = np.zeros((N_STATES, N_INPUTS))
        for k, ax in enumerate(self.params.axes):
            b[3 * k + 2, k] = 1.0 / ax.inductance
        return b

    def _build_f(self) -> np.ndarray:
        f = np.zeros(N_STATES)
        for k in range(N_INPUTS):
            f[3 * k + 1] = -self.params.axis_gravity(k)
        return f

    def output_matrix(self, output_map: str = 'sensor') -> np.ndarray:
        """
        Return C (3x9) for ``output_map``.

        ``'sensor'``: Vomax/qmax on each position (eqs. 24-26, 30);
        ``'printed'``: Vomax/thmax (eqs. 49-51, 54, a misprint kept for reproduction).
        """
        if output_map not in OUTPUT_MAPS:
            raise ModelError(f'output_map must be one of {OUTPUT_MAPS}, got {output_map!r}')
        c = np.zeros((N_OUTPUTS, N_STATES))
        for k, ax in enumerate(self.params.axes):
            scale = ax.travel if output_map == 'sensor' else ax.pot_max_angle
            c[k, _position_index(k)] = ax.pot_max_voltage / scale
        return c

    # --- evaluation ------------------------------------------------------------------------
    def dynamics(self, t: float, x, u) -> np.ndarray:
        """Free dynamics X' = A X + B U + F (eq. 53, no end stops), for ODE solvers."""
        del t
        return self.A @ np.asarray(x, dtype=float) + self.B @ np.asarray(u, dtype=float) + self.F

    def output(self, x) -> np.ndarray:
        """Return the outputs Y = C X (V) of a state (9,) or a trajectory (n, 9)."""
        return np.asarray(x, dtype=float) @ self.C.T

    def motor_force(self, x) -> np.ndarray:
        """Motor force on each link km*i (N), eq. 23; ``x`` (9,) or (n, 9)."""
        x = np.asarray(x, dtype=float)
        km = np.array([ax.torque_constant for ax in self.params.axes])
        return x[..., 2::3] * km

    def positions(self, x) -> np.ndarray:
        """Positions (x1, z2, y3) in m of a state (9,) or trajectory (n, 9)."""
        return np.asarray(x, dtype=float)[..., 0::3]

    def initial_state(self, position=(0.0, 0.0, 0.0)) -> np.ndarray:
        """
        State at rest at ``position`` (m, x z y), zero velocity and current.

        :raises ModelError: a non-finite position or one outside [0, qmax]
        """
        position = np.asarray(position, dtype=float)
        if position.shape != (N_INPUTS,):
            raise ModelError(f'initial position must have 3 values (x z y), got {position.shape}')
        for k, q in enumerate(position):
            if not math.isfinite(q) or q < 0.0 or q > self.upper_bounds[k]:
                raise ModelError(
                    f'initial position of axis {AXES[k]} = {float(q)!r} m is outside its travel '
                    f'[0, {float(self.upper_bounds[k])!r}] m')
        x = np.zeros(N_STATES)
        x[0::3] = position
        return x

    def augmented_axis_matrix(self, axis: int, mode: int) -> np.ndarray:
        """
        Continuous 5x5 matrix of axis ``axis`` acting on ``[q, v, i, U, 1]``.

        ``mode`` FREE gives eqs. 40-48 with gravity as the constant column; a held mode gives
        the end-stop dynamics: q and v frozen (v = 0, so no back emf), the current's own
        first-order dynamics ``i' = -(R/L) i + U/L``.
        """
        ax = self.params.axes[axis]
        m = np.zeros((5, 5))
        m[2, 2] = -ax.resistance / ax.inductance
        m[2, 3] = 1.0 / ax.inductance
        if mode == FREE:
            m[:3, :3] = self.axis_block(axis)
            m[1, 4] = -self.params.axis_gravity(axis)
        return m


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
