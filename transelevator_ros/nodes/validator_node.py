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

Node ``transelevator_validator``.  It subscribes (relative names, so it follows a namespace)
to the three command topics (U1..U3), the three potentiometer topics (Y1..Y3) and
``joint_states``, with :func:`transelevator_ros.qos.record_qos` (reliable, deep), and keeps
every message both in memory and in a rosbag2 bag (MCAP storage, written with ``rosbags``)
under ``output_dir/bag``.  In drive mode it first pauses and resets the simulator, waits
until the simulator's subscriptions match its command publishers, then publishes the
reference's input profile for ``duration`` seconds; otherwise it records passively.  At the
end, or on SIGINT/SIGTERM, it closes the bag and writes ``report.json``, ``report.png`` and a
table in the log (see README.md, section validator_node).

Time base: the simulator's time.  ``joint_states`` carry the simulator's stamps; the
potentiometer messages (std_msgs/Float64, no header) get the stamp of the ``joint_states``
message published in the same tick, matched by DDS publication sequence number (the
simulator publishes one message per output topic per tick); commands, and any sample
without a match, get their receive time on the validator's ROS clock (the simulator's time
when it publishes ``/clock`` and the validator runs with ``use_sim_time``).  Signals are
then held between samples and integrated exactly (:mod:`transelevator_ros.metrics`).

Exit status: 0 scored (and within ``max_rmse_y`` if set), 1 ``rmse_y`` above a set
``max_rmse_y``, 2 nothing could be scored or the run is incomplete (bad parameter or
reference, no simulator, no messages, a simulator restart); the report says why.
"""

import array
import datetime
import json
import math
import os
from pathlib import Path
import re
import signal
import struct
import sys
import time
from typing import Dict, List, Optional, Tuple

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from .qos import command_qos, record_qos
from ..core import paper
from ..core.files import atomic_write
from ..core.metrics import (
    count_gaps, find_restarts, make_signal, NS_PER_S, overlap_window, rmse, shifted,
    stamps_by_sequence, ValidationError, Window)
from ..core.reference import (
    DEFAULT_INPUT_TOPICS, DEFAULT_OUTPUT_TOPICS, load_reference, Reference,
    ReferenceDataError)
from ..core.settings import VALIDATOR_NODE_NAME

EXIT_OK, EXIT_THRESHOLD, EXIT_INCOMPLETE = 0, 1, 2
EXECUTORS = ('single', 'events')
RESET_TIME = re.compile(r'at simulated time ([0-9]+(?:\.[0-9]*)?) s')
"""sim_node's reset response: the simulated time of the reset."""
CLOCK_MISMATCH_NS = NS_PER_S // 2
"""|receive time - joint_states stamp| above this (median) means the clocks differ."""
SETTLE_S = 0.3
"""Wall time given to in-flight messages and commands while the simulator is paused."""

PARAMETERS = {
    'reference': ('paper', "'paper', a CSV file t,U1,U2,U3,Y1,Y2,Y3 or a rosbag2 bag"),
    'reference_input_topics': (list(DEFAULT_INPUT_TOPICS),
                               'input (U1..U3) topics in a reference bag'),
    'reference_output_topics': (list(DEFAULT_OUTPUT_TOPICS),
                                'output (Y1..Y3) topics in a reference bag'),
    'drive': (False, 'reset the simulator and publish the reference inputs'),
    'duration': (10.0, 's of recording (ROS clock); 0 = until stopped (passive only)'),
    'output_dir': ('', 'directory for report.json, report.png and bag/ (empty: '
                   './validation_<UTC time>)'),
    'max_rmse_y': (0.0, 'V: exit status 1 when rmse_y exceeds it (0 = no threshold)'),
    'command_topics': (list(DEFAULT_INPUT_TOPICS), 'command topics U1..U3 (Float64, V)'),
    'output_topics': (list(DEFAULT_OUTPUT_TOPICS), 'potentiometer topics Y1..Y3 (Float64, V)'),
    'joint_states_topic': ('joint_states', 'sensor_msgs/JointState of the simulator'),
    'reset_service': ('reset', 'std_srvs/Trigger of the simulator (drive mode)'),
    'pause_service': ('pause', "std_srvs/SetBool of the simulator (drive mode; '' = none)"),
    'command_rate': (20.0, 'Hz (ROS clock): rate of the command messages in drive mode'),
    'startup_timeout': (10.0, 's (wall): wait for the simulator or a first message; also '
                        'the longest silence tolerated while recording'),
    'executor': ('single', '"single" (SingleThreadedExecutor: sequence numbers, exact '
                 'stamps) or "events" (EventsExecutor: higher rates, receive-time stamps)'),
    'write_bag': (True, 'write the rosbag2 bag'),
    'write_figure': (True, 'write report.png'),
}
"""Parameter name: (default, description).  All read-only."""

NUMERIC = ('duration', 'max_rmse_y', 'command_rate', 'startup_timeout')


JOINT_VALUES = 9
"""Floats kept per joint_states message: position, velocity, effort of x, z, y."""


class SetupError(ValueError):
    """A parameter, reference or output directory that prevents the run (one line)."""


