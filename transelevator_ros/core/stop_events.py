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
The one machine: one axis stepped through its end-stop events, as plain functions.

Every path that steps an axis calls these functions: the interpreter runs them as written,
and :mod:`.axis_kernel` compiles these very function objects with ``numba.njit`` (no copy;
``compiled.py_func is`` the function here).  So they are written in the subset numba's
nopython mode takes: floats, ints, tuples and small numpy arrays, no objects.  An axis is a
parameter vector ``p`` (slots below; built by :mod:`.axis_parameters`); the state is
``(q, v, i)``.

Between events an axis is linear (eqs. 40-48 with U held); with ``a = km/m``,
``c = kb thmax/(L qmax)``, ``r = R/L``, ``b = 1/L`` its velocity and current ``(v, i)`` obey
``d' = K d`` around the equilibrium ``i* = g_axis/a``, ``v* = (b U - r i*)/c`` with
``K = [[0, a], [-c, -r]]``, whose eigenvalues ``lambda^2 + r lambda + a c = 0`` are real or a
complex pair.  With real poles, ``E = exp(lambda t)`` and ``F = expm1(lambda t)/lambda``:

.. math::

    v(t) = v^* + \alpha_1 E_1 + \alpha_2 E_2, \qquad
    i(t) = i^* + \frac{\lambda_1}{a} \alpha_1 E_1 + \frac{\lambda_2}{a} \alpha_2 E_2, \qquad
    q(t) = q_0 + v^* t + \alpha_1 F_1 + \alpha_2 F_2

(:func:`closed_state`).  It is used only where it agrees with ``expm`` of the augmented
matrix (every entry within 1e-13 of the natural size of its state: travel, terminal speed
and held current under 24 V) at durations from 1e-6 dt to dt, checked once per axis when
its parameters are built (kind :data:`CLOSED_FORM`); elsewhere (a complex pair, near-repeated
poles, extreme parameters; kind :data:`SERIES`) the motion is the exponential of the 4x4
matrix on ``[q, v, i, 1]`` by scaling and squaring of its Taylor series
(:func:`series_state`).  Stop times are roots of ``q(t) - bound`` found by a bracketed
iteration (|error| < 1e-15 s + 4 eps t): Halley's method on the closed form from the root of
its Taylor quadratic (:func:`real_stop_time`), a safeguarded Newton iteration on the series
otherwise (:func:`series_stop_time`).
"""

import math

import numpy as np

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

SERIES_TERMS = 18
"""Taylor terms of the scaled exponential (norm <= 1/2: the remainder is below 1e-22)."""

EPS = float(np.finfo(float).eps)

CLOSED_FORM, SERIES = 0.0, 1.0
"""Kinds of free motion inside a step (slot ``KIND``): real-pole closed form, or series."""

(A0, A1, A2, A3, A4, B0, B1, B2, B3, B4, C0, C1, C2, C3, C4, LOWER_DECAY, LOWER_GAIN,
 UPPER_DECAY, UPPER_GAIN, LOWER, UPPER, BALANCE, RATE, RESISTANCE, DT, TOLERANCE, KIND, MA,
 MC, MR, MB, MG, L1, L2, F0) = range(35)
"""Slots of an axis's parameter vector: the free step map's rows over dt (A, B, C: q, v, i on
``[q, v, i, U, 1]``), the held current maps ``i -> decay i + gain U``, the stops, balance
current, R/L, R, dt, position tolerance, kind of motion, the closed form's ``a c r b g`` and
poles, and from ``F0`` the 15 entries of the continuous free matrix's rows q, v, i."""

N_PARAMETERS = F0 + 15
"""Length of an axis's parameter vector."""


def axis_mode(p, q, v, i):
    """Return (mode, q, v): the axis's mode from its state, q and v put on the stop."""
    if q <= p[LOWER]:
        q = p[LOWER]
        if v <= 0.0:
            v = 0.0
            if i <= p[BALANCE]:
                return HELD_LOWER, q, v
    elif q >= p[UPPER]:
        q = p[UPPER]
        if v >= 0.0:
            v = 0.0
            if i >= p[BALANCE]:
                return HELD_UPPER, q, v
    return FREE, q, v


