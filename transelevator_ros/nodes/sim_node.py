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

A thin adapter: the machine is :class:`transelevator_ros.core.simulation.Simulation` (exact
zero-order hold with end stops, command queue, watchdog, clamping) read by a
:class:`~transelevator_ros.core.sensor.PotSensor`; this node paces it, turns messages into
commands and samples into messages.  Three ways to run (docs/sim_node.md):

- paced (``real_time_factor > 0``): the step due follows the wall clock
  (:class:`~transelevator_ros.core.pacing.Pacer`); an unstamped command acts from the physics
  step in progress when it arrives; beyond ``max_lag`` of backlog simulated time slips;
- fast (``real_time_factor = 0``): as fast as the machine can, in batches of samples;
- lockstep (``lockstep: true``): only as far as commands allow (a horizon): a
  ``voltage_cmd`` message is the command for the latest sample and allows one more publish
  period; a ``voltage_cmd_stamped`` message allows up to its stamp.  So a controller
  answering each sample takes turns with the crane, and a driver sending a schedule a window
  ahead of the samples it has received keeps the crane at most that window ahead of it,
  whatever the load.
"""

import sys
import time
from typing import List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from .parameter_check import applying_files
from .qos import command_qos, schedule_qos
from .sim_diagnostics import CommandCounters, crane_status, report_timeouts
from .sim_faults import SimFaults
from .sim_guards import refuse_a_twin, sized_callback, warn_beyond_lookahead
from .sim_outputs import SampleOutputs, vector_values
from .sim_parameters import (Built, current_values, declare_all, help_text,
                             integers_as_doubles, LIFT_BRAKE, StartupError, validate)
from .sim_visuals import SimVisuals
from .spinning import EXECUTORS, run
from ..core.kernel_loader import on_kernel_note, wait_for_kernel
from ..core.pacing import CommandWait, Pacer, PublishGrid
from ..core.params import AXES, flat_parameter_names, ParameterError, TranselevatorParams
from ..core.sensor import PotSensor
from ..core.settings import SIM_NODE_NAME
from ..core.simulation import CommandOutcome, Simulation, step_of_time

MAX_TIMER_RATE = 1000.0
"""Hz: the pacing timer never runs faster; several samples are published per tick beyond."""

TICK_BUDGET = 0.02
"""s of wall time one fast-mode or lockstep tick may compute before it yields."""

BATCH = 100
"""Fast mode and lockstep: samples computed by one run of the physics and published (100:
measured here 1.7-2x the speed of 25 without listeners; 1 s of simulated time at 100 Hz)."""

FAST_TICK_PERIOD = 0.0005
"""s: period of the fast-mode timer (the executor serves commands and services between)."""

WARN_THROTTLE = 1.0
"""s between repeats of the same kind of warning."""

MODEL_SETTINGS = frozenset(flat_parameter_names()) | {'output_map'}


class TranselevatorSimulator(Node):
    """
    The transelevator as a ROS 2 node (name ``transelevator_sim``, all names relative).

    Interface in docs/sim_node.md.  :raises StartupError: impossible parameters (the node is
    destroyed before raising)
    """

    def __init__(self, **kwargs):
        kwargs.setdefault('automatically_declare_parameters_from_overrides', True)
        self._created = time.monotonic()
        super().__init__(SIM_NODE_NAME, **kwargs)
        try:
            self._start()
        except (StartupError, KeyboardInterrupt):  # a launch shutdown during start-up
            self.destroy_node()
            raise

    # --- start -------------------------------------------------------------------------
    def _start(self) -> None:
        declare_all(self, self.FOREIGN_PARAMETERS)
        values = current_values(self)
        try:
            built = validate(values)
        except ParameterError as exc:
            raise StartupError(str(exc)) from None
        self._physics_rate = float(values['physics_rate'])
        self._factor = float(values['real_time_factor'])
        self._lockstep = bool(values['lockstep'])
        self._paused = False
        self._initial_position = built.position
        self._max_lag_steps = max(1, round(values['max_lag'] * self._physics_rate))
        self.core = Simulation(built.model, self._physics_rate, built.position,
                               float(values['command_timeout']), built.limits)
        self.core.set_lookahead(float(values['max_lookahead']))
        self.core_wait = CommandWait(float(values['stall_warning']))
        self.twins_reported, self.ack_wait_logged = '', None
        self.core.set_lift_brake(bool(self.get_parameter(LIFT_BRAKE).value))
        self.sensor = PotSensor(built.model, float(values['sensor_noise_std']),
                                int(values['adc_bits']), int(values['seed']))
        self.faults = SimFaults(self.core, self.sensor)
        self.faults.apply(built.faults, built.model)
        self.grid = PublishGrid(self._physics_rate, float(values['publish_rate']))
        self.pacer = Pacer(self._physics_rate, self._factor or 1.0)
        self.counters = CommandCounters()
        self._slips = self._slipped_steps = self._late_ticks = 0
        self._horizon = 0
        self._start_wall = time.monotonic()
        self._km = np.array([ax.torque_constant for ax in built.model.params.axes])
        refuse_a_twin(self, self._created)
        self.outputs = SampleOutputs(self, self._physics_rate, built.names,
                                     bool(values['publish_clock']) and self.OWNS_CLOCK,
                                     bool(values['publish_axis_topics']))
        reliability = str(values['command_reliability'])
        self._subscriptions_ = [
            self.create_subscription(Float64, f'{axis}/voltage_cmd', self._locked(
                lambda msg, k=k: self._on_axis_command(k, msg)), command_qos(reliability))
            for k, axis in enumerate(AXES)]
        self._subscriptions_.append(self.create_subscription(
            Float64MultiArray, 'voltage_cmd', self._locked(sized_callback(
                self, Float64MultiArray, 'voltage_cmd', self._on_command)),
            command_qos(reliability), raw=True))
        self._subscriptions_.append(self.create_subscription(
            Vector3Stamped, 'voltage_cmd_stamped', self._locked(sized_callback(
                self, Vector3Stamped, 'voltage_cmd_stamped', self._on_stamped_command)),
            schedule_qos(reliability), raw=True))
        self._reset_service = self.create_service(Trigger, 'reset', self._locked(self._on_reset))
        self._pause_service = self.create_service(SetBool, 'pause', self._locked(self._on_pause))
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._tick_timer = None
        self.visuals = SimVisuals(self, self.outputs.stamp)
        self._publish_until(0)
        if self._lockstep:
            self.core_wait.waiting(0, time.monotonic())
        self._restart_schedule()
        self._start_diagnostics(float(values['diagnostics_rate']))
        self.add_pre_set_parameters_callback(integers_as_doubles(self))
        self.add_on_set_parameters_callback(self._locked(self._on_set))
        self.add_post_set_parameters_callback(self._locked(self._on_post_set))

    # --- how the node is stepped: its own timers (a crane of a fleet_node overrides these) --
    OWNS_CLOCK = True
    """Publish ``/clock`` (if ``publish_clock``); a fleet has one ``/clock`` of its own."""
    FOREIGN_PARAMETERS = ()
    """Parameters given to the process for another node (ignored, not unknown)."""

    def _locked(self, callback):
        """Return ``callback`` as an entry point (one thread here: as it is)."""
        return callback

    def _start_diagnostics(self, rate: float) -> None:
        self._diagnostics_timer = self.create_timer(1.0 / rate, self._publish_diagnostics,
                                                    clock=self._steady)

    def _wake(self) -> None:
        """Lockstep: keep running towards the horizon after this callback."""
        self._tick_timer.reset()

    def _rest(self) -> None:
        """Lockstep: the horizon is reached (or paused): stop ticking."""
        self._tick_timer.cancel()

    def _resume(self) -> None:
        """Continue after a pause from the step it froze at."""
        self._restart_schedule()

    def _refused(self, parameters: List[Parameter]) -> str:
        """Return why a change of ``parameters`` is refused in this way of running ('' if not)."""
        del parameters
        return ''

    def describe(self, files: Sequence[str]) -> str:
        """Return the start-up line: which machine runs, how, where, how to stop it."""
        ns = self.get_namespace().rstrip('/')
        return (f'{self.summary(files)}. '
                f'Commands: {ns}/voltage_cmd [U1 U2 U3], {ns}/voltage_cmd_stamped, '
                f'{ns}/{{x,z,y}}/voltage_cmd; outputs: {ns}/pot_voltages, {ns}/joint_states, '
                f'{ns}/applied_voltages; services {ns}/reset, {ns}/pause. Stop with Ctrl-C.')

    def summary(self, files: Sequence[str]) -> str:
        """Return which machine runs (and from which params files) and how it is stepped."""
        params = self.core.model.params
        table1 = TranselevatorParams(payload_mass=params.payload_mass)
        changed = {name: value for name, value in params.to_flat().items()
                   if value != table1.to_flat()[name] or name == 'payload_mass' and value}
        machine = 'Table 1 of Rubio et al. (2014)' if not changed else (
            'Table 1 of Rubio et al. (2014) with ' + ', '.join(
                f'{name} = {value:g}' for name, value in changed.items()))
        source = f' (from {", ".join(files)})' if files else ''
        mode = ('lockstep (advancing as commands allow)' if self._lockstep else
                'as fast as possible' if self._factor == 0.0 else f'{self._factor:g} x real time')
        return (f'simulating {machine}{source}: {self._physics_rate:g} Hz physics, '
                f'{self._physics_rate / self.grid.ratio:g} Hz samples, {mode}')

    # --- parameters ----------------------------------------------------------------------
    def _on_set(self, parameters: List[Parameter]) -> SetParametersResult:
        values = current_values(self)
        for parameter in parameters:
            if parameter.name in values:
                values[parameter.name] = parameter.value
        reason = self._refused(parameters)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        try:
            built = validate(values)
            if any(p.name in MODEL_SETTINGS for p in parameters):
                upper = built.model.upper_bounds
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
        values = current_values(self)
        built: Built = validate(values)
        if names & MODEL_SETTINGS:
            self._catch_up_now()
            self.core.set_model(built.model)
            self.sensor.set_model(built.model)
            self._km = np.array([ax.torque_constant for ax in built.model.params.axes])
            self.get_logger().info('physical parameters changed: model rebuilt, state kept')
        if 'faults' in names:
            self._catch_up_now()
            self.faults.apply(built.faults, built.model)
        self.faults.set_model(built.model)
        self._initial_position = built.position
        self.core.set_voltage_limit(built.limits)
        self.outputs.set_joint_names(built.names)
        self.sensor.set_noise_std(float(values['sensor_noise_std']))
        self.sensor.set_adc_bits(int(values['adc_bits']))
        self._max_lag_steps = max(1, round(values['max_lag'] * self._physics_rate))
        self.core.set_lookahead(float(values['max_lookahead']))
        self.core_wait.limit = float(values['stall_warning'])
        if 'command_timeout' in names:
            self.core.set_command_timeout(float(values['command_timeout']))
        if LIFT_BRAKE in names:
            self.core.set_lift_brake(bool(self.get_parameter(LIFT_BRAKE).value))
        if names & {'publish_rate', 'real_time_factor'}:
            self._catch_up_now()
            if 'publish_rate' in names:
                self.grid.restart(self.core.step, float(values['publish_rate']), 1)
            self._factor = float(values['real_time_factor'])
            self.pacer.set_factor(self._factor or 1.0)
            self._restart_schedule()

    # --- timing --------------------------------------------------------------------------
    def _restart_schedule(self) -> None:
        """Anchor the pacing at (now, current step) and (re)create the tick timer."""
        if self._tick_timer is not None:
            self.destroy_timer(self._tick_timer)
        wait_for_kernel()   # a first run's load (a compile after an install) is not a slip
        self.pacer.anchor(self.core.step, time.monotonic())
        if self._lockstep:
            period, callback = FAST_TICK_PERIOD, self._lockstep_tick
        elif self._factor == 0.0:
            period, callback = FAST_TICK_PERIOD, self._fast_tick
        else:
            rate = self._physics_rate / self.grid.ratio * self._factor
            period, callback = 1.0 / min(rate, MAX_TIMER_RATE), self._paced_tick
        self._tick_timer = self.create_timer(period, callback, clock=self._steady)

    def _due_step(self) -> int:
        """Step due now (paced modes; the current step otherwise)."""
        if self._factor == 0.0 or self._paused or self._lockstep:
            return self.core.step
        return self.pacer.due_step(time.monotonic())

    def _catch_up_now(self) -> None:
        """Publish what is due and run the physics up to now (before a change of regime)."""
        if self._factor > 0.0 and not self._paused and not self._lockstep:
            target = self._due_step()
            self._publish_until(target)
            self.core.advance_to(target)
            self.outputs.publish_applied(self.core.drain_applied())

    def _publish_until(self, target: int, limit: int = 0) -> int:
        """Publish every sample due up to step ``target`` (at most ``limit``); return count."""
        steps = self.grid.due_until(target, limit)
        if steps:
            states = self.core.advance_to(steps[-1], steps)
            self.outputs.publish_applied(self.core.drain_applied())
            self.outputs.publish(steps, states, self.faults.read(states, steps),
                                 states[:, 2::3] * self._km)
            self.visuals.sample(steps[-1], states[-1])
            self.grid.consume(len(steps))
            self._report_timeouts()
        return len(steps)

    def _paced_tick(self) -> None:
        if self._paused or self._lockstep or not self.context.ok():
            return
        now = time.monotonic()
        target = self.pacer.due_step(now)
        backlog = target - self.core.step
        if target >= self.grid.next_step and not self.outputs.room():
            if backlog > 0:  # waiting for the readers: simulated time stands still
                self._slip_to(self.core.step, backlog)
            return self.pacer.anchor(self.core.step, now)
        if backlog > self._max_lag_steps:
            reached = self.core.step + self._max_lag_steps
            self._slip_to(reached, backlog - self._max_lag_steps)
            self.pacer.anchor(reached, now)  # the step reached is due now: time slips
            return
        self._paced_to(target)

    def _paced_to(self, target: int) -> None:
        """Paced modes: publish what is due up to ``target`` (counting a late tick)."""
        if self.grid.next_step + self.grid.ratio < target:
            self._late_ticks += 1
        self._publish_until(target)

    def _slip_to(self, reached: int, dropped: int) -> None:
        """Paced modes: run to ``reached`` and drop ``dropped`` steps of backlog beyond it."""
        self._slips += 1
        self._slipped_steps += dropped
        self._publish_until(reached)
        self.core.advance_to(reached)
        self.core.rebase(reached)
        self.get_logger().warning(
            f'cannot keep up: dropped {dropped / self._physics_rate:.3f} s of simulated '
            f'time (total {self._slipped_steps / self._physics_rate:.3f} s in '
            f'{self._slips} slips)', throttle_duration_sec=WARN_THROTTLE)

    def _fast_tick(self) -> None:
        if self._paused:
            return
        deadline = time.monotonic() + TICK_BUDGET
        while time.monotonic() < deadline and self.context.ok():
            room = self.outputs.room()
            if not room:
                return
            self._publish_until(self.grid.next_step + 1_000_000, min(BATCH, room))

    def _lockstep_tick(self) -> None:
        """Run and publish up to the horizon, then stop the timer until a command moves it."""
        deadline = time.monotonic() + TICK_BUDGET
        while (not self._paused and self.core.step < self._horizon
               and time.monotonic() < deadline and self.context.ok()):
            room = self.outputs.room() if self.grid.next_step <= self._horizon else -1
            if room > 0:
                self._publish_until(self._horizon, min(BATCH, room))
            elif not room:
                return  # the readers have not acknowledged the window: ask again later
            else:
                self.core.advance_to(self._horizon)
                self.outputs.publish_applied(self.core.drain_applied())
        if self._paused or self.core.step >= self._horizon:
            if not self._paused:
                self.core_wait.waiting(self.core.step, time.monotonic())
            self._rest()

    def _extend_horizon(self, step: int) -> None:
        if step > self._horizon:
            self._horizon = step
            self.core_wait.moved()
            self._lockstep_tick()
            if self.core.step < self._horizon and not self._paused:
                self._wake()

    # --- inputs --------------------------------------------------------------------------
    def _immediate_step(self) -> int:
        step = self._due_step()
        if (self._factor > 0.0 and not self._paused and not self._lockstep
                and step == self.grid.next_step):
            step -= 1  # that sample is due but not out yet: the command joins it
        return step

    def _account(self, outcome: CommandOutcome, given: Sequence[Optional[float]]) -> None:
        self.counters.account(outcome, given, self.get_logger(), self.core.limits)

    def _on_axis_command(self, axis: int, message: Float64) -> None:
        given: List[Optional[float]] = [None, None, None]
        given[axis] = message.data
        self._account(self.core.command(given, self._immediate_step()), given)

    def _on_command(self, message: Float64MultiArray) -> None:
        given = list(message.data)
        if len(given) != 3:
            self.counters.wrong_length += 1
            self.get_logger().warning(f'voltage_cmd: ignored a command of {len(given)} values '
                                      f'(expected [U1, U2, U3]; {self.counters.wrong_length} '
                                      'ignored)', throttle_duration_sec=WARN_THROTTLE)
            return
        self._account(self.core.command(given, self._immediate_step()), given)
        if self._lockstep:
            self._extend_horizon(self.grid.first_after(self.core.step))

    def _on_stamped_command(self, message: Vector3Stamped) -> None:
        given = list(vector_values(message))
        seconds = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        outcome = self.core.command(given, step_of_time(seconds, self._physics_rate),
                                    immediate=False)
        if outcome.beyond:
            return warn_beyond_lookahead(self, seconds)
        self._account(outcome, given)
        if self._lockstep and not outcome.refused:
            self._extend_horizon(outcome.step)

    def _report_timeouts(self) -> None:
        report_timeouts(self.get_logger(), self.core.drain_timeouts(), self._physics_rate)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        del request
        self._catch_up_now()
        self.core.reset(self._initial_position)
        self.faults.reseed()
        self.counters.clear_flags()
        self.grid.restart(self.core.step)
        self._publish_until(self.core.step)
        self._horizon = self.core.step
        self.core_wait.moved()
        if self._lockstep:
            self.core_wait.waiting(self.core.step, time.monotonic())
        else:
            self._restart_schedule()
        response.success = True
        response.message = (f'reset to rest at {self._initial_position} m, commands zeroed, '
                            f'at simulated time {self.core.time:.6f} s')
        self.get_logger().info(response.message)
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response):
        if request.data and not self._paused:
            self._catch_up_now()
            self._paused = True
            self.core_wait.moved()
            response.message = f'paused at simulated time {self.core.time:.6f} s'
        elif not request.data and self._paused:
            self._paused = False
            self._resume()
            response.message = f'resumed at simulated time {self.core.time:.6f} s'
            if self._lockstep:
                self._lockstep_tick()
        else:
            response.message = 'already ' + ('paused' if self._paused else 'running')
        response.success = True
        self.get_logger().info(response.message)
        return response

    # --- diagnostics ---------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        if self.context.ok():
            self._diagnostics_publisher.publish(crane_status(self, time.monotonic()))


def usage() -> str:
    """Return the text of ``sim_node --help``."""
    return ('usage: sim_node [--executor {single,events}] [--ros-args -p NAME:=VALUE ... '
            '--params-file FILE.yaml -r __ns:=/NAMESPACE]\n\n'
            'The transelevator of Rubio et al. (2014) as a ROS 2 node: actuator voltages in, '
            'potentiometer voltages out (docs/sim_node.md).\n\n'
            f'  --executor {{{",".join(EXECUTORS)}}}  rclpy executor (default single)\n\n'
            + help_text())


def main(args=None) -> int:
    """Run sim_node until SIGINT/SIGTERM (status 0); status 1 if it cannot start, 2 bad usage."""
    def build(files: Sequence[str]):
        node = TranselevatorSimulator()
        # once loaded: whether the model kernel compiled (once after an install) or is uncached
        on_kernel_note(node.get_logger().warning)
        # the start line after run's checks, naming only the files that applied
        return [node], lambda: node.get_logger().info(
            node.describe(applying_files([node], files, warn=False))), None
    return run('sim_node', SIM_NODE_NAME, usage, args, build)


if __name__ == '__main__':
    sys.exit(main())