class Stream:
    """
    In-memory recording of one topic, in arrival order, in compact typed arrays.

    ``received``, ``sequence``, ``stamps``: int64 per message; ``values``: float64, one per
    message for a Float64 topic, :data:`JOINT_VALUES` per message for joint_states (position,
    velocity, effort of x z y; NaN where a message has fewer).  About 24 bytes per Float64
    message and 96 per joint_states message (measured in bench/soak.py).
    """

    def __init__(self, topic: str, label: str):
        self.topic = topic
        self.label = label
        self.received = array.array('q')
        self.sequence = array.array('q')
        self.values = array.array('d')
        self.stamps = array.array('q')
        self.total = 0
        self.first_sequence = 0
        self.last_sequence = 0

    def count(self, info) -> int:
        """Count a received message; return its publication sequence number (0: unknown)."""
        self.total += 1
        sequence = int(info['publication_sequence_number'] or 0) if info else 0
        if sequence:
            if not self.first_sequence:
                self.first_sequence = sequence
            self.last_sequence = sequence
        return sequence

    def clear(self):
        """Forget the samples (the total count stays)."""
        for samples in (self.received, self.sequence, self.values, self.stamps):
            del samples[:]

    def joint_values(self, n: int) -> np.ndarray:
        """Return the first ``n`` joint_states samples as an (n, 3, 3) array [field, axis]."""
        # slice first: a copy, so the live array can still grow (no exported buffer)
        return np.frombuffer(self.values[:n * JOINT_VALUES], dtype=np.float64).reshape(
            n, 3, 3)


def _float64_value(raw: bytes) -> float:
    # CDR: 4-byte encapsulation header (byte 1: 1 = little endian), then the float64
    return struct.unpack_from('<d' if raw[1] == 1 else '>d', raw, 4)[0]


