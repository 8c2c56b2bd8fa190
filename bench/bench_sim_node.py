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
Benchmark of sim_node against a bare 1 kHz timer baseline, both as separate processes.

Run from the source tree: ``python bench/bench_sim_node.py [--duration 60]``.  For each
executor (``events``, ``single``) it measures, in this one run:

- baseline: a node whose 1 kHz steady timer does a 9x9 matvec and 4 publishes (3 Float64,
  1 JointState stamped with tick count x 1 ms), the scheme of the issue;
- sim_node at physics 1000 Hz, publish 100 Hz and 500 Hz, real time, ``publish_clock`` on
  (so the JointState stamps carry the simulated time).

Per run: achieved publish rate against the setpoint, period jitter |interval - period| p50
and p99 at the receiver, drift of the stamps' time against the receiver's wall clock over the
window (median offset of the last second minus that of the first), missed periods (intervals
over 1.5 periods), CPU of the node process (user + system over the window, % of one core).
Then the latency from a command published here to the first pot_voltage message reflecting
it (p50, p99; the sim node is reset to rest before each trial, so "reflecting" is "x leaves
0 V"; the baseline echoes the command), and fast mode (real_time_factor 0, publish 100 Hz of
simulated time, a reliable subscriber on every output): simulated seconds per wall second.

The receiver (this process) spins an EventsExecutor.  DDS is isolated: its own
ROS_DOMAIN_ID (``--domain``, default 90) and localhost discovery.  Also, for the sim at
100 Hz: its publish rate and longest output gap while another process sends NaN, +-inf,
+-1e308, subnormals and 3 V on every axis at 10 kHz (``--flood-duration``).
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

from bench_common import start_node, stop

ROOT = Path(__file__).resolve().parent.parent
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

EXECUTORS = ('events', 'single')
WARMUP = 2.0


def baseline_child(executor_kind: str) -> int:
    """Run the baseline node: 1 kHz steady timer, 9x9 matvec, 4 publishes per tick."""
    import numpy as np
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    sys.path.insert(0, str(ROOT))
    from transelevator_ros.nodes.qos import command_qos, output_qos

    rclpy.init()
    node = Node('bench_baseline')
    rng = np.random.default_rng(0)
    a = np.eye(9) + 1e-3 * rng.standard_normal((9, 9))
    state = {'x': np.zeros(9), 'u': 0.0, 'count': 0}
    pubs = [node.create_publisher(Float64, f'{axis}/pot_voltage', output_qos())
            for axis in 'xzy']
    joint_pub = node.create_publisher(JointState, 'joint_states', output_qos())
    messages = [Float64() for _ in range(3)]
    joint = JointState(name=['x_travel', 'z_lift', 'y_fork'])

    def on_command(msg):
        state['u'] = msg.data

    def tick():
        x = a @ state['x']
        x[0] = 0.0
        state['x'] = x
        state['count'] += 1
        messages[0].data = state['u']  # echo: the first output reflecting a command
        messages[1].data = float(x[3])
        messages[2].data = float(x[6])
        for pub, message in zip(pubs, messages):
            pub.publish(message)
        sec, nanosec = divmod(state['count'] * 1_000_000, 1_000_000_000)
        joint.header.stamp.sec = sec
        joint.header.stamp.nanosec = nanosec
        joint.position = x[0::3].tolist()
        joint_pub.publish(joint)

    node.create_subscription(Float64, 'x/voltage_cmd', on_command, command_qos())
    node.create_timer(0.001, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    if executor_kind == 'events':
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.25)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def barrage_child(duration: float, rate: float) -> int:
    """Publish NaN, +-inf, +-1e308, subnormals and 3 V on every axis at ``rate`` Hz."""
    import rclpy
    from std_msgs.msg import Float64

    sys.path.insert(0, str(ROOT))
    from transelevator_ros.nodes.qos import command_qos

    values = (float('nan'), float('inf'), -float('inf'), 1e308, -1e308, 5e-324, -5e-324, 3.0)
    rclpy.init()
    node = rclpy.create_node('bench_barrage')
    pubs = [node.create_publisher(Float64, f'{axis}/voltage_cmd', command_qos())
            for axis in 'xzy']
    deadline = time.monotonic() + 30.0
    while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < deadline:
        time.sleep(0.01)
    messages = [Float64(data=v) for v in values]
    start = time.monotonic()
    sent = 0
    while time.monotonic() - start < duration:
        due = int((time.monotonic() - start) * rate)
        while sent < due:
            for pub in pubs:
                pub.publish(messages[sent % len(messages)])
            sent += 1
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


