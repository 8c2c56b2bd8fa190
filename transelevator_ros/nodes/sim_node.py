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
sim_node: the transelevator on the ROS graph, voltages in, potentiometer voltages out.

The physics is :class:`transelevator_ros.model.DiscreteModel` (exact zero-order hold with end
stops), advanced in fixed steps of ``1/physics_rate``.  :class:`SimulationCore` (no rclpy) holds
the state, the time-stamped command queue and the per-axis watchdog; the node paces it
against the wall clock and translates messages.

Timing: the node keeps an anchor (wall time, step).  The step due at wall time ``t`` is
``anchor_step + floor((t - anchor_wall) * real_time_factor * physics_rate)``, computed from
the clock on every timer tick rather than by counting ticks, so late ticks are caught up and
the simulated time cannot drift.  A command acts on the physics step in progress when it
arrives (in simulated time), whatever the timer phase: the physics is run lazily up to each
publish sample, splitting the run at every command and watchdog event.  When the backlog
exceeds ``max_lag`` seconds of simulated time, the excess is dropped (simulated time slips
behind the wall clock), with a throttled warning and a counter in ``/diagnostics``.
"""

import argparse
import array
from collections import deque
import math
import sys
import time
from typing import Dict, List, Optional, Sequence

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from .qos import command_qos, output_qos
from ..core.discrete import DiscreteModel
from ..core.model import (FREE, HELD_LOWER, HELD_UPPER, ModelError, OUTPUT_MAPS,
                          TranselevatorModel)
from ..core.params import (AXES, flat_parameter_names, flat_parameter_spec, ParameterError,
                           TranselevatorParams)
from ..core.settings import RCL_PARAMETERS, SIM_NODE_NAME, SIM_SETTINGS

EXECUTORS = ('events', 'single')
"""Executors ``main`` can spin: ``events`` (rclpy.experimental.EventsExecutor) or ``single``."""

DEFAULT_EXECUTOR = 'single'
"""
Chosen on measurements (README.md, section sim_node): the EventsExecutor costs half the CPU,
but its FIFO event queue falls seconds behind under a command flood; the
SingleThreadedExecutor keeps the publish rate.
"""

MAX_TIMER_RATE = 1000.0
"""Hz: the pacing timer never runs faster; several samples are published per tick beyond."""

FAST_TICK_BUDGET = 0.02
"""s of wall time one fast-mode tick may compute before it yields to the executor."""

FAST_BATCH = 25
"""Fast mode: samples computed by one run of the physics (one matrix product) and published."""

FAST_BATCH_STEPS = 1_000_000
"""Fast mode: horizon in steps of one batch (the batch size limits it first)."""

FAST_TICK_PERIOD = 0.0005
"""s: period of the fast-mode timer (the executor serves commands and services between)."""

STEP_TOLERANCE = 1e-6
"""Fraction of a physics step by which a tick may come early and still count the step due."""

WARN_THROTTLE = 1.0
"""s between repeats of the same kind of warning."""

READ_ONLY_SETTINGS = ('physics_rate', 'seed', 'publish_clock', 'diagnostics_rate')
"""Settings fixed at start (the step grid, the noise stream, the publishers and timers)."""

RCLError = rclpy_implementation.RCLError
"""rcl's error type (a malformed --params-file is reported as one)."""

CONSTRAINTS = {
    'output_map': "one of 'sensor', 'printed'",
    'initial_position': '3 values (x z y), each in [0, travel] m',
    'voltage_limit': '3 values (x z y), each in [0, 1000] V',
    'joint_names': '3 distinct non-empty names (x z y)',
    'publish_rate': 'at most physics_rate',
}
"""additional_constraints of the settings whose rules a range cannot express."""

MODE_NAMES = {FREE: 'free', HELD_LOWER: 'held at lower bound', HELD_UPPER: 'held at upper bound'}


class StartupError(Exception):
    """The node cannot start with its parameters (one line saying which and why)."""