class ValidatorNode(Node):
    """Record one crane, optionally drive it, and score it with eq. 52 (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(VALIDATOR_NODE_NAME, **kwargs)
        self.cfg: Dict = {}
        self.finished = False
        self.stop_requested = False
        self.missing: List[str] = []
        self.restarts: List[Dict] = []
        self.bag_writer = None
        self.bag_connections: Dict[str, object] = {}
        self.bag_error: Optional[str] = None
        self.output_dir: Optional[Path] = None
        self.reference: Optional[Reference] = None
        self.setup_error: Optional[str] = None
        self.t0: Optional[int] = None
        self.t_end: Optional[int] = None
        self.phase = 'setup'
        self.recording = False
        self.last_message_wall = time.monotonic()
        self.phase_started = time.monotonic()
        self.known_gids: Optional[set] = None
        self._future = None
        self._command_timer = None
        self.report: Optional[Dict] = None
        self.exit_status = EXIT_INCOMPLETE
        try:
            self._declare()
            self._setup_output()
            self.reference = self._load_reference()
            try:
                self._create_interfaces()
            except Exception as exc:  # noqa: B902 (invalid topic or service names)
                raise SetupError(f'topic or service names: {exc}') from None
            self._open_bag()
        except SetupError as exc:
            self.setup_error = str(exc)
            self.get_logger().error(self.setup_error)
            self.finished = True
            if self.output_dir is None and self.cfg.get('output_dir'):
                try:  # somewhere to put the error report, if the user named it
                    Path(self.cfg['output_dir']).expanduser().mkdir(parents=True,
                                                                    exist_ok=True)
                    self.output_dir = Path(self.cfg['output_dir']).expanduser()
                except (OSError, TypeError):
                    pass
            return
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._tick, clock=steady)
        self.create_timer(1.0, self._poll_graph, clock=steady)
        mode = 'drive' if self.cfg['drive'] else 'passive'
        self.get_logger().info(
            f'{mode} mode, reference {self.reference.name!r}, duration {self.cfg["duration"]} '
            f's, output {self.output_dir}')

    # --- setup -----------------------------------------------------------------------------
    def _declare(self):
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
        for name in NUMERIC:
            value = self.cfg[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or value < 0:
                raise SetupError(f'parameter {name} must be a finite number >= 0, got '
                                 f'{value!r}')
            self.cfg[name] = float(value)
        if self.cfg['command_rate'] <= 0:
            raise SetupError('parameter command_rate must be > 0 Hz')
        if self.cfg['drive'] and self.cfg['duration'] <= 0:
            raise SetupError('parameter duration must be > 0 s in drive mode')
        if self.cfg['executor'] not in EXECUTORS:
            raise SetupError(f'parameter executor must be one of {EXECUTORS}, got '
                             f'{self.cfg["executor"]!r}')
        for name in ('command_topics', 'output_topics', 'reference_input_topics',
                     'reference_output_topics'):
            value = list(self.cfg[name])
            if len(value) != 3 or not all(isinstance(v, str) and v for v in value):
                raise SetupError(f'parameter {name} must list 3 topic names, got {value!r}')
            self.cfg[name] = value

    def _setup_output(self):
        name = self.cfg['output_dir'] or datetime.datetime.now(
            datetime.timezone.utc).strftime('validation_%Y%m%dT%H%M%SZ')
        path = Path(name).expanduser()
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SetupError(f'output_dir {path}: cannot create ({exc.strerror})') from None
        if self.cfg['write_bag'] and (path / 'bag').exists():
            raise SetupError(f'output_dir {path} already holds a bag/ from an earlier run: '
                             'not overwriting, choose another output_dir')
        self.output_dir = path

    def _load_reference(self) -> Reference:
        try:
            return load_reference(self.cfg['reference'], self.cfg['reference_input_topics'],
                                  self.cfg['reference_output_topics'])
        except ReferenceDataError as exc:
            raise SetupError(f'reference: {exc}') from None

    def _create_interfaces(self):
        with_info = self.cfg['executor'] == 'single'
        self.commands = [Stream(self.resolve_topic_name(t), f'U{k + 1}')
                         for k, t in enumerate(self.cfg['command_topics'])]
        self.outputs = [Stream(self.resolve_topic_name(t), f'Y{k + 1}')
                        for k, t in enumerate(self.cfg['output_topics'])]
        self.joints = Stream(self.resolve_topic_name(self.cfg['joint_states_topic']),
                             'joint_states')
        self.subscriptions_by_topic = {}
        for stream in self.commands + self.outputs:
            self.subscriptions_by_topic[stream.topic] = self.create_subscription(
                Float64, stream.topic, self._float_callback(stream, with_info), record_qos(),
                raw=True)
        self.subscriptions_by_topic[self.joints.topic] = self.create_subscription(
            JointState, self.joints.topic, self._joint_callback(with_info), record_qos(),
            raw=True)
        self.command_publishers = []
        if self.cfg['drive']:
            self.command_publishers = [self.create_publisher(Float64, s.topic, command_qos())
                                       for s in self.commands]
            self.reset_client = self.create_client(Trigger, self.cfg['reset_service'])
            self._reset_name = self.resolve_service_name(self.cfg['reset_service'])
            self.pause_client = (self.create_client(SetBool, self.cfg['pause_service'])
                                 if self.cfg['pause_service'] else None)

    def _open_bag(self):
        if not self.cfg['write_bag']:
            return
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import get_typestore, Stores
        from rosbags.rosbag2.errors import WriterError
        typestore = get_typestore(Stores.ROS2_JAZZY)
        writer = Writer(self.output_dir / 'bag', version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            writer.open()
        except (WriterError, OSError) as exc:
            raise SetupError(f'bag {self.output_dir / "bag"}: {exc}') from None
        for stream in self.commands + self.outputs:
            self.bag_connections[stream.topic] = writer.add_connection(
                stream.topic, 'std_msgs/msg/Float64', typestore=typestore)
        self.bag_connections[self.joints.topic] = writer.add_connection(
            self.joints.topic, 'sensor_msgs/msg/JointState', typestore=typestore)
        self.bag_writer = writer

    # --- recording -------------------------------------------------------------------------
    def _write_bag(self, topic: str, stamp: int, raw: bytes):
        if self.bag_writer is None:
            return
        try:
            self.bag_writer.write(self.bag_connections[topic], stamp, raw)
        except Exception as exc:  # disk full, ...: stop writing, keep recording in memory
            self.bag_error = f'bag write failed: {exc}'
            self.get_logger().error(self.bag_error)
            self._close_bag()

    def _receive(self, stream: Stream, raw: bytes, info) -> Tuple[int, int]:
        """Count a message and write it to the bag; return (receive time ns, sequence)."""
        now = self.get_clock().now().nanoseconds
        self.last_message_wall = time.monotonic()
        sequence = stream.count(info)
        self._write_bag(stream.topic, now, raw)
        return now, sequence

    def _float_callback(self, stream: Stream, with_info: bool):
        def record(raw, info):
            now, sequence = self._receive(stream, raw, info)
            if not self.recording:
                return
            if stream in self.outputs and sequence and stream.sequence and \
                    sequence <= stream.sequence[-1]:
                self._restart(stream.topic, f'publication sequence number fell from '
                              f'{stream.sequence[-1]} to {sequence} (a new publisher)')
                return
            stream.received.append(now)
            stream.sequence.append(sequence)
            stream.values.append(_float64_value(raw))
            self._first_message(now)

        if with_info:
            return record
        return lambda raw: record(raw, None)

    def _joint_callback(self, with_info: bool):
        stream = self.joints

        def record(raw, info):
            now, sequence = self._receive(stream, raw, info)
            if not self.recording:
                return
            message = deserialize_message(raw, JointState)
            stamp = message.header.stamp.sec * NS_PER_S + message.header.stamp.nanosec
            if stream.stamps and stamp < stream.stamps[-1]:
                self._restart(stream.topic, f'stamp went back from {stream.stamps[-1]} to '
                              f'{stamp} ns (the simulator restarted or its time was reset)')
                return
            if sequence and stream.sequence and sequence <= stream.sequence[-1]:
                self._restart(stream.topic, f'publication sequence number fell from '
                              f'{stream.sequence[-1]} to {sequence} (a new publisher)')
                return
            stream.received.append(now)
            stream.sequence.append(sequence)
            stream.stamps.append(stamp)
            for field in (message.position, message.velocity, message.effort):
                row = list(field[:3])
                stream.values.extend(row + [math.nan] * (3 - len(row)))
            self._first_message(now)

        if with_info:
            return record
        return lambda raw: record(raw, None)

    def _first_message(self, now: int):
        if self.t0 is None and not self.cfg['drive']:
            self.t0 = now
            self.get_logger().info('first message received: recording')

    def _restart(self, topic: str, reason: str):
        if not self.recording:
            return
        at = self.get_clock().now().nanoseconds
        self.restarts.append({'topic': topic, 'reason': reason, 'received_ns': at})
        self.get_logger().error(f'simulator restart detected on {topic}: {reason}; '
                                'stopping (the report covers the data before it)')
        self.recording = False
        self._cut_at = {s.topic: len(s.received) for s in self._streams()}
        self._finish_phase('restart')

    def _flush_bag(self):
        """
        End the bag's current MCAP chunk and hand it to the OS (once a second).

        rosbags keeps a chunk (up to 1 MiB) in memory until it is full; a SIGKILL would lose
        it.  Closing it every second bounds that loss to one second: :func:`recover_bag`
        rebuilds a readable bag from the completed chunks.  Uses the MCAP writer's
        ``close_chunk`` (rosbags 0.11 internals); skipped when they are not there.
        """
        storage = getattr(self.bag_writer, 'storage', None)
        chunk = getattr(storage, 'chunk', None)
        if chunk is None or not hasattr(storage, 'close_chunk') or not getattr(chunk, 'msgs',
                                                                               None):
            return
        try:
            storage.close_chunk()
            storage.bio.flush()
        except Exception as exc:  # noqa: B902 (disk full, ...)
            self.bag_error = f'bag flush failed: {exc}'
            self.get_logger().error(self.bag_error)
            self._close_bag()

    def _poll_graph(self):
        if self.bag_writer is not None:
            self._flush_bag()
        if self.finished or not self.recording:
            return
        try:
            infos = self.get_publishers_info_by_topic(self.joints.topic)
        except Exception:  # noqa: B902 (graph query during shutdown)
            return
        gids = {bytes(i.endpoint_gid) for i in infos}
        if self.known_gids is None:
            if gids:
                self.known_gids = gids
            return
        if gids - self.known_gids:
            self._restart(self.joints.topic, 'the joint_states publisher was replaced (new '
                          'DDS GID): a new simulator process')

    def _streams(self):
        return self.commands + self.outputs + [self.joints]

    # --- drive / timing state machine (steady clock) ---------------------------------------
    def _finish_phase(self, why: str):
        if self.phase in ('done', 'stopping'):
            return
        self.recording = False
        self.get_logger().info(f'recording ended: {why}')
        if self.cfg['drive'] and self.command_publishers:
            try:
                for publisher in self.command_publishers:
                    publisher.publish(Float64(data=0.0))
            except Exception:  # noqa: B902 (context already shut down)
                pass
            # spin a little longer: the stop reaches the simulator (and the bag)
            self._enter('stopping')
            return
        self.phase = 'done'
        self.finished = True

    def _timed_out(self) -> bool:
        return time.monotonic() - self.phase_started > self.cfg['startup_timeout']

    def _enter(self, phase: str):
        self.phase = phase
        self.phase_started = time.monotonic()

    def _fail(self, message: str):
        self.missing.append(message)
        self.get_logger().error(message)
        self._finish_phase('failed')

    def _tick(self):
        if self.finished:
            return
        if self.phase == 'stopping':
            if time.monotonic() - self.phase_started >= SETTLE_S:
                self.phase = 'done'
                self.finished = True
            return
        if self.stop_requested:
            self._finish_phase('stop requested (signal)')
            return
        if self.cfg['drive']:
            self._drive_tick()
        else:
            self._passive_tick()

    def _passive_tick(self):
        if self.phase == 'setup':
            self.recording = True
            self._enter('waiting')
        if self.phase == 'waiting':
            if self.t0 is not None:
                self._enter('recording')
                self.last_message_wall = time.monotonic()
            elif self._timed_out():
                self._fail(f'no messages on any recorded topic within startup_timeout '
                           f'{self.cfg["startup_timeout"]} s')
            return
        self._check_recording()

    def _check_recording(self):
        duration = self.cfg['duration']
        now = self.get_clock().now().nanoseconds
        if duration > 0 and now - self.t0 >= int(duration * NS_PER_S):
            self.t_end = self.t0 + int(duration * NS_PER_S)
            self._finish_phase(f'duration {duration} s reached')
        elif time.monotonic() - self.last_message_wall > self.cfg['startup_timeout']:
            self.missing.append(f'no messages for {self.cfg["startup_timeout"]} s while '
                                'recording (simulator gone?)')
            self._finish_phase('silence')

    def _service_ready(self, client) -> bool:
        return client is not None and client.service_is_ready()

    def _drive_tick(self):
        phase = self.phase
        if phase == 'setup':
            self._enter('services')
            phase = 'services'
        if phase == 'services':
            if self._service_ready(self.reset_client):
                self.use_pause = self._service_ready(self.pause_client)
                if self.use_pause:
                    self._future = self.pause_client.call_async(SetBool.Request(data=True))
                    self._enter('pausing')
                else:
                    self._call_reset()
            elif self._timed_out():
                self._fail(f'simulator not found: no service {self._reset_name} '
                           f'within startup_timeout {self.cfg["startup_timeout"]} s')
        elif phase == 'pausing':
            if self._future.done():
                self._call_reset()
            elif self._timed_out():
                self._fail('the simulator did not answer the pause request')
        elif phase == 'resetting':
            if self._future.done():
                result = self._future.result()
                if result is None or not result.success:
                    message = result.message if result is not None else 'no response'
                    self._fail(f'the simulator refused the reset: {message}')
                    return
                self.reset_message = result.message
                self._enter('matching')
            elif self._timed_out():
                self._fail('the simulator did not answer the reset request')
        elif phase == 'matching':
            own = 1  # this node's own recording subscription on each command topic
            commands = all(p.get_subscription_count() > own for p in self.command_publishers)
            outputs = all(self.subscriptions_by_topic[s.topic].get_publisher_count() > 0
                          for s in self.outputs + [self.joints])
            if commands and outputs:
                self._enter('settling')
            elif self._timed_out():
                unmatched = [p.topic_name for p in self.command_publishers
                             if p.get_subscription_count() <= own]
                unmatched += [s.topic for s in self.outputs + [self.joints]
                              if self.subscriptions_by_topic[s.topic].get_publisher_count() == 0]
                self._fail(f'no simulator endpoints matched on {", ".join(unmatched)} within '
                           f'startup_timeout {self.cfg["startup_timeout"]} s')
        elif phase == 'settling':
            if time.monotonic() - self.phase_started < SETTLE_S:
                return
            for stream in self._streams():
                stream.clear()
            self.recording = True
            self._publish_profile(0)
            if self.use_pause:
                self._enter('commanding')
            else:
                self._start_drive()
        elif phase == 'commanding':
            # the first command reaches the paused simulator before time runs again
            if time.monotonic() - self.phase_started >= SETTLE_S:
                self.t0, self.t0_source = self._paused_start()
                self._future = self.pause_client.call_async(SetBool.Request(data=False))
                self._start_drive()
        elif phase == 'driving':
            self._check_recording()

    def _paused_start(self) -> Tuple[int, str]:
        """
        Return the time from which the first command acts: the paused simulator time.

        sim_node's reset response says ``at simulated time S s``; with ``use_sim_time`` that
        is the validator's time base (the ``/clock`` it publishes may lag it by up to one
        publish period, the last sample before the pause).  Otherwise the validator's clock.
        """
        now = self.get_clock().now().nanoseconds
        match = RESET_TIME.search(getattr(self, 'reset_message', '') or '')
        if match and self.get_parameter('use_sim_time').value:
            reported = round(float(match.group(1)) * NS_PER_S)
            if abs(reported - now) < NS_PER_S:  # a sanity bound on the parsed value
                return reported, 'simulated time in the reset response'
        return now, 'validator clock at the end of the pause'

    def _call_reset(self):
        self._future = self.reset_client.call_async(Trigger.Request())
        self._enter('resetting')

    def _start_drive(self):
        if self.t0 is None:
            self.t0 = self.get_clock().now().nanoseconds
            self.t0_source = 'validator clock at the first command'
        self._enter('driving')
        self.last_message_wall = time.monotonic()
        self._command_timer = self.create_timer(1.0 / self.cfg['command_rate'],
                                                self._command_tick)
        self.get_logger().info('driving: publishing the reference input profile')

    def _command_tick(self):
        if self.phase == 'driving' and self.t0 is not None:
            self._publish_profile(self.get_clock().now().nanoseconds - self.t0)

    def _publish_profile(self, t_ns: int):
        for publisher, value in zip(self.command_publishers, self.reference.input_at(t_ns)):
            publisher.publish(Float64(data=float(value)))

    # --- the end: bag, analysis, report ----------------------------------------------------
    def _close_bag(self):
        writer, self.bag_writer = self.bag_writer, None
        if writer is None:
            return
        try:
            writer.close()
        except Exception as exc:  # noqa: B902 (report it, leave no half-written metadata)
            self.bag_error = f'bag close failed: {exc}'
            try:
                writer.abort()
            except Exception:  # noqa: B902
                pass

    def finish(self) -> int:
        """Close the bag, analyse, write the report; return the process exit status."""
        self.recording = False
        self._close_bag()
        if self.setup_error is not None:
            self.report = {'status': 'error', 'error': self.setup_error,
                           'exit_status': EXIT_INCOMPLETE}
            if self.output_dir is not None:
                self._write_json()
            return EXIT_INCOMPLETE
        try:
            self.report = self._analyse()
        except Exception as exc:  # noqa: B902 (never a traceback instead of a report)
            self.missing.append(f'analysis failed: {exc}')
            self.report = self._base_report()
            self.report['status'] = 'incomplete'
        self.exit_status = self._exit_status(self.report)
        self.report['exit_status'] = self.exit_status
        self._write_json()
        if self.cfg['write_figure'] and self.report.get('window'):
            try:
                self._write_figure()
                self.report['figure'] = str(self.output_dir / 'report.png')
            except Exception as exc:  # noqa: B902
                self.report['figure_error'] = str(exc)
            self._write_json()
        self._log_table()
        return self.exit_status

    def _exit_status(self, report: Dict) -> int:
        if report['status'] != 'ok':
            return EXIT_INCOMPLETE
        limit = self.cfg['max_rmse_y']
        if limit > 0 and report.get('rmse_y') is not None and report['rmse_y'] > limit:
            report['status'] = 'threshold_failed'
            return EXIT_THRESHOLD
        return EXIT_OK

    def _base_report(self) -> Dict:
        ref = self.reference
        return {
            'status': 'incomplete',
            'rmse_u': None, 'rmse_y': None,
            'rmse_u_per_channel': None, 'rmse_y_per_channel': None,
            'final_errors_u': None, 'final_errors_y': None,
            'paper': {'table2': {'rmse_u': paper.TABLE2_RMSE['e_u'],
                                 'rmse_y': paper.TABLE2_RMSE['e_y'], 'where': 'Table 2'},
                      'final_y': list(paper.FIG6_FINAL_OUTPUTS),
                      'inputs': list(paper.EXPERIMENT_INPUTS)},
            'reference': {'source': ref.name, 'kind': ref.kind, 'constant': ref.constant,
                          'sources': ref.sources, 'table2': ref.table2},
            'parameters': {k: (list(v) if isinstance(v, (list, tuple)) else v)
                           for k, v in self.cfg.items()},
            'mode': 'drive' if self.cfg['drive'] else 'passive',
            'messages': {s.topic: {'received': s.total, 'in_recording': len(s.received),
                                   'lost': count_gaps(s.sequence),
                                   'first_sequence': s.first_sequence,
                                   'last_sequence': s.last_sequence}
                         for s in self._streams()},
            'interrupted': self.stop_requested,
            'restarts': self.restarts,
            'missing': self.missing,
            'warnings': [],
            'bag': str(self.output_dir / 'bag') if self.cfg['write_bag'] else None,
            'bag_error': self.bag_error,
            'window': None,
        }

    def _cut(self, stream: Stream) -> int:
        cut = getattr(self, '_cut_at', None)
        return cut.get(stream.topic, len(stream.received)) if cut else len(stream.received)

    def _analyse(self) -> Dict:
        report = self._base_report()
        if self.t0 is None:
            if not self.missing:
                self.missing.append('recording never started')
            return report
        joints_n = self._cut(self.joints)
        js_received = np.asarray(self.joints.received[:joints_n], dtype=np.int64)
        js_stamps = np.asarray(self.joints.stamps[:joints_n], dtype=np.int64)
        js_sequence = np.asarray(self.joints.sequence[:joints_n], dtype=np.int64)
        time_base = 'receive time on the validator clock'
        use_ticks = joints_n > 0 and bool(np.any(js_sequence > 0))
        if joints_n > 0:
            offset = int(np.median(js_received - js_stamps))
            report['clock_offset_ns'] = offset
            if abs(offset) > CLOCK_MISMATCH_NS:
                use_ticks = False
                report['warnings'].append(
                    f'joint_states stamps differ from the validator clock by {offset / 1e9:.3f}'
                    ' s (run the validator with use_sim_time when the simulator publishes '
                    '/clock): receive times used for all signals, states not plotted')
        if use_ticks:
            time_base = ('simulator time: joint_states stamps; pot_voltage samples get the '
                         'stamp of the joint_states message with the same publication '
                         'sequence number; commands: receive time on the validator clock')
        report['time_base'] = time_base
        measured_u, measured_y = [], []
        for stream, bucket in [(s, measured_u) for s in self.commands] + \
                [(s, measured_y) for s in self.outputs]:
            n = self._cut(stream)
            if n == 0:
                self.missing.append(f'no messages on {stream.topic}')
                bucket.append(None)
                continue
            received = np.asarray(stream.received[:n], dtype=np.int64)
            stamps = received
            if use_ticks and stream in self.outputs:
                stamps, matched = stamps_by_sequence(stream.sequence[:n], received,
                                                     js_sequence, js_stamps)
                report['messages'][stream.topic]['stamped_by_tick'] = matched
            order = np.argsort(stamps, kind='stable')
            bucket.append(make_signal(stream.topic, stamps[order],
                                      np.frombuffer(stream.values[:n], np.float64)[order]))
        if joints_n:
            restarts = find_restarts(self.joints.topic, js_stamps, js_sequence)
            for found in restarts:
                self.restarts.append({'topic': found.topic, 'reason': found.reason})
        recorded = [s for s in measured_u + measured_y if s is not None]
        if not any(s is not None for s in measured_y):
            self.missing.append('no output messages: nothing to score')
            return report
        ref = self.reference
        ref_u = [shifted(s, self.t0) for s in ref.inputs]
        ref_y = [shifted(s, self.t0) for s in ref.outputs]
        series = [s for s in ref_u + ref_y if s.stamps.shape[0] > 1]
        held = [s for s in ref_u + ref_y if s.stamps.shape[0] == 1]
        # recorded signals hold their last value to the end of the recording (a command
        # stays until the next one); only a time-series reference limits the window's end
        end = self.t_end
        if end is None:  # interrupted or restarted: up to the last output sample
            end = max(int(s.stamps[-1]) for s in measured_y if s is not None)
        for signal_ in recorded:
            if end - int(signal_.stamps[-1]) > NS_PER_S:
                report['warnings'].append(
                    f'{signal_.topic}: last sample {(end - int(signal_.stamps[-1])) / 1e9:.3f}'
                    ' s before the end of the recording, held to the end')
        try:
            window = overlap_window(series, held=held + recorded, start=self.t0, end=end)
        except ValidationError as exc:
            self.missing.append(f'no common window: {exc}')
            return report
        report['window'] = {'start_ns': window.start, 'end_ns': window.end,
                            'duration_s': window.duration, 't0_ns': self.t0,
                            't0_source': getattr(self, 't0_source', 'first message received')}
        self._scored = {'window': window, 'measured_u': measured_u, 'measured_y': measured_y,
                        'ref_u': ref_u, 'ref_y': ref_y, 'use_ticks': use_ticks}
        for key, measured, reference in (('u', measured_u, ref_u), ('y', measured_y, ref_y)):
            if any(s is None for s in measured):
                continue
            try:
                result = rmse(reference, measured, window)
            except ValidationError as exc:
                self.missing.append(f'e_{key}: {exc}')
                continue
            names = [f'{"U" if key == "u" else "Y"}{k + 1}' for k in range(3)]
            report[f'rmse_{key}'] = result.rmse
            report[f'rmse_{key}_per_channel'] = dict(zip(names, result.per_channel))
            report[f'final_errors_{key}'] = dict(zip(names, result.final_errors))
            report[f'final_values_{key}'] = {
                n: {'reference': float(r.values[np.searchsorted(r.stamps, window.end,
                                                                side='right') - 1]),
                    'recorded': float(m.values[np.searchsorted(m.stamps, window.end,
                                                               side='right') - 1])}
                for n, r, m in zip(names, reference, measured)}
        lost = {t: m['lost'] for t, m in report['messages'].items() if m['lost']}
        if lost:
            report['warnings'].append(
                f'messages lost (gaps in publication sequence numbers): {lost}; the recorder '
                'fell behind, the lost samples are bridged by the zero-order hold (at '
                'publish rates above ~500 Hz use executor:=events)')
        incomplete = bool(self.missing) or bool(self.restarts)
        report['status'] = 'incomplete' if incomplete else 'ok'
        return report

    def _write_json(self):
        data = json.dumps(self.report, indent=2, sort_keys=True, default=str) + '\n'
        try:
            atomic_write(self.output_dir / 'report.json', lambda stream: stream.write(data))
        except OSError as exc:
            self.get_logger().error(f'cannot write {self.output_dir}/report.json: '
                                    f'{exc.strerror}')

    def _write_figure(self):
        import matplotlib
        matplotlib.use('Agg')
        from matplotlib import pyplot

        scored = getattr(self, '_scored', None)
        if scored is None:
            return
        window: Window = scored['window']
        t0 = self.t0

        def seconds(stamps):
            return (np.asarray(stamps, dtype=np.int64) - t0) / NS_PER_S

        def held_trace(signal):
            times = np.concatenate([[window.start], signal.stamps[
                (signal.stamps > window.start) & (signal.stamps < window.end)], [window.end]])
            rows = np.maximum(np.searchsorted(signal.stamps, times, side='right') - 1, 0)
            return seconds(times), signal.values[rows]

        figure, axes = pyplot.subplots(6, 3, figsize=(13, 16), sharex=True)
        axis_names = ('x (travel)', 'z (lift)', 'y (fork)')
        for k in range(3):
            for row, (measured, reference, name) in enumerate(
                    ((scored['measured_u'], scored['ref_u'], 'U'),
                     (scored['measured_y'], scored['ref_y'], 'Y'))):
                ax = axes[row][k]
                if measured[k] is not None:
                    ax.step(*held_trace(measured[k]), where='post', label=f'{name}{k + 1} model')
                ax.step(*held_trace(reference[k]), where='post', linestyle='--',
                        label=f'{name}{k + 1}r reference')
                ax.set_ylabel(f'{name}{k + 1} (V)')
                ax.legend(fontsize=7)
            axes[0][k].set_title(axis_names[k])
            ax = axes[2][k]
            for measured, reference, name in ((scored['measured_u'], scored['ref_u'], 'Ue'),
                                              (scored['measured_y'], scored['ref_y'], 'Ye')):
                if measured[k] is None:
                    continue
                times, model = held_trace(measured[k])
                rows = np.maximum(np.searchsorted(reference[k].stamps,
                                                  np.asarray(times * NS_PER_S + t0,
                                                             dtype=np.int64),
                                                  side='right') - 1, 0)
                ax.step(times, reference[k].values[rows] - model, where='post',
                        label=f'{name}{k + 1} = {name[0]}{k + 1}r - {name[0]}{k + 1}')
            ax.set_ylabel('error (V)')
            ax.legend(fontsize=7)
        n = self._cut(self.joints)
        if n and abs(self.report.get('clock_offset_ns', CLOCK_MISMATCH_NS)) < CLOCK_MISMATCH_NS:
            stamps = np.asarray(self.joints.stamps[:n])
            inside = (stamps >= window.start) & (stamps <= window.end)
            for row, (field, unit) in enumerate((('position', 'm'), ('velocity', 'm/s'),
                                                 ('effort', 'N')), start=3):
                joint_values = self.joints.joint_values(n)
                for k in range(3):
                    axes[row][k].plot(seconds(stamps[inside]),
                                      joint_values[:, row - 3, k][inside])
                    axes[row][k].set_ylabel(f'{field} ({unit})')
        for k in range(3):
            axes[5][k].set_xlabel('t since start of the drive/recording (s)')
        figure.suptitle('transelevator validation (after Rubio et al. 2014, Figs. 6-8): '
                        f"e_u = {self._fmt(self.report.get('rmse_u'))}, "
                        f"e_y = {self._fmt(self.report.get('rmse_y'))}")
        figure.tight_layout(rect=(0, 0, 1, 0.98))
        temporary = self.output_dir / '.report.png.tmp'
        figure.savefig(temporary, format='png', dpi=80)
        pyplot.close(figure)
        os.replace(temporary, self.output_dir / 'report.png')

    @staticmethod
    def _fmt(value) -> str:
        return 'n/a' if value is None else f'{value:.4f}'

    def _log_table(self):
        report = self.report
        table2 = paper.TABLE2_RMSE
        lines = ['', f'{"quantity":<28}{"paper (Table 2 / Fig. 6)":>26}{"computed":>12}',
                 f'{"RMSE e_u (eq. 52)":<28}{table2["e_u"]:>26.4f}'
                 f'{self._fmt(report["rmse_u"]):>12}',
                 f'{"RMSE e_y (eq. 52)":<28}{table2["e_y"]:>26.4f}'
                 f'{self._fmt(report["rmse_y"]):>12}']
        for key in ('u', 'y'):
            per = report.get(f'rmse_{key}_per_channel') or {}
            for name, value in per.items():
                lines.append(f'{"  RMSE " + name:<28}{"-":>26}{self._fmt(value):>12}')
        finals = report.get('final_values_y') or {}
        paper_final = dict(zip(('Y1', 'Y2', 'Y3'), paper.FIG6_FINAL_OUTPUTS))
        for name, values in finals.items():
            lines.append(f'{"final " + name + " (V)":<28}{paper_final[name]:>26.4f}'
                         f'{values["recorded"]:>12.4f}')
        lines.append(f'status: {report["status"]} (exit {report.get("exit_status")}); '
                     f'report in {self.output_dir}')
        for item in report.get('missing') or []:
            lines.append(f'missing: {item}')
        for item in report.get('warnings') or []:
            lines.append(f'warning: {item}')
        for item in report.get('restarts') or []:
            lines.append(f'restart: {item["topic"]}: {item["reason"]}')
        self.get_logger().info('\n'.join(lines))


def _records(data: bytes, start: int):
    """Yield (opcode, content) of the complete MCAP records from ``start`` on."""
    offset = start
    while offset + 9 <= len(data):
        opcode = data[offset]
        (length,) = struct.unpack_from('<Q', data, offset + 1)
        if offset + 9 + length > len(data):
            return
        yield opcode, data[offset + 9:offset + 9 + length]
        offset += 9 + length


def _string(content: bytes, offset: int) -> Tuple[str, int]:
    (length,) = struct.unpack_from('<I', content, offset)
    return content[offset + 4:offset + 4 + length].decode('utf-8'), offset + 4 + length


def recover_bag(damaged, target) -> Dict[str, int]:
    """
    Rebuild a readable bag at ``target`` from the complete chunks of a killed recording.

    ``damaged`` is a bag directory without ``metadata.yaml`` (or its ``.mcap``) left by a
    SIGKILL: the MCAP file has no summary or footer, and its last chunk may be cut short.
    Every message of every complete (uncompressed) chunk is copied; the cut one is dropped.
    Return the number of messages recovered per topic.

    :raises ValueError: not an MCAP file, or nothing recoverable in it
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    path = Path(damaged)
    if path.is_dir():
        files = sorted(path.glob('*.mcap'))
        if not files:
            raise ValueError(f'{path}: no .mcap file to recover')
        path = files[0]
    data = path.read_bytes()
    if not data.startswith(b'\x89MCAP0\r\n'):
        raise ValueError(f'{path}: not an MCAP file')
    schemas: Dict[int, Tuple[str, str]] = {}
    channels: Dict[int, Tuple[str, int]] = {}
    messages: List[Tuple[int, int, bytes]] = []
    for opcode, content in _records(data, 8):
        if opcode != 0x06:
            continue
        _, _, size, _ = struct.unpack_from('<QQQI', content, 0)
        compression, offset = _string(content, 28)
        (compressed,) = struct.unpack_from('<Q', content, offset)
        if compression:
            continue  # this package writes uncompressed chunks
        inner = content[offset + 8:offset + 8 + compressed]
        for kind, record in _records(inner, 0):
            if kind == 0x03:
                (schema_id,) = struct.unpack_from('<H', record, 0)
                name, at = _string(record, 2)
                schemas[schema_id] = (name, at)
            elif kind == 0x04:
                channel_id, schema_id = struct.unpack_from('<HH', record, 0)
                topic, _ = _string(record, 4)
                channels[channel_id] = (topic, schema_id)
            elif kind == 0x05:
                channel_id, _, log_time = struct.unpack_from('<HIQ', record, 0)
                messages.append((channel_id, log_time, bytes(record[22:])))
    if not channels:
        raise ValueError(f'{path}: no complete chunk with channel definitions')
    typestore = get_typestore(Stores.ROS2_JAZZY)
    counts: Dict[str, int] = {}
    with Writer(Path(target), version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for channel_id, (topic, schema_id) in sorted(channels.items()):
            msgtype = schemas[schema_id][0]
            connections[channel_id] = writer.add_connection(topic, msgtype,
                                                            typestore=typestore)
            counts[topic] = 0
        for channel_id, log_time, payload in messages:
            writer.write(connections[channel_id], log_time, payload)
            counts[channels[channel_id][0]] += 1
    return counts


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
    (SIGKILL is the way to end a hung process; see ``recover_bag``).
    """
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
