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
storage_cycle: one single-command cycle of the crane, driven through controller_node.

The legs are :func:`transelevator_ros.core.cycle.storage_legs` (home, shelf, fork out, lift
with the load, fork in, home, fork out, lower, fork in).  Each leg is one JointTrajectory
point on ``joint_trajectory``; the leg ends when the controller reports the goal reached on
``/diagnostics`` (its times are simulated time).  The load is put on the fork before the
lift and taken off after the lowering by setting ``payload_mass`` on the simulator and on
the controller, with the simulator paused meanwhile so that both change at one sample.
Each leg's time, its minimum-time bound, the final error (the true position from
``joint_states`` averaged over ``--dwell`` s, else the controller's estimate) and the total
are printed; exit status 0 when every leg arrived, 1 otherwise, 2 for bad arguments, 3 when
interrupted by SIGINT/SIGTERM (one line, no traceback).  A wait of more than 2 s says what
it waits for.
"""

import argparse
import json
import sys
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from . import end_quiet_start
from .controller_node import CONTROLLER_NODE_NAME
from .controller_report import GOAL_STATUS
from .crane_config import CRANE_NAMES, value_of
from .parameter_check import refuse_unknown
from .qos import output_qos
from .sim_parameters import StartupError
from .spinning import non_ros_arguments, quiet_teardown
from ..core.controller import JOINT_NAMES
from ..core.cycle import CycleSpec, leg_bound, leg_positions, storage_legs
from ..core.exit_codes import EXIT_INTERRUPTED
from ..core.params import flat_parameter_names, TranselevatorParams
from ..core.settings import SIM_NODE_NAME


QUIET = 0.3
"""s of wall time without a new sample after which the paused simulator counts as still."""
SAY_WAITING = 2.0
"""s of wall time a wait lasts before it says what it waits for."""


class CycleError(RuntimeError):
    """A leg that could not be run (refused, timed out, no controller)."""


class CycleDriver(Node):
    """Sends the legs, follows the controller's goal status, records the true positions."""

    def __init__(self, options):
        super().__init__('transelevator_storage_cycle')
        self.options = options
        ns = self.get_namespace().rstrip('/')
        self.controller_name = f'{ns}/{options.controller}'
        self.sim_name = f'{ns}/{options.sim}'
        self.goal: Dict[str, str] = {}
        self.joints: List[tuple] = []
        self.estimate: Optional[JointState] = None
        self._trajectory = self.create_publisher(JointTrajectory, 'joint_trajectory', 10)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 100)
        self.create_subscription(JointState, 'joint_states', self._on_joints, output_qos())
        self.create_subscription(JointState, 'estimated_joint_states',
                                 lambda m: setattr(self, 'estimate', m), output_qos())
        self.sim_parameters = AsyncParameterClient(self, self.sim_name)
        self.controller_parameters = AsyncParameterClient(self, self.controller_name)
        self.pause = self.create_client(SetBool, 'pause')

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        for status in message.status:
            if status.name == f'{self.controller_name}: {GOAL_STATUS}':
                self.goal = {kv.key: kv.value for kv in status.values}

    def _on_joints(self, message: JointState) -> None:
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        names = list(message.name)
        try:
            order = [names.index(n) for n in JOINT_NAMES]
        except ValueError:
            return
        self.joints.append((stamp, [message.position[j] for j in order],
                            [message.velocity[j] for j in order]))
        if len(self.joints) > 20000:
            del self.joints[:10000]

    # --- waiting ---------------------------------------------------------------------------
    def spin_until(self, predicate, what: str, timeout: Optional[float] = None):
        """
        Spin until ``predicate()`` is true; raise CycleError after ``timeout`` wall s.

        A wait longer than :data:`SAY_WAITING` s says once, on stderr, what it waits for.
        """
        start = time.monotonic()
        deadline = start + (timeout or self.options.timeout)
        said = False
        while not predicate():
            now = time.monotonic()
            if now > deadline:
                raise CycleError(f'timed out waiting for {what}')
            if not said and now - start > SAY_WAITING:
                print(f'storage_cycle: waiting for {what} (up to --timeout '
                      f'{timeout or self.options.timeout:g} s; Ctrl-C to stop)',
                      file=sys.stderr, flush=True)
                said = True
            try:
                rclpy.spin_once(self, timeout_sec=0.05)
            except Exception:  # noqa: B902  an RCLError of a context a signal shut down
                if self.context.ok():
                    raise
                raise ExternalShutdownException() from None

    def call(self, future, what: str):
        """Wait for a service future and return its result."""
        self.spin_until(future.done, what)
        return future.result()

    def sim_time(self) -> float:
        """Latest simulated time seen (s): joint_states, else the estimate."""
        if self.joints:
            return self.joints[-1][0]
        if self.estimate is not None:
            stamp = self.estimate.header.stamp
            return stamp.sec + stamp.nanosec * 1e-9
        return 0.0

    # --- the machine -----------------------------------------------------------------------
    def crane(self):
        """Physical parameters and voltage limit of the simulator (Table 1 if it is silent)."""
        if not self.sim_parameters.wait_for_services(timeout_sec=5.0):
            return TranselevatorParams(), (24.0, 24.0, 24.0)
        result = self.call(self.sim_parameters.get_parameters(list(CRANE_NAMES)),
                           'the simulator parameters')
        values = {name: value_of(v) for name, v in zip(CRANE_NAMES, result.values)}
        params = TranselevatorParams.from_flat(
            {name: values[name] for name in flat_parameter_names()})
        return params, tuple(values['voltage_limit'])

    def set_payload(self, mass: float) -> None:
        """Put ``mass`` kg on the fork: simulator paused, both parameters set, resumed."""
        paused = self.pause.wait_for_service(timeout_sec=5.0)
        if paused:
            self.call(self.pause.call_async(SetBool.Request(data=True)), 'pause')
            self._wait_caught_up()
        for client, who in ((self.sim_parameters, 'simulator'),
                            (self.controller_parameters, 'controller')):
            if not client.wait_for_services(timeout_sec=10.0):
                raise CycleError(f'the {who} has no parameter services')
            results = self.call(client.set_parameters(
                [Parameter('payload_mass', value=float(mass))]), f'payload on the {who}')
            if not results.results[0].successful:
                raise CycleError(f'the {who} refused payload_mass = {mass}: '
                                 f'{results.results[0].reason}')
        if paused:
            self.call(self.pause.call_async(SetBool.Request(data=False)), 'resume')

    def _wait_caught_up(self) -> None:
        """
        Wait until the controller has taken the last sample of the paused simulator.

        The new payload then applies, for the controller's observer as for the simulator,
        from that sample on.
        """
        def estimate_time():
            stamp = self.estimate.header.stamp if self.estimate is not None else None
            return -1.0 if stamp is None else stamp.sec + stamp.nanosec * 1e-9
        quiet = {'time': self.sim_time(), 'since': time.monotonic()}

        def settled():
            if self.sim_time() != quiet['time']:
                quiet.update(time=self.sim_time(), since=time.monotonic())
            return (time.monotonic() - quiet['since'] > QUIET
                    and abs(estimate_time() - self.sim_time()) < 1e-9)
        self.spin_until(settled, 'the controller to take the last sample')

    def run_leg(self, targets) -> Dict[str, str]:
        """Send one point and wait for the controller to report it reached."""
        number = int(self.goal.get('goal', '0') or 0) + 1
        refused = int(self.goal.get('goals refused', '0') or 0)
        message = JointTrajectory()
        message.joint_names = [JOINT_NAMES[k] for k, t in enumerate(targets) if t is not None]
        message.points = [JointTrajectoryPoint(positions=[float(t) for t in targets
                                                          if t is not None])]
        self._trajectory.publish(message)

        def done():
            if int(self.goal.get('goals refused', '0') or 0) > refused:
                raise CycleError(f'goal refused: {self.goal.get("last refusal")}')
            if self.goal.get('goal') == str(number) and self.goal.get('state') == 'aborted':
                raise CycleError(f'goal aborted: {self.goal.get("abort reason")}')
            return (self.goal.get('goal') == str(number)
                    and self.goal.get('state') == 'arrived')
        self.spin_until(done, f'goal {number}')
        return dict(self.goal)

    def dwell_error(self, since: float, targets) -> tuple:
        """Mean position over ``--dwell`` s of simulated time after ``since``, minus targets."""
        end = since + self.options.dwell
        self.spin_until(lambda: self.sim_time() >= end, 'the dwell')
        rows = [p for t, p, _ in self.joints if since <= t <= end]
        if rows:
            return tuple(np.mean(np.array(rows), axis=0) - np.asarray(targets)), 'true'
        estimate = self.estimate.position if self.estimate is not None else targets
        return tuple(np.asarray(estimate) - np.asarray(targets)), 'estimated'


