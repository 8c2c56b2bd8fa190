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
Benchmark of sim_node as fast as it goes: simulated s per wall s, and messages lost.

``python bench/bench_fast_mode.py [--duration 10] [--repeats 3] [--baseline main]``

sim_node runs as a child process (physics 1 kHz, publish 100 Hz of simulated time,
``publish_axis_topics: false``), once from this tree and once from the baseline commit
(``git archive``, same run, same load), with this process as the listener, a plain rclpy
node on an EventsExecutor (``--receiver single`` for the SingleThreadedExecutor; ``--raw``:
its lossless subscriptions take serialized bytes, as a recorder does, and read the stamp):

- ``none``: no output subscribed (only /diagnostics, which gives the speed);
- ``joint``: ``joint_states`` with ``lossless_qos()`` (RELIABLE, KEEP_ALL);
- ``stamped``: ``joint_states`` and ``pot_voltages``, the stamped outputs of issue #17's
  target, both lossless;
- ``all``: ``joint_states``, ``pot_voltages``, ``applied_voltages`` lossless, and
  ``/clock`` with a time source's QoS (its depth-1 history loses by design; not counted).

Two ways of running: ``fast`` (``real_time_factor: 0``, free running) and ``lockstep``
(this process drives ``voltage_cmd_stamped`` a window ahead of the last sample it received,
the flow control of docs/sim_node.md; needs a subscription, so not with ``none``).
Speed: simulated time over the sim's own wall time between two /diagnostics messages
``--duration`` apart.  Lost: after the window the sim is paused (fast) or no longer driven
(lockstep); every sample of the grid from the first one received to the last one published
that did not arrive within 10 s, per lossless topic.  CPU: the sim process.
"""

import argparse
import struct
import sys
import time

from bench_common import export_tree, isolate, ROOT, spread, start_node, stop

PUBLISH_RATE = 100.0
WINDOW = 1.0
"""s of simulated time the lockstep driver keeps ahead of the last sample received."""
VOLTAGES = (6.0, 8.0, 3.0)
STAMP = struct.Struct('<iI')


def seconds(stamp) -> float:
    """Return a builtin_interfaces/Time as seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


