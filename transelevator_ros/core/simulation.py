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
The simulated machine without rclpy: state, step clock, command schedule, watchdog, clamping.

Both front ends run this class: ``sim_node`` (commands from topics, paced against the wall
clock or in lockstep) and ``transelevator simulate`` (a schedule from a file), so that they are
one machine.  Time is counted in whole physics steps of ``dt = 1/physics_rate``.

Commands.  :meth:`Simulation.command` queues per-axis voltages from a step on.  The queue is
ordered by step; commands for the same step apply in arrival order (a later one wins, axis by
axis).  A command for a step already simulated applies at the current step and is counted
late.  Each value goes through the actuator checks first: a non-finite value is ignored (the
last valid command stays), and ``|U| > voltage_limit`` is clamped to the limit.

Look-ahead.  With :meth:`Simulation.set_lookahead`, a stamped command for a step more than the
look-ahead after the current one is refused (counted in :attr:`Simulation.beyond_lookahead`).

Watchdog.  With ``command_timeout > 0``, an axis that received no command for that long (in
simulated time, from the step its last command took effect) falls to 0 V.  Each cut-off is
recorded (:meth:`Simulation.drain_timeouts`) so a node can log which axis timed out.

Applied record.  Every change of the applied input vector (a command taking effect, a
watchdog cut-off, a reset) is recorded with its step (:meth:`Simulation.drain_applied`): the
honest record of U that a validator integrates.