def run(driver: CycleDriver, spec: CycleSpec) -> dict:
    """Run every leg; return the report (legs, totals)."""
    driver.spin_until(lambda: driver.goal.get('state') in ('idle', 'arrived')
                      and driver.estimate is not None,
                      f'the controller {driver.controller_name} (its goal status on '
                      '/diagnostics and estimated_joint_states; is controller_node running, '
                      'and a simulator?)')
    params, limits = driver.crane()
    position = driver.estimate.position
    if any(abs(q) > 1e-9 for q in position):
        print('homing first (not part of the cycle)', flush=True)
        driver.run_leg((0.0, 0.0, 0.0))
    legs = storage_legs(spec)
    report = {'legs': []}
    for leg, start in zip(legs, leg_positions(legs)):
        if params.payload_mass != leg.payload:
            driver.set_payload(leg.payload)
            params = TranselevatorParams(**{**params.__dict__, 'payload_mass': leg.payload})
        status = driver.run_leg(leg.targets)
        arrival, begin = float(status['arrival [s]']), float(status['goal start [s]'])
        end = [q if t is None else t for q, t in zip(start, leg.targets)]
        # the dwell starts at the report (settled for settle_time), never on older samples
        since = max(float(status['simulated time [s]']), arrival)
        error, kind = driver.dwell_error(since, end)
        bound = leg_bound(params, start, leg, limits)
        entry = {'leg': leg.name, 'time': arrival - begin, 'bound': bound,
                 'ratio': (arrival - begin) / bound if bound else None,
                 'final_error_m': [float(e) for e in error], 'error_source': kind,
                 'payload': leg.payload}
        report['legs'].append(entry)
        print(f'{leg.name:9s} {entry["time"]:8.4f} s  bound {bound:8.4f} s  ratio '
              f'{entry["ratio"]:6.3f}  final error ({kind}) x z y '
              + ' '.join(f'{e * 1e3:+.3f}' for e in error) + ' mm', flush=True)
        if leg.release:
            driver.set_payload(0.0)
            params = TranselevatorParams(**{**params.__dict__, 'payload_mass': 0.0})
    total = sum(e['time'] for e in report['legs'])
    bound = sum(e['bound'] for e in report['legs'])
    report.update(total=total, bound=bound, ratio=total / bound)
    print(f'cycle time {total:.4f} s, sum of the leg bounds {bound:.4f} s, ratio '
          f'{total / bound:.4f}', flush=True)
    return report