def coefficients(p, v, i, u):
    """Return (v*, i*, alpha1, alpha2) of the real-pole motion from (v, i) under ``u``."""
    a, l1, l2 = p[MA], p[L1], p[L2]
    i_eq = p[MG] / a
    v_eq = (p[MB] * u - p[MR] * i_eq) / p[MC]
    dv, di = v - v_eq, i - i_eq
    return v_eq, i_eq, (l2 * dv - a * di) / (l2 - l1), (a * di - l1 * dv) / (l2 - l1)


def closed_state(p, q, v, i, u, t):
    """Return (q, v, i) after ``t`` of free motion by the real-pole closed form."""
    v_eq, i_eq, alpha1, alpha2 = coefficients(p, v, i, u)
    l1, l2 = p[L1], p[L2]
    m1, m2 = math.expm1(l1 * t), math.expm1(l2 * t)
    term1, term2 = alpha1 * (1.0 + m1), alpha2 * (1.0 + m2)
    return (q + v_eq * t + (alpha1 * m1 / l1 + alpha2 * m2 / l2),
            v_eq + (term1 + term2),
            i_eq + ((l1 * term1 + l2 * term2) / p[MA]))


def _product(x, y):
    """Return the 4x4 product ``x @ y`` (loops: the same sums compiled and interpreted)."""
    out = np.empty((4, 4))
    for r in range(4):
        for c in range(4):
            out[r, c] = x[r, 0] * y[0, c] + x[r, 1] * y[1, c] + x[r, 2] * y[2, c] \
                + x[r, 3] * y[3, c]
    return out


def series_state(p, q, v, i, u, t):
    """
    Return (q, v, i) after ``t`` of free motion: ``expm`` of the matrix on [q, v, i, 1].

    Scaling and squaring: ``M t / 2^s`` with max row sum <= 1/2, its Taylor series by
    Horner's rule (:data:`SERIES_TERMS` terms), squared ``s`` times.
    """
    m = np.zeros((4, 4))
    norm = 0.0
    for r in range(3):
        row = 0.0
        for c in range(3):
            m[r, c] = p[F0 + 5 * r + c] * t
            row += abs(m[r, c])
        m[r, 3] = (p[F0 + 5 * r + 3] * u + p[F0 + 5 * r + 4]) * t
        row += abs(m[r, 3])
        norm = max(norm, row)
    squarings = 0
    while norm > 0.5:
        norm *= 0.5
        squarings += 1
    scale = 0.5 ** squarings
    for r in range(3):
        for c in range(4):
            m[r, c] *= scale
    e = np.eye(4)
    for k in range(SERIES_TERMS, 0, -1):
        e = _product(m, e)
        for r in range(4):
            for c in range(4):
                e[r, c] = e[r, c] / k + (1.0 if r == c else 0.0)
    for _ in range(squarings):
        e = _product(e, e)
    return (e[0, 0] * q + e[0, 1] * v + e[0, 2] * i + e[0, 3],
            e[1, 0] * q + e[1, 1] * v + e[1, 2] * i + e[1, 3],
            e[2, 0] * q + e[2, 1] * v + e[2, 2] * i + e[2, 3])


def free_state(p, q, v, i, u, t):
    """Return (q, v, i) after ``t`` (0 <= t <= dt) of free motion under ``u``."""
    if p[KIND] == CLOSED_FORM:
        return closed_state(p, q, v, i, u, t)
    return series_state(p, q, v, i, u, t)