class SimulationCore:
    """
    State, time and inputs of the simulated machine, without rclpy.

    Time is counted in whole physics steps.  A command is queued with the step from which it
    applies; :meth:`advance_to` runs the physics up to a step, splitting the run at every
    queued command and watchdog expiry, each piece one call of :meth:`DiscreteModel.advance`.

    :param model: the continuous model
    :param physics_rate: steps per simulated second (Hz)
    :param initial_position: m, x z y, at rest
    :param command_timeout: s of simulated time without a valid command before an axis
        falls to 0 V (0 disables)
    :param chunk: see :class:`DiscreteModel`
    """

    def __init__(self, model: TranselevatorModel, physics_rate: float, initial_position,
                 command_timeout: float = 0.0, chunk: int = 64):
        self.physics_rate = float(physics_rate)
        self.dt = 1.0 / self.physics_rate
        self.chunk = int(chunk)
        self.discrete = DiscreteModel(model, self.dt, self.chunk)
        self.x = model.initial_state(initial_position)
        self.step = 0
        self.u = np.zeros(3)
        self.timeout_steps = 0
        self.set_command_timeout(command_timeout)
        self.last_command_step: List[Optional[int]] = [None, None, None]
        self.timed_out = [False, False, False]
        self._pending: deque = deque()
        self._latest_scheduled = 0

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
        self.timeout_steps = max(1, round(timeout * self.physics_rate)) if timeout > 0 else 0

    def set_model(self, model: TranselevatorModel) -> None:
        """
        Rebuild the discrete model for new parameters, keeping the state.

        An axis beyond a shortened travel (it moved there since the change was validated)
        is put on the new end stop at rest.
        """
        x = self.x.copy()
        for k in range(3):
            if x[3 * k] > model.upper_bounds[k]:
                x[3 * k], x[3 * k + 1] = model.upper_bounds[k], 0.0
        self.discrete = DiscreteModel(model, self.dt, self.chunk)
        self.x = self.discrete.check_state(x)

    def reset(self, initial_position) -> None:
        """Back to rest at ``initial_position``, inputs and queued commands cleared."""
        self.x = self.model.initial_state(initial_position)
        self.u = np.zeros(3)
        self.last_command_step = [None, None, None]
        self.timed_out = [False, False, False]
        self._pending.clear()

    def command(self, axis: int, value: float, step: int) -> int:
        """
        Queue ``value`` (V) for ``axis`` from ``step`` on; return the step used.

        The step is raised to the current one and to the latest already queued (commands
        apply in arrival order); commands for one step coalesce, so the queue holds at most
        one entry per step.
        """
        step = max(int(step), self.step, self._latest_scheduled)
        self._latest_scheduled = step
        if self._pending and self._pending[-1][0] == step:
            self._pending[-1][1][axis] = value
        else:
            values = [None, None, None]
            values[axis] = value
            self._pending.append((step, values))
        return step

    def pending_count(self) -> int:
        """Return the number of queued command entries (at most one per future step)."""
        return len(self._pending)

    def rebase(self, step: int) -> None:
        """Pull queued commands and watchdog times later than ``step`` back to it."""
        if self._pending and self._pending[-1][0] > step:
            merged = [None, None, None]
            kept = deque()
            for entry_step, values in self._pending:
                if entry_step <= step:
                    kept.append((entry_step, values))
                else:
                    merged = [v if v is not None else m for v, m in zip(values, merged)]
            kept.append((step, merged))
            self._pending = kept
        self._latest_scheduled = min(self._latest_scheduled, step)
        self.last_command_step = [None if s is None else min(s, step)
                                  for s in self.last_command_step]

    def _apply_due(self) -> None:
        while self._pending and self._pending[0][0] <= self.step:
            entry_step, values = self._pending.popleft()
            for k, value in enumerate(values):
                if value is not None:
                    self.u[k] = value
                    self.last_command_step[k] = entry_step
                    self.timed_out[k] = False
        if self.timeout_steps:
            for k, last in enumerate(self.last_command_step):
                if (last is not None and not self.timed_out[k]
                        and self.step >= last + self.timeout_steps):
                    self.u[k] = 0.0
                    self.timed_out[k] = True

    def _next_event(self, target: int) -> int:
        boundary = target
        if self._pending:
            boundary = min(boundary, self._pending[0][0])
        if self.timeout_steps:
            for k, last in enumerate(self.last_command_step):
                if last is not None and not self.timed_out[k]:
                    boundary = min(boundary, last + self.timeout_steps)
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
            states = self.discrete.advance(self.x, self.u, boundary - self.step)
            while j < len(keep) and keep[j] <= boundary:
                kept[j] = states[keep[j] - self.step - 1]
                j += 1
            self.x = states[-1]
            self.step = boundary
        self._apply_due()
        return kept

    def modes(self):
        """Per-axis mode of the current state (FREE, HELD_LOWER, HELD_UPPER)."""
        return self.discrete.modes(self.x)


