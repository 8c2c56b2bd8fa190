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
One axis of the model in output units, simulated fast (exact ZOH with end stops).

The identification simulates each axis hundreds of times, so it needs a per-axis simulator
that costs a few vectorised filter passes, not a Python loop per step.  In output units
(docs/identification.md) an axis of eqs. 40-48 with ``y = (Vomax/qmax) q`` is

.. math::

    \dot y = w, \qquad \dot w = a, \qquad
    \dot a = -a_0 w - a_1 a + b_0 (U - U_h)

with ``a`` the net acceleration in V/s^2 (motor force minus weight), ``a1 = R/L``,
``a0 = km kb (thmax/qmax)/(m L)``, ``b0 = km Vomax/(qmax m L)`` and the holding voltage
``U_h = m g R / km`` (zero off the lift).  The stops are ``y = 0`` and ``y = Vomax``; at a stop
``w = 0`` and ``a`` relaxes as ``a' = -a1 a + b0 (U - U_h)`` (the held current of
:class:`~transelevator_ros.core.discrete.DiscreteModel`) until it points inward.  The rules
are those of ``DiscreteModel`` (same events, located inside the step on the exact solution),
so both give the same outputs to rounding.

Free runs use the Cayley-Hamilton recursion of the exact (w, a) step map, run by
``scipy.signal.lfilter``; y is the cumulative sum of its exact increments.  Held runs are a
first-order filter.  Only the steps in which a stop is reached or left go through the scalar
event solver.
"""

import math
from typing import NamedTuple, Tuple

import numpy as np
from scipy.linalg import expm
from scipy.signal import lfilter

FREE, HELD_LOWER, HELD_UPPER = 0, -1, 1
"""Mode of the axis (the values of :mod:`transelevator_ros.core.model`)."""

MAX_EVENTS_PER_STEP = 16
"""Stop/release events handled inside one step (as in DiscreteModel)."""

MAX_CHUNK = 1 << 16
"""Longest run computed by one filter pass."""

POSITION_TOLERANCE = 1e-12
"""Relative (to Vomax) distance past a stop that is clamped instead of event-located."""


class AxisCoefficients(NamedTuple):
    """The identifiable coefficients of one axis (output units, SI time)."""

    a1: float
    """R/L, 1/s."""
    a0: float
    """km kb (thmax/qmax)/(m L), 1/s^2."""
    b0: float
    """km Vomax/(qmax m L), V/(V s^3)."""
    hold: float
    """Holding voltage m g R / km, V (0 off the lift)."""
    vmax: float
    """Vomax, V: the output at the upper stop."""


class AxisSimulator:
    """
    Exact ZOH simulation of one axis in output units, with its two end stops.

    :param coefficients: :class:`AxisCoefficients`
    :param dt: step, s
    :param chunk: first run computed by one filter pass; runs without an event grow x4
    """

    def __init__(self, coefficients: AxisCoefficients, dt: float, chunk: int = 256):
        self.c = AxisCoefficients(*(float(v) for v in coefficients))
        self.dt = float(dt)
        self.chunk = int(chunk)
        a1, a0, b0 = self.c.a1, self.c.a0, self.c.b0
        self.matrix = np.array([[0.0, 1.0, 0.0, 0.0],
                                [0.0, 0.0, 1.0, 0.0],
                                [0.0, -a0, -a1, b0],
                                [0.0, 0.0, 0.0, 0.0]])
        phi = expm(self.matrix * self.dt)
        self.phi = phi
        block, gamma = phi[1:3, 1:3], phi[1:3, 3]
        trace, det = block[0, 0] + block[1, 1], np.linalg.det(block)
        shifted = (block - trace * np.eye(2)) @ gamma
        self._den = np.array([1.0, -trace, det])
        self._num = [np.array([gamma[0], shifted[0]]), np.array([gamma[1], shifted[1]])]
        self._trace, self._det = trace, det
        self._adjugate = np.array([[block[1, 1], -block[0, 1]], [-block[1, 0], block[0, 0]]])
        self._row = phi[0, 1:3]
        self._gamma_y = phi[0, 3]
        self._decay = math.exp(-a1 * self.dt)
        self._held_gain = -math.expm1(-a1 * self.dt) * b0 / a1
        self._tol = POSITION_TOLERANCE * self.c.vmax

    # --- initial state -----------------------------------------------------------------
    def rest_state(self, y0: float) -> Tuple[float, float, float]:
        """State at rest at ``y0`` with zero motor current: (y0, 0, -g in output units)."""
        return (float(y0), 0.0, -self.c.hold * self.c.b0 / self.c.a1)

    # --- modes -------------------------------------------------------------------------
    def mode(self, y: float, w: float, a: float) -> Tuple[int, float, float]:
        """Mode from a state; returns (mode, y, w) put on the stop (DiscreteModel rules)."""
        if y <= 0.0:
            y = 0.0
            if w <= 0.0:
                w = 0.0
                if a <= 0.0:
                    return HELD_LOWER, y, w
        elif y >= self.c.vmax:
            y = self.c.vmax
            if w >= 0.0:
                w = 0.0
                if a >= 0.0:
                    return HELD_UPPER, y, w
        return FREE, y, w

    # --- one step through the event solver ---------------------------------------------
    def _free_partial(self, state: np.ndarray, u: float, tau: float) -> np.ndarray:
        step = expm(self.matrix * tau)
        return step[:3, :3] @ state + step[:3, 3] * u

    def _crossing(self, state: np.ndarray, end: float, u: float, bound: float,
                  remaining: float):
        """Root in (0, remaining] of y(tau) = bound (safeguarded Newton), and its state."""
        sign = 1.0 if bound == 0.0 else -1.0   # sign * (y - bound) is >= 0 at 0, < 0 at end
        lo, hi = 0.0, remaining
        start_gap = state[0] - bound
        tau = remaining * start_gap / (start_gap - (end - bound))   # secant first guess
        z = self._free_partial(state, u, tau)
        for _ in range(100):
            gap = z[0] - bound
            if sign * gap >= 0.0:
                lo = tau
            else:
                hi = tau
            newton = tau - gap / z[1] if z[1] != 0.0 else -1.0
            if gap == 0.0 or abs(newton - tau) <= 1e-15 or hi - lo <= 1e-15:
                break
            tau = newton if lo < newton < hi else 0.5 * (lo + hi)
            z = self._free_partial(state, u, tau)
        return tau, z

    def event_step(self, y: float, w: float, a: float, u: float) -> Tuple[float, float, float]:
        """
        Advance one step of ``dt`` from (y, w, a) under the net input ``u = U - U_h``.

        Stops and releases inside the step are located on the exact solution, as in
        ``DiscreteModel._axis_event_step`` (same rules, output units).
        """
        vmax, a1 = self.c.vmax, self.c.a1
        held_a = self.c.b0 * u / a1
        remaining = self.dt
        released = False
        for _ in range(MAX_EVENTS_PER_STEP):
            if remaining <= 0.0:
                break
            mode = FREE
            if not released:
                mode, y, w = self.mode(y, w, a)
            if mode != FREE:
                # held: a(t) = held_a + (a0 - held_a) exp(-a1 t); it leaves where a crosses 0
                leaves = held_a > 0.0 if mode == HELD_LOWER else held_a < 0.0
                t_release = math.inf
                if leaves and a == 0.0:
                    t_release = 0.0
                elif leaves:   # a ratio that underflows to 0: no release within the step
                    ratio = -held_a / (a - held_a)
                    t_release = -math.log(ratio) / a1 if ratio > 0.0 else math.inf
                if t_release >= remaining:
                    a = held_a + (a - held_a) * math.exp(-a1 * remaining)
                    remaining = 0.0
                else:
                    a = 0.0
                    remaining -= t_release
                    released = True
                continue
            released = False
            state = np.array([y, w, a])
            end = (self.phi[:3, :3] @ state + self.phi[:3, 3] * u if remaining == self.dt
                   else self._free_partial(state, u, remaining))
            if -self._tol <= end[0] <= vmax + self._tol:
                y, w, a = end
                if y < 0.0:    # within tolerance past a stop: on it, outward speed lost
                    y, w = 0.0, max(w, 0.0)
                elif y > vmax:
                    y, w = vmax, min(w, 0.0)
                remaining = 0.0
                break
            bound = 0.0 if end[0] < 0.0 else vmax
            tau, hit = self._crossing(state, end[0], u, bound, remaining)
            y, w, a = bound, 0.0, hit[2]   # inelastic stop: velocity lost at the bound
            remaining -= tau
        if remaining > 0.0:   # event budget spent: stay on the stop for the rest of the step
            mode, y, w = self.mode(y, w, a)
            a = held_a + (a - held_a) * math.exp(-a1 * remaining)
            if mode == FREE:
                w = 0.0
        return float(y), float(w), float(a)

    # --- runs --------------------------------------------------------------------------
    def _free_run(self, w: float, a: float, u: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """
        Velocity and acceleration at steps 0..n of a free run under inputs ``u`` (n,).

        Each component obeys v[p+1] = tr v[p] - det v[p-1] + (input terms) (Cayley-Hamilton
        on the 2x2 step map Phi); the filter state starts from v[0] and the state one step
        before it with zero input, det * v[-1] = adj(Phi) v[0] (no inverse: Phi may be
        nearly singular for a fast pole).
        """
        start = np.array([w, a])
        before = self._adjugate @ start   # det * Phi^-1 v[0]
        out = []
        for k in range(2):
            zi = np.array([self._trace * start[k] - before[k], -self._det * start[k]])
            values = lfilter(self._num[k], self._den, u, zi=zi)[0]
            out.append(np.concatenate(([start[k]], values)))
        return out[0], out[1]

    def simulate(self, u, state=None, y0: float = 0.0) -> np.ndarray:
        """
        Return the outputs y (V) at steps 0..N under per-step inputs ``u`` (N,).

        Each input is held over its step.

        :param state: initial (y, w, a); default :meth:`rest_state` at ``y0``
        """
        net = np.asarray(u, dtype=float) - self.c.hold
        n = net.shape[0]
        y_out = np.empty(n + 1)
        y, w, a = self.rest_state(y0) if state is None else (float(v) for v in state)
        y = min(max(y, 0.0), self.c.vmax)
        y_out[0] = y
        k = 0
        size = self.chunk
        while k < n:
            mode, y, w = self.mode(y, w, a)
            count = min(size, n - k)
            size = min(4 * size, MAX_CHUNK)
            seg = net[k:k + count]
            if mode == FREE:
                ws, accs = self._free_run(w, a, seg)
                ys = y + np.cumsum(self._row[0] * ws[:-1] + self._row[1] * accs[:-1]
                                   + self._gamma_y * seg)
                bad = (ys < 0.0) | (ys > self.c.vmax)
                first = int(bad.argmax()) if bad.any() else count
                y_out[k + 1:k + first + 1] = ys[:first]
                if first == count:
                    y, w, a = float(ys[-1]), float(ws[-1]), float(accs[-1])
                    k += count
                    continue
                y_start = y if first == 0 else float(ys[first - 1])
                y, w, a = self.event_step(y_start, float(ws[first]), float(accs[first]),
                                          float(seg[first]))
            else:
                zi = np.array([self._decay * a])   # lfilter state holding a at step -1
                accs = lfilter([self._held_gain], [1.0, -self._decay], seg, zi=zi)[0]
                bad = accs > 0.0 if mode == HELD_LOWER else accs < 0.0
                first = int(bad.argmax()) if bad.any() else count
                y_out[k + 1:k + first + 1] = y
                if first == count:
                    a = float(accs[-1])
                    k += count
                    continue
                a_start = a if first == 0 else float(accs[first - 1])
                y, w, a = self.event_step(y, 0.0, a_start, float(seg[first]))
            y_out[k + first + 1] = y
            size = self.chunk
            k += first + 1
        return y_out
