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
fleet_node: a warehouse of cranes in one process, each the sim_node interface in its aisle.

``fleet_node --ros-args -p cranes:=16`` runs cranes ``/aisle1/transelevator_sim`` ...
``/aisle16/transelevator_sim`` (``namespace_prefix``, default ``aisle``), each a node with
every topic, service, parameter and diagnostic of sim_node (docs/sim_node.md): a node per
crane, because parameter services are per node, so ``ros2 param set
/aisle3/transelevator_sim publish_rate 50.0`` and a ``/aisle3/transelevator_sim:`` section
of a params file work as for a lone sim_node (a ``/**`` section or ``-p`` applies to all).

One time for the fleet (docs/fleet.md): one stepping thread advances every crane to the same
simulated step, as a lone sim_node's timer would (paced, fast or lockstep, fleet-wide), and
publishes the one ``/clock`` (node ``/transelevator_fleet``) and each crane's
/diagnostics.  The crane nodes are spun by an EventsExecutor on the main thread (commands,
services, parameters).  The stepping runs on a thread of its own because the Jazzy
EventsExecutor runs timer events in line behind subscription events: a command flood on one
crane stalled every crane's output by seconds; a thread only waits for the GIL (at most the
interpreter's switch interval, 5 ms) while commands keep arriving, and each command topic
keeps only its newest ``COMMAND_DEPTH`` messages in the middleware (stale ones dropped).
"""

import sys
import threading
import time
from typing import Dict, List, Optional, Sequence

from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.validate_namespace import validate_namespace
from rosgraph_msgs.msg import Clock as ClockMsg

from .fleet_crane import FLEET_WIDE, FleetCrane
from .parameter_check import applying_files
from .qos import clock_qos
from .sim_node import BATCH, FAST_TICK_PERIOD, MAX_TIMER_RATE, TICK_BUDGET
from .sim_outputs import NS_PER_S, time_msg
from .sim_parameters import help_text, StartupError
from .spinning import EXECUTORS, run
from ..core.kernel_loader import wait_for_kernel
from ..core.pacing import Pacer
from ..core.settings import SIM_NODE_NAME

FLEET_NODE_NAME = 'transelevator_fleet'
MAX_CRANES = 1000
DEFAULT_CRANES = 4
DEFAULT_PREFIX = 'aisle'


def fleet_parameter_kind(name: str) -> str:
    """Return what the fleet parameter ``name`` must be, said in a refusal."""
    return f'an integer in [1, {MAX_CRANES}]' if name == 'cranes' else 'a string'


class Fleet:
    """
    N cranes and the thread that steps them together.

    :param context: rclpy context (default: the global one)
    :param cranes: number of cranes (default: the ``cranes`` parameter)
    :param prefix: namespace prefix (default: the ``namespace_prefix`` parameter)
    :param overrides: parameters for every crane (beside the process's ROS arguments)
    :param crane_overrides: parameters for crane k (1-based)
    :raises StartupError: impossible fleet or crane parameters (every node destroyed)
    """

    def __init__(self, context=None, cranes: Optional[int] = None, prefix: Optional[str] = None,
                 overrides: Sequence = (), crane_overrides: Optional[Dict[int, Sequence]] = None):
        self.node = Node(FLEET_NODE_NAME, context=context)
        self.cranes: List[FleetCrane] = []
        self.pacer: Optional[Pacer] = None
        self.step = 0
        self._period = FAST_TICK_PERIOD
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.error: Optional[BaseException] = None
        try:
            count, prefix = self._declare(cranes, prefix)
            for k in range(1, count + 1):
                self._add_crane(context, f'/{prefix}{k}', list(overrides)
                                + list((crane_overrides or {}).get(k, ())))
            self._configure()
        except StartupError:
            self.destroy()
            raise

    @property
    def nodes(self) -> List[Node]:
        """Return the fleet's node, then the cranes."""
        return [self.node, *self.cranes]

    def _declare(self, cranes, prefix):
        node = self.node
        given = getattr(node, '_parameter_overrides', {})
        for name, kind in (('cranes', int), ('namespace_prefix', str)):
            if name in given and type(given[name].value) is not kind:  # noqa: E721 (no bool)
                raise StartupError(f'{name} must be {fleet_parameter_kind(name)}, got '
                                   f'{given[name].value!r}')
        if 'cranes' in given and not 1 <= given['cranes'].value <= MAX_CRANES:
            raise StartupError(f'cranes must be an integer in [1, {MAX_CRANES}], got '
                               f'{given["cranes"].value!r}')
        count = node.declare_parameter('cranes', DEFAULT_CRANES, ParameterDescriptor(
            description='number of cranes', read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=MAX_CRANES, step=1)])).value
        text = node.declare_parameter('namespace_prefix', DEFAULT_PREFIX, ParameterDescriptor(
            description='crane k runs in namespace /<prefix><k>', read_only=True)).value
        count = count if cranes is None else cranes
        text = text if prefix is None else prefix
        if not isinstance(count, int) or not 1 <= count <= MAX_CRANES:
            raise StartupError(f'cranes must be an integer in [1, {MAX_CRANES}], got {count!r}')
        text = str(text).strip('/')
        if not text:
            raise StartupError('namespace_prefix must not be empty')
        return count, text

    def _add_crane(self, context, namespace: str, overrides) -> None:
        try:  # before the node: a node refused half-built leaves rclpy warning at its end
            validate_namespace(namespace)
        except Exception as exc:  # noqa: B902
            raise StartupError(f'namespace {namespace!r}: {exc}') from None
        try:
            crane = FleetCrane(self, context=context, namespace=namespace,
                               parameter_overrides=overrides)
        except StartupError as exc:
            raise StartupError(f'{namespace}/{SIM_NODE_NAME}: {exc}') from None
        except Exception as exc:  # noqa: B902  rclpy raises several kinds for a bad name
            raise StartupError(f'namespace {namespace!r}: {exc}') from None
        self.cranes.append(crane)
        if crane.get_fully_qualified_name() != f'{namespace}/{SIM_NODE_NAME}':
            raise StartupError(f'crane {namespace} came up as {crane.get_fully_qualified_name()}'
                               ': a -r __ns:= or __node:= remapping applies to every node of '
                               'the process; use -p namespace_prefix:=... instead')
        if self.pacer is None:
            self.pacer = Pacer(crane.fleet_value('physics_rate'), 1.0)
        crane.pacer = self.pacer

    def _configure(self) -> None:
        first = self.cranes[0]
        for name in FLEET_WIDE:
            value = first.fleet_value(name)
            for crane in self.cranes[1:]:
                if crane.fleet_value(name) != value:
                    raise StartupError(
                        f'{name} must be the same on every crane of a fleet: '
                        f'{first.get_namespace()} has {value!r}, {crane.get_namespace()} has '
                        f'{crane.fleet_value(name)!r}')
        self.physics_rate = float(first.fleet_value('physics_rate'))
        self.factor = float(first.fleet_value('real_time_factor'))
        self.lockstep = bool(first.fleet_value('lockstep'))
        self.max_lag_steps = max(1, round(first.fleet_value('max_lag') * self.physics_rate))
        self.pacer.set_factor(self.factor or 1.0)
        self._ns_per_step = NS_PER_S / self.physics_rate
        self._clock = (self.node.create_publisher(ClockMsg, '/clock', clock_qos())
                       if first.fleet_value('publish_clock') else None)
        self._published_step = -1
        self.schedule_changed()

    def describe(self, files: Sequence[str]) -> str:
        """Return the start-up line: how many cranes, where, which machine, how it runs."""
        first = self.cranes[0].get_namespace()
        last = self.cranes[-1].get_namespace()
        return (f'fleet of {len(self.cranes)} cranes, {first}/{SIM_NODE_NAME} .. '
                f'{last}/{SIM_NODE_NAME}, the first {self.cranes[0].summary(files)}; one '
                '/clock. Stop with Ctrl-C.')

    # --- the stepping thread --------------------------------------------------------------
    def start(self) -> None:
        """Anchor the fleet's time at now and start the stepping thread."""
        wait_for_kernel()   # a first run's load (a compile after an install) is not a slip
        self.pacer.anchor(self.step, time.monotonic())
        self._thread = threading.Thread(target=self._run, name='fleet_stepping', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the stepping thread (waits for its round to end)."""
        self._stopping.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=30.0)

    def destroy(self) -> None:
        """Stop and destroy every node of the fleet."""
        self.stop()
        for node in reversed(self.nodes):
            node.destroy_node()
        self.cranes = []

    def wake(self) -> None:
        """Lockstep: a crane's horizon moved beyond what its callback ran."""
        self._wake.set()

    def schedule_changed(self) -> None:
        """Recompute the tick period (a crane's publish rate changed)."""
        if self.pacer is None or not hasattr(self, 'factor'):
            return
        if self.lockstep or self.factor == 0.0:
            self._period = FAST_TICK_PERIOD
            return
        rate = max(self.physics_rate / c.sample_period_steps() for c in self.cranes)
        self._period = 1.0 / min(rate * self.factor, MAX_TIMER_RATE)

    def _run(self) -> None:
        context = self.node.context
        next_tick = time.monotonic()
        while not self._stopping.is_set() and context.ok():
            try:
                busy = self.tick(time.monotonic())
            except Exception as exc:  # noqa: B902  any error ends the fleet, said once
                if context.ok():
                    self.error = exc
                    self.node.get_logger().fatal(f'stepping stopped: {exc!r}')
                    context.try_shutdown()
                return
            if self.lockstep and not busy:
                self._wake.wait(timeout=self._until_diagnostics())
                self._wake.clear()
                continue
            next_tick += self._period
            delay = next_tick - time.monotonic()
            if delay < -self._period:
                next_tick = time.monotonic()
            time.sleep(max(delay, 0.0))

    def _until_diagnostics(self) -> float:
        return max(0.0, min(c.diagnostics_due for c in self.cranes) - time.monotonic())

    def tick(self, now: float) -> bool:
        """One round of the fleet at monotonic time ``now``; return whether work remains."""
        busy = True
        if self.lockstep:
            busy = self._lockstep_round()
        elif self.factor == 0.0:
            self._fast_round()
        else:
            self._paced_round(now)
        for crane in self.cranes:
            with crane.lock:
                crane.diagnostics_if_due(now)
        return busy

    def _paced_round(self, now: float) -> None:
        target = self.pacer.due_step(now)
        backlog = target - self.step
        if backlog > self.max_lag_steps:
            reached = self.step + self.max_lag_steps
            self._publish_clock(reached)
            for crane in self.cranes:
                with crane.lock:
                    if crane.running():
                        crane.slip_to(reached, backlog - self.max_lag_steps)
            self.pacer.anchor(reached, now)  # the step reached is due now: time slips
            self.step = reached
            return
        self._publish_clock(target)
        for crane in self.cranes:
            with crane.lock:
                if crane.running():
                    crane.paced_to(target)
        self.step = max(self.step, target)

    def _fast_round(self) -> None:
        batch = max(1, round(BATCH * min(c.sample_period_steps() for c in self.cranes)))
        deadline = time.monotonic() + TICK_BUDGET
        context = self.node.context
        while time.monotonic() < deadline and context.ok() and not self._stopping.is_set():
            target = self.step + batch
            self._publish_clock(target)
            for crane in self.cranes:
                with crane.lock:
                    if crane.running():
                        crane.publish_until(target)
            self.step = target

    def _lockstep_round(self) -> bool:
        behind = False
        for crane in self.cranes:
            with crane.lock:
                behind = crane.lockstep_run() or behind
        self.step = max(self.step, min(c.core.step for c in self.cranes))
        self._publish_clock(self.step)
        return behind

    def _publish_clock(self, step: int) -> None:
        """Publish /clock at ``step`` if it moved on (before the samples up to it)."""
        if self._clock is not None and step > self._published_step:
            self._published_step = step
            self._clock.publish(ClockMsg(clock=time_msg(round(step * self._ns_per_step))))


def usage() -> str:
    """Return the text of ``fleet_node --help``."""
    return ('usage: fleet_node [--executor {events,single}] [--ros-args -p cranes:=N '
            '-p namespace_prefix:=PREFIX -p NAME:=VALUE ... --params-file FILE.yaml]\n\n'
            'A fleet of transelevators in one process: crane k is /<prefix><k>/'
            f'{SIM_NODE_NAME}, each with the interface of sim_node (docs/fleet.md).\n\n'
            f'  --executor {{{",".join(EXECUTORS)}}}  rclpy executor of the cranes '
            '(default events)\n\n'
            f'fleet parameters (node /{FLEET_NODE_NAME}):\n'
            f'  cranes = {DEFAULT_CRANES} (read-only)\n      number of cranes, 1..{MAX_CRANES}\n'
            f'  namespace_prefix = {DEFAULT_PREFIX!r} (read-only)\n'
            '      crane k runs in namespace /<prefix><k>\n\n'
            'every crane takes the sim_node parameters (-p and /** apply to all, a '
            '/<prefix><k>/transelevator_sim: section to one); the same on every crane and '
            f'fixed at start: {", ".join(FLEET_WIDE)}.\n' + help_text())


def main(args=None) -> int:
    """Run fleet_node until SIGINT/SIGTERM (0); 1: cannot start or stepping failed; 2: usage."""
    fleets = []

    def build(files: Sequence[str]):
        fleet = Fleet()
        fleets.append(fleet)

        def start():  # the start line after run's checks, naming the files that applied
            fleet.node.get_logger().info(fleet.describe(
                applying_files(fleet.nodes, files, warn=False)))
            fleet.start()
        return fleet.nodes, start, fleet.stop
    status = run('fleet_node', FLEET_NODE_NAME, usage, args, build, executor_kind='events')
    return 1 if any(fleet.error is not None for fleet in fleets) else status


if __name__ == '__main__':
    sys.exit(main())