def parse(argv):
    """Parse the program's own arguments (exit 2 on bad ones)."""
    parser = argparse.ArgumentParser(
        prog='storage_cycle', description='Run one single-command cycle of the crane through '
        'controller_node and print each leg (docs/controller.md).')
    d = CycleSpec()
    parser.add_argument('--shelf', nargs=2, type=float, default=[d.shelf_x, d.shelf_z],
                        metavar=('X', 'Z'), help='shelf position (m)')
    parser.add_argument('--reach', type=float, default=d.reach, help='fork stroke (m)')
    parser.add_argument('--lift', type=float, default=d.lift, help='lift under the load (m)')
    parser.add_argument('--payload', type=float, default=d.payload, help='load (kg)')
    parser.add_argument('--dwell', type=float, default=0.5,
                        help='s of simulated time averaged for the final error')
    parser.add_argument('--timeout', type=float, default=600.0,
                        help='wall s to wait for any one step')
    parser.add_argument('--controller', default=CONTROLLER_NODE_NAME)
    parser.add_argument('--sim', default=SIM_NODE_NAME)
    parser.add_argument('--json', help='also write the report to this file')
    options = parser.parse_args(argv)
    if not 0.0 <= options.payload or options.dwell < 0.0 or options.timeout <= 0.0:
        parser.error('payload and dwell must be >= 0, timeout > 0')
    return options


def main(args=None) -> int:
    """Run the cycle; 0 every leg arrived, 1 one did not, 2 bad arguments, 3 interrupted."""
    end_quiet_start()
    try:
        options = parse(non_ros_arguments(args, sys.argv))
    except SystemExit as exc:
        return int(exc.code or 0)
    spec = CycleSpec(options.shelf[0], options.shelf[1], options.reach, options.lift,
                     options.payload)
    driver = None
    status = 0
    try:
        rclpy.init(args=args)
        driver = CycleDriver(options)
        refuse_unknown([driver], sys.argv if args is None else args)
        report = run(driver, spec)
        if options.json:
            with open(options.json, 'w', encoding='utf-8') as handle:
                json.dump(report, handle, indent=1)
    except (CycleError, StartupError) as exc:
        print(f'storage_cycle: {exc}', file=sys.stderr)
        status = 1
    except OSError as exc:
        print(f'storage_cycle: cannot write {options.json}: {exc.strerror or exc}',
              file=sys.stderr)
        status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        print('storage_cycle: interrupted (the crane keeps its last goal)', file=sys.stderr)
        status = EXIT_INTERRUPTED
    finally:
        quiet_teardown(None, [driver] if driver is not None else [])
    return status


if __name__ == '__main__':
    sys.exit(main())
