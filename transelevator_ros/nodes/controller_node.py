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
controller_node: the reference position controller, goals in, ``voltage_cmd`` out.

Goals are ``trajectory_msgs/JointTrajectory`` on ``joint_trajectory`` (one point: go there;
several: follow them in time; :mod:`transelevator_ros.core.controller`).  Every sample of
the crane is answered with one ``voltage_cmd`` (std_msgs/Float64MultiArray [U1, U2, U3]),
which is also the turn-taking of the simulator's lockstep mode.  The estimate comes from an
in-process :class:`~transelevator_ros.core.observer.CraneObserver` (``observer: internal``,
published on ``estimated_joint_states``) or from an observer_node (``observer: external``).
Progress, errors and refusals go to ``/diagnostics``; the goal's state (accepted, arrived,
left the goal, aborted with the axis, the error and the limit) also goes to ``goal_status``
(diagnostic_msgs/DiagnosticStatus, the same entry, at every change, transient local).  The
samples are taken newest first (KEEP_LAST 1): a late loop skips what it missed; the applied
record says how late each command acted, and a loop too late or stalled for its gains stops
the crane (docs/controller.md).
"""

import sys
import time
from typing import List

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from .controller_report import estimate_of, goal_status, points_of
from .crane_config import (crane_model, crane_table, crane_values, declare, reject_or_accept,
                           SimFollower)
from .observer_node import (axis_values, EstimatorPipeline, joint_state_of, observer_table,
                            sample_qos, stamp_ns)
from .qos import applied_qos, command_qos, output_qos
from .sim_parameters import Declaration, StartupError
from .spinning import run
from ..core.controller import CraneController, GoalError
from ..core.observer import Estimate
from ..core.params import ParameterError
from ..core.servo import ServoSettings
from ..core.timed_reference import MAX_TIMED_POINTS

CONTROLLER_NODE_NAME = 'transelevator_controller'

DEFAULT_EXECUTOR = 'events'
"""Measured (docs/controller.md): at 1 kHz the EventsExecutor needs half the CPU of the
SingleThreadedExecutor (0.48 against 1.07 s of CPU per simulated second)."""

KICK_AFTER = 1.0
"""s of wall time without a sample after which the last command is sent again (it starts
the turn-taking of a lockstep simulator whose first sample was published before we matched)."""


def controller_table() -> List[Declaration]:
    """Return the controller's own parameters (read-only: fixed at start)."""
    s = ServoSettings()

    def entry(name, default, text):
        return Declaration(name, default, ParameterDescriptor(description=text, read_only=True))

    return [
        entry('observer', 'internal', "'internal': estimate in process from pot_voltages and "
              "applied_voltages; 'external': use estimated_joint_states of an observer_node"),
        entry('command_reliability', 'reliable', "QoS of voltage_cmd: 'reliable' or "
              "'best_effort' (the simulator's setting)"),
        entry('reference_fraction', s.reference_fraction, 'share of the voltage limit the '
              'planned moves use; the rest is left to feedback'),
        entry('margin', s.margin, 'a position target lies at least this far from each stop, '
              'or exactly on it [m]'),
        entry('stop_zone', s.stop_zone, 'band next to a stop crossed at creep_speed [m]'),
        entry('creep_speed', s.creep_speed, 'speed inside stop_zone [m/s]'),
        entry('settle_position', s.settle_position, '|q - target| of a settled axis [m]'),
        entry('settle_velocity', s.settle_velocity, '|v| of a settled axis [m/s]'),
        entry('settle_time', s.settle_time, 'time every axis stays settled before a goal '
              'counts as reached [s]'),
        entry('path_tolerance', list(s.path_tolerance), 'x z y: largest estimated error from '
              'the reference while a goal runs; beyond it the goal is aborted and the crane '
              'stopped (0: not checked) [m]'),
        entry('goal_tolerance', list(s.goal_tolerance), 'x z y: largest error from the '
              'target goal_time after the planned end (beyond: aborted) and after the '
              'arrival (beyond: reported) [m]'),
        entry('goal_time', s.goal_time, 'time after the planned end within which a goal '
              'must be reached [s]'),
        entry('delay_share', s.delay_share, 'share of the delay margin of the feedback '
              'loops a command may take to act (applied_voltages) before it is late'),
        entry('late_samples', s.late_samples, 'late commands in a row (or one gap between '
              'answered samples as long) that abort the goal and stop the crane'),
    ]


