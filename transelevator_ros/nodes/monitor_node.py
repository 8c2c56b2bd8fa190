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
monitor_node: the shadow-mode fault monitor of a crane, beside it on the graph.

Reads only ``pot_voltages`` and ``applied_voltages`` (what a real crane gives), runs
:class:`~transelevator_ros.core.monitor.ShadowMonitor` with the crane's parameters (a params
file, and with ``follow_sim`` the simulator's own values and every change it announces, a
payload included; never its ``faults``, the ground truth), publishes the residuals on
``monitor/residuals`` (geometry_msgs/Vector3Stamped, V, stamped with the sample's time; x =
axis x, z = axis z, y = axis y as ``pot_voltages``) and one /diagnostics status per axis,
``<node>: monitor axis <x|z|y>``: OK healthy, WARN once a fault is detected, ERROR once it is
isolated (kind and magnitude in the message).  docs/faults.md.
"""

import sys
from typing import List

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from .crane_config import (crane_model, crane_table, crane_values, declare, reject_or_accept,
                           SimFollower)
from .qos import applied_qos, output_qos
from .sim_parameters import Declaration, StartupError
from .spinning import run
from ..core.monitor import MonitorSettings, ShadowMonitor
from ..core.params import AXES, ParameterError
from ..core.settings import SIM_NODE_NAME

MONITOR_NODE_NAME = 'transelevator_monitor'
LEVELS = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)


def monitor_table() -> List[Declaration]:
    """Return the monitor's own parameters (the crane's: :func:`crane_table`)."""
    def setting(name, default, description, read_only=False):
        return Declaration(name, default, ParameterDescriptor(description=description,
                                                              read_only=read_only))
    return [
        setting('follow_sim', True, 'copy the crane parameters from the simulator node (at '
                'start and at every change it announces; never its faults)', read_only=True),
        setting('sim_node', SIM_NODE_NAME, 'name of the simulator node to follow, relative '
                'to the namespace of this node', read_only=True),
        setting('model_error_std', 0.0, 'allowance for model error added to the sensor '
                'noise in the tests [V]'),
        setting('diagnostics_rate', 1.0, 'rate of /diagnostics (wall clock) [Hz]',
                read_only=True),
    ]


def stamp_ns(stamp) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def axis_values(message: Vector3Stamped):
    """(x, z, y) of a Vector3Stamped that maps the crane's axes (x = U1/Y1, z = 2, y = 3)."""
    return (message.vector.x, message.vector.z, message.vector.y)