class Receiver:
    """The measuring side: subscriptions in this process, spun by an EventsExecutor."""

    def __init__(self):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        from std_srvs.srv import Trigger

        from transelevator_ros.nodes.qos import command_qos

        rclpy.init()
        self.node = Node('bench_receiver')
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.arrivals = []
        self.stamps = []
        self.pot_x = []
        self.clock = []
        self._output_specs = [(JointState, 'joint_states', self._on_joint),
                              (Float64, 'x/pot_voltage', self._on_pot),
                              (Float64, 'z/pot_voltage', lambda m: None),
                              (Float64, 'y/pot_voltage', lambda m: None)]
        self._reliable = reliable
        self._outputs = []
        self.subscribe_outputs()
        self.node.create_subscription(Clock, '/clock', self._on_clock, reliable)
        self.command = self.node.create_publisher(Float64, 'x/voltage_cmd', command_qos())
        self.reset_client = self.node.create_client(Trigger, 'reset')
        self._float64 = Float64
        self._trigger = Trigger
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)

    def subscribe_outputs(self):
        """Subscribe the output topics (reliable, depth 1000)."""
        self._outputs = [self.node.create_subscription(kind, topic, callback, self._reliable)
                         for kind, topic, callback in self._output_specs]

    def unsubscribe_outputs(self):
        """Keep only the /clock subscription."""
        for subscription in self._outputs:
            self.node.destroy_subscription(subscription)
        self._outputs = []

    def _on_joint(self, message):
        self.arrivals.append(time.monotonic_ns())
        stamp = message.header.stamp
        self.stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)

    def _on_pot(self, message):
        self.pot_x.append((time.monotonic_ns(), message.data))

    def _on_clock(self, message):
        self.clock.append((time.monotonic_ns(),
                           message.clock.sec * 1_000_000_000 + message.clock.nanosec))

    def clear(self):
        """Forget all samples."""
        self.arrivals, self.stamps, self.pot_x, self.clock = [], [], [], []

    def spin_for(self, seconds):
        """Spin for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(), 0)))

    def spin_until(self, predicate, timeout):
        """Spin until ``predicate()`` or ``timeout`` s; return it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not predicate():
            self.executor.spin_once(timeout_sec=0.005)
        return predicate()

    def send(self, value):
        """Publish an x command."""
        self.command.publish(self._float64(data=float(value)))

    def reset(self, timeout=10.0):
        """Call the sim's reset service; return True when it answered."""
        if not self.spin_until(self.reset_client.service_is_ready, timeout):
            return False
        future = self.reset_client.call_async(self._trigger.Request())
        return self.spin_until(future.done, timeout)

    def close(self):
        """Shut the receiver down."""
        import rclpy
        self.node.destroy_node()
        rclpy.try_shutdown()


