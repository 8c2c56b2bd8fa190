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
observer_node: the crane's state estimated from its potentiometers and applied voltages.

Reads ``pot_voltages`` and ``applied_voltages`` (never ``joint_states``, the ground truth),
runs :class:`~transelevator_ros.core.observer.CraneObserver` and publishes
``estimated_joint_states`` (sensor_msgs/JointState: position m, velocity m/s, effort = the
motor force km i, N), stamped with the sample's simulated time.  docs/controller.md.
"""

import sys
from typing import Callable, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from .crane_config import (crane_model, crane_table, crane_values, declare, reject_or_accept,
                           SimFollower)
from .qos import applied_qos, output_qos
from .sim_parameters import Declaration, StartupError
from .spinning import run
from ..core.control_design import ObserverTuning
from ..core.model import FREE, HELD_LOWER
from ..core.observer import CraneObserver, Estimate
from ..core.params import AXES, ParameterError
from ..core.settings import SIM_NODE_NAME

OBSERVER_NODE_NAME = 'transelevator_observer'

MODE_NAMES = {FREE: 'free', HELD_LOWER: 'held at lower stop'}

SAMPLE_DEPTH = 1
"""History of the sample subscriptions of a loop (pot_voltages, estimated_joint_states)."""


def sample_qos() -> QoSProfile:
    """
    Return the QoS of a loop's sample input: reliable, KEEP_LAST :data:`SAMPLE_DEPTH`.

    Reliable matches the simulator's reliable offer and keeps lockstep's one outstanding
    sample; KEEP_LAST 1 hands the callback the newest sample, so a late loop skips the
    samples it missed instead of answering them in order (a backlog is answered late).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SAMPLE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE)


def _setting(name, default, description, read_only=False) -> Declaration:
    return Declaration(name, default, ParameterDescriptor(description=description,
                                                          read_only=read_only))


def observer_table() -> List[Declaration]:
    """Return the estimator's own parameters (the crane's: :func:`crane_table`)."""
    tuning = ObserverTuning()
    return [
        _setting('follow_sim', True, 'copy the crane parameters from the simulator node '
                 '(at start and at every change it announces)', read_only=True),
        _setting('sim_node', SIM_NODE_NAME, 'name of the simulator node to follow, relative '
                 'to the namespace of this node', read_only=True),
        _setting('input_noise', tuning.input_noise, 'observer process noise: std of an '
                 'unknown input-voltage error per sample [V]'),
        _setting('disturbance_force', list(tuning.disturbance_force), 'observer process '
                 'noise: random-walk intensity of an unknown force on each link x z y '
                 '[N/sqrt(s)]'),
        _setting('noise_floor', tuning.noise_floor, 'std added to the sensor noise in the '
                 'filter design [V]'),
        _setting('diagnostics_rate', 1.0, 'rate of /diagnostics (wall clock) [Hz]',
                 read_only=True),
    ]


def stamp_ns(stamp) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def axis_values(message: Vector3Stamped):
    """(x, z, y) of a Vector3Stamped that maps the crane's axes (x = U1/Y1, z = 2, y = 3)."""
    return (message.vector.x, message.vector.z, message.vector.y)


class EstimatorPipeline:
    """
    ``applied_voltages`` + ``pot_voltages`` -> :class:`CraneObserver` -> ``on_estimate``.

    :param node: the node owning the subscriptions; its parameters are the crane's
    :param on_estimate: called with each new estimate and the sample's stamp message
    :param on_applied: called with each applied-input record (stamp ns, x z y volts)
    :param newest: take only the newest sample (a control loop: :func:`sample_qos`); else
        every sample in order (an estimator publishing every sample, observer_node)
    """

    def __init__(self, node: Node, on_estimate: Callable[[Estimate, object], None],
                 on_applied: Optional[Callable[[int, tuple], None]] = None,
                 newest: bool = False):
        self.node = node
        self.on_estimate = on_estimate
        self.on_applied = on_applied
        self.observer = None
        self.samples = 0
        self.waited = 0
        # False while the crane's parameters are not known yet (follow_sim: until the
        # simulator answered): a sample then is left out rather than estimated with
        # defaults (another sample period, another noise) that a controller would act on
        self.ready: Callable[[], bool] = lambda: True
        self.rebuild()
        # applied first: when both are ready, the executor takes the input record first
        self._applied = node.create_subscription(Vector3Stamped, 'applied_voltages',
                                                 self._on_applied, applied_qos())
        # a loop takes the newest sample only (KEEP_LAST, depth SAMPLE_DEPTH): it answers the
        # crane as it is, never a backlog of old samples; the input records (deep, reliable)
        # may then arrive after a newer sample, which the observer's replay puts back in
        # stamp order.  An estimator takes every sample, in the order the simulator sent them
        self._pots = node.create_subscription(
            Vector3Stamped, 'pot_voltages', self._on_pot, sample_qos() if newest else
            QoSProfile(depth=output_qos().depth, reliability=ReliabilityPolicy.RELIABLE))

    def tuning(self) -> ObserverTuning:
        """Return the process-noise choices from the node's parameters."""
        get = self.node.get_parameter
        return ObserverTuning(float(get('input_noise').value),
                              tuple(float(v) for v in get('disturbance_force').value),
                              float(get('noise_floor').value))

    def rebuild(self) -> None:
        """(Re)build the filter from the parameters; physics changes keep the state."""
        values = crane_values(self.node)
        model = crane_model(values)
        period = 1.0 / float(values['publish_rate'])
        physics = 1.0 / float(values['physics_rate'])
        noise, bits = float(values['sensor_noise_std']), int(values['adc_bits'])
        old = self.observer
        if (old is not None and old.sample_period == period and old.noise_std == noise
                and old.adc_bits == bits and old.physics_ns == round(physics * 1e9)
                and old.tuning == self.tuning()):
            old.set_model(model)
            return
        self.observer = CraneObserver(model, period, physics, noise, bits, self.tuning())

    def _on_applied(self, message: Vector3Stamped) -> None:
        self.observer.add_input(stamp_ns(message.header.stamp), axis_values(message))
        if self.on_applied is not None:
            self.on_applied(stamp_ns(message.header.stamp), axis_values(message))

    def _on_pot(self, message: Vector3Stamped) -> None:
        if not self.ready():
            self.waited += 1
            return
        self.samples += 1
        estimate = self.observer.update(stamp_ns(message.header.stamp), axis_values(message))
        self.on_estimate(estimate, message.header.stamp)

    def status_values(self) -> dict:
        """Key-values for /diagnostics."""
        o = self.observer
        estimate = o.estimate()
        values = {'samples': str(self.samples),
                  'samples before the crane was known': str(self.waited),
                  'replays (late inputs)': str(o.replays),
                  'inputs too late to replay': str(o.late_inputs),
                  'reinitialisations': str(o.resets)}
        for k, axis in enumerate(AXES):
            values[f'{axis} position [m]'] = f'{estimate.position[k]:.6f}'
            values[f'{axis} velocity [m/s]'] = f'{estimate.velocity[k]:.6f}'
            values[f'{axis} disturbance [V]'] = f'{estimate.disturbance[k]:.4f}'
            values[f'{axis} mode'] = MODE_NAMES.get(estimate.modes[k], 'held at upper stop')
        return values


