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
Events at the end stops inside one step: exact sub-step motion, stop times and releases.

Pure Python and numpy (no rclpy, no ``scipy.optimize``).  One axis between events is linear
(eqs. 40-48 with U held); with ``a = km/m``, ``c = kb thmax/(L qmax)``, ``r = R/L``,
``b = 1/L`` its velocity and current ``(v, i)`` obey ``d' = K d`` around the equilibrium
``i* = g_axis/a``, ``v* = (b U - r i*)/c`` with ``K = [[0, a], [-c, -r]]``, whose eigenvalues
``lambda^2 + r lambda + a c = 0`` are real or a complex pair.  So, with ``E = exp(lambda t)``
and ``F = expm1(lambda t)/lambda``:

.. math::

    v(t) = v^* + \alpha_1 E_1 + \alpha_2 E_2, \qquad
    i(t) = i^* + \frac{\lambda_1}{a} \alpha_1 E_1 + \frac{\lambda_2}{a} \alpha_2 E_2, \qquad
    q(t) = q_0 + v^* t + \alpha_1 F_1 + \alpha_2 F_2

(:class:`FreeMotion`).  It is used only where it agrees with ``expm`` of the augmented matrix
(every entry within 1e-13 of the natural size of its state: travel, terminal speed and held
current under 24 V) at durations from 1e-6 dt to dt, checked once per axis at its first
event; elsewhere (near-repeated eigenvalues, extreme parameters) ``expm`` is used.  Stop times are
roots of ``q(t) - bound`` found by a bracketed iteration (|error| < 1e-15 s + 4 eps t): Halley's
method on the closed form from the root of its Taylor quadratic (real poles, about three
evaluations of two ``expm1`` each), a safeguarded Newton iteration otherwise.
"""

import cmath
import math
from typing import Callable, Optional, Tuple

import numpy as np
from scipy.linalg import expm

from .model import FREE, HELD_LOWER, HELD_UPPER

POSITION_TOLERANCE = 1e-12
"""m: an end of step this close outside a bound is clamped to it rather than event-located."""

MAX_EVENTS_PER_STEP = 16
"""Bound on stop/release events handled inside one step of one axis (guards zero-time loops)."""

CLOSED_FORM_TOLERANCE = 1e-13
"""Largest difference of the closed form from ``expm``, relative to the natural sizes."""

REFERENCE_VOLTAGE = 24.0
"""V: the voltage whose terminal speed and held current set the natural sizes of v and i."""

CHECK_FRACTIONS = (1.0, 0.5, 0.125, 1.0 / 64.0, 1e-3, 1e-6)
"""Durations (fractions of dt) at which the closed form is checked against ``expm``."""

TIME_TOLERANCE = 1e-15
"""s: absolute part of the accuracy of a located stop time (plus 4 eps times the time)."""

EPS = float(np.finfo(float).eps)


def _expm1_complex(z: complex) -> complex:
    """Return exp(z) - 1 without cancellation for small |z|."""
    x, y = z.real, z.imag
    if y == 0.0:
        return complex(math.expm1(x), 0.0)
    half = math.sin(0.5 * y)
    return complex(math.expm1(x) * math.cos(y) - 2.0 * half * half, math.exp(x) * math.sin(y))


class FreeMotion:
    """
    Exact motion of one free axis over a duration up to one step, for the event solver.

    :param matrix: the continuous 5x5 free matrix on ``[q, v, i, U, 1]``
        (:meth:`~transelevator_ros.core.model.TranselevatorModel.augmented_axis_matrix`)
    :param dt: the step (s): the closed form is checked on durations up to it
    :param travel: qmax (m), the natural size of the position
    """

    def __init__(self, matrix: np.ndarray, dt: float, travel: float):
        self.matrix = np.array(matrix, dtype=float)
        self.travel = float(travel)
        self.a = float(matrix[1, 2])
        self.c = -float(matrix[2, 1])
        self.r = -float(matrix[2, 2])
        self.b = float(matrix[2, 3])
        self.g = -float(matrix[1, 4])
        self.dt = float(dt)
        root = cmath.sqrt(self.r * self.r - 4.0 * self.a * self.c)
        big = -0.5 * (self.r + root)   # the root of larger modulus, without cancellation
        small = self.a * self.c / big if big != 0 else 0j
        self._real = small.imag == 0.0 and big.imag == 0.0
        self.lambdas = (small.real, big.real) if self._real else (small, big)
        self._closed_form: Optional[bool] = None

    @property
    def closed_form(self) -> bool:
        """Tell whether the closed form is used (True) or ``expm`` (checked on first use)."""
        if self._closed_form is None:
            self._closed_form = self._agrees_with_expm(self.dt)
        return self._closed_form

    def _coefficients(self, v, i, u, one):
        """Return (v*, i*, alpha1, alpha2) of the motion from (v, i) under ``u``."""
        a, (l1, l2) = self.a, self.lambdas
        i_eq = one * self.g / a
        v_eq = (self.b * u - self.r * i_eq) / self.c
        dv, di = v - v_eq, i - i_eq
        return (v_eq, i_eq, (l2 * dv - a * di) / (l2 - l1), (a * di - l1 * dv) / (l2 - l1))

    def _at(self, q, coefficients, t):
        """Return (q, v, i) after ``t`` from ``q`` with :meth:`_coefficients`."""
        v_eq, i_eq, alpha1, alpha2 = coefficients
        l1, l2 = self.lambdas
        if self._real:
            m1, m2 = math.expm1(l1 * t), math.expm1(l2 * t)
        else:
            m1, m2 = _expm1_complex(l1 * t), _expm1_complex(l2 * t)
        term1, term2 = alpha1 * (1.0 + m1), alpha2 * (1.0 + m2)
        return (q + v_eq * t + (alpha1 * m1 / l1 + alpha2 * m2 / l2).real,
                v_eq + (term1 + term2).real,
                i_eq + ((l1 * term1 + l2 * term2) / self.a).real)

    def _closed(self, q, v, i, u, one, t):
        return self._at(q, self._coefficients(v, i, u, one), t)

    def _agrees_with_expm(self, dt: float) -> bool:
        l1, l2 = self.lambdas
        if l1 == 0 or l2 == 0 or not abs(l2 - l1) > 1e-6 * abs(l2):
            return False
        # natural sizes of q, v, i, U, 1: travel, and the terminal speed and held current
        # under REFERENCE_VOLTAGE; errors are compared with the size of the row's state
        scale = np.array([self.travel, REFERENCE_VOLTAGE * self.b / self.c,
                          REFERENCE_VOLTAGE * self.b / self.r, REFERENCE_VOLTAGE, 1.0])
        for fraction in CHECK_FRACTIONS:
            t = dt * fraction
            exact = expm(self.matrix * t)[:3]
            try:
                closed = np.array([self._closed(*unit, t) for unit in np.eye(5)]).T
            except (OverflowError, ZeroDivisionError, ValueError):
                return False
            error = np.abs(closed - exact) * scale[None, :] / scale[:3, None]
            if not np.all(error <= CLOSED_FORM_TOLERANCE):
                return False
        return True

    def state(self, q: float, v: float, i: float, u: float, t: float
              ) -> Tuple[float, float, float]:
        """Return (q, v, i) after ``t`` s (0 <= t <= dt) of free motion under ``u``."""
        if self.closed_form:
            return self._closed(q, v, i, u, 1.0, t)
        z = expm(self.matrix * t) @ np.array([q, v, i, u, 1.0])
        return float(z[0]), float(z[1]), float(z[2])

    def stop_time(self, q: float, v: float, i: float, u: float, bound: float,
                  duration: float, end_q: float) -> Tuple[float, Tuple[float, float, float]]:
        """
        Return the time in [0, duration] at which q reaches ``bound``, and the state there.

        ``q`` is on the inner side of ``bound`` (or on it); ``end_q``, the position after
        ``duration``, on its outer side.
        """
        if self.closed_form:
            coefficients = self._coefficients(v, i, u, 1.0)
            if self._real:
                return self._real_stop_time(q, coefficients, bound, duration, end_q)

            def state(t):
                return self._at(q, coefficients, t)
        else:
            def state(t):
                return self.state(q, v, i, u, t)

        def gap(t):
            at = state(t)
            return at[0] - bound, at[1]

        t = find_root(gap, duration, q - bound, end_q - bound)
        return t, state(t)

    def _real_stop_time(self, q, coefficients, bound, duration, end_q):
        r"""
        :meth:`stop_time` for real poles: Halley's method on the closed form, bracketed.

        With ``m_k = expm1(lambda_k t)``, ``f(t) = q - bound + v^* t + (alpha_1/lambda_1)
        m_1 + (alpha_2/lambda_2) m_2``, ``f' = v^* + alpha_1 (1 + m_1) + alpha_2 (1 + m_2)``
        and ``f'' = lambda_1 alpha_1 (1 + m_1) + lambda_2 alpha_2 (1 + m_2)``: one pair of
        ``expm1`` per iterate.  The start is the first root of the Taylor quadratic
        ``f(0) + f'(0) t + f''(0) t^2 / 2`` (the secant where it has none in the bracket);
        a Halley step ``f f' / (f'^2 - f f'' / 2)`` that leaves the bracket, or does not at
        least halve the previous one, is replaced by bisection, and the iteration stops as
        :func:`find_root` does (|error| < TIME_TOLERANCE + 4 eps t).  The state at the root
        ``t - s`` comes from the last iterate's exponentials to first order in the last
        step ``s`` (``exp(lambda (t - s)) = E (1 - lambda s)``, the neglected term
        ``(lambda s)^2 / 2 < 1e-23`` relative).
        """
        v_eq, i_eq, alpha1, alpha2 = coefficients
        l1, l2 = self.lambdas
        beta1, beta2 = alpha1 / l1, alpha2 / l2
        f0 = q - bound
        if f0 == 0.0:
            return 0.0, self._at(q, coefficients, 0.0)
        lo, hi = 0.0, duration
        t = _first_guess(f0, end_q - bound, v_eq + alpha1 + alpha2,
                         l1 * alpha1 + l2 * alpha2, duration)
        previous = math.inf
        for _ in range(400):
            if not lo < t < hi:
                t = 0.5 * (lo + hi)
            m1, m2 = math.expm1(l1 * t), math.expm1(l2 * t)
            value = f0 + v_eq * t + beta1 * m1 + beta2 * m2
            e1, e2 = alpha1 * (1.0 + m1), alpha2 * (1.0 + m2)
            if value == 0.0:
                return t, (q + v_eq * t + beta1 * m1 + beta2 * m2, v_eq + e1 + e2,
                           i_eq + (l1 * e1 + l2 * e2) / self.a)
            rate = v_eq + e1 + e2
            if (value < 0.0) == (f0 < 0.0):
                lo = t
            else:
                hi = t
            tolerance = TIME_TOLERANCE + 4.0 * EPS * t
            bend = rate * rate - 0.5 * value * (l1 * e1 + l2 * e2)
            step = value * rate / bend if bend != 0.0 else math.inf
            if abs(step) < tolerance or hi - lo < tolerance:
                if not (abs(step) < tolerance and lo <= t - step <= hi):
                    step = 0.0
                e1, e2 = e1 * (1.0 - l1 * step), e2 * (1.0 - l2 * step)
                t -= step
                return t, (q + v_eq * t + beta1 * (m1 - l1 * step * (1.0 + m1))
                           + beta2 * (m2 - l2 * step * (1.0 + m2)),
                           v_eq + e1 + e2, i_eq + (l1 * e1 + l2 * e2) / self.a)
            if lo < t - step < hi and abs(step) < 0.5 * previous:
                previous = abs(step)
                t -= step
            else:
                previous = 0.5 * (hi - lo)
                t = lo + previous
        return t, self._at(q, coefficients, t)


def _first_guess(f0: float, f_end: float, rate0: float, curve0: float,
                 duration: float) -> float:
    """Return the first root of the Taylor quadratic in (0, duration), or the secant's."""
    secant = duration * f0 / (f0 - f_end) if f_end != f0 else 0.5 * duration
    # first root of the Taylor quadratic, written for g = f sign(f0) > 0 at 0
    sign = 1.0 if f0 > 0.0 else -1.0
    w, b = rate0 * sign, curve0 * sign
    disc = w * w - 2.0 * b * f0 * sign
    denominator = -w + math.sqrt(disc) if disc >= 0.0 else 0.0
    guess = 2.0 * f0 * sign / denominator if denominator > 0.0 else -1.0
    return guess if 0.0 < guess < duration else secant