def start_process(kind, executor, *ros_args):
    """Start the baseline or sim_node child process."""
    if kind != 'baseline':
        return start_node('sim_node', ros_args, ('--executor', executor))
    env = dict(os.environ, PYTHONUNBUFFERED='1', PYTHONPATH=str(ROOT))
    command = [sys.executable, str(Path(__file__).resolve()), '--baseline-child',
               '--executor', executor]
    return subprocess.Popen(command, env=env, cwd=str(ROOT), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def percentile(values, q):
    """Percentile of a list (numpy), NaN when empty."""
    import numpy as np
    return float(np.percentile(values, q)) if len(values) else float('nan')


def measure_rate(receiver, process, setpoint, duration):
    """Rate, jitter, drift, missed periods and CPU of ``process`` publishing at ``setpoint``."""
    import numpy as np
    import psutil

    if not receiver.spin_until(lambda: len(receiver.arrivals) > 10, 30.0):
        detail = process.stderr.read() if process.poll() is not None else ''
        raise RuntimeError(f'no samples from the child process: {detail}')
    receiver.spin_for(WARMUP)
    receiver.clear()
    child = psutil.Process(process.pid)
    cpu0 = child.cpu_times()
    wall0 = time.monotonic()
    receiver.spin_for(duration)
    wall = time.monotonic() - wall0
    cpu1 = child.cpu_times()
    cpu = (cpu1.user - cpu0.user + cpu1.system - cpu0.system) / wall * 100.0
    arrivals = np.array(receiver.arrivals, dtype=np.int64)
    stamps = np.array(receiver.stamps, dtype=np.int64)
    period_ns = 1e9 / setpoint
    intervals = np.diff(arrivals)
    rate = (len(arrivals) - 1) / ((arrivals[-1] - arrivals[0]) * 1e-9)
    jitter = np.abs(intervals - period_ns) / 1e3
    offsets = (stamps - arrivals).astype(float)
    first = arrivals < arrivals[0] + 1e9
    last = arrivals > arrivals[-1] - 1e9
    drift_ms = (np.median(offsets[last]) - np.median(offsets[first])) / 1e6
    span = (arrivals[-1] - arrivals[0]) * 1e-9
    return {
        'rate': rate, 'rate_error_pct': (rate - setpoint) / setpoint * 100.0,
        'jitter_p50_us': percentile(jitter, 50), 'jitter_p99_us': percentile(jitter, 99),
        'drift_ms': drift_ms, 'span_s': span,
        'missed': int(np.sum(intervals > 1.5 * period_ns)), 'cpu_pct': cpu,
        'samples': len(arrivals),
    }


def measure_latency(receiver, kind, trials, period):
    """Command-to-output latency (ms) p50/p99 over ``trials`` commands."""
    import numpy as np

    rng = np.random.default_rng(1)
    latencies = []
    receiver.spin_for(0.5)
    for trial in range(trials):
        if kind == 'sim':
            if not receiver.reset():
                raise RuntimeError('the sim did not answer reset')
            receiver.spin_for(0.03 + 2 * period)
            if not receiver.pot_x or receiver.pot_x[-1][1] != 0.0:
                continue
            value = 24.0
        else:
            value = 24.0 if trial % 2 == 0 else 0.0
            receiver.spin_for(0.01)
        receiver.spin_for(float(rng.uniform(0.0, period)))
        count = len(receiver.pot_x)
        t0 = time.monotonic_ns()
        receiver.send(value)

        def reflected(count=count, value=value):
            new = receiver.pot_x[count:]
            if kind == 'sim':
                return any(v > 0.0 for _, v in new)
            return any(v == value for _, v in new)

        if receiver.spin_until(reflected, 5.0):
            arrival = next(t for t, v in receiver.pot_x[count:]
                           if (v > 0.0 if kind == 'sim' else v == value))
            latencies.append((arrival - t0) / 1e6)
    return {'latency_p50_ms': percentile(latencies, 50),
            'latency_p99_ms': percentile(latencies, 99), 'trials': len(latencies)}


def measure_flood(receiver, duration, rate=10000.0):
    """Publish rate and longest gap of the sim's output during a command barrage."""
    import numpy as np

    if not receiver.spin_until(lambda: len(receiver.arrivals) > 10, 30.0):
        raise RuntimeError('no samples from the sim')
    env = dict(os.environ, PYTHONUNBUFFERED='1', PYTHONPATH=str(ROOT))
    barrage = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), '--barrage-child',
                                '--duration', str(duration + 1.0), '--barrage-rate', str(rate)],
                               env=env, cwd=str(ROOT))
    receiver.spin_for(1.5)  # the barrage process starts and discovers the sim
    receiver.clear()
    wall0 = time.monotonic_ns()
    receiver.spin_for(duration - 1.0)
    wall1 = time.monotonic_ns()
    arrivals = np.array(receiver.arrivals, dtype=np.int64)
    barrage.wait(timeout=60)
    edges = np.concatenate(([wall0], arrivals, [wall1]))
    return {'flood_rate': len(arrivals) / ((wall1 - wall0) * 1e-9),
            'flood_gap_ms': float(np.diff(edges).max() / 1e6)}


def measure_fast(receiver, process, duration):
    """Measure simulated seconds per wall second in fast mode, from the /clock received."""
    import psutil

    if not receiver.spin_until(lambda: len(receiver.clock) > 10, 30.0):
        raise RuntimeError('no /clock from the fast sim_node')
    receiver.spin_for(1.0)
    receiver.clear()
    child = psutil.Process(process.pid)
    cpu0 = child.cpu_times()
    wall0 = time.monotonic()
    receiver.spin_for(duration)
    wall = time.monotonic() - wall0
    cpu1 = child.cpu_times()
    (w0, s0), (w1, s1) = receiver.clock[0], receiver.clock[-1]
    return {'sim_per_wall': (s1 - s0) / (w1 - w0),
            'cpu_pct': (cpu1.user - cpu0.user + cpu1.system - cpu0.system) / wall * 100.0,
            'joint_states_received': len(receiver.arrivals)}