def first_guess(f0, f_end, rate0, curve0, duration):
    """Return the first root of the Taylor quadratic in (0, duration), or the secant's."""
    secant = duration * f0 / (f0 - f_end) if f_end != f0 else 0.5 * duration
    # first root of the Taylor quadratic, written for g = f sign(f0) > 0 at 0
    sign = 1.0 if f0 > 0.0 else -1.0
    w, b = rate0 * sign, curve0 * sign
    disc = w * w - 2.0 * b * f0 * sign
    denominator = -w + math.sqrt(disc) if disc >= 0.0 else 0.0
    guess = 2.0 * f0 * sign / denominator if denominator > 0.0 else -1.0
    return guess if 0.0 < guess < duration else secant


def real_stop_time(p, q, v, i, u, bound, duration, end_q):
    r"""
    Return (t, q, v, i) where q reaches ``bound`` in [0, duration]: Halley on the closed form.

    With ``m_k = expm1(lambda_k t)``, ``f(t) = q - bound + v^* t + (alpha_1/lambda_1)
    m_1 + (alpha_2/lambda_2) m_2``, ``f' = v^* + alpha_1 (1 + m_1) + alpha_2 (1 + m_2)``
    and ``f'' = lambda_1 alpha_1 (1 + m_1) + lambda_2 alpha_2 (1 + m_2)``: one pair of
    ``expm1`` per iterate.  The start is the first root of the Taylor quadratic
    (:func:`first_guess`); a Halley step that leaves the bracket, or does not at least halve
    the previous one, is replaced by bisection, and the iteration stops at |error| <
    TIME_TOLERANCE + 4 eps t.  The state at the root ``t - s`` comes from the last iterate's
    exponentials to first order in the last step ``s`` (``exp(lambda (t - s)) = E (1 -
    lambda s)``, the neglected term ``(lambda s)^2 / 2 < 1e-23`` relative).
    """
    v_eq, i_eq, alpha1, alpha2 = coefficients(p, v, i, u)
    l1, l2, a = p[L1], p[L2], p[MA]
    beta1, beta2 = alpha1 / l1, alpha2 / l2
    f0 = q - bound
    if f0 == 0.0:
        nq, nv, ni = closed_state(p, q, v, i, u, 0.0)
        return 0.0, nq, nv, ni
    lo, hi = 0.0, duration
    t = first_guess(f0, end_q - bound, v_eq + alpha1 + alpha2, l1 * alpha1 + l2 * alpha2,
                    duration)
    previous = math.inf
    for _ in range(400):
        if not lo < t < hi:
            t = 0.5 * (lo + hi)
        m1, m2 = math.expm1(l1 * t), math.expm1(l2 * t)
        value = f0 + v_eq * t + beta1 * m1 + beta2 * m2
        e1, e2 = alpha1 * (1.0 + m1), alpha2 * (1.0 + m2)
        if value == 0.0:
            return (t, q + v_eq * t + beta1 * m1 + beta2 * m2, v_eq + e1 + e2,
                    i_eq + (l1 * e1 + l2 * e2) / a)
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
            return (t, q + v_eq * t + beta1 * (m1 - l1 * step * (1.0 + m1))
                    + beta2 * (m2 - l2 * step * (1.0 + m2)),
                    v_eq + e1 + e2, i_eq + (l1 * e1 + l2 * e2) / a)
        if lo < t - step < hi and abs(step) < 0.5 * previous:
            previous = abs(step)
            t -= step
        else:
            previous = 0.5 * (hi - lo)
            t = lo + previous
    nq, nv, ni = closed_state(p, q, v, i, u, t)
    return t, nq, nv, ni