def _describe(description: str, unit: str, read_only: bool = False, lower=None, upper=None,
              integer: bool = False) -> ParameterDescriptor:
    text = f'{description} [{unit}]' if unit else description
    descriptor = ParameterDescriptor(description=text, read_only=read_only)
    if lower is not None and upper is not None:
        if integer:
            descriptor.integer_range = [IntegerRange(from_value=int(lower), to_value=int(upper),
                                                     step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(lower), to_value=float(upper), step=0.0)]
    return descriptor


def _clock_qos() -> QoSProfile:
    """Return the /clock QoS: reliable, depth 1 (matches rclpy's best-effort time source)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _time_msg(nanoseconds: int) -> TimeMsg:
    sec, nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


class TranselevatorSimulator(Node):
    """
    The transelevator as a ROS 2 node (name ``transelevator_sim``, all names relative).

    Subscribes ``{x,z,y}/voltage_cmd`` (std_msgs/Float64, V); publishes
    ``{x,z,y}/pot_voltage`` (std_msgs/Float64, V), ``joint_states`` (sensor_msgs/JointState),
    ``/diagnostics`` and, with ``publish_clock``, ``/clock``; serves ``reset``
    (std_srvs/Trigger) and ``pause`` (std_srvs/SetBool).  README.md (section sim_node) has
    the details.

    :raises StartupError: impossible parameters (the node is destroyed before raising)
    """

    def __init__(self, **kwargs):
        super().__init__(SIM_NODE_NAME, **kwargs)
        try:
            self._start()
        except StartupError:
            self.destroy_node()
            raise

    # --- parameters -------------------------------------------------------------------------
    def _declare_all(self) -> None:
        overrides = getattr(self, '_parameter_overrides', {})
        declarations = []
        physical = TranselevatorParams().to_flat()
        for name in flat_parameter_names():
            spec = flat_parameter_spec(name)
            declarations.append((name, physical[name], _describe(
                f'{spec.symbol}: {spec.description}', spec.unit, lower=spec.lower,
                upper=spec.upper)))
        for name, setting in SIM_SETTINGS.items():
            integer = isinstance(setting.default, int) and not isinstance(setting.default, bool)
            scalar = isinstance(setting.default, (int, float))
            descriptor = _describe(setting.description, setting.unit, name in READ_ONLY_SETTINGS,
                                   setting.lower if scalar else None,
                                   setting.upper if scalar else None, integer)
            descriptor.additional_constraints = CONSTRAINTS.get(name, '')
            declarations.append((name, setting.default, descriptor))
        for name, default, descriptor in declarations:
            value, ignore = default, False
            if name in overrides:
                given = overrides[name].value
                value, ignore = _coerce_override(name, default, given), True
            try:
                self.declare_parameter(name, value, descriptor, ignore_override=ignore)
            except ParameterException as exc:
                raise StartupError(f'parameter {name}: {exc}') from None
        declared = set(self._parameters)
        unknown = sorted(name for name in overrides
                         if name not in declared and name not in RCL_PARAMETERS
                         and not name.startswith('qos_overrides.'))
        if unknown:
            raise StartupError(f'unknown parameter(s) {", ".join(unknown)}; known: physical '
                               f'{", ".join(flat_parameter_names())} and settings '
                               f'{", ".join(SIM_SETTINGS)}')

    def _values(self) -> Dict[str, object]:
        names = list(flat_parameter_names()) + list(SIM_SETTINGS)
        return {name: self.get_parameter(name).value for name in names}

    def _validate(self, values: Dict[str, object]) -> Dict[str, object]:
        """
        Check a complete set of parameter values; return what the node is built from.

        :raises ParameterError: the first impossible value, with the reason
        """
        physical = {name: values[name] for name in flat_parameter_names()}
        params = TranselevatorParams.from_flat(physical)
        if values['output_map'] not in OUTPUT_MAPS:
            raise ParameterError(f'output_map must be one of {OUTPUT_MAPS}, '
                                 f'got {values["output_map"]!r}')
        model = TranselevatorModel(params, values['output_map'])
        position = list(values['initial_position'])
        if len(position) != 3:
            raise ParameterError(f'initial_position must have 3 values (x z y), got {position}')
        try:
            model.initial_state(position)
        except ModelError as exc:
            raise ParameterError(f'initial_position: {exc}') from None
        for name in ('physics_rate', 'publish_rate', 'command_timeout', 'sensor_noise_std',
                     'real_time_factor', 'diagnostics_rate', 'max_lag'):
            value = values[name]
            setting = SIM_SETTINGS[name]
            if not math.isfinite(value) or not setting.lower <= value <= setting.upper:
                raise ParameterError(f'{name} = {value!r} {setting.unit} is outside '
                                     f'[{setting.lower}, {setting.upper}]')
        if values['publish_rate'] > values['physics_rate']:
            raise ParameterError(f'publish_rate = {values["publish_rate"]!r} Hz exceeds '
                                 f'physics_rate = {values["physics_rate"]!r} Hz')
        limits = list(values['voltage_limit'])
        low, high = SIM_SETTINGS['voltage_limit'].lower, SIM_SETTINGS['voltage_limit'].upper
        if len(limits) != 3 or not all(math.isfinite(v) and low <= v <= high for v in limits):
            raise ParameterError(f'voltage_limit must be 3 values in [{low}, {high}] V, '
                                 f'got {limits}')
        names = list(values['joint_names'])
        if len(names) != 3 or not all(names) or len(set(names)) != 3:
            raise ParameterError(f'joint_names must be 3 distinct non-empty names, got {names}')
        return {'model': model, 'position': position, 'limits': limits, 'names': names}

    def _on_set(self, parameters: List[Parameter]) -> SetParametersResult:
        values = self._values()
        for parameter in parameters:
            if parameter.name in values:
                values[parameter.name] = parameter.value
        try:
            built = self._validate(values)
            if any(p.name in self._physical_names or p.name == 'output_map'
                   for p in parameters):
                upper = built['model'].upper_bounds
                q = self.core.x[0::3]
                if np.any(q > upper):
                    k = int(np.argmax(q > upper))
                    raise ParameterError(
                        f'axis {AXES[k]} is at {float(q[k])!r} m, beyond the new travel '
                        f'{float(upper[k])!r} m')
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_post_set(self, parameters: List[Parameter]) -> None:
        names = {p.name for p in parameters}
        values = self._values()
        built = self._validate(values)
        if names & (self._physical_names | {'output_map'}):
            self._catch_up_now()
            self.core.set_model(built['model'])
            self._refresh_model_constants()
            self.get_logger().info('physical parameters changed: discrete model rebuilt, '
                                   'state kept')
        self._initial_position = built['position']
        self._limits = built['limits']
        self._joint_state.name = built['names']
        self._noise_std = float(values['sensor_noise_std'])
        self._adc_bits = int(values['adc_bits'])
        self._max_lag_steps = max(1, round(values['max_lag'] * self._physics_rate))
        if 'command_timeout' in names:
            self.core.set_command_timeout(float(values['command_timeout']))
        if names & {'publish_rate', 'real_time_factor'}:
            self._catch_up_now()
            self._publish_rate = float(values['publish_rate'])
            self._factor = float(values['real_time_factor'])
            self._restart_schedule(regrid='publish_rate' in names)

    # --- start ------------------------------------------------------------------------------
    def _start(self) -> None:
        self._declare_all()
        values = self._values()
        try:
            built = self._validate(values)
        except ParameterError as exc:
            raise StartupError(str(exc)) from None
        self._physical_names = set(flat_parameter_names())
        self._physics_rate = float(values['physics_rate'])
        self._publish_rate = float(values['publish_rate'])
        self._factor = float(values['real_time_factor'])
        self._initial_position = built['position']
        self._limits = built['limits']
        self._noise_std = float(values['sensor_noise_std'])
        self._adc_bits = int(values['adc_bits'])
        self._seed = int(values['seed'])
        self._rng = np.random.default_rng(self._seed)
        self._max_lag_steps = max(1, round(values['max_lag'] * self._physics_rate))
        self._publish_clock = bool(values['publish_clock'])
        steps_per_publish = self._physics_rate / self._publish_rate
        chunk = int(min(1024, max(16, math.ceil(steps_per_publish))))
        self.core = SimulationCore(built['model'], self._physics_rate, built['position'],
                                   float(values['command_timeout']), chunk)
        self._refresh_model_constants()

        # counters for /diagnostics
        self._paused = False
        self._invalid = [0, 0, 0]
        self._clamped = [0, 0, 0]
        self._received = [0, 0, 0]
        self._last_clamped = [False, False, False]
        self._last_invalid = [False, False, False]
        self._samples = 0
        self._slips = 0
        self._slipped_steps = 0
        self._late_ticks = 0
        self._start_wall = time.monotonic()

        # outputs
        out_qos = output_qos()
        self._pot_publishers = [self.create_publisher(Float64, f'{axis}/pot_voltage', out_qos)
                                for axis in AXES]
        self._joint_publisher = self.create_publisher(JointState, 'joint_states', out_qos)
        self._clock_publisher = (self.create_publisher(ClockMsg, '/clock', _clock_qos())
                                 if self._publish_clock else None)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._pot_messages = [Float64() for _ in AXES]
        self._joint_state = JointState()
        self._joint_state.name = built['names']
        self._clock_message = ClockMsg()

        # inputs and services
        self._command_subscriptions = [
            self.create_subscription(Float64, f'{axis}/voltage_cmd',
                                     lambda msg, k=k: self._on_command(k, msg), command_qos())
            for k, axis in enumerate(AXES)]
        self._reset_service = self.create_service(Trigger, 'reset', self._on_reset)
        self._pause_service = self.create_service(SetBool, 'pause', self._on_pause)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._tick_timer = None
        self._publish_base = 0
        self._publish_index = 0
        self._publish_ratio = self._physics_rate / self._publish_rate
        self._restart_schedule()
        self._diagnostics_timer = self.create_timer(
            1.0 / float(values['diagnostics_rate']), self._publish_diagnostics,
            clock=self._steady)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._on_post_set)
        mode = ('as fast as possible' if self._factor == 0.0
                else f'{self._factor:g} x real time')
        self.get_logger().info(
            f'simulating at {self._physics_rate:g} Hz physics, publishing at '
            f'{self._publish_rate:g} Hz of simulated time, {mode}'
            f'{", publishing /clock" if self._publish_clock else ""}')

    def _refresh_model_constants(self) -> None:
        model = self.core.model
        self._c_diag = np.array([model.C[k, 3 * k] for k in range(3)])
        self._vomax = np.array([ax.pot_max_voltage for ax in model.params.axes])
        self._km = np.array([ax.torque_constant for ax in model.params.axes])

    # --- timing -----------------------------------------------------------------------------
    def _restart_schedule(self, regrid: bool = False) -> None:
        """
        Anchor the pacing at (now, current step) and (re)create the tick timer.

        :param regrid: start a new publish grid one (new) period after the current step
        """
        if regrid:
            self._publish_base = self.core.step
            self._publish_index = 1
            self._publish_ratio = self._physics_rate / self._publish_rate
        if self._tick_timer is not None:
            self.destroy_timer(self._tick_timer)
        self._anchor_step = self.core.step
        self._anchor_ros = self.get_clock().now().nanoseconds
        self._anchor_wall = time.monotonic()
        if self._factor == 0.0:
            period = FAST_TICK_PERIOD
            callback = self._fast_tick
        else:
            period = 1.0 / min(self._publish_rate * self._factor, MAX_TIMER_RATE)
            callback = self._paced_tick
        self._steps_per_wall_second = self._factor * self._physics_rate
        self._tick_timer = self.create_timer(period, callback, clock=self._steady)

    def _due_step(self, wall: float) -> int:
        """Step due at monotonic time ``wall`` (paced modes; the current step otherwise)."""
        if self._factor == 0.0 or self._paused:
            return self.core.step
        elapsed = (wall - self._anchor_wall) * self._steps_per_wall_second
        return self._anchor_step + math.floor(elapsed + STEP_TOLERANCE)

    def _next_publish_step(self) -> int:
        return self._publish_base + round(self._publish_index * self._publish_ratio)

    def _catch_up_now(self) -> None:
        """Publish what is due and run the physics up to now (before a change of regime)."""
        if self._factor > 0.0 and not self._paused:
            target = self._due_step(time.monotonic())
            self._publish_until(target)
            self.core.advance_to(target)

    def _publish_until(self, target: int, limit: int = 0) -> None:
        """Publish every sample due up to step ``target`` (at most ``limit`` if > 0)."""
        steps = []
        while not limit or len(steps) < limit:
            step = self._publish_base + round((self._publish_index + len(steps))
                                              * self._publish_ratio)
            if step > target:
                break
            steps.append(step)
        if steps:
            states = self.core.advance_to(steps[-1], steps)
            self._publish_samples(steps, states)
            self._publish_index += len(steps)

    def _paced_tick(self) -> None:
        if self._paused or not self.context.ok():
            return
        now = time.monotonic()
        target = self._due_step(now)
        backlog = target - self.core.step
        if backlog > self._max_lag_steps:
            dropped = backlog - self._max_lag_steps
            self._slips += 1
            self._slipped_steps += dropped
            reached = self.core.step + self._max_lag_steps
            self._publish_until(reached)
            self.core.advance_to(reached)
            self.core.rebase(reached)
            # re-anchor so that the step reached is due now: simulated time slips
            self._anchor_step = reached
            self._anchor_wall = now
            self._anchor_ros = self.get_clock().now().nanoseconds
            self.get_logger().warning(
                f'cannot keep up: dropped {dropped / self._physics_rate:.3f} s of simulated '
                f'time (total {self._slipped_steps / self._physics_rate:.3f} s in '
                f'{self._slips} slips)', throttle_duration_sec=WARN_THROTTLE)
            return
        if self._next_publish_step() + self._publish_ratio < target:
            self._late_ticks += 1
        self._publish_until(target)

    def _fast_tick(self) -> None:
        if self._paused:
            return
        deadline = time.monotonic() + FAST_TICK_BUDGET
        while time.monotonic() < deadline and self.context.ok():
            self._publish_until(self._next_publish_step() + FAST_BATCH_STEPS, FAST_BATCH)

    def _stamp_ns(self, step: int) -> int:
        if self._publish_clock:
            return round(step * 1e9 / self._physics_rate)
        if self._factor == 0.0:
            return self.get_clock().now().nanoseconds
        return self._anchor_ros + round(
            (step - self._anchor_step) * 1e9 / (self._physics_rate * self._factor))

    # --- outputs ----------------------------------------------------------------------------
    def _publish_samples(self, steps: Sequence[int], states: np.ndarray) -> None:
        """Publish the samples ``states`` (n, 9) of ``steps``: /clock, pot voltages, joints."""
        q = states[:, 0::3]
        volts = q * self._c_diag
        if self._noise_std > 0.0:
            volts = volts + self._rng.normal(0.0, self._noise_std, volts.shape)
        if self._adc_bits > 0:
            levels = float(2 ** self._adc_bits - 1)
            volts = np.round(np.clip(volts / self._vomax, 0.0, 1.0) * levels) / levels * \
                self._vomax
        rows = zip(steps, volts.tolist(), q.tolist(), states[:, 1::3].tolist(),
                   (states[:, 2::3] * self._km).tolist())
        joint = self._joint_state
        pots = list(zip(self._pot_messages, self._pot_publishers))
        for step, pot, position, velocity, effort in rows:
            stamp = _time_msg(self._stamp_ns(step))
            if self._clock_publisher is not None:
                self._clock_message.clock = stamp
                self._clock_publisher.publish(self._clock_message)
            for (message, publisher), value in zip(pots, pot):
                message.data = value
                publisher.publish(message)
            joint.header.stamp = stamp
            joint.position = array.array('d', position)
            joint.velocity = array.array('d', velocity)
            joint.effort = array.array('d', effort)
            self._joint_publisher.publish(joint)
        self._samples += len(steps)

    # --- inputs -----------------------------------------------------------------------------
    def _on_command(self, axis: int, message: Float64) -> None:
        value = message.data
        self._received[axis] += 1
        if not math.isfinite(value):
            self._invalid[axis] += 1
            self._last_invalid[axis] = True
            self.get_logger().warning(
                f'{AXES[axis]}/voltage_cmd: ignored a non-finite command ({value!r}); the last '
                f'valid one stays ({self._invalid[axis]} ignored on this axis)',
                throttle_duration_sec=WARN_THROTTLE)
            return
        self._last_invalid[axis] = False
        limit = self._limits[axis]
        clamped = abs(value) > limit
        self._last_clamped[axis] = clamped
        if clamped:
            self._clamped[axis] += 1
            self.get_logger().warning(
                f'{AXES[axis]}/voltage_cmd: {value!r} V clamped to +-{limit!r} V '
                f'({self._clamped[axis]} clamped on this axis)',
                throttle_duration_sec=WARN_THROTTLE)
            value = math.copysign(limit, value)
        # acts on the physics step in progress when it arrives (ZOH on the 1/physics_rate grid)
        step = self._due_step(time.monotonic())
        if self._factor > 0.0 and not self._paused and step == self._next_publish_step():
            step -= 1  # that sample is due but not out yet: the command joins it
        self.core.command(axis, float(value), step)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        del request
        self._catch_up_now()
        self.core.reset(self._initial_position)
        self._rng = np.random.default_rng(self._seed)
        self._last_clamped = [False, False, False]
        self._last_invalid = [False, False, False]
        response.success = True
        response.message = (f'reset to rest at {self._initial_position} m, commands zeroed, '
                            f'at simulated time {self.core.time:.6f} s')
        self.get_logger().info(response.message)
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response):
        if request.data and not self._paused:
            self._catch_up_now()
            self._paused = True
            response.message = f'paused at simulated time {self.core.time:.6f} s'
        elif not request.data and self._paused:
            self._paused = False
            self._restart_schedule()
            response.message = f'resumed at simulated time {self.core.time:.6f} s'
        else:
            response.message = 'already ' + ('paused' if self._paused else 'running')
        response.success = True
        self.get_logger().info(response.message)
        return response

    # --- diagnostics ------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        name = self.get_fully_qualified_name()
        array_msg = DiagnosticArray()
        array_msg.header.stamp = self.get_clock().now().to_msg()
        modes = self.core.modes()
        currents = self.core.x[2::3]
        any_warn = False
        for k, axis in enumerate(AXES):
            status = DiagnosticStatus(name=f'{name}: axis {axis}', hardware_id=name)
            problems = []
            if self.core.timed_out[k]:
                problems.append('command timed out')
            if self._last_clamped[k]:
                problems.append('command clamped')
            if self._last_invalid[k]:
                problems.append('last command not finite (ignored)')
            status.level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
            any_warn = any_warn or bool(problems)
            status.message = ', '.join(problems) if problems else MODE_NAMES[modes[k]]
            values = {
                'current [A]': f'{float(currents[k]):.6g}',
                'input voltage [V]': f'{float(self.core.u[k]):.6g}',
                'position [m]': f'{float(self.core.x[3 * k]):.9g}',
                'mode': MODE_NAMES[modes[k]],
                'held at bound': str(modes[k] != FREE).lower(),
                'clamped': str(self._last_clamped[k]).lower(),
                'timed out': str(self.core.timed_out[k]).lower(),
                'commands received': str(self._received[k]),
                'commands clamped': str(self._clamped[k]),
                'commands ignored (non-finite)': str(self._invalid[k]),
            }
            status.values = [KeyValue(key=key, value=value) for key, value in values.items()]
            array_msg.status.append(status)
        overall = DiagnosticStatus(name=f'{name}: simulation', hardware_id=name)
        wall = time.monotonic()
        behind = (self._due_step(wall) - self.core.step) / self._physics_rate
        problems = []
        if self._slips:
            problems.append(f'fell behind {self._slips} times '
                            f'({self._slipped_steps / self._physics_rate:.3f} s dropped)')
        overall.level = DiagnosticStatus.WARN if (problems or any_warn) else DiagnosticStatus.OK
        overall.message = '; '.join(problems) if problems else (
            'paused' if self._paused else 'running')
        overall.values = [KeyValue(key=key, value=value) for key, value in {
            'simulated time [s]': f'{self.core.time:.6f}',
            'wall time since start [s]': f'{wall - self._start_wall:.3f}',
            'paused': str(self._paused).lower(),
            'real_time_factor': f'{self._factor:g}',
            'samples published': str(self._samples),
            'slips (backlog dropped)': str(self._slips),
            'simulated time dropped [s]': f'{self._slipped_steps / self._physics_rate:.6f}',
            'late ticks (caught up)': str(self._late_ticks),
            'backlog [s]': f'{behind:.6f}',
            'queued commands': str(self.core.pending_count()),
        }.items()]
        array_msg.status.append(overall)
        self._diagnostics_publisher.publish(array_msg)


def _kind(value) -> str:
    if isinstance(value, bool):
        return 'boolean'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, (list, tuple)) or hasattr(value, 'typecode'):
        kinds = {_kind(v) for v in value}
        return f'{kinds.pop()} array' if len(kinds) == 1 else 'array'
    return type(value).__name__


def _coerce_override(name: str, default, given):
    """
    Return the override ``given`` for a parameter declared with ``default``, type-checked.

    An integer (array) is accepted for a double (array) and converted: a params file may say
    ``mass: 3``.  Any other type mismatch raises :class:`StartupError`.
    """
    expected, got = _kind(default), _kind(given)
    if expected == got:
        return list(given) if isinstance(default, list) else given
    if expected == 'double' and got == 'integer':
        return float(given)
    if expected == 'double array' and got in ('integer array', 'array') and all(
            _kind(v) in ('integer', 'double') for v in given):
        return [float(v) for v in given]
    raise StartupError(f'parameter {name} must be a {expected}, got {got} {given!r}')


def spin(node: Node, executor) -> None:
    """
    Spin ``executor`` with ``node`` until its context shuts down (SIGINT, SIGTERM).

    A loop of ``spin_once`` rather than ``executor.spin()``: the Jazzy EventsExecutor's
    ``spin()`` does not return when the context is shut down by a signal.  An error raised
    by a callback racing the shutdown (a publish on the invalidated context) ends the loop
    quietly; any other error propagates.
    """
    executor.add_node(node)
    context = node.context
    while context.ok():
        try:
            executor.spin_once(timeout_sec=0.25)
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception:
            if context.ok():
                raise
            return


def make_executor(kind: str, context=None):
    """Return an executor of ``kind`` (:data:`EXECUTORS`) on ``context``."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def _parse_arguments(args: Optional[Sequence[str]]):
    parser = argparse.ArgumentParser(
        prog='sim_node', description='Transelevator simulator node (Rubio et al. 2014). '
        'Parameters: --ros-args -p name:=value or --params-file FILE.yaml.')
    parser.add_argument('--executor', choices=EXECUTORS, default=DEFAULT_EXECUTOR,
                        help=f'rclpy executor (default {DEFAULT_EXECUTOR})')
    non_ros = rclpy.utilities.remove_ros_args(list(sys.argv if args is None else args))
    return parser.parse_args(non_ros[1:])


def main(args=None) -> int:
    """Run sim_node until SIGINT/SIGTERM (status 0); status 1 if it cannot start."""
    logger = rclpy.logging.get_logger(SIM_NODE_NAME)
    try:
        options = _parse_arguments(args)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.ALL)
    except RCLError as exc:  # rcl reports a malformed --params-file here
        detail = ' '.join(str(exc).split())
        print(f'[FATAL] [{SIM_NODE_NAME}]: cannot start: {detail}', file=sys.stderr)
        return 1
    node = None
    status = 0
    try:
        node = TranselevatorSimulator()
        spin(node, make_executor(options.executor))
    except StartupError as exc:
        logger.fatal(f'cannot start: {exc}')
        status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