Lift holding brake (``lift_brake``, off by default: the paper's machine has none).  When on,
a watchdog cut-off of the lift engages a brake that holds the lift where it is (``v = 0``;
the current decays through the coil as ``L di/dt = -R i`` at the 0 V now applied) until the
lift's next command releases it: a crane whose controller went silent stops with its load
instead of sinking at about 0.33 m/s onto the lower stop.
"""

import heapq
import math
from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .discrete import DiscreteModel
from .faulted_machine import FaultedPlant
from .faults import Fault, FaultSchedule
from .model import TranselevatorModel

MAX_PENDING = 200_000
"""Longest command queue (entries); beyond it new commands are refused (counted)."""

LIFT = 1
"""Index of the lift axis (z), the one a holding brake can hold."""

DEFAULT_VOLTAGE_LIMIT = (24.0, 24.0, 24.0)
"""V per axis: the actuators' default supply limit (a documented choice, docs/model.md)."""


class SimulationError(ValueError):
    """An impossible simulation setting or command (names it and the value)."""


class CommandOutcome(NamedTuple):
    """What became of one command: the step it applies at, and per-axis flags."""

    step: int
    late: bool
    """The requested step was already simulated: applied at the current step instead."""
    ignored: Tuple[bool, bool, bool]
    """Per axis: a non-finite value, ignored (the last valid command stays)."""
    clamped: Tuple[bool, bool, bool]
    """Per axis: the value exceeded the voltage limit and was clamped."""
    refused: bool = False
    """Nothing was queued: the queue was full, or the stamp was beyond the look-ahead."""
    beyond: bool = False
    """A stamped command for a step beyond the look-ahead (refused, counted)."""


class Timeout(NamedTuple):
    """A watchdog cut-off: axis index, the step it happened at, the voltage cut."""

    axis: int
    step: int
    voltage: float


def check_voltage_limit(limits: Sequence[float]) -> Tuple[float, float, float]:
    """Return the three per-axis limits (V, finite, >= 0) or raise :class:`SimulationError`."""
    values = tuple(float(v) for v in limits)
    if len(values) != 3 or not all(math.isfinite(v) and v >= 0.0 for v in values):
        raise SimulationError(f'voltage_limit must be 3 finite values >= 0 V, got {list(limits)}')
    return values


def clamp_voltages(voltages, limits) -> np.ndarray:
    """Clamp per-step voltages (n, 3) to +-limits (3,): the actuator supply limit."""
    limits = np.asarray(limits, dtype=float)
    return np.clip(np.asarray(voltages, dtype=float), -limits, limits)


class Simulation:
    """
    State, time and inputs of the simulated machine.

    :param model: the continuous model
    :param physics_rate: steps per simulated second (Hz)
    :param initial_position: m, x z y, at rest
    :param command_timeout: s of simulated time without a command before an axis falls to
        0 V (0 disables)
    :param voltage_limit: per-axis |U| limit (V); larger commands are clamped
    :param chunk: see :class:`DiscreteModel`
    """

    def __init__(self, model: TranselevatorModel, physics_rate: float,
                 initial_position=(0.0, 0.0, 0.0), command_timeout: float = 0.0,
                 voltage_limit: Sequence[float] = DEFAULT_VOLTAGE_LIMIT, chunk: int = 256):
        rate = float(physics_rate)
        if not math.isfinite(rate) or rate <= 0.0:
            raise SimulationError(f'physics_rate must be a positive finite rate, got {rate!r}')
        self.physics_rate = rate
        self.dt = 1.0 / rate
        self.chunk = int(chunk)
        self.discrete = DiscreteModel(model, self.dt, self.chunk)
        self.x = model.initial_state(initial_position)
        self.step = 0
        self.u = np.zeros(3)
        self.limits = check_voltage_limit(voltage_limit)
        self.timeout_steps = 0
        self.set_command_timeout(command_timeout)
        self.last_command_step: List[Optional[int]] = [None, None, None]
        self.timed_out = [False, False, False]
        self.cut_voltage = [0.0, 0.0, 0.0]
        self.late_commands = 0
        self.refused_commands = 0
        self.lookahead_steps = 0
        self.beyond_lookahead = 0
        self._queue: list = []  # heap of (step, arrival, values)
        self._arrivals = 0
        self._latest_immediate = 0
        self._applied: List[Tuple[int, Tuple[float, float, float]]] = [(0, (0.0, 0.0, 0.0))]
        self._timeouts: List[Timeout] = []
        self.plant: Optional[FaultedPlant] = None
        self.lift_brake = False

    # --- configuration -------------------------------------------------------------------
    @property
    def model(self) -> TranselevatorModel:
        """Return the continuous model the physics runs."""
        return self.discrete.model

    @property
    def time(self) -> float:
        """Return the simulated seconds of the current state."""
        return self.step * self.dt

    def set_command_timeout(self, timeout: float) -> None:
        """Set the watchdog timeout (s of simulated time; 0 disables)."""
        timeout = float(timeout)
        if not math.isfinite(timeout) or timeout < 0.0:
            raise SimulationError(f'command_timeout must be finite and >= 0 s, got {timeout!r}')
        self.timeout_steps = max(1, round(timeout * self.physics_rate)) if timeout > 0 else 0

    def set_lookahead(self, seconds: float) -> None:
        """
        Set how far ahead of the current step a stamped command may be (s; 0: no bound).

        A stamped command for a later step is refused and counted (:attr:`beyond_lookahead`):
        a stamp from another clock (the wall clock, 2038) cannot queue a command that would
        act in hours, nor move a lockstep horizon there.
        """
        seconds = float(seconds)
        if not math.isfinite(seconds) or seconds < 0.0:
            raise SimulationError(f'max_lookahead must be finite and >= 0 s, got {seconds!r}')
        self.lookahead_steps = max(1, round(seconds * self.physics_rate)) if seconds else 0

    def set_voltage_limit(self, limits: Sequence[float]) -> None:
        """Set the per-axis |U| limit (V) for commands received from now on."""
        self.limits = check_voltage_limit(limits)

    def set_model(self, model: TranselevatorModel) -> None:
        """
        Rebuild the discrete model for new parameters, keeping the state.

        An axis beyond a shortened travel is put on the new end stop at rest.
        """
        x = self.x.copy()
        for k in range(3):
            if x[3 * k] > model.upper_bounds[k]:
                x[3 * k], x[3 * k + 1] = model.upper_bounds[k], 0.0
        self.discrete = DiscreteModel(model, self.dt, self.chunk)
        self.x = self.discrete.check_state(x)
        if self.plant is not None:
            self.plant.set_model(model)

    # --- faults (docs/faults.md) ------------------------------------------------------------
    def set_faults(self, faults: Sequence[Fault]) -> None:
        """
        Run the machine under the fault schedule ``faults`` from now on (empty: healthy).

        Times are simulated seconds; a fault whose start is past is active from the current
        step (a jam holds the axis where it is now).
        """
        schedule = FaultSchedule(faults, self.physics_rate)
        self.plant = FaultedPlant(self.model, schedule, self.dt, self.chunk) if schedule \
            else None
        if self.plant is not None:
            self.x = self.plant.enter(self.step, self.x)

    def active_faults(self) -> List[Fault]:
        """Return the faults active at the current step."""
        return self.plant.active_faults() if self.plant is not None else []

    def _physics(self) -> DiscreteModel:
        return self.plant.discrete() if self.plant is not None else self.discrete

    def reset(self, initial_position) -> None:
        """Back to rest at ``initial_position``: inputs 0 V, queue and watchdog cleared."""
        self.x = self.model.initial_state(initial_position)
        self.last_command_step = [None, None, None]
        self.timed_out = [False, False, False]
        self.cut_voltage = [0.0, 0.0, 0.0]
        self._queue.clear()
        self._latest_immediate = self.step
        self.u = np.zeros(3)
        self._applied.append((self.step, (0.0, 0.0, 0.0)))
        if self.plant is not None:
            self.x = self.plant.restart(self.step, self.x)

    # --- commands --------------------------------------------------------------------------
    def command(self, voltages: Sequence[Optional[float]], step: int,
                immediate: bool = True) -> CommandOutcome:
        """
        Queue per-axis ``voltages`` (V; None leaves an axis as it is) from ``step`` on.

        :param immediate: a command that acts "now" (from a topic without a stamp): its step is
            also raised to the latest immediate one, so such commands apply in arrival order
            even when the wall-clock step estimate jitters.  A stamped command keeps its step.
        """
        values: List[Optional[float]] = [None, None, None]
        ignored = [False, False, False]
        clamped = [False, False, False]
        for k, value in enumerate(voltages):
            if value is None:
                continue
            value = float(value)
            if not math.isfinite(value):
                ignored[k] = True
                continue
            if abs(value) > self.limits[k]:
                clamped[k] = True
                value = math.copysign(self.limits[k], value)
            values[k] = value
        step = int(step)
        late = step < self.step
        if immediate:
            step = max(step, self._latest_immediate)
            self._latest_immediate = max(step, self.step)
        step = max(step, self.step)
        outcome = CommandOutcome(step, late and not immediate, tuple(ignored), tuple(clamped))
        if self.lookahead_steps and step > self.step + self.lookahead_steps:
            self.beyond_lookahead += 1
            return outcome._replace(refused=True, beyond=True)
        if all(v is None for v in values):
            return outcome
        if len(self._queue) >= MAX_PENDING:
            self.refused_commands += 1
            return outcome._replace(refused=True)
        if outcome.late:
            self.late_commands += 1
        self._arrivals += 1
        heapq.heappush(self._queue, (step, self._arrivals, values))
        return outcome

    def pending_count(self) -> int:
        """Return the number of queued commands."""
        return len(self._queue)

    def rebase(self, step: int) -> None:
        """Pull queued immediate commands and watchdog times later than ``step`` back to it."""
        self._queue = [(min(s, step), arrival, values) for s, arrival, values in self._queue]
        heapq.heapify(self._queue)
        self._latest_immediate = min(self._latest_immediate, step)
        self.last_command_step = [None if s is None else min(s, step)
                                  for s in self.last_command_step]

    def skip_to(self, step: int) -> None:
        """
        Move the clock on to ``step`` without running the physics; the state stays as it is.

        For a crane of a fleet resumed after a pause: the fleet's time went on, this crane's
        physics did not.  Queued commands due in the skipped steps apply at ``step`` (counted
        late), and so does the watchdog.
        """
        step = int(step)
        if step <= self.step:
            return
        self.late_commands += sum(1 for due, _, _ in self._queue if due < step)
        self.step = step
        self._latest_immediate = max(self._latest_immediate, step)
        self._apply_due()

    def next_command_step(self) -> Optional[int]:
        """Step of the earliest queued command, or None."""
        return self._queue[0][0] if self._queue else None

    # --- records ---------------------------------------------------------------------------
    def drain_applied(self) -> List[Tuple[int, Tuple[float, float, float]]]:
        """Return and forget the changes of the applied input since the last call."""
        changes, self._applied = self._applied, []
        return changes

    def drain_timeouts(self) -> List[Timeout]:
        """Return and forget the watchdog cut-offs since the last call."""
        timeouts, self._timeouts = self._timeouts, []
        return timeouts

    # --- stepping --------------------------------------------------------------------------
    def _apply_due(self) -> None:
        before = self.u.copy()
        while self._queue and self._queue[0][0] <= self.step:
            _, _, values = heapq.heappop(self._queue)
            for k, value in enumerate(values):
                if value is not None:
                    self.u[k] = value
                    self.last_command_step[k] = self.step
                    self.timed_out[k] = False
        if self.timeout_steps:
            for k, last in enumerate(self.last_command_step):
                if (last is not None and not self.timed_out[k]
                        and self.step >= last + self.timeout_steps):
                    self._timeouts.append(Timeout(k, self.step, float(self.u[k])))
                    self.cut_voltage[k] = float(self.u[k])
                    self.u[k] = 0.0
                    self.timed_out[k] = True
        if not np.array_equal(before, self.u):
            self._applied.append((self.step, tuple(float(v) for v in self.u)))

    def _next_event(self, target: int) -> int:
        boundary = target
        if self._queue:
            boundary = min(boundary, self._queue[0][0])
        if self.timeout_steps:
            for k, last in enumerate(self.last_command_step):
                if last is not None and not self.timed_out[k]:
                    boundary = min(boundary, last + self.timeout_steps)
        if self.plant is not None:
            fault_boundary = self.plant.next_boundary(self.step)
            if fault_boundary is not None:
                boundary = min(boundary, fault_boundary)
        return max(boundary, self.step + 1)

    def advance_to(self, target: int, keep: Sequence[int] = ()) -> np.ndarray:
        """
        Run the physics up to step ``target`` (no-op if already there).

        :param keep: sorted steps (at most ``target``) whose states are wanted; a step not
            after the current one gives the current state
        :return: the states at the ``keep`` steps, array (len(keep), 9)
        """
        kept = np.empty((len(keep), 9))
        j = 0
        while j < len(keep) and keep[j] <= self.step:
            kept[j] = self.x
            j += 1
        while self.step < target:
            self._apply_due()
            boundary = self._next_event(target)
            if self.plant is None:
                states = self.discrete.advance(self.x, self.u, boundary - self.step)
            else:
                self.x = self.plant.enter(self.step, self.x)
                states = self.plant.discrete().advance(
                    self.x, self.plant.effective_input(self.u), boundary - self.step)
            if self.lift_brake and self.timed_out[LIFT]:
                states = self._braked(states)
            while j < len(keep) and keep[j] <= boundary:
                kept[j] = states[keep[j] - self.step - 1]
                j += 1
            self.x = states[-1]
            self.step = boundary
            if self.plant is not None:
                self.x = self.plant.enter(self.step, self.x)
                for jj in range(j):   # a sample at an onset is the state after it
                    if keep[jj] == boundary:
                        kept[jj] = self.x
        self._apply_due()
        return kept

    # --- lift holding brake ---------------------------------------------------------------
    def set_lift_brake(self, on: bool) -> None:
        """Fit (or remove) the lift's holding brake: engaged after a watchdog cut-off."""
        self.lift_brake = bool(on)

    @property
    def brake_engaged(self) -> bool:
        """Whether the lift's brake holds it now."""
        return self.lift_brake and self.timed_out[LIFT]

    def _braked(self, states: np.ndarray) -> np.ndarray:
        """Return the states of a chunk with the lift held by its brake (from ``self.x`` on)."""
        axis = self.model.params.axes[LIFT]
        n = states.shape[0]
        decay = np.exp(-axis.resistance / axis.inductance * self.dt * np.arange(1, n + 1))
        states = np.array(states)
        states[:, 3 * LIFT] = self.x[3 * LIFT]
        states[:, 3 * LIFT + 1] = 0.0
        states[:, 3 * LIFT + 2] = self.x[3 * LIFT + 2] * decay
        return states

    def modes(self):
        """Per-axis mode of the current state (FREE, HELD_LOWER, HELD_UPPER)."""
        return self._physics().modes(self.x)

    def settled(self, axis: int) -> bool:
        """Whether ``axis`` is at rest and stays at rest under the input applied now."""
        if self.plant is not None:
            return self._physics().settled(self.x, self.plant.effective_input(self.u), axis)
        return self.discrete.settled(self.x, self.u, axis)


def step_of_time(seconds: float, physics_rate: float, tolerance: float = 1e-6) -> int:
    """First physics step at or after ``seconds`` (a time within ``tolerance`` steps counts)."""
    return int(math.ceil(seconds * physics_rate - tolerance))
