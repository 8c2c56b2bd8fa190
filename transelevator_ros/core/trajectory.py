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
Per-axis reference trajectories from the model: time-optimal moves, creeps, timed points.

Pure numpy/scipy.  A reference is sampled on the controller's grid: the state
``(q, v, i)`` the axis should have at each sample and the feed-forward voltage to hold over
the sample (zero-order hold).  Three kinds, each consistent with eqs. 40-48 of one axis:

- :func:`time_optimal_arcs`: rest-to-rest (or from any state) in minimum time under
  ``|U| <= u_max``: bang-bang with two switches, ``(+u, -u, +u)`` or its mirror, the
  time-optimal control of a third-order linear system with real eigenvalues (Feldbaum's
  theorem; gravity is a constant input and does not change the structure).  The three arc
  durations solve ``Phi(t3) Phi(t2) Phi(t1) [s0, 1] = [q1, 0, i_b]`` on the exact solution
  ``expm(A_aug t)`` of the axis (``A_aug`` = :meth:`TranselevatorModel.augmented_axis_matrix`),
  started from the same problem with the inductance neglected (closed form, one
  ``brentq``).  The controller runs it with ``u_max`` a fraction of the voltage limit, so
  that feedback keeps some authority; with the full limit it is the minimum-time bound.
- :func:`creep_reference`: constant low speed ``v_c`` (``i = i_b``, ``U = R i_b + kb' v``),
  used next to an end stop.
- timed points: :mod:`~transelevator_ros.core.timed_reference` (cubic Hermite, lazy).
"""

import math
from typing import List, NamedTuple, Sequence, Tuple

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq, least_squares

from .model import FREE, TranselevatorModel


class TrajectoryError(ValueError):
    """A reference that cannot be built (unreachable target, infeasible timing)."""


class Arc(NamedTuple):
    """One constant-voltage piece of a bang-bang input: ``voltage`` (V) for ``duration`` (s)."""

    voltage: float
    duration: float


class AxisConstants(NamedTuple):
    """Constants of one axis for the given parameters (eqs. 40-48), SI units."""

    mass: float        # moved mass m incl. payload, kg
    gravity: float     # g on this axis, m/s^2
    km: float          # N/A
    emf: float         # kb thmax/qmax, V s/m (back emf per m/s)
    resistance: float  # R = Rm + Rc, ohm
    inductance: float  # L, H
    balance: float     # current holding gravity m g/km, A

    def steady_voltage(self, velocity: float) -> float:
        """Voltage of steady motion at ``velocity`` (i = i_b, di/dt = 0)."""
        return self.resistance * self.balance + self.emf * velocity


def axis_constants(model: TranselevatorModel, axis: int) -> AxisConstants:
    """Return :class:`AxisConstants` of axis ``axis`` of ``model``."""
    p = model.params
    ax = p.axes[axis]
    return AxisConstants(p.moved_mass(axis), p.axis_gravity(axis), ax.torque_constant,
                         ax.back_emf_constant * ax.transmission, ax.resistance,
                         ax.inductance, float(model.balance_currents[axis]))


def _reduced_guess(c: AxisConstants, s0, q1: float, voltages,
                   v1: float = 0.0) -> Tuple[float, float]:
    """Two-arc solution with L neglected: ``v' = b U - a v - g`` (first order in v)."""
    a = c.km * c.emf / (c.mass * c.resistance)
    b = c.km / (c.mass * c.resistance)
    u1, u2 = voltages[0], voltages[1]
    v_inf1 = (b * u1 - c.gravity) / a
    v_inf2 = (b * u2 - c.gravity) / a
    distance = q1 - s0[0]
    v1_target = v1

    def after(t1):
        decay = math.exp(-a * t1)
        v1 = v_inf1 + (s0[1] - v_inf1) * decay
        q_a = v_inf1 * t1 + (s0[1] - v_inf1) * (1.0 - decay) / a
        ratio = (v1_target - v_inf2) / (v1 - v_inf2) if v1 != v_inf2 else -1.0
        if not 0.0 < ratio <= 1.0:
            return None
        t2 = -math.log(ratio) / a
        q_b = v_inf2 * t2 + (v1 - v_inf2) * (1.0 - math.exp(-a * t2)) / a
        return q_a + q_b, t2

    def gap(t1):
        result = after(t1)
        return math.nan if result is None else result[0] - distance

    previous_t, previous = 0.0, gap(0.0)
    if previous == 0.0:
        return 0.0, after(0.0)[1]
    t1 = 1e-6
    while t1 < 1e4:
        value = gap(t1)
        if math.isfinite(value) and math.isfinite(previous) and value * previous <= 0.0:
            root = brentq(gap, previous_t, t1, xtol=1e-13)
            return root, after(root)[1]
        previous_t, previous = t1, value
        t1 *= 1.5
    raise TrajectoryError('no two-arc solution in this direction')


def time_optimal_arcs(model: TranselevatorModel, axis: int, s0, q1: float,
                      u_max: float, v1: float = 0.0) -> List[Arc]:
    """
    Minimum-time bang-bang arcs taking axis ``axis`` from state ``s0`` to ``q1`` at ``v1``.

    The end is steady motion at ``v1`` (rest for 0): ``i = i_b``, the current that holds
    gravity (0 off the lift), so the voltage ``R i_b + kb' v1`` keeps it going afterwards.
    End stops are not modelled: the caller keeps ``q1`` inside the travel.

    :param s0: initial ``(q, v, i)`` of the axis
    :param u_max: voltage bound (V) of the arcs
    :param v1: final velocity (m/s)
    :raises TrajectoryError: ``u_max`` cannot hold the axis, or no solution is found
    """
    c = axis_constants(model, axis)
    s0 = np.asarray(s0, dtype=float)
    hold = c.resistance * c.balance
    if u_max <= abs(hold) * 1.001:
        raise TrajectoryError(f'{u_max:.4g} V cannot move axis {axis}: holding it needs '
                              f'{hold:.4g} V')
    if abs(q1 - s0[0]) < 1e-12 and abs(s0[1] - v1) < 1e-12 and abs(s0[2] - c.balance) < 1e-12:
        return []
    matrix = model.augmented_axis_matrix(axis, FREE)
    target = np.array([q1, v1, c.balance])
    v_scale = max(abs(u_max - hold), abs(u_max + hold)) / c.emf
    scale = np.array([1e-3, 1e-2 * v_scale, 1e-2 * u_max / c.resistance])
    tau = c.inductance / c.resistance
    best = None
    for sign in (1.0, -1.0):
        voltages = (sign * u_max, -sign * u_max, sign * u_max)
        try:
            t1, t2 = _reduced_guess(c, s0, q1, voltages, v1)
        except TrajectoryError:
            continue

        def residual(times, voltages=voltages):
            state = s0
            for voltage, duration in zip(voltages, times):
                state = (expm(matrix * duration) @ np.r_[state, voltage, 1.0])[:3]
            return (state - target) / scale

        for t3 in (0.7 * tau, 2.0 * tau, 0.2 * tau):
            solution = least_squares(residual, [t1, t2, t3], bounds=(0.0, np.inf),
                                     xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400)
            if np.max(np.abs(solution.fun)) < 1e-6:
                total = float(np.sum(solution.x))
                if best is None or total < best[0]:
                    best = (total, [Arc(v, float(d)) for v, d in zip(voltages, solution.x)])
                break
    if best is None:
        raise TrajectoryError(f'no time-optimal move of axis {axis} from {s0.tolist()} to '
                              f'{q1!r} m under {u_max:.4g} V found')
    return [arc for arc in best[1] if arc.duration > 0.0]


def minimum_move_time(model: TranselevatorModel, axis: int, q0: float, q1: float,
                      u_max: float) -> float:
    """Minimum time (s) of a rest-to-rest move ``q0 -> q1`` of ``axis`` under ``|U| <= u_max``."""
    c = axis_constants(model, axis)
    arcs = time_optimal_arcs(model, axis, (q0, 0.0, c.balance), q1, u_max)
    return float(sum(arc.duration for arc in arcs))


class AxisReference:
    """
    A reference of one axis on a sample grid: states and feed-forward voltages.

    ``states[k]`` (q, v, i) is the reference at ``start + k * period``; ``voltages[k]`` is
    the feed-forward held over ``[t_k, t_k + period)``.  After the last sample the
    reference stays at ``states[-1]`` with ``final_voltage``.

    :param start: time of sample 0 (s)
    :param period: sample period (s)
    :param states: array (n, 3), n >= 1
    :param voltages: array (n,)
    :param final_voltage: feed-forward after the end (V)
    :param kind: what it is ('move', 'creep', 'timed', 'hold')
    """

    def __init__(self, start: float, period: float, states, voltages, final_voltage: float,
                 kind: str):
        self.start = float(start)
        self.period = float(period)
        self.states = np.asarray(states, dtype=float).reshape(-1, 3)
        self.voltages = np.asarray(voltages, dtype=float).reshape(-1)
        self.final_voltage = float(final_voltage)
        self.kind = kind

    @property
    def end(self) -> float:
        """Time of the last sample (s)."""
        return self.start + (len(self.states) - 1) * self.period

    @property
    def target(self) -> float:
        """Return the final position of the reference (m)."""
        return float(self.states[-1, 0])

    def index(self, t: float) -> int:
        """Sample index of time ``t`` (nearest, clamped to the reference)."""
        k = int(math.floor((t - self.start) / self.period + 0.5))
        return min(max(k, 0), len(self.states) - 1)

    def peak_voltage(self) -> float:
        """Return the largest |U| (V) of the sampled feed-forward."""
        return float(np.max(np.abs(self.voltages))) if self.voltages.size else 0.0

    def at(self, t: float) -> Tuple[np.ndarray, float, bool]:
        """Return (state (3,), feed-forward V, finished) at time ``t``."""
        k = self.index(t)
        finished = t >= self.end - 0.5 * self.period
        voltage = self.final_voltage if finished else float(self.voltages[k])
        return self.states[k], voltage, finished


def hold_reference(model, axis: int, start: float, period: float, q: float) -> AxisReference:
    """Rest at ``q``: ``(q, 0, i_b)`` with the hold voltage ``R i_b`` (gravity feed-forward)."""
    c = axis_constants(model, axis)
    hold = c.resistance * c.balance
    return AxisReference(start, period, [[q, 0.0, c.balance]], [hold], hold, 'hold')


def sample_arcs(model, axis: int, start: float, period: float, s0, arcs: Sequence[Arc],
                target=None, limit: float = math.inf) -> AxisReference:
    """
    Sample bang-bang ``arcs`` from ``s0`` on the grid, consistent with the sampled model.

    The feed-forward of a sample is the mean of the arc voltages over it (a switch rarely
    falls on the grid), and the reference states are the exact ZOH step of the axis under
    those voltages, so a plant equal to the model follows them with no feedback at all.
    The averaging leaves the end a little off ``target`` (q, v, i); the last voltages (three
    to eight, the fewest that stay within ``limit``) are then corrected, least-norm, so that
    the sampled model lands on it exactly (a third-order axis is reachable in three steps).
    Where none fits (a very coarse grid), the last state is set to the target.
    """
    c = axis_constants(model, axis)
    hold = c.resistance * c.balance
    total = sum(arc.duration for arc in arcs)
    n = int(math.ceil(total / period - 1e-9)) + 1
    times = np.arange(n) * period
    edges = np.concatenate(([0.0], np.cumsum([arc.duration for arc in arcs])))
    voltages = np.empty(n)
    for k in range(n):
        low, high = times[k], times[k] + period
        energy = 0.0
        for index, arc in enumerate(arcs):
            overlap = min(high, edges[index + 1]) - max(low, edges[index])
            if overlap > 0.0:
                energy += overlap * arc.voltage
        energy += max(0.0, high - max(low, total)) * hold
        voltages[k] = energy / period
    step = expm(model.augmented_axis_matrix(axis, FREE) * period)
    a, b, f = step[:3, :3], step[:3, 3], step[:3, 4]
    landed = target is not None and n >= 4 and _land_exactly(
        a, b, f, np.asarray(s0, dtype=float), voltages, np.asarray(target), limit)
    states = np.empty((n, 3))
    states[0] = s0
    for k in range(n - 1):
        states[k + 1] = a @ states[k] + b * voltages[k] + f
    if target is not None and not landed:
        states[-1] = target  # too coarse a grid to land: the reference ends on it anyway
    return AxisReference(start, period, states, voltages, hold, 'move')


def _land_exactly(a, b, f, s0, voltages, target, limit) -> bool:
    """
    Correct the last voltages (fewest of 3-8) so that the sampled model ends on ``target``.

    The correction is the least-norm one that lands exactly; the first that keeps every
    voltage within ``limit`` is applied.  Return whether one was.
    """
    n = voltages.size
    states = [s0]
    for k in range(n - 1):
        states.append(a @ states[-1] + b * voltages[k] + f)
    miss = target - states[-1]
    # the effect on the end state of a change of voltage k is a^(n-2-k) b
    columns = [b]
    for _ in range(min(8, n - 1) - 1):
        columns.append(a @ columns[-1])
    for m in range(3, min(8, n - 1) + 1):
        reach = np.column_stack(columns[:m][::-1])  # voltages n-1-m .. n-2
        change = np.linalg.pinv(reach) @ miss
        corrected = voltages[n - 1 - m:n - 1] + change
        if np.all(np.abs(corrected) <= limit) and np.allclose(reach @ change, miss,
                                                              atol=1e-12):
            voltages[n - 1 - m:n - 1] = corrected
            return True
    return False


def move_reference(model, axis: int, start: float, period: float, s0, q1: float,
                   u_max: float, v1: float = 0.0) -> AxisReference:
    """Time-optimal move from state ``s0`` to ``q1`` at ``v1`` under ``u_max``, sampled."""
    arcs = time_optimal_arcs(model, axis, s0, q1, u_max, v1)
    if not arcs:
        return hold_reference(model, axis, start, period, q1)
    target = (q1, v1, axis_constants(model, axis).balance)
    reference = sample_arcs(model, axis, start, period, s0, arcs, target, u_max / 0.97)
    reference.final_voltage = axis_constants(model, axis).steady_voltage(v1)
    return reference


def ramp_reference(model, axis: int, start: float, period: float, q0: float, q1: float,
                   speed: float, u_max: float) -> AxisReference:
    """
    From rest at ``q0`` toward ``q1``: accelerate to ``speed``, then keep it, up to ``q1``.

    The acceleration is half of what the voltage left above the hold voltage gives at rest,
    ``a = (km / (2 m R)) (u_max - |R i_b|)``, so a heavy axis ramps gently; the feed-forward
    is the model solved for U (``i = m (a + g) / km``, ``U = R i + kb' v``; the inductive
    term of the current step is left to feedback).
    """
    c = axis_constants(model, axis)
    sign = math.copysign(1.0, q1 - q0)
    accel = c.km * (u_max - abs(c.resistance * c.balance)) / (2.0 * c.mass * c.resistance)
    distance = abs(q1 - q0)
    t_ramp = min(speed / accel, math.sqrt(2.0 * distance / accel))
    d_ramp = 0.5 * accel * t_ramp ** 2
    total = t_ramp + (distance - d_ramp) / max(accel * t_ramp, 1e-12)
    n = max(int(math.ceil(total / period - 1e-9)), 1) + 1
    t = np.minimum(np.arange(n) * period, total)
    ramping = t < t_ramp
    s = np.where(ramping, 0.5 * accel * t ** 2, d_ramp + accel * t_ramp * (t - t_ramp))
    v = np.where(ramping, accel * t, accel * t_ramp)
    a = np.where(ramping, accel, 0.0)
    current = c.mass * (sign * a + c.gravity) / c.km
    states = np.column_stack((q0 + sign * s, sign * v, current))
    voltages = c.resistance * current + c.emf * sign * v
    return AxisReference(start, period, states, voltages, float(voltages[-1]), 'creep')


def rise_reference(model, axis: int, start: float, period: float,
                   q: float) -> AxisReference:
    """
    On a lower stop at 0 V: the hold voltage applied, the current rising to the balance.

    ``L di/dt = R (i_b - i)`` at rest (the stop takes what the motor does not hold yet), so
    ``i = i_b (1 - exp(-t R / L))``; five electrical time constants, at least 3 samples.  A
    lift leaving its lower stop starts the ramp with its weight held, instead of a
    feedback kick of the current error that throws it off the stop and back onto it.
    """
    c = axis_constants(model, axis)
    tau = c.inductance / c.resistance
    n = max(3, int(math.ceil(5.0 * tau / period))) + 1
    current = c.balance * (1.0 - np.exp(-np.arange(n) * period / tau))
    states = np.column_stack((np.full(n, q), np.zeros(n), current))
    hold = c.resistance * c.balance
    return AxisReference(start, period, states, np.full(n, hold), hold, 'creep')


def creep_reference(model, axis: int, start: float, period: float, q0: float, q1: float,
                    speed: float) -> AxisReference:
    """Constant-speed ``|v| = speed`` from ``q0`` to ``q1`` (steady motion, eqs. 40-48)."""
    c = axis_constants(model, axis)
    distance = q1 - q0
    velocity = math.copysign(speed, distance)
    n = max(int(math.ceil(abs(distance) / speed / period - 1e-9)), 1) + 1
    q = q0 + velocity * period * np.arange(n)
    q[-1] = q1
    states = np.column_stack((q, np.full(n, velocity), np.full(n, c.balance)))
    voltages = np.full(n, c.steady_voltage(velocity))
    return AxisReference(start, period, states, voltages, c.steady_voltage(velocity), 'creep')