def series_stop_time(p, q, v, i, u, bound, duration, end_q):
    """
    Return (t, q, v, i) where q reaches ``bound`` in [0, duration]: Newton on the series.

    ``f(t) = q(t) - bound``, ``f' = v(t)``; a Newton step that leaves the bracket, or does not
    at least halve the previous step, is replaced by bisection (as ``rtsafe``), so the
    iteration converges; it stops at |error| < TIME_TOLERANCE + 4 eps t.
    """
    f_start = q - bound
    if f_start == 0.0:
        return 0.0, q, v, i
    lo, hi, f_lo = 0.0, duration, f_start
    f_end = end_q - bound
    t = duration * f_start / (f_start - f_end) if f_end != f_start else 0.5 * duration
    previous = math.inf
    for _ in range(400):
        if not lo < t < hi:
            t = 0.5 * (lo + hi)
        nq, nv, ni = series_state(p, q, v, i, u, t)
        value = nq - bound
        if value == 0.0:
            break
        if (value < 0.0) == (f_lo < 0.0):
            lo, f_lo = t, value
        else:
            hi = t
        tolerance = TIME_TOLERANCE + 4.0 * EPS * t
        step = value / nv if nv != 0.0 else math.inf
        if abs(step) < tolerance:
            if lo <= t - step <= hi:
                t -= step
            break
        if hi - lo < tolerance:
            break
        if lo < t - step < hi and abs(step) < 0.5 * previous:
            previous = abs(step)
            t -= step
        else:
            previous = 0.5 * (hi - lo)
            t = lo + previous
    nq, nv, ni = series_state(p, q, v, i, u, t)
    return t, nq, nv, ni


def stop_time(p, q, v, i, u, bound, duration, end_q):
    """Return (t, q, v, i) where q reaches ``bound``: ``q`` inside it, ``end_q`` outside."""
    if p[KIND] == CLOSED_FORM:
        return real_stop_time(p, q, v, i, u, bound, duration, end_q)
    return series_stop_time(p, q, v, i, u, bound, duration, end_q)


def held(p, mode, i, u, remaining):
    """
    Return (current, release time) of an axis held over ``remaining`` s.

    ``i(t) = i_ss + (i0 - i_ss) exp(-rate t)`` with ``i_ss = U/R``; it is released when its
    current crosses the balance.  No release within ``remaining``: the current after it and
    ``inf``; else the balance and the time.  A ratio that underflows to 0 (a held current a
    few 1e-324 A past the balance) is a release after more than 700 time constants: none.
    """
    held_current = u / p[RESISTANCE]
    balance, rate = p[BALANCE], p[RATE]
    leaves = held_current > balance if mode == HELD_LOWER else held_current < balance
    t_release = math.inf
    if leaves and i == balance:
        t_release = 0.0
    elif leaves:
        ratio = (balance - held_current) / (i - held_current)
        t_release = -math.log(ratio) / rate if ratio > 0.0 else math.inf
    if t_release >= remaining:
        return held_current + (i - held_current) * math.exp(-rate * remaining), math.inf
    return balance, t_release


def event_step(p, q, v, i, u, duration):
    """
    Return (q, v, i) after ``duration`` (<= dt), locating stops and releases inside it.

    End stops (lower <= q <= upper, inelastic): an axis whose position is at a bound is held
    there with zero velocity while its net force ``km i - m g_axis`` points outward (or is
    zero); its current keeps its own dynamics (``i' = -(R/L) i + U/L``, no back emf since
    v = 0).  It leaves the bound as soon as the net force points inward.
    """
    lower, upper, tolerance = p[LOWER], p[UPPER], p[TOLERANCE]
    remaining = duration
    released = False
    for _ in range(MAX_EVENTS_PER_STEP):
        if remaining <= 0.0:
            break
        mode = FREE
        if not released:
            mode, q, v = axis_mode(p, q, v, i)
        if mode != FREE:
            i, t_release = held(p, mode, i, u, remaining)
            if t_release == math.inf:
                remaining = 0.0
            else:
                remaining -= t_release
                released = True
            continue
        released = False
        if remaining == p[DT]:
            end_q = p[A0] * q + p[A1] * v + p[A2] * i + p[A3] * u + p[A4]
            end_v = p[B0] * q + p[B1] * v + p[B2] * i + p[B3] * u + p[B4]
            end_i = p[C0] * q + p[C1] * v + p[C2] * i + p[C3] * u + p[C4]
        else:
            end_q, end_v, end_i = free_state(p, q, v, i, u, remaining)
        if lower - tolerance <= end_q <= upper + tolerance:
            q, v, i = end_q, end_v, end_i
            if q <= lower:   # on or within tolerance past a stop: outward speed lost
                q, v = lower, (0.0 if 0.0 > v else v)
            elif q >= upper:
                q, v = upper, (0.0 if 0.0 < v else v)
            remaining = 0.0
            break
        bound = lower if end_q < lower else upper
        if q == bound and v == 0.0:
            # at rest on the stop, its force inward, yet outside at the end: stopped
            # again at once, every time (the budget below would be spent in zero time)
            break
        tau, _, _, hit_i = stop_time(p, q, v, i, u, bound, remaining, end_q)
        q, v, i = bound, 0.0, hit_i   # inelastic stop: velocity lost at the bound
        remaining -= tau
    if remaining > 0.0:   # event budget spent: stay on the stop for the rest of the step
        mode, q, v = axis_mode(p, q, v, i)
        held_current = u / p[RESISTANCE]
        i = held_current + (i - held_current) * math.exp(-p[RATE] * remaining)
        if mode == FREE:
            v = 0.0
    return q, v, i


