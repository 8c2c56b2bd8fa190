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
Issue 30's user run, repeated: one goal in real time beside busy loops, outcome per run.

``python bench/bench_paced_goal.py [--rates 1000 250] [--runs 5] [--busy 2]``: per rate and
run, sim_node paced in real time (its defaults otherwise: ``command_timeout`` 0.5 s, no
brake), observer_node, controller_node, one ``JointTrajectory`` to (0.30, 0.20, 0.02) m
from home; ``--busy`` CPU-bound loops (``python -c 'while True: pass'``) run beside it for
the whole benchmark and are ended at the end.  A run ends at the goal's arrival or abort
plus 2 s of simulated time, or after 45 s of simulated time.  Printed per run: the outcome
(arrived, aborted and why, or neither), the final true positions (``joint_states``), the
largest command delay the controller measured, and every stop an axis met after leaving it
(none was sent to: the goal names no stop) with its speed.
"""

import argparse
import subprocess
import sys
import time

from bench_common import isolate, ROOT, start_node, stop
import numpy as np

sys.path.insert(0, str(ROOT))

from transelevator_ros.core.cycle import stops_met  # noqa: E402

GOAL = (0.30, 0.20, 0.02)
UPPER = (0.45, 0.29, 0.23)
LONGEST = 45.0


def one_run(rate: float, sim_args=()):
    """Run the goal once at ``rate``; return a dict of what happened."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from diagnostic_msgs.msg import DiagnosticStatus
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from transelevator_ros.nodes.qos import lossless_qos

    extra = [arg for setting in sim_args for arg in ('-p', setting)]
    sim = start_node('sim_node', ('-p', f'publish_rate:={rate}', *extra),
                     ('--executor', 'events'))
    observer = start_node('observer_node')
    controller = start_node('controller_node')
    context = Context()
    rclpy.init(args=[], context=context)  # not sys.argv: --sim values are no ROS arguments
    rows, status = [], {}
    try:
        node = Node('paced_goal_probe', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)

        def on_joints(message):
            state = np.zeros(9)
            state[0::3], state[1::3] = message.position, message.velocity
            rows.append((message.header.stamp.sec + message.header.stamp.nanosec * 1e-9,
                         state))
        node.create_subscription(JointState, 'joint_states', on_joints, lossless_qos())
        node.create_subscription(
            DiagnosticStatus, 'goal_status',
            lambda m: status.update({kv.key: kv.value for kv in m.values}),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        publisher = node.create_publisher(JointTrajectory, 'joint_trajectory', 10)

        def spin_until(predicate, limit):
            deadline = time.monotonic() + limit
            while time.monotonic() < deadline and not predicate():
                executor.spin_once(timeout_sec=0.05)
            return predicate()

        if not spin_until(lambda: status.get('state') == 'idle' and rows
                          and publisher.get_subscription_count() > 0, 120.0):
            return {'outcome': f'controller never idle: {status.get("state")}'}
        start = rows[-1][0]
        message = JointTrajectory(joint_names=['x_travel', 'z_lift', 'y_fork'])
        message.points = [JointTrajectoryPoint(positions=list(GOAL))]
        publisher.publish(message)
        spin_until(lambda: status.get('goal') == '1' and status.get('state') in (
            'arrived', 'aborted') or rows[-1][0] > start + LONGEST, 3 * LONGEST)
        end = min(rows[-1][0] + 2.0, start + LONGEST)
        spin_until(lambda: rows[-1][0] >= end, 3 * LONGEST)
        states = np.array([s for t, s in rows if t >= start])
        met = [(('x', 'z', 'y')[k], 'lower' if side < 0 else 'upper',
                abs(states[row - 1, 3 * k + 1])) for k, side, row in stops_met(states, UPPER)]
        outcome = status.get('state', '?')
        if outcome == 'aborted':
            outcome += ': ' + status.get('abort reason', '')
        elif outcome == 'arrived':
            took = float(status['arrival [s]']) - float(status['goal start [s]'])
            outcome += f' in {took:.3f} s'
        return {'outcome': outcome, 'final': states[-1, 0::3], 'met': met,
                'delay': status.get('command delay last / mean / worst [ms]', '')}
    finally:
        rclpy.try_shutdown(context=context)
        for process in (controller, observer, sim):
            stop(process)


def main() -> int:
    """Run the goal per rate and run; print one line each."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[1000.0, 250.0])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--busy', type=int, default=2, help='busy loops run beside it')
    parser.add_argument('--sim', nargs='*', default=[], metavar='NAME:=VALUE',
                        help='more sim_node parameters, e.g. lift_brake:=true')
    options = parser.parse_args()
    domain = isolate()
    loops = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
             for _ in range(options.busy)]
    try:
        print(f'goal {GOAL} m from home, paced, {options.busy} busy loops, domain {domain}, '
              f'sim_node {" ".join(options.sim) or "defaults"}')
        for rate in options.rates:
            for run in range(1, options.runs + 1):
                result = one_run(rate, options.sim)
                final = result.get('final')
                shown = '-' if final is None else ' '.join(f'{q:.4f}' for q in final)
                met = ', '.join(f'{a} {side} at {v:.3f} m/s' for a, side, v in
                                result.get('met', [])) or 'none'
                print(f'{rate:6g} Hz run {run}: final x z y {shown} m; {result["outcome"]}; '
                      f'command delay last/mean/worst {result.get("delay", "")} ms; '
                      f'stops met: {met}', flush=True)
    finally:
        for process in loops:
            process.kill()
            process.wait()
    return 0


if __name__ == '__main__':
    sys.exit(main())