def find_root(gap: Callable[[float], Tuple[float, float]], t_end: float, f_start: float,
              f_end: float) -> float:
    """
    Root of ``f`` in [0, t_end] by Newton's method kept inside a shrinking bracket.

    A Newton step that leaves the bracket, or does not at least halve the previous step, is
    replaced by bisection (as ``rtsafe``), so the iteration always converges.

    :param gap: ``t -> (f(t), f'(t))``
    :param t_end: end of the bracket (s)
    :param f_start: f(0)
    :param f_end: f(t_end), of the other sign than ``f_start`` (or zero)
    :returns: t, |t - root| < TIME_TOLERANCE + 4 eps t
    """
    if f_start == 0.0:
        return 0.0
    lo, hi, f_lo = 0.0, t_end, f_start
    t = t_end * f_start / (f_start - f_end) if f_end != f_start else 0.5 * t_end
    previous = math.inf
    for _ in range(400):
        if not lo < t < hi:
            t = 0.5 * (lo + hi)
        value, rate = gap(t)
        if value == 0.0:
            return t
        if (value < 0.0) == (f_lo < 0.0):
            lo, f_lo = t, value
        else:
            hi = t
        tolerance = TIME_TOLERANCE + 4.0 * EPS * t
        step = value / rate if rate != 0.0 else math.inf
        if abs(step) < tolerance:
            return t - step if lo <= t - step <= hi else t
        if hi - lo < tolerance:
            return t
        if lo < t - step < hi and abs(step) < 0.5 * previous:
            previous = abs(step)
            t -= step
        else:
            previous = 0.5 * (hi - lo)
            t = lo + previous
    return t