def joint_state_of(estimate: Estimate, names, stamp) -> JointState:
    """Return the estimate as a sensor_msgs/JointState stamped ``stamp``."""
    message = JointState()
    message.header.stamp = stamp
    message.name = list(names)
    message.position = [float(v) for v in estimate.position]
    message.velocity = [float(v) for v in estimate.velocity]
    message.effort = [float(v) for v in estimate.effort]
    return message


class TranselevatorObserver(Node):
    """The estimator as a node (name ``transelevator_observer``, relative names)."""

    def __init__(self, **kwargs):
        kwargs.setdefault('automatically_declare_parameters_from_overrides', True)
        super().__init__(OBSERVER_NODE_NAME, **kwargs)
        try:
            declare(self, crane_table() + observer_table())
            self.pipeline = EstimatorPipeline(self, self._publish)
        except (StartupError, ParameterError) as exc:
            self.destroy_node()
            raise StartupError(str(exc)) from None
        self._publisher = self.create_publisher(JointState, 'estimated_joint_states',
                                                output_qos())
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(lambda _: self.pipeline.rebuild())
        if self.get_parameter('follow_sim').value:
            self.follower = SimFollower(self, self.get_parameter('sim_node').value)
            self.pipeline.ready = lambda: self.follower.synced
        self._timer = self.create_timer(
            1.0 / float(self.get_parameter('diagnostics_rate').value), self._report,
            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_set(self, parameters: List[Parameter]):
        values = crane_values(self)
        for parameter in parameters:
            if parameter.name in values:
                values[parameter.name] = parameter.value
        return reject_or_accept(lambda: crane_model(values))

    def _publish(self, estimate: Estimate, stamp) -> None:
        message = joint_state_of(estimate, self.get_parameter('joint_names').value, stamp)
        try:
            self._publisher.publish(message)
        except Exception:  # noqa: B902  rclpy's RCLError has no public name
            if self.context.ok():
                raise  # not the shutdown race: a real error

    def _report(self) -> None:
        message = DiagnosticArray()
        message.header.stamp = self.get_clock().now().to_msg()
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}: estimate',
                                  hardware_id=self.get_fully_qualified_name(),
                                  level=DiagnosticStatus.OK, message='estimating')
        status.values = [KeyValue(key=k, value=v)
                         for k, v in self.pipeline.status_values().items()]
        message.status.append(status)
        self._diagnostics.publish(message)


def usage() -> str:
    """Return the --help text."""
    return ('usage: observer_node [--executor {events,single}] [--ros-args -p NAME:=VALUE '
            '...]\n\nKalman filter of the '
            'transelevator: pot_voltages + applied_voltages in, estimated_joint_states out '
            '(docs/controller.md).\n\nparameters: those of the crane (as sim_node) and\n'
            + '\n'.join(f'  {d.name} = {d.default!r}: {d.descriptor.description}'
                        for d in observer_table()))


def main(args=None) -> int:
    """Run observer_node until SIGINT/SIGTERM (0); 1 if it cannot start, 2 bad usage."""
    def build(_params_files):
        return [TranselevatorObserver()], None, None
    return run('observer_node', OBSERVER_NODE_NAME, usage, args, build, executor_kind='events')


if __name__ == '__main__':
    sys.exit(main())