def main(argv=None) -> int:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=60.0,
                        help='s of each rate/jitter/drift window (default 60)')
    parser.add_argument('--latency-trials', type=int, default=150)
    parser.add_argument('--fast-duration', type=float, default=10.0)
    parser.add_argument('--executors', nargs='+', choices=EXECUTORS, default=list(EXECUTORS))
    parser.add_argument('--domain', type=int, default=90)
    parser.add_argument('--flood-duration', type=float, default=6.0,
                        help='s of the 10 kHz/axis command barrage run (default 6)')
    parser.add_argument('--barrage-rate', type=float, default=10000.0, help=argparse.SUPPRESS)
    parser.add_argument('--baseline-child', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--barrage-child', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--executor', choices=EXECUTORS, default='events',
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.baseline_child:
        return baseline_child(args.executor)
    if args.barrage_child:
        return barrage_child(args.duration, args.barrage_rate)
    os.environ['ROS_DOMAIN_ID'] = str(args.domain)
    sys.path.insert(0, str(ROOT))
    receiver = Receiver()
    results = []
    common = ('-p', 'command_timeout:=0.0', '-p', 'physics_rate:=1000.0')
    try:
        for executor in args.executors:
            configs = [('baseline 1 kHz timer', 'baseline', 1000.0, ()),
                       ('sim_node publish 100 Hz', 'sim', 100.0,
                        ('-p', 'publish_rate:=100.0', '-p', 'publish_clock:=true')),
                       ('sim_node publish 500 Hz', 'sim', 500.0,
                        ('-p', 'publish_rate:=500.0', '-p', 'publish_clock:=true'))]
            for label, kind, rate, params in configs:
                receiver.clear()
                process = start_process(kind, executor, *common, *params)
                try:
                    row = measure_rate(receiver, process, rate, args.duration)
                    row.update(measure_latency(receiver, kind, args.latency_trials, 1.0 / rate))
                    if kind == 'sim' and rate == 100.0:
                        receiver.clear()
                        row.update(measure_flood(receiver, args.flood_duration))
                finally:
                    row['status'] = stop(process)
                row.update(label=label, executor=executor, setpoint=rate)
                results.append(row)
                print_row(row)
            for outputs in (True, False):
                if not outputs:
                    receiver.unsubscribe_outputs()
                receiver.clear()
                process = start_process('sim', executor, *common, '-p', 'publish_rate:=100.0',
                                        '-p', 'publish_clock:=true', '-p',
                                        'real_time_factor:=0.0')
                try:
                    row = measure_fast(receiver, process, args.fast_duration)
                finally:
                    row['status'] = stop(process)
                    if not outputs:
                        receiver.subscribe_outputs()
                which = 'all outputs' if outputs else 'only /clock'
                row.update(label=f'sim_node fast mode, publish 100 Hz sim, subscriber on '
                           f'{which}', executor=executor)
                results.append(row)
                print(f"{executor:6s} {row['label']}: {row['sim_per_wall']:.1f} simulated s "
                      f"per wall s, CPU {row['cpu_pct']:.0f} %, {row['joint_states_received']} "
                      f"joint_states received, exit {row['status']}", flush=True)
    finally:
        receiver.close()
    print_summary(results, args.duration)
    return 0


def print_row(row):
    """Print one rate/latency row (and the flood result)."""
    print(f"{row['executor']:6s} {row['label']:24s} rate {row['rate']:8.2f} Hz "
          f"({row['rate_error_pct']:+.3f} %), jitter p50 {row['jitter_p50_us']:6.0f} us "
          f"p99 {row['jitter_p99_us']:6.0f} us, drift {row['drift_ms']:+.3f} ms over "
          f"{row['span_s']:.0f} s, missed {row['missed']}, CPU {row['cpu_pct']:5.1f} %, "
          f"latency p50 {row['latency_p50_ms']:.2f} ms p99 {row['latency_p99_ms']:.2f} ms "
          f"({row['trials']} trials), exit {row['status']}", flush=True)
    if 'flood_rate' in row:
        print(f"{row['executor']:6s} {row['label']:24s} under a 10 kHz/axis barrage of bad "
              f"commands: rate {row['flood_rate']:.2f} Hz, longest gap "
              f"{row['flood_gap_ms']:.1f} ms", flush=True)


def flood_text(row):
    """Describe the flood result of a row, if any."""
    if 'flood_rate' not in row:
        return ''
    return (f"; under a flood rate {row['flood_rate']:.1f} Hz, longest gap "
            f"{row['flood_gap_ms']:.0f} ms")


def print_summary(results, duration):
    """Print the targets of the issue against the measurements."""
    print('\ntargets (issue 3) against this run:')
    for row in results:
        if 'rate' not in row or row['label'].startswith('baseline'):
            continue
        setpoint = row['setpoint']
        budget = 1e3 / setpoint + 1.0
        print(f"  {row['executor']:6s} {row['label']}: rate within 1 %: "
              f"{abs(row['rate_error_pct']) < 1.0}; drift under 1 ms over {duration:.0f} s: "
              f"{abs(row['drift_ms']) < 1.0}; latency p99 {row['latency_p99_ms']:.2f} ms under "
              f"{budget:.1f} ms: {row['latency_p99_ms'] < budget}; CPU {row['cpu_pct']:.1f} % "
              '(aim < 25 % at 100 Hz)' + flood_text(row))
    for row in results:
        if 'sim_per_wall' in row:
            print(f"  {row['executor']:6s} {row['label']}: {row['sim_per_wall']:.1f} "
                  f"sim s/wall s (at least 50, aim 100): {row['sim_per_wall'] >= 50}")


if __name__ == '__main__':
    sys.exit(main())