def run_axis(p, q, v, i, carry, inputs, out, start, stop, quiet):
    """
    Step one axis from ``start`` to ``stop``, writing the state after step k into ``out[k]``.

    A step in the mode of its start state: free, ``x[k+1] = Phi x[k] + gamma u[k] + f``
    (the step map's rows), the position as the compensated (Kahan) sum of its increments
    ``(Phi_00 - 1) q + Phi_01 v + ...`` with ``carry`` what the sum lost to rounding so far
    (so the rounding of a long run does not grow with its length); held, the current
    alone.  A step whose end leaves the mode is redone by :func:`event_step` (carry 0 after
    it).  The mode is a function of the state, so a run continued from the state and carry
    another returned is that run continued, bit for bit.

    :param quiet: 0, or return after this many steps without an event (half as many before
        the first one)
    :returns: (steps done, q, v, i, carry, event steps, ended quiet)
    """
    lower, upper, balance = p[LOWER], p[UPPER], p[BALANCE]
    a0 = p[A0] - 1.0   # the position row as an increment: a0 = 1 for the model's maps
    events = 0
    calm = 0
    limit = quiet // 2
    for k in range(start, stop):
        if quiet > 0 and calm >= limit:
            return k, q, v, i, carry, events, True
        u = inputs[k]
        mode, q, v = axis_mode(p, q, v, i)
        nc = 0.0
        if mode == FREE:
            increment = (a0 * q + p[A1] * v + p[A2] * i + p[A3] * u + p[A4]) - carry
            nq = q + increment
            nc = (nq - q) - increment
            nv = p[B0] * q + p[B1] * v + p[B2] * i + p[B3] * u + p[B4]
            ni = p[C0] * q + p[C1] * v + p[C2] * i + p[C3] * u + p[C4]
            ok = (lower < nq < upper or (nq == lower and nv >= 0.0)
                  or (nq == upper and nv <= 0.0))
        elif mode == HELD_LOWER:
            nq, nv, ni = q, v, p[LOWER_DECAY] * i + p[LOWER_GAIN] * u
            ok = ni <= balance
        else:
            nq, nv, ni = q, v, p[UPPER_DECAY] * i + p[UPPER_GAIN] * u
            ok = ni >= balance
        if ok:
            q, v, i, carry = nq, nv, ni, nc
            calm += 1
        else:
            q, v, i = event_step(p, q, v, i, u, p[DT])
            carry = 0.0
            events += 1
            calm = 0
            limit = quiet
        out[k, 0] = q
        out[k, 1] = v
        out[k, 2] = i
    return stop, q, v, i, carry, events, False


PHYSICS = (axis_mode, coefficients, closed_state, _product, series_state, free_state,
           first_guess, real_stop_time, series_stop_time, stop_time, held, event_step,
           run_axis)
"""Every function of the machine (what :mod:`.axis_kernel` compiles)."""
