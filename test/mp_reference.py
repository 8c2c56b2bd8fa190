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
An independent reference of the model with its end stops, in 30-digit arithmetic (mpmath).

It shares no code with the package: from the parameters alone (Table 1's fields, payload,
gravity) it writes eqs. 40-48 per axis, a linear system on ``[q, v, i, U, 1]`` with the
input held over each step, and steps it with ``mpmath.expm`` of that 5x5 matrix; a step in
which the position leaves the travel is redone from its start with the crossing time found
by ``mpmath.findroot`` on ``q(t) - bound`` (a bracketing solver), the velocity lost there
(inelastic stop), the rest of the step held; a held axis (at a stop, its net force
``km i - m g`` pointing outward or zero) keeps ``q`` and ``v = 0`` while its current
follows ``L i' = -R i + U``, released when that current crosses the balance
``m g / km`` (its time in closed form).  The rules are docs/model.md's: events are seen at
the end of a step, an end within 1e-12 m past a stop is put on it, at most 16 events per
step.  Steps without an event (nearly all) are the 30-digit step maps applied in binary
fixed point (Python integers scaled by 2^FRACTION_BITS, about 1e-38): exact products, one
rounding of 3e-39 per step, so the state carried from step to step keeps some 30 digits
where the package rounds to doubles at every step.  The exactness tests compare the
package's doubles with this to 1e-12 m, 1e-12 m/s, 1e-11 A.
"""

import mpmath
import numpy as np

DIGITS = 30
"""Decimal digits of the arithmetic."""

FRACTION_BITS = 128
"""Binary digits after the point of the fixed-point states and step maps."""

ONE = 1 << FRACTION_BITS

POSITION_TOLERANCE = 1e-12
"""m: an end of step this close outside a stop is put on it (docs/model.md)."""

MAX_EVENTS = 16
"""Events handled inside one step (docs/model.md)."""

FREE, HELD_LOWER, HELD_UPPER = 'free', 'lower', 'upper'


def _fixed(value):
    """Return ``value`` (mpf) in fixed point, rounded to the nearest."""
    return int(mpmath.nint(value * ONE))


def _fixed_double(value: float) -> int:
    """Return a double in fixed point: exact (a power-of-two scaling) but below 2^-75."""
    return int(value * float(ONE))


class _Axis:
    """One axis of eqs. 40-48 in mpmath: its matrix, stops and balance current."""

    def __init__(self, axis, payload, gravity, dt):
        mp = mpmath.mp
        resistance = mp.mpf(axis.motor_resistance) + mp.mpf(axis.circuit_resistance)
        inductance, km = mp.mpf(axis.inductance), mp.mpf(axis.torque_constant)
        mass = mp.mpf(axis.mass) + mp.mpf(payload)
        self.upper = mp.mpf(axis.travel)
        gain = mp.mpf(axis.back_emf_constant) * mp.mpf(axis.pot_max_angle) / self.upper
        self.gravity = mp.mpf(gravity)
        self.rate = resistance / inductance
        self.resistance = resistance
        self.balance = mass * self.gravity / km
        self.matrix = mp.matrix(5, 5)   # on [q, v, i, U, 1]
        self.matrix[0, 1] = 1
        self.matrix[1, 2] = km / mass
        self.matrix[1, 4] = -self.gravity
        self.matrix[2, 1] = -gain / inductance
        self.matrix[2, 2] = -self.rate
        self.matrix[2, 3] = 1 / inductance
        # (v, i) around its equilibrium: d' = [[0, a], [-c, -r]] d, poles l1, l2
        self.a, self.c, self.b = km / mass, gain / inductance, 1 / inductance
        root = mp.sqrt(self.rate ** 2 - 4 * self.a * self.c)   # complex for a complex pair
        self.poles = ((-self.rate + root) / 2, (-self.rate - root) / 2)
        self.distinct = abs(root) > mp.mpf(10) ** -12 * self.rate
        self.dt = mp.mpf(dt)
        self.step_map = mp.expm(self.matrix * self.dt)
        self.events = 0
        self.rows = [[_fixed(self.step_map[r, c]) for c in range(5)] for r in range(3)]
        """The free step map's rows q, v, i in fixed point."""
        decay = mp.exp(-self.rate * self.dt)
        self.held_rows = (_fixed(decay), _fixed((1 - decay) / resistance))
        """The held current's step ``i -> decay i + gain U`` in fixed point."""
        self.fixed_upper, self.fixed_balance = _fixed(self.upper), _fixed(self.balance)
        self.fixed_tolerance = _fixed_double(POSITION_TOLERANCE)

    def fixed_step(self, q, v, i, u):
        """
        Return the fixed-point state one step later, or None where the step has an event.

        A free step whose end is inside the travel (or within the tolerance past a stop,
        put on it), or a held step whose current keeps the net force outward: the step
        maps.  Else None (:meth:`step` locates the events).
        """
        upper, balance = self.fixed_upper, self.fixed_balance
        mode = FREE
        if q <= 0 and v <= 0 and i <= balance:
            mode, q, v = HELD_LOWER, 0, 0
        elif q >= upper and v >= 0 and i >= balance:
            mode, q, v = HELD_UPPER, upper, 0
        if mode != FREE:
            decay, gain = self.held_rows
            i = (decay * i + gain * u) >> FRACTION_BITS
            if (i <= balance) if mode == HELD_LOWER else (i >= balance):
                return q, v, i
            return None
        if q <= 0:
            q, v = 0, max(v, 0)
        elif q >= upper:
            q, v = upper, min(v, 0)
        z = (q, v, i, u, ONE)
        q, v, i = (sum(a * b for a, b in zip(row, z)) >> FRACTION_BITS for row in self.rows)
        if not -self.fixed_tolerance <= q <= upper + self.fixed_tolerance:
            return None
        if q <= 0:
            q, v = 0, max(v, 0)
        elif q >= upper:
            q, v = upper, min(v, 0)
        return q, v, i

    def free(self, state, u, t):
        """Return (q, v, i) after ``t`` of free motion under ``u``."""
        if t != self.dt and self.distinct:
            return self.modal(state, u, t)
        z = mpmath.matrix([state[0], state[1], state[2], u, 1])
        e = self.step_map if t == self.dt else mpmath.expm(self.matrix * t)
        out = e * z
        return out[0], out[1], out[2]

    def modal(self, state, u, t):
        """
        Return (q, v, i) after ``t`` of free motion by the modes of (v, i) (distinct poles).

        Around ``i* = g/a``, ``v* = (b U - r i*)/c``: ``v = v* + A1 e^(l1 t) + A2 e^(l2 t)``,
        ``i = i* + (l1 A1 e^(l1 t) + l2 A2 e^(l2 t))/a``, ``q = q0 + v* t + sum_k A_k
        (e^(lk t) - 1)/lk`` (checked against ``mpmath.expm`` by the exactness tests).
        """
        q, v, i = state
        (l1, l2), a = self.poles, self.a
        i_eq = self.gravity / a
        v_eq = (self.b * u - self.rate * i_eq) / self.c
        dv, di = v - v_eq, i - i_eq
        a1, a2 = (l2 * dv - a * di) / (l2 - l1), (a * di - l1 * dv) / (l2 - l1)
        m1, m2 = mpmath.expm1(l1 * t), mpmath.expm1(l2 * t)
        return (mpmath.re(q + v_eq * t + a1 * m1 / l1 + a2 * m2 / l2),
                mpmath.re(v_eq + a1 * (1 + m1) + a2 * (1 + m2)),
                mpmath.re(i_eq + (l1 * a1 * (1 + m1) + l2 * a2 * (1 + m2)) / a))

    def mode(self, q, v, i):
        """Return (mode, q, v): held at a stop whose net force points outward, else free."""
        if q <= 0:
            q = mpmath.mpf(0)
            if v <= 0:
                v = mpmath.mpf(0)
                if i <= self.balance:
                    return HELD_LOWER, q, v
        elif q >= self.upper:
            q = self.upper
            if v >= 0:
                v = mpmath.mpf(0)
                if i >= self.balance:
                    return HELD_UPPER, q, v
        return FREE, q, v

    def step(self, q, v, i, u):
        """Return (q, v, i) one step later under ``u``, every event inside it located."""
        remaining = self.dt
        released = False
        for _ in range(MAX_EVENTS):
            if remaining <= 0:
                break
            mode = FREE
            if not released:
                mode, q, v = self.mode(q, v, i)
            if mode != FREE:
                steady = u / self.resistance
                leaves = steady > self.balance if mode == HELD_LOWER else steady < self.balance
                release = mpmath.inf
                if leaves and i == self.balance:
                    release = mpmath.mpf(0)
                elif leaves:
                    release = mpmath.log((i - steady) / (self.balance - steady)) / self.rate
                if release >= remaining:
                    i = steady + (i - steady) * mpmath.exp(-self.rate * remaining)
                    remaining = 0
                else:
                    i, remaining, released = self.balance, remaining - release, True
                    self.events += 1
                continue
            released = False
            end = self.free((q, v, i), u, remaining)
            if -POSITION_TOLERANCE <= end[0] <= self.upper + POSITION_TOLERANCE:
                q, v, i = end
                if q <= 0:
                    q, v = mpmath.mpf(0), max(v, 0)
                elif q >= self.upper:
                    q, v = self.upper, min(v, 0)
                return q, v, i
            bound = mpmath.mpf(0) if end[0] < 0 else self.upper
            if q == bound and v == 0:
                break
            start = (q, v, i)
            tau = mpmath.findroot(lambda t: self.free(start, u, t)[0] - bound,
                                  (mpmath.mpf(0), remaining), solver='anderson')
            q, v, i = bound, mpmath.mpf(0), self.free(start, u, tau)[2]
            remaining -= tau
            self.events += 1
        if remaining > 0:   # the event budget spent: on the stop for the rest of the step
            mode, q, v = self.mode(q, v, i)
            steady = u / self.resistance
            i = steady + (i - steady) * mpmath.exp(-self.rate * remaining)
            if mode == FREE:
                v = mpmath.mpf(0)
        return q, v, i