class TranselevatorMonitor(Node):
    """The fault monitor as a node (name ``transelevator_monitor``, relative names)."""

    def __init__(self, **kwargs):
        kwargs.setdefault('automatically_declare_parameters_from_overrides', True)
        super().__init__(MONITOR_NODE_NAME, **kwargs)
        try:
            declare(self, crane_table() + monitor_table())
            self.monitor = self._build()
        except (StartupError, ParameterError) as exc:
            self.destroy_node()
            raise StartupError(str(exc)) from None
        self.samples = self.waited = self.inputs = 0
        self._levels = [0, 0, 0]
        self.ready = lambda: True
        # applied first: when both are ready, the executor takes the input record first
        self._applied = self.create_subscription(Vector3Stamped, 'applied_voltages',
                                                 self._on_applied, applied_qos())
        self._pots = self.create_subscription(
            Vector3Stamped, 'pot_voltages', self._on_pot,
            QoSProfile(depth=output_qos().depth, reliability=ReliabilityPolicy.RELIABLE))
        self._residuals = self.create_publisher(Vector3Stamped, 'monitor/residuals',
                                                output_qos())
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._restart = self.create_service(Trigger, 'monitor/restart', self._on_restart)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._on_post_set)
        if self.get_parameter('follow_sim').value:
            self.follower = SimFollower(self, self.get_parameter('sim_node').value)
            self.ready = lambda: self.follower.synced
        self._timer = self.create_timer(
            1.0 / float(self.get_parameter('diagnostics_rate').value), self._report,
            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _settings(self) -> MonitorSettings:
        values = crane_values(self)
        return MonitorSettings(noise_std=float(values['sensor_noise_std']),
                               adc_bits=int(values['adc_bits']),
                               physics_rate=float(values['physics_rate']),
                               model_error_std=float(self.get_parameter('model_error_std').value))

    def _build(self) -> ShadowMonitor:
        return ShadowMonitor(crane_model(crane_values(self)), self._settings())

    def _on_set(self, parameters: List[Parameter]):
        values = crane_values(self)
        for parameter in parameters:
            if parameter.name in values:
                values[parameter.name] = parameter.value
            if parameter.name == 'model_error_std' and not (
                    isinstance(parameter.value, float) and 0.0 <= parameter.value < 1e3):
                return reject_or_accept(lambda: (_ for _ in ()).throw(
                    ParameterError('model_error_std must be a double in [0, 1000) V')))
        return reject_or_accept(lambda: crane_model(values))

    def _on_post_set(self, parameters: List[Parameter]) -> None:
        if self._settings() != self.monitor.settings:
            self.monitor = self._build()   # another sensor or step grid: start again
            self.get_logger().info('sensor settings changed: monitor restarted')
        else:
            self.monitor.set_model(crane_model(crane_values(self)))

    def _step(self, stamp) -> int:
        return round(stamp_ns(stamp) * self.monitor.rate / 1e9)

    def _on_applied(self, message: Vector3Stamped) -> None:
        self.inputs += 1
        self.monitor.add_input(self._step(message.header.stamp), axis_values(message))

    def _on_pot(self, message: Vector3Stamped) -> None:
        if not self.ready():
            self.waited += 1
            return
        self.samples += 1
        residual = self.monitor.feed([self._step(message.header.stamp)],
                                     [axis_values(message)])[0]
        out = Vector3Stamped()
        out.header.stamp = message.header.stamp
        out.vector.x, out.vector.z, out.vector.y = (float(v) for v in residual)
        self._residuals.publish(out)
        levels = [self.monitor.status(k)[0] for k in range(3)]
        if levels != self._levels:   # a new detection is reported at once
            for k, level in enumerate(levels):
                if level != self._levels[k]:
                    self.get_logger().warning(f'axis {AXES[k]}: {self.monitor.status(k)[1]}')
            self._levels = levels
            self._report()

    def _on_restart(self, request, response):
        del request
        self.monitor.restart()
        self._levels = [0, 0, 0]
        response.success, response.message = True, 'monitor restarted: warming up'
        return response

    def _report(self) -> None:
        if not self.context.ok():
            return
        message = DiagnosticArray()
        message.header.stamp = self.get_clock().now().to_msg()
        name = self.get_fully_qualified_name()
        for k, axis in enumerate(AXES):
            level, text = self.monitor.status(k)
            status = DiagnosticStatus(name=f'{name}: monitor axis {axis}', hardware_id=name,
                                      level=LEVELS[level], message=text)
            found = self.monitor.detections[k]
            values = {'samples': str(self.samples), 'inputs': str(self.inputs),
                      'samples before the crane was known': str(self.waited),
                      'late inputs': str(self.monitor.late_inputs),
                      'invalid samples (left out)': str(self.monitor.invalid_samples),
                      'restarts after a jump in time': str(self.monitor.gaps),
                      'crane parameters': 'known' if self.ready() else 'waiting for the sim',
                      'payload_mass [kg]': f'{self.monitor.model.params.payload_mass:g}'}
            if found is not None:
                values.update({'kind': found.kind, 'magnitude': f'{found.magnitude:.6g}',
                               'onset [s]': f'{found.onset:.6f}',
                               'detected [s]': f'{found.detected:.6f}', 'test': found.test})
            status.values = [KeyValue(key=key, value=value) for key, value in values.items()]
            message.status.append(status)
        self._diagnostics.publish(message)


def usage() -> str:
    """Return the --help text."""
    return ('usage: monitor_node [--executor {events,single}] [--ros-args -p NAME:=VALUE '
            '...]\n\nShadow-mode fault monitor of the transelevator: pot_voltages + '
            'applied_voltages in, monitor/residuals and /diagnostics out (docs/faults.md).'
            '\n\nparameters: those of the crane (as sim_node) and\n'
            + '\n'.join(f'  {d.name} = {d.default!r}: {d.descriptor.description}'
                        for d in monitor_table()))


def main(args=None) -> int:
    """Run monitor_node until SIGINT/SIGTERM (0); 1 if it cannot start, 2 bad usage."""
    def build(_params_files):
        return [TranselevatorMonitor()], None, None
    return run('monitor_node', MONITOR_NODE_NAME, usage, args, build)


if __name__ == '__main__':
    sys.exit(main())
