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
One axis of the reference controller: plan, track with state feedback, seat on a stop.

Pure numpy.  The law of a tracking axis, at each sample (zero-order hold):

.. math::

    u = u_{ff} - K [q - q_r,\; v - v_r,\; i - i_r,\; \xi] - \hat d, \qquad
    \xi \leftarrow \xi + T (q - q_r)

with ``K`` the LQR gain (:func:`~transelevator_ros.core.control_design.servo_gain`),
``(q_r, v_r, i_r, u_ff)`` the reference (:mod:`transelevator_ros.core.trajectory`, which
carries the gravity feed-forward ``R m g / km`` of the lift), ``d`` the observer's input
disturbance, and ``u`` saturated at the voltage limit.  Anti-windup: the integral only
moves when the output is not saturated or when the error drives it out of saturation, and
``|K_xi xi|`` stays within ``integral_limit`` volts.

Near a stop (a band ``stop_zone`` wide) the reference moves at ``creep_speed``: a move to a
stop ends with a creep toward it, and the axis is seated (a constant voltage, no feedback:
0 V on a lower stop, the hold voltage plus ``seat_push`` on an upper one) once the observer
has it held there for ``seat_samples`` samples.  Leaving a stop starts with a creep out of
the band.  So a stop is never struck at more than about the creep speed.
"""

import math
from typing import List, NamedTuple, Optional, Tuple

import numpy as np

from .control_design import delay_margin, servo_gain, ServoTuning
from .model import HELD_LOWER, HELD_UPPER, TranselevatorModel
from .trajectory import (axis_constants, AxisReference, creep_reference, hold_reference,
                         move_reference, ramp_reference, rise_reference, TrajectoryError)


class ServoSettings(NamedTuple):
    """
    Choices of the reference controller (SI units); see docs/controller.md.

    :param period: control period (s): the simulator's sample period
    :param voltage_limit: |U| limit per axis (V), the simulator's ``voltage_limit``
    :param reference_fraction: share of the limit the planned moves use (the rest is
        left to feedback)
    :param margin: a position target lies at least this far from each stop (m), or on it
    :param stop_zone: band next to a stop crossed at ``creep_speed`` (m)
    :param creep_speed: speed inside ``stop_zone`` (m/s)
    :param overtravel: the creep toward a stop aims this far beyond it (m)
    :param seat_samples: samples held at the stop before the axis is seated
    :param seat_push: V pushing into an upper stop beyond the hold voltage
    :param integral_limit: V, bound of the integral action
    :param settle_position: m, |q - target| of a settled axis
    :param settle_velocity: m/s, |v| of a settled axis
    :param settle_time: s every axis stays settled before a goal counts as reached
    :param settle_filter: s, time constant of the low-pass of the settle test (at least
        5 samples)
    :param tuning: LQR weights
    :param path_tolerance: m per axis (x z y): the largest estimated error from the
        reference while a goal runs; beyond it the goal is aborted (0 for none)
    :param goal_tolerance: m per axis: the largest error from the target when the goal
        time is up, and after the arrival (then reported, not aborted)
    :param goal_time: s after the planned end within which the goal must be reached
    :param delay_share: share of the smallest delay margin of the feedback loops a command
        may take to act (measured on applied_voltages) before it counts as late
    :param late_samples: late commands in a row that abort the goal
    """

    period: float = 1e-3
    voltage_limit: Tuple[float, float, float] = (24.0, 24.0, 24.0)
    reference_fraction: float = 0.97
    margin: float = 2e-3
    stop_zone: float = 5e-4
    creep_speed: float = 0.01
    overtravel: float = 2e-4
    seat_samples: int = 10
    seat_push: float = 0.5
    integral_limit: float = 2.0
    settle_position: float = 2e-4
    settle_velocity: float = 5e-3
    settle_time: float = 0.05
    settle_filter: float = 0.01
    tuning: ServoTuning = ServoTuning()
    path_tolerance: Tuple[float, float, float] = (0.005, 0.08, 0.03)
    goal_tolerance: Tuple[float, float, float] = (5e-4, 5e-4, 5e-4)
    goal_time: float = 1.0
    delay_share: float = 0.75
    late_samples: int = 3


class AxisServo:
    """
    Planner and state-feedback servo of one axis (0 x, 1 z, 2 y).

    :param axis: axis index
    :param model: the model with the parameters as told (payload included)
    :param settings: :class:`ServoSettings`
    """

    def __init__(self, axis: int, model: TranselevatorModel, settings: ServoSettings):
        self.axis = axis
        self.settings = settings
        self.plan: List[AxisReference] = []
        self.seat = 0          # 0 tracking; -1 / +1 seated on the lower / upper stop
        self.stop_target = 0   # the stop the plan ends on (0: a position)
        self.target: Optional[float] = None
        self.xi = 0.0
        self.held_count = 0
        self.last_time = 0.0
        self.error = np.zeros(3)
        self.saturated = False
        self.smoothed = np.zeros(2)  # low-passed (q - target, v) for the settle test
        self.open_loop = False  # stopped after an abort: a constant voltage, no feedback
        self.set_model(model)

    # --- model --------------------------------------------------------------------------------
    def set_model(self, model: TranselevatorModel) -> None:
        """Redesign for new parameters (payload); a plan in progress is replanned."""
        self.model = model
        self.constants = axis_constants(model, self.axis)
        self.gain, self.poles = servo_gain(model, self.axis, self.settings.period,
                                           self.settings.tuning)
        self.limit = float(self.settings.voltage_limit[self.axis])
        self.u_max = self.settings.reference_fraction * self.limit
        self.hold_voltage = self.constants.resistance * self.constants.balance
        self.delay_margin = delay_margin(model, self.axis, self.settings.period, self.gain)
        if self.plan and not self.seat and self.target is not None:
            self.go_to(self.last_time, self.target, self.stop_target)

    @property
    def bound(self) -> float:
        """Upper end of the travel (m)."""
        return float(self.model.upper_bounds[self.axis])

    def seat_voltage(self, side: int) -> float:
        """Voltage resting on a stop: 0 V on a lower stop, hold + push on an upper one."""
        return 0.0 if side < 0 else self.hold_voltage + self.settings.seat_push

    def open_loop_voltage(self) -> float:
        """
        Voltage of an axis stopped without feedback: its hold voltage ``R m g / km``.

        0 V on the travel and the fork, the weight of the told load on the lift: the back
        emf brakes a moving axis to rest (time constant ``m R / (km kb')``) and the lift
        then holds its load.  No feedback, so no delay can destabilise it.
        """
        return self.hold_voltage

    def stop_open_loop(self) -> None:
        """Stop tracking (an aborted goal): hold a seat, else the open-loop voltage."""
        self.plan, self.xi, self.held_count = [], 0.0, 0
        self.error[:] = 0.0
        self.open_loop = not self.seat

    def can_move(self) -> Optional[str]:
        """Return why the axis cannot be moved (its hold voltage is too high), else None."""
        if abs(self.hold_voltage) >= self.u_max:
            return (f'holding needs {self.hold_voltage:.3g} V, more than the '
                    f'{self.u_max:.3g} V the planner may use (payload too heavy)')
        return None

    # --- planning -----------------------------------------------------------------------------
    def start(self, t: float, position: float, mode: int) -> None:
        """Take over an axis found at ``position`` (m) in observer ``mode``."""
        self.last_time = t
        self.open_loop = False
        if mode in (HELD_LOWER, HELD_UPPER):
            self.seat = -1 if mode == HELD_LOWER else 1
            self.target = 0.0 if self.seat < 0 else self.bound
            self.plan = []
        else:
            self.seat = 0
            self.target = float(position)
            self.plan = [hold_reference(self.model, self.axis, t, self.settings.period,
                                        self.target)]
        self.stop_target = self.seat

    def reference_state(self, t: float) -> np.ndarray:
        """Return the reference (q, v, i) at ``t`` (the stop itself when seated)."""
        if self.seat:
            return np.array([0.0 if self.seat < 0 else self.bound, 0.0, self.constants.balance])
        return self._current(t).at(t)[0].copy()

    def go_to(self, t: float, q: float, stop: int) -> float:
        """
        Plan from the reference at ``t`` to ``q`` (``stop`` -1/+1: rest on that stop).

        :return: the planned end time (s)
        """
        s = self.settings
        period = s.period
        plan: List[AxisReference] = []
        if self.seat:
            if self.seat == stop:
                self.target, self.stop_target = q, stop
                return t
            bound = 0.0 if self.seat < 0 else self.bound
            if self.seat < 0 and self.hold_voltage:
                plan.append(rise_reference(self.model, self.axis, t, period, bound))
            plan.append(ramp_reference(self.model, self.axis, plan[-1].end if plan else t,
                                       period, bound,
                                       bound - self.seat * s.stop_zone, s.creep_speed,
                                       self.u_max))
            state = plan[-1].states[-1].copy()
        else:
            state = self.reference_state(t)
        goal, speed = (q, 0.0) if not stop else (q - stop * s.stop_zone, stop * s.creep_speed)
        begin = plan[-1].end if plan else t
        try:
            plan.append(move_reference(self.model, self.axis, begin, period, state, goal,
                                       self.u_max, speed))
        except TrajectoryError:
            plan.append(hold_reference(self.model, self.axis, begin, period, goal))
        if stop:
            plan.append(creep_reference(self.model, self.axis, plan[-1].end, period, goal,
                                        q + stop * s.overtravel, s.creep_speed))
        self.plan = plan
        self.seat = 0
        self.held_count = 0
        self.target, self.stop_target = q, stop
        return plan[-1].end

    def follow(self, reference: AxisReference) -> None:
        """Track a prepared (timed) reference, then hold its end."""
        self.plan = [reference]
        self.seat = 0
        self.target, self.stop_target = reference.target, 0

    def _current(self, t: float) -> AxisReference:
        while len(self.plan) > 1 and t >= self.plan[0].end + 0.5 * self.settings.period:
            self.plan.pop(0)
        return self.plan[0]

    def planned_end(self) -> float:
        """End time of the plan (s); the last step time when seated."""
        return self.plan[-1].end if self.plan and not self.seat else self.last_time

    # --- control ------------------------------------------------------------------------------
    def step(self, t: float, state, disturbance: float, mode: int) -> float:
        """
        Voltage for the sample at ``t`` from the estimated ``state`` (q, v, i) and ``mode``.

        The returned voltage is within the axis limit.
        """
        self.last_time = t
        if self.target is not None:
            span = max(self.settings.settle_filter, 5.0 * self.settings.period)
            weight = self.settings.period / span
            if self.plan and t < self.plan[-1].end:
                weight = 1.0  # the low-pass starts when the plan ends
            self.smoothed += weight * (np.array([state[0] - self.target, state[1]])
                                       - self.smoothed)
        if self.seat:
            self.error[:] = 0.0
            self.saturated = False
            return self.seat_voltage(self.seat)
        if self.open_loop:
            self.saturated = False
            return self.open_loop_voltage()
        if self.stop_target and mode == (HELD_LOWER if self.stop_target < 0 else HELD_UPPER):
            self.held_count += 1
            if self.held_count >= self.settings.seat_samples and t >= self.planned_end():
                self.seat, self.plan, self.xi = self.stop_target, [], 0.0
                return self.seat_voltage(self.seat)
        else:
            self.held_count = 0
        reference = self._current(t)
        ref_state, feed_forward, _ = reference.at(t)
        self.error = np.asarray(state, dtype=float) - ref_state
        k = self.gain
        raw = feed_forward - k[:3] @ self.error - k[3] * self.xi - disturbance
        output = min(max(raw, -self.limit), self.limit)
        self.saturated = output != raw
        step = self.settings.period * self.error[0]
        # conditional integration: not while the output is saturated in the error's direction
        if not self.saturated or (raw > output) == (k[3] * step > 0.0):
            cap = self.settings.integral_limit / max(abs(k[3]), 1e-12)
            self.xi = min(max(self.xi + step, -cap), cap)
        return float(output)

    def settled(self) -> bool:
        """
        Seated, or at the end of its plan with the low-passed estimate in the tolerances.

        The estimate is low-passed (time constant ``settle_filter``) so that sensor noise
        in it does not keep a still axis from counting as settled.
        """
        if self.seat:
            return True
        if self.open_loop or self.stop_target or self.target is None or not self.plan:
            return False
        if self.last_time < self.plan[-1].end:
            return False
        return (abs(self.smoothed[0]) <= self.settings.settle_position
                and abs(self.smoothed[1]) <= self.settings.settle_velocity)

    def mode_name(self) -> str:
        """Say what the axis does: seated, creeping, moving or holding."""
        if self.seat:
            return 'seated on the ' + ('lower' if self.seat < 0 else 'upper') + ' stop'
        if self.open_loop:
            return 'stopped (open loop, load held)' if self.hold_voltage else 'stopped (0 V)'
        reference = self.plan[0] if self.plan else None
        if reference is None or self.last_time >= self.planned_end():
            return 'holding' if not self.stop_target else 'seating'
        return {'creep': 'creeping', 'move': 'moving', 'timed': 'following',
                'hold': 'holding'}.get(reference.kind, reference.kind)


def feasible(reference: AxisReference, limit: float) -> Optional[str]:
    """Return why a timed reference needs more than ``limit`` volts, else None."""
    peak = reference.peak_voltage()
    if peak > limit or not math.isfinite(peak):
        return f'needs {peak:.3g} V, more than the {limit:.3g} V the planner may use'
    return None