class Listener:
    """The measuring node: lossless subscriptions, diagnostics, pause client, lockstep driver."""

    def __init__(self, case: str, receiver: str, lockstep: bool, raw: bool = False):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Vector3Stamped
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_srvs.srv import SetBool

        from transelevator_ros.nodes.qos import lossless_qos, schedule_qos
        from transelevator_ros.nodes.sim_outputs import time_msg, vector_msg
        from transelevator_ros.nodes.spinning import make_executor

        rclpy.init()
        self.node = Node('bench_listener')
        self.stamps = {}
        self.diagnostics = []
        lossless = {'none': [], 'joint': [(JointState, 'joint_states')],
                    'stamped': [(JointState, 'joint_states'), (Vector3Stamped, 'pot_voltages')],
                    'all': [(JointState, 'joint_states'), (Vector3Stamped, 'pot_voltages'),
                            (Vector3Stamped, 'applied_voltages')]}[case]
        for kind, topic in lossless:
            self.stamps[topic] = []
            self.node.create_subscription(kind, topic, self._recorder(topic, raw),
                                          lossless_qos(), raw=raw)
        if case == 'all':
            self.node.create_subscription(Clock, '/clock', lambda m: None, QoSProfile(
                depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.pause_client = self.node.create_client(SetBool, 'pause')
        self._set_bool = SetBool
        self.lockstep = lockstep
        self.edge = 0.0
        if lockstep:
            self.commands = self.node.create_publisher(Vector3Stamped, 'voltage_cmd_stamped',
                                                       schedule_qos())
            self._command = lambda t: vector_msg(time_msg(round(t * 1e9)), VOLTAGES)
            self.node.create_subscription(JointState, 'joint_states', self._drive,
                                          lossless_qos())
        self.executor = make_executor(receiver)
        self.executor.add_node(self.node)

    def _recorder(self, topic, raw):
        stamps = self.stamps[topic]
        if raw:
            def record(data):  # serialized: the stamp follows the 4-byte CDR header
                sec, nanosec = STAMP.unpack_from(data, 4)
                stamps.append(sec + nanosec * 1e-9)
            return record
        return lambda message: stamps.append(seconds(message.header.stamp))

    def _on_diagnostics(self, message):
        for status in message.status:
            if status.name.endswith(': simulation'):
                values = {kv.key: kv.value for kv in status.values}
                self.diagnostics.append((float(values['wall time since start [s]']),
                                         float(values['simulated time [s]'])))

    def _drive(self, message):
        self.send_window(seconds(message.header.stamp))

    def send_window(self, t: float) -> None:
        """Lockstep: move the horizon to ``t + WINDOW`` when half the window is used."""
        if self.lockstep and t + WINDOW >= self.edge + WINDOW / 2:
            self.edge = round((t + WINDOW) * PUBLISH_RATE) / PUBLISH_RATE
            self.commands.publish(self._command(self.edge))

    def spin_until(self, predicate, timeout: float) -> bool:
        """Spin until ``predicate()`` or ``timeout`` s; return it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not predicate():
            self.executor.spin_once(timeout_sec=0.01)
        return bool(predicate())

    def pause(self) -> float:
        """Pause the sim; return the simulated time it paused at."""
        self.spin_until(self.pause_client.service_is_ready, 30.0)
        future = self.pause_client.call_async(self._set_bool.Request(data=True))
        self.spin_until(future.done, 30.0)
        return float(future.result().message.split()[-2])

    def close(self):
        """Shut the listener down."""
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def lost(stamps, last: float) -> int:
    """Count the grid samples from the first received to ``last`` that did not arrive."""
    got = {round(t * PUBLISH_RATE) for t in stamps}
    if not got:
        return -1
    return sum(1 for k in range(min(got), round(last * PUBLISH_RATE) + 1) if k not in got)


def run_case(tree, case, mode, duration, receiver, raw=False):
    """Run one sim process against one listener; return speed, CPU, losses."""
    import psutil

    from bench_common import cpu_seconds

    lockstep = mode == 'lockstep'
    params = ['-p', 'physics_rate:=1000.0', '-p', f'publish_rate:={PUBLISH_RATE}',
              '-p', 'publish_axis_topics:=false', '-p', 'command_timeout:=0.0',
              '-p', 'lockstep:=true' if lockstep else 'real_time_factor:=0.0']
    process = start_node('sim_node', params, tree=tree)
    listener = Listener(case, receiver, lockstep, raw)
    try:
        if lockstep:
            ok = listener.spin_until(lambda: listener.commands.get_subscription_count() > 0
                                     and listener.node.count_publishers('joint_states'), 30.0)
            listener.spin_until(lambda: False, 0.5)
            listener.send_window(0.0)
        ok = listener.spin_until(lambda: len(listener.diagnostics) >= 2, 60.0)
        if not ok:
            raise RuntimeError(f'no diagnostics from the sim: {process.stderr.read()}')
        child = psutil.Process(process.pid)
        first = len(listener.diagnostics)
        cpu0, wall0 = cpu_seconds(child), time.monotonic()
        listener.spin_until(lambda: len(listener.diagnostics) >= first + 1 + duration, 3 * duration
                            + 30)
        cpu = (cpu_seconds(child) - cpu0) / (time.monotonic() - wall0) * 100.0
        (w0, s0), (w1, s1) = listener.diagnostics[first], listener.diagnostics[-1]
        if lockstep:
            listener.lockstep = False
            last = listener.edge
        else:
            last = listener.pause()
        for stamps in listener.stamps.values():
            listener.spin_until(lambda s=stamps: s and s[-1] >= last - 1e-9, 10.0)
        losses = {topic: lost(stamps, last) for topic, stamps in listener.stamps.items()
                  if topic != 'applied_voltages'}
        received = sum(len(s) for s in listener.stamps.values())
    finally:
        listener.close()
        status = stop(process)
    return {'speed': (s1 - s0) / (w1 - w0), 'cpu': cpu, 'lost': losses, 'received': received,
            'status': status}


def main(argv=None) -> int:
    """Run the cases and print the table and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='s per measurement')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--baseline', default='main',
                        help="git ref of the baseline ('' for none; default main)")
    parser.add_argument('--cases', nargs='+', default=['none', 'joint', 'all'],
                        choices=['none', 'joint', 'stamped', 'all'])
    parser.add_argument('--modes', nargs='+', default=['fast', 'lockstep'],
                        choices=['fast', 'lockstep'])
    parser.add_argument('--receiver', choices=['events', 'single'], default='events')
    parser.add_argument('--raw', action='store_true',
                        help='the listener takes the lossless topics as serialized bytes')
    args = parser.parse_args(argv)
    isolate()
    sys.path.insert(0, str(ROOT))
    trees = [('this tree', ROOT)]
    if args.baseline:
        trees.insert(0, (f'baseline {args.baseline}', export_tree(args.baseline)))
    results = {}
    for repeat in range(args.repeats):
        for mode in args.modes:
            for case in args.cases:
                if mode == 'lockstep' and case == 'none':
                    continue
                for label, tree in trees:
                    row = run_case(tree, case, mode, args.duration, args.receiver, args.raw)
                    results.setdefault((mode, case, label), []).append(row)
                    print(f'[{repeat + 1}/{args.repeats}] {mode:8s} {case:7s} {label:15s}: '
                          f"{row['speed']:7.1f} sim s/wall s, CPU {row['cpu']:5.1f} %, "
                          f"received {row['received']}, lost {row['lost']}, "
                          f"exit {row['status']}", flush=True)
    print('\nsummary (median [min, max] over repeats):')
    for (mode, case, label), rows in results.items():
        line = (f'  {mode:8s} {case:7s} {label:15s}: {spread(r["speed"] for r in rows)} sim s '
                f'per wall s, lost {[r["lost"] for r in rows]}')
        base = results.get((mode, case, trees[0][0]))
        if label == 'this tree' and base is not None and base is not rows:
            ratios = [r['speed'] / b['speed'] for r, b in zip(rows, base)]
            line += f', x{spread(ratios)} the baseline'
        print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