class TranselevatorController(Node):
    """The reference controller as a node (name ``transelevator_controller``)."""

    def __init__(self, **kwargs):
        kwargs.setdefault('automatically_declare_parameters_from_overrides', True)
        super().__init__(CONTROLLER_NODE_NAME, **kwargs)
        try:
            declare(self, crane_table() + observer_table() + controller_table())
            self._mode = self.get_parameter('observer').value
            if self._mode not in ('internal', 'external'):
                raise StartupError(f"observer must be 'internal' or 'external', got "
                                   f'{self._mode!r}')
            self._build()
        except (StartupError, ParameterError) as exc:
            self.destroy_node()
            raise StartupError(str(exc)) from None
        reliability = self.get_parameter('command_reliability').value
        self._command = self.create_publisher(Float64MultiArray, 'voltage_cmd',
                                              command_qos(reliability))
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._last_u = [0.0, 0.0, 0.0]
        self._last_sample_wall = time.monotonic()
        self.commands = 0
        self.rejected = 0
        self.last_rejection = ''
        self._reported_arrival = None
        self._reported_state = None
        self._goal_status = self.create_publisher(
            DiagnosticStatus, 'goal_status',
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        if self._mode == 'internal':
            self.pipeline = EstimatorPipeline(self, self._on_estimate, self._on_applied,
                                              newest=True)
            self._estimates = self.create_publisher(JointState, 'estimated_joint_states',
                                                    output_qos())
        else:
            self.pipeline = None
            self._estimate_sub = self.create_subscription(
                JointState, 'estimated_joint_states', self._on_external, sample_qos())
            self._applied_sub = self.create_subscription(
                Vector3Stamped, 'applied_voltages', lambda m: self._on_applied(
                    stamp_ns(m.header.stamp), axis_values(m)), applied_qos())
        self._goals = self.create_subscription(JointTrajectory, 'joint_trajectory',
                                               self._on_goal, 10)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._on_post_set)
        self.follower = None
        if self.get_parameter('follow_sim').value:
            self.follower = SimFollower(self, self.get_parameter('sim_node').value)
            if self.pipeline is not None:  # no estimate (and no command) with defaults
                self.pipeline.ready = lambda: self.follower.synced
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(
            1.0 / float(self.get_parameter('diagnostics_rate').value), self._tick, clock=steady)

    # --- parameters ----------------------------------------------------------------------
    def _settings(self, values) -> ServoSettings:
        get = self.get_parameter
        own = {name: float(get(name).value) for name in (
            'reference_fraction', 'margin', 'stop_zone', 'creep_speed', 'settle_position',
            'settle_velocity', 'settle_time', 'goal_time', 'delay_share')}
        for name in ('path_tolerance', 'goal_tolerance'):
            values3 = [float(v) for v in get(name).value]
            if len(values3) != 3 or not all(v >= 0.0 for v in values3):
                raise StartupError(f'{name} must be 3 values >= 0 m (x z y), got {values3}')
            own[name] = tuple(values3)
        own['late_samples'] = max(1, int(get('late_samples').value))
        return ServoSettings()._replace(period=1.0 / float(values['publish_rate']),
                                        voltage_limit=tuple(float(v) for v in
                                                            values['voltage_limit']), **own)

    def _build(self) -> None:
        values = crane_values(self)
        model = crane_model(values)
        self.controller = CraneController(model, self._settings(values),
                                          list(values['joint_names']))

    def _on_set(self, parameters: List[Parameter]):
        values = crane_values(self)
        for parameter in parameters:
            if parameter.name in values:
                values[parameter.name] = parameter.value
        return reject_or_accept(lambda: crane_model(values))

    def _on_post_set(self, parameters: List[Parameter]) -> None:
        values = crane_values(self)
        settings = self._settings(values)
        if (settings != self.controller.settings
                or list(values['joint_names']) != list(self.controller.joint_names)):
            self.get_logger().warning('rates, limits or names changed: controller rebuilt, '
                                      'the current goal is dropped')
            self._build()
        else:
            self.controller.set_model(crane_model(values))
        if self.pipeline is not None:
            self.pipeline.rebuild()

    # --- samples -------------------------------------------------------------------------
    def _on_estimate(self, estimate: Estimate, stamp) -> None:
        self._last_sample_wall = time.monotonic()
        u = [float(v) for v in self.controller.step(estimate)]
        try:
            self._send(u)
            if self.pipeline is not None:
                self._estimates.publish(joint_state_of(estimate, self.controller.joint_names,
                                                       stamp))
        except Exception:  # noqa: B902  rclpy's RCLError has no public name
            if self.context.ok():
                raise
            return  # shutting down: the publishers' context is gone
        self._report_if_arrived()
        self._report_if_changed()

    def _on_applied(self, stamp: int, voltages) -> None:
        self.controller.applied(stamp, voltages)
        self._report_if_changed()

    def _report_if_changed(self) -> None:
        """Publish the goal's status at once when its state changed (an abort, say)."""
        c = self.controller
        key = (c.goal, c.state, c.abort, bool(c.off_goal))
        if key != self._reported_state:
            self._reported_state = key
            if c.state == 'aborted':
                self.get_logger().error(c.message)
            elif c.off_goal:
                self.get_logger().warning(c.status().message)
            self._report()

    def _on_external(self, message: JointState) -> None:
        if self.follower is not None and not self.follower.synced:
            return  # the crane's parameters are not known yet: no command from defaults
        try:
            estimate = estimate_of(message, self.controller)
        except ValueError as exc:
            self.get_logger().warning(f'estimated_joint_states ignored: {exc}',
                                      throttle_duration_sec=5.0)
            return
        self._on_estimate(estimate, message.header.stamp)

    def _send(self, u) -> None:
        self._last_u = u
        self._command.publish(Float64MultiArray(data=u))
        self.commands += 1

    def _tick(self) -> None:
        if (time.monotonic() - self._last_sample_wall > KICK_AFTER
                and self._command.get_subscription_count() > 0):
            self.controller.delays.forget()  # its record (after a watchdog cut) is no delay
            self._send(self._last_u)
            self._last_sample_wall = time.monotonic()
        self._report()

    # --- goals ---------------------------------------------------------------------------
    def _on_goal(self, message: JointTrajectory) -> None:
        try:
            if len(message.points) > MAX_TIMED_POINTS:  # refused before any per-point work
                raise GoalError(f'the trajectory has {len(message.points)} points: at most '
                                f'{MAX_TIMED_POINTS} are taken')
            end = self.controller.submit(self.controller.time, list(message.joint_names),
                                         points_of(message))
        except (GoalError, ValueError, ArithmeticError) as exc:
            self.rejected += 1
            self.last_rejection = str(exc)
            self.get_logger().warning(f'goal refused, nothing moves: {exc}')
        else:
            self.get_logger().info(f'goal {self.controller.goal} accepted: planned to end at '
                                   f'{end:.3f} s (simulated time)')
        self._reported_arrival = None
        self._report()

    def _report_if_arrived(self) -> None:
        arrival = self.controller.arrival
        if arrival is not None and arrival != self._reported_arrival:
            self._reported_arrival = arrival
            self.get_logger().info(self.controller.message)
            self._report()

    def _report(self) -> None:
        message = DiagnosticArray()
        message.header.stamp = self.get_clock().now().to_msg()
        message.status = goal_status(self)
        self._diagnostics.publish(message)
        self._goal_status.publish(message.status[0])


def usage() -> str:
    """Return the --help text."""
    return ('usage: controller_node [--executor {events,single}] [--ros-args -p NAME:=VALUE '
            '...]\n\nReference position '
            'controller of the transelevator: joint_trajectory in, voltage_cmd out '
            '(docs/controller.md).\n\nparameters: those of the crane (as sim_node) and\n'
            + '\n'.join(f'  {d.name} = {d.default!r}: {d.descriptor.description}'
                        for d in observer_table() + controller_table()))


def main(args=None) -> int:
    """Run controller_node until SIGINT/SIGTERM (0); 1 if it cannot start, 2 bad usage."""
    def build(_params_files):
        return [TranselevatorController()], None, None
    return run('controller_node', CONTROLLER_NODE_NAME, usage, args, build,
               executor_kind=DEFAULT_EXECUTOR)


if __name__ == '__main__':
    sys.exit(main())
