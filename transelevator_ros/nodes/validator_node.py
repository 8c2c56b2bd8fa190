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
:mod:`~transelevator_ros.core.recording` (counts, the streaming eq. 52 of
:mod:`~transelevator_ros.core.scoring` on the stamps, the figure's bounded traces),
:mod:`~transelevator_ros.core.drive_protocol` (schedule, reset marker, window),
:mod:`~transelevator_ros.core.bagio` (the bag, written as messages come),
:mod:`~transelevator_ros.core.report` and :mod:`~transelevator_ros.core.figure` (the end).

It subscribes (relative names, so it follows a namespace) to ``pot_voltages`` (Y),
``applied_voltages`` (U as applied) and ``joint_states``, all stamped in simulated time, and,
for the bag and for a rig without an applied record, to the command topics and the per-axis
potentiometer topics; every message received goes into a rosbag2 bag (MCAP) under
``output_dir/bag``.  In drive mode it resets the simulator and applies the input schedule at
intended simulated times as ``voltage_cmd_stamped``
(:mod:`~transelevator_ros.nodes.validator_drive`); otherwise it records passively.  At the
end, or on SIGINT/SIGTERM, it closes the bag and writes ``report.json``, ``report.png`` and a
table in the log.

Output directory (:mod:`~transelevator_ros.core.outdir`): a rerun into an ``output_dir``
that holds an earlier run's results refuses at start and writes nothing; no file is ever
replaced.  A feature whose Python package is missing (the bag: mcap, rosbags; the figure:
matplotlib) stops the run at start with one line naming it (exit 2).

Exit status (:mod:`~transelevator_ros.core.report`): 0 scored, 1 ``rmse_y`` above a set
``max_rmse_y``, 2 nothing could be scored or the run is incomplete, 3 interrupted (SIGINT,
SIGTERM) before the duration ended; the report says why (docs/exit-codes.md).
"""

import datetime
from pathlib import Path
import signal
import sys
import time
from typing import Dict, Optional, Sequence

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .parameter_check import applying_files, unknown_in
from .spinning import non_ros_arguments, params_files
from .validator_drive import PhasesMixin
from .validator_topics import TopicsMixin
from ..core import optional, outdir
from ..core.drive_protocol import (DriveSchedule, schedule_from_csv, schedule_from_reference,
                                   ScheduleError)
from ..core.parameter_names import unknown_message
from ..core.recording import CLOCK_MISMATCH_NS
from ..core.reference import load_reference, Reference, ReferenceDataError
from ..core.report import (
    analyse, base_report, EXIT_INCOMPLETE, EXIT_OK, RunFacts, settle, table, to_json)
from ..core.settings import VALIDATOR_NODE_NAME
from ..core.validator_config import check_parameters, NUMERIC, PARAMETERS, usage

__all__ = ['main', 'make_executor', 'PARAMETERS', 'ValidatorNode']


class SetupError(ValueError):
    """A parameter, reference, dependency or output directory that prevents the run."""


class ValidatorNode(PhasesMixin, TopicsMixin, Node):
    """Record one crane, optionally drive it, and score it with eq. 52 (module docstring)."""

    def __init__(self, process_args: Sequence[str] = (), **kwargs):
        super().__init__(VALIDATOR_NODE_NAME, **kwargs)
        self.process_args = list(process_args)
        """The process's arguments (``-p`` and params files for the parameter check)."""
        self.cfg: Dict = {}
        self.finished = self.stop_requested = self.recording = False
        self.taking_unstamped = self.paused_by_us = False
        self.run = RunFacts(mode='passive')
        self.bag = None
        self.channels: Dict[str, int] = {}
        self.output_dir: Optional[Path] = None
        self.reference: Optional[Reference] = None
        self.schedule: Optional[DriveSchedule] = None
        self.setup_error: Optional[str] = None
        self.phase = 'setup'
        self.messages_taken = 0
        """Messages taken from the readers so far (:func:`drain` watches it)."""
        self.last_message_wall = self.phase_started = self.last_window_message = \
            time.monotonic()
        self.known_gids: Optional[set] = None
        self.latest_stamp: Optional[int] = None
        self.marker = self.sender = self.pause_client = self.parameters_client = None
        self.stamped_publisher = None
        self.sim_lockstep: Optional[bool] = None
        self.sim_period: Optional[int] = None
        self.sim_timeout: Optional[float] = None
        self.pre_t0 = []
        self._future = None
        self.report: Optional[Dict] = None
        try:
            self._declare()
            self._check_dependencies()
            self.output_dir = self._prepare_output()
            self.reference = self._load_reference()
            self.schedule = self._load_schedule()
            self._create_interfaces()
            self._start_bag()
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
        unknown = unknown_in(self, self.process_args)
        if unknown:
            raise SetupError(unknown_message(unknown, PARAMETERS))
        applying_files([self], params_files(self.process_args))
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

    def _load_schedule(self) -> Optional[DriveSchedule]:
        if not self.cfg['drive']:
            return None
        try:
            schedule = (schedule_from_csv(Path(self.cfg['inputs']).expanduser())
                        if self.cfg['inputs'] else schedule_from_reference(self.reference))
        except ScheduleError as exc:
            raise SetupError(f'inputs: {exc}') from None
        self.run.drive = {'schedule': schedule.source, 'change_points': int(len(schedule.times)),
                          'protocol': 'unknown'}
        return schedule

    def _start_bag(self) -> None:
        from ..core.bagio import BagError
        try:
            self._open_bag()
        except BagError as exc:
            raise SetupError(str(exc)) from None

    def _create_interfaces(self) -> None:
        try:
            self._create_endpoints()
        except Exception as exc:  # noqa: B902 (invalid topic or service names)
            raise SetupError(f'topic or service names: {exc}') from None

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
        states = self.rec.chosen.name != 'received' or abs(
            report.get('clock_offset_ns', CLOCK_MISMATCH_NS)) < CLOCK_MISMATCH_NS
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
        self.run.cut_short = self.stop_requested and self.cfg['duration'] > 0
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
        written = self._publish(self.output_dir / 'report.json', to_json(report))
        if not written:
            status = report['exit_status'] = EXIT_INCOMPLETE
            report['status'] = 'incomplete'
        self.get_logger().info(table(report, self.output_dir, written))
        return status


DRAIN_LIMIT_S = 2.0
"""Longest time a stop request spends taking the messages the readers already hold."""


def drain(executor, node: ValidatorNode) -> None:
    """
    Take the messages the readers already hold before a stop: what was delivered is kept.

    A sample the simulator published before the signal may sit in a reader, not yet taken
    (a process behind on a loaded machine); spinning without waiting takes one callback at a
    time, until three in a row take no message or :data:`DRAIN_LIMIT_S` passes.
    """
    deadline = time.monotonic() + DRAIN_LIMIT_S
    idle = 0
    while idle < 3 and time.monotonic() < deadline:
        before = node.messages_taken
        executor.spin_once(timeout_sec=0.0)
        idle = idle + 1 if node.messages_taken == before else 0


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
    never interrupts a bag write or the bag's close: the loop then takes what its readers
    already hold (:func:`drain`, at most 2 s) and ends, the bag is closed and the report
    written in ``finally``.  Further signals change nothing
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
        node = ValidatorNode(process_args=sys.argv if args is None else args)
        executor = make_executor(node) if node.setup_error is None else None
        if executor is not None:
            executor.add_node(node)
            while rclpy.ok() and not node.finished:
                executor.spin_once(timeout_sec=0.05)
                if node.stop_requested and not node.finished:
                    drain(executor, node)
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