class ReferenceModel:
    """
    The model of ``params`` stepped in 30 digits; :meth:`simulate` as the package's.

    :param params: a :class:`~transelevator_ros.core.params.TranselevatorParams` (its fields
        only are read: the parameters are data)
    :param dt: step (s)
    """

    def __init__(self, params, dt):
        with mpmath.workdps(DIGITS):
            self.axes = [_Axis(axis, params.payload_mass, params.gravity if k == 1 else 0.0,
                               dt) for k, axis in enumerate(params.axes)]

    @property
    def events(self):
        """Return how many stops and releases were located so far."""
        return sum(axis.events for axis in self.axes)

    def simulate(self, x0, inputs):
        """Return the trajectory (N+1, 9) from ``x0`` under inputs (N, 3), rounded to doubles."""
        inputs = np.asarray(inputs, dtype=float)
        out = np.empty((inputs.shape[0] + 1, 9))
        out[0] = x0
        with mpmath.workdps(DIGITS):
            for k, axis in enumerate(self.axes):
                state = tuple(_fixed_double(float(c)) for c in x0[3 * k:3 * k + 3])
                rows = []
                for u in inputs[:, k].tolist():
                    fixed_u = _fixed_double(u)
                    after = axis.fixed_step(*state, fixed_u)
                    if after is None:
                        exact = axis.step(*(mpmath.mpf(c) / ONE for c in state),
                                          mpmath.mpf(u))
                        after = tuple(_fixed(c) for c in exact)
                    state = after
                    rows.append(state)
                out[1:, 3 * k:3 * k + 3] = [[c / ONE for c in row] for row in rows]
        return out
