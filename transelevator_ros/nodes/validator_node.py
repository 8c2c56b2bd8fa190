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
The validator: records one crane's topics and scores them with eq. 52 against a reference.

Node ``transelevator_validator``, a thin adapter: parameters, subscriptions, timers and
signals here; what the messages feed is rclpy-free in ``transelevator_ros.core``:
:mod:`~transelevator_ros.core.recording` (counts, stamps, the streaming eq. 52 of
:mod:`~transelevator_ros.core.scoring`, the figure's bounded traces),
:mod:`~transelevator_ros.core.bagio` (the bag, written as messages come),
:mod:`~transelevator_ros.core.report` and :mod:`~transelevator_ros.core.figure` (the end).

It subscribes (relative names, so it follows a namespace) to the three command topics
(U1..U3), the three potentiometer topics (Y1..Y3) and ``joint_states`` with
:func:`transelevator_ros.nodes.qos.record_qos`, and writes every message received into a
rosbag2 bag (MCAP) under ``output_dir/bag``.  In drive mode it first pauses and resets the
simulator and publishes the reference's input profile for ``duration`` seconds
(:mod:`~transelevator_ros.nodes.validator_drive`); otherwise it records passively.  At the
end, or on SIGINT/SIGTERM, it closes the bag and writes ``report.json``, ``report.png`` and
a table in the log.

Output directory (:mod:`~transelevator_ros.core.outdir`): a rerun into an ``output_dir``
that holds an earlier run's results refuses at start and writes nothing; no file is ever
replaced.  A feature whose Python package is missing (the bag: mcap, rosbags; the figure:
matplotlib) stops the run at start with one line naming it (exit 2).

Exit status (:mod:`~transelevator_ros.core.report`): 0 scored, 1 ``rmse_y`` above a set
``max_rmse_y``, 2 nothing could be scored or the run is incomplete; the report says why.
"""

import datetime
from pathlib import Path
import signal
import sys
import time
from typing import Dict, Optional

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from .qos import command_qos, record_qos
from .spinning import non_ros_arguments
from .validator_drive import PhasesMixin
from ..core import optional, outdir
from ..core.recording import CLOCK_MISMATCH_NS, Recording
from ..core.reference import load_reference, Reference, ReferenceDataError
from ..core.report import (
    analyse, base_report, EXIT_INCOMPLETE, EXIT_OK, RunFacts, settle, table, to_json)
from ..core.settings import VALIDATOR_NODE_NAME
from ..core.validator_config import check_parameters, NUMERIC, PARAMETERS, usage

__all__ = ['main', 'make_executor', 'PARAMETERS', 'ValidatorNode']


class SetupError(ValueError):
    """A parameter, reference, dependency or output directory that prevents the run."""


def _sequence(info) -> int:
    return int(info['publication_sequence_number'] or 0) if info else 0


class ValidatorNode(PhasesMixin, Node):
    """Record one crane, optionally drive it, and score it with eq. 52 (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(VALIDATOR_NODE_NAME, **kwargs)
        self.cfg: Dict = {}
        self.finished = self.stop_requested = self.recording = False
        self.run = RunFacts(mode='passive')
        self.bag = None
        self.channels: Dict[str, int] = {}
        self.output_dir: Optional[Path] = None
        self.reference: Optional[Reference] = None
        self.setup_error: Optional[str] = None
        self.phase = 'setup'
        self.last_message_wall = self.phase_started = time.monotonic()
        self.known_gids: Optional[set] = None
        self.command_publishers = []
        self._future = self._command_timer = None
        self.report: Optional[Dict] = None
        try:
            self._declare()
            self._check_dependencies()
            self.output_dir = self._prepare_output()
            self.reference = self._load_reference()
            self._create_interfaces()
            self._open_bag()
        except SetupError as exc:
            self.setup_error = str(exc)
            self.get_logger().error(self.setup_error)
            self.finished = True
            return
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._tick, clock=steady)
        self.create_timer(1.0, self._poll_graph, clock=steady)
        self.get_logger().info(
            f'{self.run.mode} mode, reference {self.reference.name!r}, duration '
            f'{self.cfg["duration"]} s, output {self.output_dir}')

    # --- setup -----------------------------------------------------------------------------
    def _declare(self) -> None:
        errors = []
        for name, (default, description) in PARAMETERS.items():
            descriptor = ParameterDescriptor(description=description, read_only=True,
                                             dynamic_typing=name in NUMERIC)
            try:
                self.cfg[name] = self.declare_parameter(name, default, descriptor).value
            except Exception as exc:  # noqa: B902 (rclpy raises several types for a bad value)
                errors.append(f'parameter {name}: {exc}')
        if errors:
            raise SetupError(errors[0])
        try:
            self.cfg = check_parameters(self.cfg)
        except ValueError as exc:
            raise SetupError(str(exc)) from None
        self.run.mode = 'drive' if self.cfg['drive'] else 'passive'

    def _check_dependencies(self) -> None:
        features = [name for name, wanted in (('recording', True),
                                              ('bag', self.cfg['write_bag']),
                                              ('figure', self.cfg['write_figure'])) if wanted]
        reference = Path(str(self.cfg['reference'])).expanduser()
        if reference.is_dir() or reference.suffix in ('.mcap', '.db3'):
            features.append('bag_reference')
        found = optional.missing(features)
        if found:
            raise SetupError(optional.explain(*found[0]))

    def _prepare_output(self) -> Path:
        name = self.cfg['output_dir'] or datetime.datetime.now(
            datetime.timezone.utc).strftime('validation_%Y%m%dT%H%M%SZ')
        try:
            return outdir.prepare(name)
        except OSError as exc:
            raise SetupError(str(exc)) from None

    def _load_reference(self) -> Reference:
        try:
            return load_reference(self.cfg['reference'], self.cfg['reference_input_topics'],
                                  self.cfg['reference_output_topics'])
        except ReferenceDataError as exc:
            raise SetupError(f'reference: {exc}') from None

    def _create_interfaces(self) -> None:
        try:
            self._create_endpoints()
        except Exception as exc:  # noqa: B902 (invalid topic or service names)
            raise SetupError(f'topic or service names: {exc}') from None

    def _create_endpoints(self) -> None:
        from ..core.cdr import Decoder
        self.decode = Decoder()
        with_info = self.cfg['executor'] == 'single'
        topics = {'u': [self.resolve_topic_name(t) for t in self.cfg['command_topics']],
                  'y': [self.resolve_topic_name(t) for t in self.cfg['output_topics']],
                  'joints': self.resolve_topic_name(self.cfg['joint_states_topic'])}
        self.rec = Recording({'u': self.reference.inputs, 'y': self.reference.outputs},
                             topics, use_sequence=with_info)
        self.output_subscriptions = {}
        for k, topic in enumerate(topics['u']):
            self.create_subscription(Float64, topic, self._callback(self._on_command, k,
                                                                    with_info),
                                     record_qos(), raw=True)
        for k, topic in enumerate(topics['y']):
            self.output_subscriptions[topic] = self.create_subscription(
                Float64, topic, self._callback(self._on_pot, k, with_info), record_qos(),
                raw=True)
        self.output_subscriptions[topics['joints']] = self.create_subscription(
            JointState, topics['joints'], self._callback(self._on_joints, None, with_info),
            record_qos(), raw=True)
        if self.cfg['drive']:
            self.command_publishers = [self.create_publisher(Float64, t, command_qos())
                                       for t in topics['u']]
            self.reset_client = self.create_client(Trigger, self.cfg['reset_service'])
            self._reset_name = self.resolve_service_name(self.cfg['reset_service'])
            self.pause_client = (self.create_client(SetBool, self.cfg['pause_service'])
                                 if self.cfg['pause_service'] else None)

    def _open_bag(self) -> None:
        if not self.cfg['write_bag']:
            return
        from ..core.bagio import BagError, BagWriter
        try:
            self.bag = BagWriter(self.output_dir / 'bag')
        except BagError as exc:
            raise SetupError(str(exc)) from None
        for counter in self.rec.counters['u'] + self.rec.counters['y']:
            self.channels[counter.topic] = self.bag.add_topic(counter.topic,
                                                              'std_msgs/msg/Float64')
        joints = self.rec.counters['joints'].topic
        self.channels[joints] = self.bag.add_topic(joints, 'sensor_msgs/msg/JointState')
        self.run.bag = str(self.output_dir / 'bag')

    # --- messages --------------------------------------------------------------------------
    def _callback(self, handler, k, with_info: bool):
        if with_info:
            return lambda raw, info: handler(k, raw, _sequence(info))
        return lambda raw: handler(k, raw, 0)

    def _receive(self, topic: str, raw: bytes) -> int:
        """Write a message to the bag; return its receive time (ns, ROS clock)."""
        now = self.get_clock().now().nanoseconds
        self.last_message_wall = time.monotonic()
        if self.bag is not None:
            try:
                self.bag.write(self.channels[topic], now, raw)
            except Exception as exc:  # noqa: B902 (disk full, ...): keep scoring
                self.run.bag_error = f'bag write failed: {exc}'
                self.get_logger().error(self.run.bag_error)
                bag, self.bag = self.bag, None
                bag.abort()
        return now

    def _first_message(self, now: int) -> None:
        if self.run.t0 is None and not self.cfg['drive']:
            self._start_recording(now, 'first message received')
            self.get_logger().info('first message received: recording')

    def _on_command(self, k: int, raw: bytes, sequence: int) -> None:
        counter = self.rec.counters['u'][k]
        counter.received(sequence)
        now = self._receive(counter.topic, raw)
        if self.recording:
            self._first_message(now)
            self.rec.on_command(k, now, sequence, self.decode.float64(raw))

    def _on_pot(self, k: int, raw: bytes, sequence: int) -> None:
        counter = self.rec.counters['y'][k]
        counter.received(sequence)
        now = self._receive(counter.topic, raw)
        if self.recording:
            self._first_message(now)
            reason = self.rec.on_pot_voltage(k, now, sequence, self.decode.float64(raw))
            if reason:
                self._restart(counter.topic, reason)

    def _on_joints(self, _, raw: bytes, sequence: int) -> None:
        counter = self.rec.counters['joints']
        counter.received(sequence)
        now = self._receive(counter.topic, raw)
        if self.recording:
            self._first_message(now)
            reason = self.rec.on_joint_states(now, sequence, *self.decode.joint_state(raw))
            if reason:
                self._restart(counter.topic, reason)

    def _restart(self, topic: str, reason: str) -> None:
        if not self.recording:
            return
        at = self.get_clock().now().nanoseconds
        self.run.restarts.append({'topic': topic, 'reason': reason, 'received_ns': at})
        self.get_logger().error(f'simulator restart detected on {topic}: {reason}; '
                                'stopping (the report covers the data before it)')
        self._finish_phase('restart')

    def _poll_graph(self) -> None:
        if self.finished or not self.recording:
            return
        topic = self.rec.counters['joints'].topic
        try:
            gids = {bytes(i.endpoint_gid) for i in self.get_publishers_info_by_topic(topic)}
        except Exception:  # noqa: B902 (graph query during shutdown)
            return
        if self.known_gids is None:
            self.known_gids = gids or None
        elif gids - self.known_gids:
            self._restart(topic, 'the joint_states publisher was replaced (new DDS GID): a '
                          'new simulator process')

    # --- the end ---------------------------------------------------------------------------
    def _close_bag(self) -> None:
        bag, self.bag = self.bag, None
        if bag is None:
            return
        try:
            bag.close()
        except Exception as exc:  # noqa: B902 (report it: the bag is recoverable)
            self.run.bag_error = f'bag close failed: {exc}'
            bag.abort()

    def _error_report(self) -> int:
        """Report a setup error, only into a directory free of earlier results."""
        self.report = {'status': 'error', 'error': self.setup_error,
                       'exit_status': EXIT_INCOMPLETE}
        directory = self.output_dir
        if directory is None and self.cfg.get('output_dir'):
            try:
                directory = outdir.prepare(self.cfg['output_dir'])
            except (OSError, TypeError):
                directory = None
        if directory is not None:
            self._publish(directory / 'report.json', to_json(self.report))
        return EXIT_INCOMPLETE

    def _publish(self, path: Path, text: str) -> bool:
        try:
            outdir.publish(path, lambda stream: stream.write(text))
            return True
        except OSError as exc:
            self.get_logger().error(f'cannot write {path}: {exc.strerror or exc}')
            return False

    def _figure(self, report: Dict, scores) -> None:
        from ..core import figure
        path = self.output_dir / 'report.png'
        states = abs(report.get('clock_offset_ns', CLOCK_MISMATCH_NS)) < CLOCK_MISMATCH_NS
        try:
            outdir.publish(path, lambda stream: figure.draw(
                stream, self.rec, scores.window, self.run.t0, report.get('rmse_u'),
                report.get('rmse_y'), states), binary=True)
            report['figure'] = str(path)
        except Exception as exc:  # noqa: B902 (disk full, a plotting error: say so)
            report['figure_error'] = str(exc)
            self.run.missing.append(f'figure {path} not written: {exc}')

    def finish(self) -> int:
        """Close the bag, analyse, write the figure and report; return the exit status."""
        self.recording = False
        self._close_bag()
        if self.setup_error is not None:
            return self._error_report()
        self.run.interrupted = self.stop_requested
        if self.run.bag_error:
            self.run.missing.append(f'bag: {self.run.bag_error}')
        try:
            report, scores = analyse(self.cfg, self.reference, self.rec, self.run)
        except Exception as exc:  # noqa: B902 (never a traceback instead of a report)
            self.run.missing.append(f'analysis failed: {exc}')
            report, scores = base_report(self.cfg, self.reference, self.rec, self.run), None
        if self.cfg['write_figure'] and scores is not None and scores.window is not None:
            self._figure(report, scores)
        status = settle(report, self.run, self.cfg['max_rmse_y'])
        self.report = report
        if not self._publish(self.output_dir / 'report.json', to_json(report)):
            status = EXIT_INCOMPLETE
        self.get_logger().info(table(report, self.output_dir))
        return status


def make_executor(node: ValidatorNode, context=None):
    """Create the executor named by the node's ``executor`` parameter."""
    if node.cfg.get('executor') == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def main(args=None):
    """
    Run the validator until its duration ends or SIGINT/SIGTERM; return the exit status.

    rclpy's own signal handlers are replaced by ones that only set a flag, so that a signal
    never interrupts a bag write or the bag's close: the loop then ends within 50 ms, the
    bag is closed and the report written in ``finally``.  Further signals change nothing
    (SIGKILL is the way to end a hung process; see
    :func:`transelevator_ros.core.bagio.recover_bag`).
    """
    try:
        own = non_ros_arguments(args, sys.argv)
    except Exception as exc:  # noqa: B902  rcl parses --params-file here (RCLInvalidROSArgsError,
        # which rclpy exports under no public name)
        print(f'validator_node: cannot start: {" ".join(str(exc).split())}', file=sys.stderr)
        return EXIT_INCOMPLETE
    if own:
        print(usage(), file=sys.stdout if own in (['-h'], ['--help']) else sys.stderr)
        return EXIT_OK if own in (['-h'], ['--help']) else EXIT_INCOMPLETE
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    status = EXIT_INCOMPLETE

    def request_stop(signum, frame):
        if node is None:
            raise KeyboardInterrupt  # still starting: nothing recorded yet
        node.stop_requested = True

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = ValidatorNode()
        executor = make_executor(node) if node.setup_error is None else None
        if executor is not None:
            executor.add_node(node)
            while rclpy.ok() and not node.finished:
                executor.spin_once(timeout_sec=0.05)
                if node.stop_requested and not node.finished:
                    node._finish_phase('stop requested (signal)')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            status = node.finish()
            node.destroy_node()
        rclpy.try_shutdown()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return status


if __name__ == '__main__':
    sys.exit(main())