REST_SPEED = 1e-9
"""m/s: a free axis this slow counts as at rest (far below what a potentiometer resolves)."""
REST_CURRENT = 1e-9
"""A: and its current this close to the balancing current."""


class AxisStops:
    """
    One axis at its end stops: its mode, and one step (or part) of it through any events.

    End stops (0 <= q <= qmax, inelastic): an axis whose position is at a bound is held there
    with zero velocity while its net force ``km*i - m*g_axis`` points outward (or is zero); its
    current keeps its own dynamics (``i' = -(R/L) i + U/L``, no back emf since v = 0).  It
    leaves the bound as soon as the net force points inward.

    :param lower: lower bound (m); :param upper: upper bound (m)
    :param balance: the current whose force balances gravity (A)
    :param rate: R/L (1/s); :param resistance: R (ohm)
    :param free_step: the exact 5x5 free step map over dt
    :param motion: the free motion over parts of a step
    :param dt: the step (s)
    """

    def __init__(self, lower: float, upper: float, balance: float, rate: float,
                 resistance: float, free_step: np.ndarray, motion: FreeMotion, dt: float):
        self.lower, self.upper, self.balance = float(lower), float(upper), float(balance)
        self.rate, self.resistance = float(rate), float(resistance)
        self.free_step = free_step
        self._rows = [[float(c) for c in row] for row in free_step[:3]]
        self.motion = motion
        self.dt = float(dt)

    def mode(self, q: float, v: float, i: float) -> Tuple[int, float, float]:
        """Mode of the axis from its state; returns (mode, q, v) with q, v put on the stop."""
        if q <= self.lower:
            q = self.lower
            if v <= 0.0:
                v = 0.0
                if i <= self.balance:
                    return HELD_LOWER, q, v
        elif q >= self.upper:
            q = self.upper
            if v >= 0.0:
                v = 0.0
                if i >= self.balance:
                    return HELD_UPPER, q, v
        return FREE, q, v

    def settled(self, q: float, v: float, i: float, u: float) -> bool:
        """
        Whether the axis is at rest and stays at rest under a constant input ``u`` (V).

        Held at a stop: its current tends to ``u/R``, so the hold lasts for good if ``u/R``
        keeps the net force outward (a lift cut to 0 V on its upper stop rests there for a
        few ms while its current decays, then falls: not settled).  Free: still within
        :data:`REST_SPEED` and :data:`REST_CURRENT` of a balance that ``u`` keeps.
        """
        mode = self.mode(q, v, i)[0]
        steady = u / self.resistance
        if mode == HELD_LOWER:
            return steady <= self.balance
        if mode == HELD_UPPER:
            return steady >= self.balance
        return (abs(v) <= REST_SPEED and abs(i - self.balance) <= REST_CURRENT
                and steady == self.balance)

    def _held(self, mode: int, i: float, u: float, remaining: float
              ) -> Tuple[float, Optional[float]]:
        """Return the held current after ``remaining`` s and None, or at its release and when."""
        # held: i(t) = i_ss + (i0 - i_ss) exp(-rate t); release when it crosses balance
        held_current = u / self.resistance
        balance = self.balance
        leaves = (held_current > balance) if mode == HELD_LOWER else (held_current < balance)
        t_release = math.inf
        if leaves and i == balance:
            t_release = 0.0
        elif leaves:
            # a ratio that underflows to 0 (a held current a few 1e-324 A past the balance)
            # is a release after more than 700 time constants: none within the step
            ratio = (balance - held_current) / (i - held_current)
            t_release = -math.log(ratio) / self.rate if ratio > 0.0 else math.inf
        if t_release >= remaining:
            return held_current + (i - held_current) * math.exp(-self.rate * remaining), None
        return balance, t_release

    def step(self, q: float, v: float, i: float, u: float,
             duration: float) -> Tuple[float, float, float]:
        """Advance the axis exactly over ``duration`` (<= dt), locating stops and releases."""
        remaining = duration
        released = False
        for _ in range(MAX_EVENTS_PER_STEP):
            if remaining <= 0.0:
                break
            mode = FREE
            if not released:
                mode, q, v = self.mode(q, v, i)
            if mode != FREE:
                i, t_release = self._held(mode, i, u, remaining)
                if t_release is None:
                    remaining = 0.0
                else:
                    remaining -= t_release
                    released = True
                continue
            released = False
            if remaining == self.dt:
                a, b, c = self._rows
                end = (a[0] * q + a[1] * v + a[2] * i + a[3] * u + a[4],
                       b[0] * q + b[1] * v + b[2] * i + b[3] * u + b[4],
                       c[0] * q + c[1] * v + c[2] * i + c[3] * u + c[4])
            else:
                end = self.motion.state(q, v, i, u, remaining)
            if self.lower - POSITION_TOLERANCE <= end[0] <= self.upper + POSITION_TOLERANCE:
                q, v, i = end
                if q <= self.lower:   # on or within tolerance past a stop: outward speed lost
                    q, v = self.lower, max(v, 0.0)
                elif q >= self.upper:
                    q, v = self.upper, min(v, 0.0)
                remaining = 0.0
                break
            bound = self.lower if end[0] < self.lower else self.upper
            if q == bound and v == 0.0:
                # at rest on the stop, its force inward, yet outside at the end: stopped
                # again at once, every time (the budget below would be spent in zero time)
                break
            tau, hit = self.motion.stop_time(q, v, i, u, bound, remaining, end[0])
            q, v, i = bound, 0.0, hit[2]  # inelastic stop: velocity lost at the bound
            remaining -= tau
        if remaining > 0.0:  # event budget spent: stay on the stop for the rest of the step
            mode, q, v = self.mode(q, v, i)
            held_current = u / self.resistance
            i = held_current + (i - held_current) * math.exp(-self.rate * remaining)
            if mode == FREE:
                v = 0.0
        return q, v, i
