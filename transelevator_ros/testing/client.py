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
The test's side of one crane: a node on the crane's domain that records, commands and waits.

:class:`SimClient` owns a private rclpy Context on the sim_node process's domain and one
executor; nothing spins in the background: every wait spins it (and any node added to it)
until a condition holds, so a test reads its recordings between waits without locks.  Waits
are in simulated time, with a wall-clock safety deadline that fails the test with a message
saying what was awaited and where simulated time stood.  Lockstep driving is in
:mod:`transelevator_ros.testing.lockstep`.
"""

import itertools
from typing import List, Optional, Sequence, Union

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from .domains import environment, isolated_environment, isolation_overrides
from .lockstep import LockstepMixin
from .process import SimProcess, SimProcessError, SimStartError
from .recording import joint_sample, NS_PER_S, vector_sample
from .services import ServicesMixin
from .waiting import last_line, START_TIMEOUT, WaitingMixin
from ..core.pacing import PublishGrid
from ..core.params import AXES
from ..core.settings import SIM_NODE_NAME
from ..nodes.qos import command_qos, lossless_qos, schedule_qos

DEFAULT_WALL_TIMEOUT = 90.0
"""s of wall time any one wait may take before it fails the test (the machine may be loaded)."""

_CLIENT_NUMBERS = itertools.count(1)


def _axis_index(axis: Union[int, str]) -> int:
    if isinstance(axis, str):
        return AXES.index(axis)
    return int(axis)


class SimClient(WaitingMixin, ServicesMixin, LockstepMixin):
    """
    Talk to one sim_node process over its topics, services and parameter services.

    Created by the ``transelevator_sim`` fixture (or :func:`transelevator_ros.testing.launch`)
    and connected: the sim is up, it has matched the client's readers and writers, and (in
    lockstep) the client holds the sample of the start state.

    :param process: the started sim_node process
    :param wall_timeout: s of wall time after which a wait fails (its safety deadline)
    """

    def __init__(self, process: SimProcess, wall_timeout: float = DEFAULT_WALL_TIMEOUT):
        self.process = process
        self.domain_id = process.domain_id
        self.namespace = process.namespace.rstrip('/') if process.namespace else ''
        self.fully_qualified_name = f'{self.namespace}/{SIM_NODE_NAME}'
        self.wall_timeout = float(wall_timeout)
        self.states: List = []
        """Every ``joint_states`` sample received, as :class:`JointSample`, in arrival order."""
        self.pots: List = []
        """Every ``pot_voltages`` sample received (Y1 Y2 Y3), as :class:`VectorSample`."""
        self.applied: List = []
        """Every ``applied_voltages`` record received (U1 U2 U3), as :class:`VectorSample`
        (an exact repeat of the previous record, which says nothing new, is left out)."""
        self.diagnostics: List = []
        """Every /diagnostics message received (all cranes of the domain), raw."""
        self._extra_nodes: List[Node] = []
        self._diagnostics_subscription = None
        self._sequence = {'states': 0, 'pots': 0}
        """Publication sequence numbers of the latest samples received (per writer)."""
        self._stopped_status: Optional[int] = None
        self._closed = False
        self.context = Context()
        with environment(isolation_overrides(self.domain_id)):
            rclpy.init(context=self.context, domain_id=self.domain_id)
        self.node = Node(f'transelevator_test_client_{next(_CLIENT_NUMBERS)}',
                         namespace=self.namespace or '/', context=self.context,
                         start_parameter_services=False, enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._make_endpoints()

    # --- set-up ------------------------------------------------------------------------------
    def _make_endpoints(self) -> None:
        node = self.node
        self._axis_publishers = [node.create_publisher(Float64, f'{axis}/voltage_cmd',
                                                       command_qos()) for axis in AXES]
        self._command = node.create_publisher(Float64MultiArray, 'voltage_cmd', command_qos())
        self._stamped = node.create_publisher(Vector3Stamped, 'voltage_cmd_stamped',
                                              schedule_qos())
        # in the order the sim publishes them (applied record, pots, joint states): rclpy's
        # executor serves ready subscriptions in creation order, so once a joint_states sample
        # is taken, the messages the sim published before it are taken too
        node.create_subscription(Vector3Stamped, 'applied_voltages', self._on_applied,
                                 lossless_qos())
        node.create_subscription(Vector3Stamped, 'pot_voltages', self._on_pots, lossless_qos())
        node.create_subscription(JointState, 'joint_states', self._on_joints, lossless_qos())
        self._reset_client = node.create_client(Trigger, 'reset')
        self._pause_client = node.create_client(SetBool, 'pause')
        self._parameters = AsyncParameterClient(node, self.fully_qualified_name)

    def _on_applied(self, message) -> None:
        record = vector_sample(message)
        if not self.applied or self.applied[-1] != record:  # a repeat says nothing new
            self.applied.append(record)

    def _on_pots(self, message, info) -> None:
        self.pots.append(vector_sample(message))
        self._sequence['pots'] = info['publication_sequence_number']

    def _on_joints(self, message, info) -> None:
        self.states.append(joint_sample(message))
        self._sequence['states'] = info['publication_sequence_number']

    def connect(self, start_timeout: float = START_TIMEOUT) -> 'SimClient':
        """
        Wait until the sim is up and has matched this client; read its rates; return self.

        :param start_timeout: s of wall time it gets to come up
        :raises SimStartError: the process exited while starting (its output in the error)
        """
        deadline, self.wall_timeout = self.wall_timeout, max(self.wall_timeout, start_timeout)
        try:
            self._start()
        finally:
            self.wall_timeout = deadline
        return self

    def _start(self) -> None:
        try:
            self.spin_until(lambda: (
                all(p.get_subscription_count() > 0 for p in self._axis_publishers)
                and self._command.get_subscription_count() > 0
                and self._stamped.get_subscription_count() > 0
                and self._reset_client.service_is_ready()
                and self._pause_client.service_is_ready()
                and self._parameters.services_are_ready()),
                message='sim_node did not come up (subscriptions and services)')
        except SimProcessError as exc:
            raise SimStartError(
                f'sim_node could not start (status {self.process.poll()}): '
                f'{last_line(self.process.output())}', self.process.poll(),
                self.process.output()) from exc
        # before any service call: the sim's response writers must have matched this client's
        # response readers, or a reply can be lost (a service being "ready" says only that
        # this side has matched)
        self.wait_matched()
        values = self.get_parameters('physics_rate', 'publish_rate', 'lockstep',
                                     'command_timeout')
        self.physics_rate = float(values['physics_rate'])
        self.publish_rate = float(values['publish_rate'])
        self.lockstep = bool(values['lockstep'])
        self.command_timeout = float(values['command_timeout'])
        self.grid = PublishGrid(self.physics_rate, self.publish_rate)
        if self.lockstep:
            self._reset_at_start()
        else:
            self.spin_until(lambda: self.states, message='no first joint_states sample')

    def _reset_at_start(self) -> None:
        """
        Reset the waiting crane, so that every recording starts with the same sample 0.

        sim_node published sample 0 at start, which this client got if it was up first.  The
        reset republishes it (rest, 0 V, the noise restarted): it is the sample published after
        the ``samples published`` the sim reported before the call, and alone is kept.
        """
        values, _ = self.diagnostic_status('simulation')
        published = int(values['samples published'])
        self.reset()
        self.spin_until(lambda: self._sequence['states'] > published
                        and self._sequence['pots'] > published,
                        message='no sample of the reset state')
        del self.states[:-1], self.pots[:-1], self.applied[:-1]

    def wait_matched(self) -> None:
        """
        Make sure the sim has matched every reader of this Context created so far.

        Creates a new /diagnostics subscription and waits for a status of this sim on it:
        discovery data reaches the sim in the order the readers were created, so once this
        last one is matched, so are the others (nodes added to the client included).  The new
        subscription then records into :attr:`diagnostics` in place of the previous one.
        """
        probe = {'matched': False}

        def on_diagnostics(message):
            if probe['matched']:
                self.diagnostics.append(message)
            elif self._status_of(message, 'simulation') is not None:
                probe['matched'] = True
                if self._diagnostics_subscription is None:  # else the old one records it
                    self.diagnostics.append(message)
        subscription = self.node.create_subscription(
            DiagnosticArray, '/diagnostics', on_diagnostics,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.spin_until(lambda: probe['matched'],
                        message='no /diagnostics from the sim (it has not matched this client)')
        if self._diagnostics_subscription is not None:
            self.node.destroy_subscription(self._diagnostics_subscription)
        self._diagnostics_subscription = subscription

    def add_node(self, node: Node) -> None:
        """Spin ``node`` (made with ``context=sim.context``) in every wait; destroyed at close."""
        if node.context is not self.context:
            raise ValueError(f"node {node.get_name()} is not in this client's context: create "
                             f'it with context=sim.context')
        if node not in self._extra_nodes:
            self._extra_nodes.append(node)
            self.executor.add_node(node)

    @property
    def environment(self) -> dict:
        """Return an environment for another process on this crane's domain (loopback only)."""
        return isolated_environment(self.domain_id)

    # --- reading -----------------------------------------------------------------------------
    @property
    def time(self) -> Optional[float]:
        """Return the simulated time of the latest ``joint_states`` sample (s), None before."""
        return self.states[-1].t if self.states else None

    @property
    def latest_state(self):
        """Return the latest ``joint_states`` sample (:class:`JointSample`) or None."""
        return self.states[-1] if self.states else None

    @property
    def latest_position(self):
        """Return the latest positions x z y (m)."""
        return self.states[-1].position

    @property
    def latest_pots(self):
        """Return the latest potentiometer voltages Y1 Y2 Y3 (V) or None."""
        return self.pots[-1].values if self.pots else None

    @property
    def latest_applied(self):
        """Return the voltages applied now, U1 U2 U3 (V), from the applied record."""
        return self.applied[-1].values if self.applied else (0.0, 0.0, 0.0)

    # --- commands ----------------------------------------------------------------------------
    def send_axis(self, axis: Union[int, str], volts: float) -> None:
        """Publish ``volts`` on ``{x,z,y}/voltage_cmd`` (axis 'x' 'z' 'y' or 0 1 2)."""
        self._axis_publishers[_axis_index(axis)].publish(Float64(data=float(volts)))

    def send(self, voltages: Sequence[float]) -> None:
        """Publish ``voltage_cmd`` [U1 U2 U3] (in lockstep: the command for the latest sample)."""
        self._command.publish(Float64MultiArray(data=[float(v) for v in voltages]))

    def send_stamped(self, t: float, voltages: Sequence[float]) -> None:
        """Publish ``voltage_cmd_stamped``: U1 U2 U3 from simulated time ``t`` (s) on."""
        self._send_at_ns(round(float(t) * NS_PER_S), voltages)

    def _send_at_ns(self, stamp: int, voltages: Sequence[float]) -> None:
        from ..nodes.sim_outputs import time_msg, vector_msg
        self._stamped.publish(vector_msg(time_msg(stamp), [float(v) for v in voltages]))

    # --- the end -----------------------------------------------------------------------------
    def stop(self, sig: Optional[int] = None) -> int:
        """Stop the sim process now (SIGINT by default) and its group; return its status."""
        import signal as signals
        self._stopped_status = self.process.stop(signals.SIGINT if sig is None else sig)
        return self._stopped_status

    def close(self, expected_status: Optional[int] = 0) -> Optional[int]:
        """
        Shut the client down and stop the sim (if :meth:`stop` did not); return its status.

        :raises SimProcessError: it exited with another status than ``expected_status`` (None
            accepts any), or a process of its group survived
        """
        if self._closed:
            return self.process.poll()
        self._closed = True
        try:
            for node in [self.node] + self._extra_nodes:
                self.executor.remove_node(node)
                node.destroy_node()
            self.executor.shutdown()
        finally:
            rclpy.try_shutdown(context=self.context)
            if self._stopped_status is not None:
                self.process.stop()
                return self._stopped_status
            status = self.process.stop()
        if expected_status is not None and status != expected_status:
            raise SimProcessError(f'sim_node exited with status {status} (expected '
                                  f'{expected_status}); its output:\n'
                                  f'{self.process.output()[-4000:]}')
        return status

    def __repr__(self) -> str:
        return f'<SimClient {self.fully_qualified_name} domain={self.domain_id} t={self.time}>'
