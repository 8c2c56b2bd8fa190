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
The simulator's guards against its peers: command sizes, a twin simulator, stalls, slow readers.

- :func:`sized_callback`: ``voltage_cmd`` and ``voltage_cmd_stamped`` are subscribed as bytes
  (``raw=True``); a message of more than :data:`MAX_COMMAND_BYTES` is counted and dropped
  before rclpy deserializes it.  What it still costs is the middleware's: it received the
  message and holds it (up to the subscription's depth of them) until it is taken, once.
- :func:`refuse_a_twin` / :func:`twin_report`: one crane per namespace.  At start, another
  publisher of this namespace's ``pot_voltages`` found within :data:`DISCOVERY_WAIT` of the
  node's creation refuses the start, naming it; one appearing later, or a second publisher of
  ``/clock``, is an ERROR on /diagnostics and a log line.
- :func:`health`: the WARN and ERROR reasons of the simulation status that come from peers: a
  lockstep simulator waiting for commands for longer than ``stall_warning`` (logged once per
  wait), the readers not acknowledging the output window, another simulator.
"""

import time
from typing import Dict, List, Tuple

from rclpy.node import Node
from rclpy.serialization import deserialize_message

from .sim_parameters import StartupError

MAX_COMMAND_BYTES = 1024
"""Largest serialized voltage_cmd / voltage_cmd_stamped read (a command is 40-100 bytes)."""

DISCOVERY_WAIT = 0.3
"""s after the node's creation within which another simulator of its namespace is looked for
(start-up goes on meanwhile; only what is left of it is waited for)."""

NAMING_WAIT = 2.0
"""s more to wait for the name of a twin found (ROS names follow the DDS endpoints)."""

UNKNOWN = '_NODE_NAME_UNKNOWN_'
"""The name rclpy gives an endpoint whose node is not known yet."""

ACK_WAIT_REPORTED = 5.0
"""s of waiting for the readers' acknowledgements after which /diagnostics says WARN and the
log says so once (a slow reader's acknowledgements come every 2 s or so: not reported)."""

_DISCOVERY_STARTED: Dict[int, float] = {}
"""Monotonic creation time of the first simulator node of each context (by id)."""

WARN_THROTTLE = 1.0
"""s between repeats of the same kind of warning."""


def sized_callback(node, kind, topic: str, callback):
    """Return a raw-message callback of ``node`` that reads a ``kind`` into ``callback``."""
    def on_bytes(raw: bytes) -> None:
        if len(raw) > MAX_COMMAND_BYTES:
            node.counters.oversized += 1
            node.get_logger().warning(
                f'{topic}: ignored a message of {len(raw)} bytes (a command is at most '
                f'{MAX_COMMAND_BYTES}; {node.counters.oversized} ignored)',
                throttle_duration_sec=WARN_THROTTLE)
            return
        try:
            message = deserialize_message(raw, kind)
        except Exception as exc:  # noqa: B902 (whatever rclpy raises for bad bytes)
            node.counters.oversized += 1
            node.get_logger().warning(f'{topic}: ignored an unreadable message ({exc})',
                                      throttle_duration_sec=WARN_THROTTLE)
            return
        callback(message)
    return on_bytes


def warn_beyond_lookahead(node, seconds: float) -> None:
    """Log (throttled) that a command stamped ``seconds`` was beyond the look-ahead."""
    core = node.core
    node.get_logger().warning(
        f'voltage_cmd_stamped: refused a command stamped {seconds:.6g} s, more than '
        f'max_lookahead ({core.lookahead_steps / core.physics_rate:g} s) after the simulated '
        f'time {core.time:.6f} s ({core.beyond_lookahead} refused)',
        throttle_duration_sec=WARN_THROTTLE)


def publishers_of(node: Node, topic: str) -> List[str]:
    """Return the nodes that publish ``topic`` (fully qualified names, ``node`` included)."""
    return [info.node_namespace.rstrip('/') + '/' + info.node_name
            for info in node.get_publishers_info_by_topic(node.resolve_topic_name(topic))]


def twin_report(node: Node, clock: bool) -> str:
    """Return who else publishes the crane's pot_voltages (or /clock if ``clock``); ''."""
    found = []
    for topic, ours in (('pot_voltages', True), ('/clock', clock)):
        names = publishers_of(node, topic) if ours else []
        if len(names) > 1:
            found.append(f'{len(names)} publishers of {node.resolve_topic_name(topic)} '
                         f'({", ".join(sorted(names))})')
    return '; '.join(found)


def refuse_a_twin(node: Node, created: float) -> None:
    """
    Start-up: raise :class:`StartupError` if another node publishes ``pot_voltages``.

    Called before the crane's own publishers exist; looks until :data:`DISCOVERY_WAIT` after
    the first simulator of the node's context was created (``created``, monotonic): the
    context's one DDS participant discovers from then on, so the cranes of a fleet after the
    first do not wait again.
    """
    started = _DISCOVERY_STARTED.setdefault(id(node.context), created)
    deadline = started + DISCOVERY_WAIT
    while True:
        others = publishers_of(node, 'pot_voltages')
        if others or time.monotonic() >= deadline:
            break
        time.sleep(0.01)
    named = time.monotonic() + NAMING_WAIT  # the node's name comes after its endpoints
    while others and any(UNKNOWN in name for name in others) and time.monotonic() < named:
        time.sleep(0.01)
        others = publishers_of(node, 'pot_voltages') or others
    if others:
        raise StartupError(
            f'{node.resolve_topic_name("pot_voltages")} is already published by '
            f'{", ".join(others)}: this namespace is already simulated (two simulators would '
            'interleave their samples); start this one in another namespace (-r __ns:=/NAME) '
            'or stop the other')


def health(node, wall: float) -> Tuple[List[str], List[str]]:
    """Return the (WARN, ERROR) reasons a simulator's peers give, logging each news once."""
    problems, errors = [], []
    outputs = node.outputs
    waiting = outputs.waiting_since
    if waiting is not None and wall - waiting >= ACK_WAIT_REPORTED:
        problems.append(f'waiting {wall - waiting:.1f} s for the readers to acknowledge the '
                        f'output window ({outputs.samples} samples published)')
        if node.ack_wait_logged != waiting:
            node.ack_wait_logged = waiting
            node.get_logger().warning(problems[-1] + ': a reliable reader does not keep up '
                                      '(or stopped); the simulator waits for it')
    elif node.ack_wait_logged is not None and waiting is None:
        node.ack_wait_logged = None
        node.get_logger().info(f'the readers acknowledged after {outputs.last_wait:.1f} s: '
                               f'going on ({outputs.samples} samples published)')
    wait = node.core_wait
    at_horizon = node._lockstep and not node._paused and node.core.step >= node._horizon
    if at_horizon and wait.stalled(wall):
        rate = node.core.physics_rate
        text = (f'lockstep: waiting for commands since simulated time '
                f'{(wait.since_step or 0) / rate:.6f} s ({wait.waited(wall):.1f} s of wall time, '
                f'stall_warning {wait.limit:g} s)')
        problems.append(text)
        if wait.report_due(wall):
            node.get_logger().warning(text + '; /diagnostics says WARN until a command comes')
    twins = twin_report(node, node.outputs.clock_published)
    if twins:
        errors.append(f'another simulator here: {twins}')
        if twins != node.twins_reported:
            node.get_logger().error(errors[-1])
    node.twins_reported = twins
    return problems, errors
