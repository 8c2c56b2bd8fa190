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
One axis stepped in machine code (numba), events included, as the Python event solver steps it.

Optional: this module imports numba, and only
:func:`~transelevator_ros.core.axis_runs.compiled_kernel` imports this module (for long runs,
or where asked for).  Without numba the core runs its numpy path (:mod:`.axis_runs`), with
the same results to rounding.  numba keeps the machine code in its cache (``__pycache__``
beside this file, or ``NUMBA_CACHE_DIR``), so only the first process compiles it.

:func:`run_axis` is the step-by-step recursion of
:meth:`~transelevator_ros.core.axis_runs.AxisRunner._burst` over a whole run: a free step is
``x[k+1] = Phi x[k] + gamma u[k] + f`` (the mode's exact step map), a held step moves the
current alone; a step whose end leaves the mode is redone by :func:`_event_step`, a line for
line copy of :meth:`~transelevator_ros.core.stop_events.AxisStops.step` with the real-pole
closed form of :class:`~transelevator_ros.core.stop_events.FreeMotion` (its stop time by
``_real_stop_time``), each expression in the order Python evaluates it, no fast-math.  One
choice differs from Python's stepping: the position, which integrates, is the compensated
(Kahan) sum of its increments ``(Phi_00 - 1) q + Phi_01 v + ...``, so its rounding does not
grow with the length of a run (plain stepping drifted by 1e-13 m over 19 s of travel, which
moves an impact by 7e-12 s and the current after it by 6e-10 A; docs/model.md).  An axis
whose free motion does not use the real-pole closed form (coincident or complex poles, or
``expm`` where the closed form disagrees with it) is still stepped here between events; at
each of its event steps the kernel returns and Python's :meth:`AxisStops.step` takes it.
"""

import math

import numba
import numpy as np

from . import stop_events
from .model import FREE, HELD_LOWER, HELD_UPPER
from .stop_events import (AxisStops, EPS, MAX_EVENTS_PER_STEP, POSITION_TOLERANCE,
                          TIME_TOLERANCE)

(A0, A1, A2, A3, A4, B0, B1, B2, B3, B4, C0, C1, C2, C3, C4, LOWER_DECAY, LOWER_GAIN,
 UPPER_DECAY, UPPER_GAIN, LOWER, UPPER, BALANCE, RATE, RESISTANCE, DT, CAPABLE, MA, MC, MR,
 MB, MG, L1, L2, N_PARAMETERS) = range(34)
"""Slots of the parameter vector of one axis (:func:`parameters`)."""

JIT = numba.njit(cache=True)
"""Compiled, cached on disk, IEEE arithmetic as written (no fast-math)."""


def parameters(stops: AxisStops, free_map: np.ndarray, lower_map: np.ndarray,
               upper_map: np.ndarray) -> np.ndarray:
    """
    Return the parameter vector of one axis for :func:`run_axis`.

    :param stops: the axis's stops and event solver
    :param free_map: the free 5x5 step map; ``lower_map``, ``upper_map``: the held ones
    """
    out = np.zeros(N_PARAMETERS)
    out[A0:C4 + 1] = np.asarray(free_map, dtype=float)[:3, :5].ravel()
    out[LOWER_DECAY], out[LOWER_GAIN] = lower_map[2, 2], lower_map[2, 3]
    out[UPPER_DECAY], out[UPPER_GAIN] = upper_map[2, 2], upper_map[2, 3]
    out[LOWER], out[UPPER], out[BALANCE] = stops.lower, stops.upper, stops.balance
    out[RATE], out[RESISTANCE], out[DT] = stops.rate, stops.resistance, stops.dt
    motion = stops.motion
    if motion.closed_form and motion._real:
        out[CAPABLE] = 1.0
        out[MA], out[MC], out[MR], out[MB], out[MG] = (motion.a, motion.c, motion.r,
                                                       motion.b, motion.g)
        out[L1], out[L2] = motion.lambdas
    return out


@JIT
def _mode(p, q, v, i):
    """:meth:`AxisStops.mode`: (mode, q, v) with q, v put on the stop."""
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


@JIT
def _coefficients(p, v, i, u):
    """``FreeMotion._coefficients`` (one = 1.0): (v*, i*, alpha1, alpha2)."""
    a, l1, l2 = p[MA], p[L1], p[L2]
    i_eq = 1.0 * p[MG] / a
    v_eq = (p[MB] * u - p[MR] * i_eq) / p[MC]
    dv, di = v - v_eq, i - i_eq
    return v_eq, i_eq, (l2 * dv - a * di) / (l2 - l1), (a * di - l1 * dv) / (l2 - l1)


@JIT
def _at(p, q, v_eq, i_eq, alpha1, alpha2, t):
    """``FreeMotion._at`` for real poles: (q, v, i) after ``t``."""
    l1, l2 = p[L1], p[L2]
    m1, m2 = math.expm1(l1 * t), math.expm1(l2 * t)
    term1, term2 = alpha1 * (1.0 + m1), alpha2 * (1.0 + m2)
    return (q + v_eq * t + (alpha1 * m1 / l1 + alpha2 * m2 / l2),
            v_eq + (term1 + term2),
            i_eq + ((l1 * term1 + l2 * term2) / p[MA]))


_first_guess = JIT(stop_events._first_guess)
"""The first guess of ``FreeMotion._real_stop_time``, compiled from its Python source."""


@JIT
def _stop_time(p, q, v, i, u, bound, duration, end_q):
    """``FreeMotion._real_stop_time``: (t, q, v, i) where q reaches ``bound``."""
    v_eq, i_eq, alpha1, alpha2 = _coefficients(p, v, i, u)
    l1, l2, a = p[L1], p[L2], p[MA]
    beta1, beta2 = alpha1 / l1, alpha2 / l2
    f0 = q - bound
    if f0 == 0.0:
        nq, nv, ni = _at(p, q, v_eq, i_eq, alpha1, alpha2, 0.0)
        return 0.0, nq, nv, ni
    lo, hi = 0.0, duration
    t = _first_guess(f0, end_q - bound, v_eq + alpha1 + alpha2, l1 * alpha1 + l2 * alpha2,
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
    nq, nv, ni = _at(p, q, v_eq, i_eq, alpha1, alpha2, t)
    return t, nq, nv, ni


@JIT
def _event_step(p, q, v, i, u, duration):
    """:meth:`AxisStops.step` over ``duration`` with the real-pole closed form."""
    lower, upper, balance, rate = p[LOWER], p[UPPER], p[BALANCE], p[RATE]
    remaining = duration
    released = False
    for _ in range(MAX_EVENTS_PER_STEP):
        if remaining <= 0.0:
            break
        mode = FREE
        if not released:
            mode, q, v = _mode(p, q, v, i)
        if mode != FREE:   # AxisStops._held
            held_current = u / p[RESISTANCE]
            leaves = held_current > balance if mode == HELD_LOWER else held_current < balance
            t_release = math.inf
            if leaves and i == balance:
                t_release = 0.0
            elif leaves:
                ratio = (balance - held_current) / (i - held_current)
                t_release = -math.log(ratio) / rate if ratio > 0.0 else math.inf
            if t_release >= remaining:
                i = held_current + (i - held_current) * math.exp(-rate * remaining)
                remaining = 0.0
            else:
                i = balance
                remaining -= t_release
                released = True
            continue
        released = False
        if remaining == p[DT]:
            end_q = p[A0] * q + p[A1] * v + p[A2] * i + p[A3] * u + p[A4]
            end_v = p[B0] * q + p[B1] * v + p[B2] * i + p[B3] * u + p[B4]
            end_i = p[C0] * q + p[C1] * v + p[C2] * i + p[C3] * u + p[C4]
        else:
            v_eq, i_eq, alpha1, alpha2 = _coefficients(p, v, i, u)
            end_q, end_v, end_i = _at(p, q, v_eq, i_eq, alpha1, alpha2, remaining)
        if lower - POSITION_TOLERANCE <= end_q <= upper + POSITION_TOLERANCE:
            q, v, i = end_q, end_v, end_i
            if q <= lower:   # as max(v, 0.0) and min(v, 0.0) in Python
                q, v = lower, (0.0 if 0.0 > v else v)
            elif q >= upper:
                q, v = upper, (0.0 if 0.0 < v else v)
            remaining = 0.0
            break
        bound = lower if end_q < lower else upper
        if q == bound and v == 0.0:
            break
        tau, _, _, hit_i = _stop_time(p, q, v, i, u, bound, remaining, end_q)
        q, v, i = bound, 0.0, hit_i
        remaining -= tau
    if remaining > 0.0:
        mode, q, v = _mode(p, q, v, i)
        held_current = u / p[RESISTANCE]
        i = held_current + (i - held_current) * math.exp(-rate * remaining)
        if mode == FREE:
            v = 0.0
    return q, v, i


@JIT
def run_axis(p, q, v, i, inputs, out, start):
    """
    Step from ``start`` to the end of ``inputs``, writing the states after each step.

    :returns: (steps done, q, v, i, event steps solved here, stuck): ``stuck`` when the
        kernel stopped at an event step it does not solve (no real closed form); the state
        is then the one before that step
    """
    lower, upper, balance = p[LOWER], p[UPPER], p[BALANCE]
    capable = p[CAPABLE] == 1.0
    a0 = p[A0] - 1.0   # the position row as an increment: a0 = 1 for the model's maps
    events = 0
    carry = 0.0        # what the position sum lost to rounding (compensated summation)
    mode, q, v = _mode(p, q, v, i)
    for k in range(start, inputs.shape[0]):
        u = inputs[k]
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
        elif capable:
            q, v, i = _event_step(p, q, v, i, u, p[DT])
            events += 1
            carry = 0.0
            mode, q, v = _mode(p, q, v, i)
        else:
            return k, q, v, i, events, True
        out[k, 0] = q
        out[k, 1] = v
        out[k, 2] = i
    return inputs.shape[0], q, v, i, events, False
