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
Benchmark of fleet_node against separate sim_node processes: CPU, memory, rate, drift.

``python bench/bench_fleet.py [--sizes 1 4 16 64 100] [--separate 1 4 16] [--duration 20]
[--commands 0 50]``

Every crane: physics 1 kHz, publish 50 Hz, real time, the sim_node defaults otherwise (so
five sample messages per crane and sample: three Float64 pot voltages, pot_voltages,
joint_states), no watchdog.  A fleet is one ``fleet_node`` process with ``cranes: N``;
"separate" is N ``sim_node`` processes in namespaces ``/aisle1`` ... (only the first
publishes /clock).  ``--commands R``: a commander process sends each crane a
``voltage_cmd`` R times a second (a controller per crane; 0 = none).

Measured over the window, after a warm-up of 3 s + N/50 s: CPU of the simulator process(es) (user +
system, % of one core) and per crane, resident memory (sum), and for up to 8 cranes spread
over the fleet, from their ``joint_states`` received here (reliable, KEEP_ALL): the publish
rate error (samples per wall second against 50 Hz), the simulated-time rate error (stamp
span over arrival span, minus 1), the drift (median of stamp minus arrival time in the last
second minus that of the first), and missed samples (gaps in the stamps); and from the same
cranes' own /diagnostics (simulated time against their own monotonic clock, immune to this
listener's lag): the simulated-time error and the slips.  The worst crane is reported.  The
listener takes the samples raw (the stamp read from the bytes) to lag as little as it can;
its lag still shows in the drift on a loaded machine.
"""

import argparse
import os
from pathlib import Path
import struct
import subprocess
import sys
import time

from bench_common import cpu_seconds, isolate, ROOT, spread, start_node, stop

PHYSICS_RATE = 1000.0
PUBLISH_RATE = 50.0
WARMUP = 3.0
STAMP = struct.Struct('<iI')
"""header.stamp of a serialized JointState: after the 4-byte CDR encapsulation header."""
COMMON = ('-p', f'physics_rate:={PHYSICS_RATE}', '-p', f'publish_rate:={PUBLISH_RATE}',
          '-p', 'command_timeout:=0.0', '-p', 'real_time_factor:=1.0')


def commander_child(count: int, rate: float) -> int:
    """Send every crane ``/aisle<k>/voltage_cmd`` at ``rate`` Hz until interrupted."""
    import rclpy
    from std_msgs.msg import Float64MultiArray

    from transelevator_ros.nodes.qos import command_qos

    rclpy.init()
    node = rclpy.create_node('bench_commander')
    publishers = [node.create_publisher(Float64MultiArray, f'/aisle{k}/voltage_cmd',
                                        command_qos()) for k in range(1, count + 1)]
    messages = [Float64MultiArray(data=[v, 0.0, v / 2]) for v in (4.0, -4.0)]
    start, tick = time.monotonic(), 0
    try:
        while rclpy.ok():
            message = messages[(tick // int(rate)) % 2]
            for publisher in publishers:
                publisher.publish(message)
            tick += 1
            time.sleep(max(0.0, start + tick / rate - time.monotonic()))
    except KeyboardInterrupt:
        pass
    finally:
        try:
            rclpy.try_shutdown()
        except Exception:  # noqa: B902  the SIGINT handler may have shut it down meanwhile
            pass
    return 0


class Listener:
    """Receives the sampled cranes' joint_states (raw, stamp read) and their /diagnostics."""

    def __init__(self, cranes):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from transelevator_ros.nodes.qos import lossless_qos

        rclpy.init()
        self.node = Node('bench_fleet_listener')
        self.samples = {k: [] for k in cranes}
        self.diagnostics = {f'/aisle{k}/transelevator_sim: simulation': [] for k in cranes}
        for k in cranes:
            self.node.create_subscription(JointState, f'/aisle{k}/joint_states',
                                          self._recorder(self.samples[k]), lossless_qos(),
                                          raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      lossless_qos())
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)

    @staticmethod
    def _recorder(samples):
        def record(data):
            sec, nanosec = STAMP.unpack_from(data, 4)
            samples.append((time.monotonic_ns(), sec * 1_000_000_000 + nanosec))
        return record

    def _on_diagnostics(self, message):
        for status in message.status:
            series = self.diagnostics.get(status.name)
            if series is not None:
                values = {kv.key: kv.value for kv in status.values}
                series.append((float(values['wall time since start [s]']),
                               float(values['simulated time [s]']),
                               int(values['slips (backlog dropped)'])))

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def spin_until_all(self, timeout: float) -> bool:
        """Spin until every sampled crane has published."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not all(self.samples.values()):
            self.executor.spin_once(timeout_sec=0.05)
        return all(self.samples.values())

    def clear(self) -> None:
        """Forget what was received."""
        for series in [*self.samples.values(), *self.diagnostics.values()]:
            series.clear()

    def sim_side(self):
        """Worst simulated-time error (%) and slips from the cranes' own /diagnostics."""
        errors, slips = [], 0
        for series in self.diagnostics.values():
            if len(series) >= 2:
                (w0, s0, k0), (w1, s1, k1) = series[0], series[-1]
                errors.append(((s1 - s0) / (w1 - w0) - 1.0) * 100.0)
                slips += k1 - k0
        return (max(errors, key=abs) if errors else float('nan')), slips

    def close(self) -> None:
        """Shut the listener down."""
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def crane_metrics(samples):
    """Rate errors (%), drift (ms) and missed samples of one crane's (arrival, stamp) pairs."""
    import numpy as np

    data = np.array(samples, dtype=np.int64)
    arrival, stamp = data[:, 0], data[:, 1]
    span = (arrival[-1] - arrival[0]) * 1e-9
    offsets = (stamp - arrival).astype(float)
    first, last = arrival < arrival[0] + 1e9, arrival > arrival[-1] - 1e9
    steps = np.round(np.sort(stamp) * 1e-9 * PUBLISH_RATE).astype(np.int64)
    return {'rate_error': ((len(data) - 1) / span / PUBLISH_RATE - 1.0) * 100.0,
            'time_error': ((stamp[-1] - stamp[0]) * 1e-9 / span - 1.0) * 100.0,
            'drift_ms': (np.median(offsets[last]) - np.median(offsets[first])) / 1e6,
            'missed': int(np.sum(np.diff(steps) - 1))}


def run_config(kind, count, duration, commands, executor):
    """Start a fleet or ``count`` sim_node processes, measure, stop; return the numbers."""
    import psutil

    if kind == 'fleet':
        processes = [start_node('fleet_node', ('-p', f'cranes:={count}', *COMMON),
                                args=('--executor', executor))]
    else:
        processes = [start_node('sim_node', ('-r', f'__ns:=/aisle{k}', *COMMON, '-p',
                                             f'publish_clock:={"true" if k == 1 else "false"}'),
                                args=('--executor', executor))
                     for k in range(1, count + 1)]
    started = time.monotonic()
    sampled = sorted({1 + round(i * (count - 1) / 7) for i in range(min(8, count))})
    listener = Listener(sampled)
    commander = None
    try:
        if not listener.spin_until_all(60.0 + count):
            raise RuntimeError(f'no samples from {kind} {count}: '
                               + ' '.join(p.stderr.read() for p in processes if p.poll()))
        startup = time.monotonic() - started
        if commands:
            env = dict(os.environ, PYTHONPATH=str(ROOT))
            commander = subprocess.Popen([sys.executable, str(Path(__file__).resolve()),
                                          '--commander-child', str(count), str(commands)],
                                         env=env, cwd=str(ROOT))
        listener.spin_for(WARMUP + count / 50.0)
        listener.clear()
        children = [psutil.Process(p.pid) for p in processes]
        cpu0, wall0 = sum(cpu_seconds(c) for c in children), time.monotonic()
        listener.spin_for(duration)
        wall = time.monotonic() - wall0
        cpu = (sum(cpu_seconds(c) for c in children) - cpu0) / wall * 100.0
        rss = sum(c.memory_info().rss for c in children) / 2 ** 20
        per_crane = [crane_metrics(s) for s in listener.samples.values()]
        sim_error, slips = listener.sim_side()
    finally:
        if commander is not None:
            stop(commander)
        listener.close()
        statuses = [stop(p) for p in processes]
    worst = {key: max((m[key] for m in per_crane), key=abs) for key in per_crane[0]}
    return {'cpu': cpu, 'cpu_per_crane': cpu / count, 'rss': rss, 'rss_per_crane': rss / count,
            'startup': startup, 'sim_error': sim_error, 'slips': slips,
            'statuses': sorted(set(statuses)), **worst}


def main(argv=None) -> int:
    """Run the configurations and print the table and the comparisons."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', type=int, nargs='*', default=[1, 4, 16, 64, 100])
    parser.add_argument('--separate', type=int, nargs='*', default=[1, 4, 16])
    parser.add_argument('--duration', type=float, default=20.0)
    parser.add_argument('--commands', type=float, nargs='+', default=[0.0],
                        help='voltage_cmd per crane per second (0 = none)')
    parser.add_argument('--executor', choices=['events', 'single'], default='events',
                        help='executor of fleet_node (sim_node processes: the same)')
    parser.add_argument('--repeats', type=int, default=1)
    parser.add_argument('--commander-child', nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    if args.commander_child:
        return commander_child(int(args.commander_child[0]), float(args.commander_child[1]))
    isolate()
    configs = [('fleet', n) for n in args.sizes] + [('separate', n) for n in args.separate]
    results = {}
    for repeat in range(args.repeats):
        for commands in args.commands:
            for kind, count in configs:
                row = run_config(kind, count, args.duration, commands, args.executor)
                results.setdefault((commands, kind, count), []).append(row)
                print(f'[{repeat + 1}/{args.repeats}] {kind:8s} N={count:3d} commands '
                      f"{commands:g} Hz: CPU {row['cpu']:6.1f} % ({row['cpu_per_crane']:.2f} % "
                      f"per crane), RSS {row['rss']:7.0f} MB ({row['rss_per_crane']:.1f} per "
                      f"crane), rate error {row['rate_error']:+.3f} %, sim-time error "
                      f"{row['time_error']:+.3f} %, drift {row['drift_ms']:+.2f} ms, missed "
                      f"{row['missed']}; own diagnostics: sim-time error "
                      f"{row['sim_error']:+.4f} %, slips {row['slips']}; first samples after "
                      f"{row['startup']:.1f} s, exit {row['statuses']}", flush=True)
    print('\nsummary (median [min, max] over repeats):')
    for (commands, kind, count), rows in results.items():
        line = (f'  {kind:8s} N={count:3d} commands {commands:g} Hz: CPU/crane '
                f'{spread(r["cpu_per_crane"] for r in rows)} %, RSS '
                f'{spread(r["rss"] for r in rows)} MB, worst rate error '
                f'{spread(r["rate_error"] for r in rows)} %, drift '
                f'{spread(r["drift_ms"] for r in rows)} ms, own sim-time error '
                f'{spread(r["sim_error"] for r in rows)} %, slips {[r["slips"] for r in rows]}')
        other = results.get((commands, 'fleet' if kind == 'separate' else 'separate', count))
        if kind == 'fleet' and other:
            cpu = spread(o['cpu'] / r['cpu'] for o, r in zip(other, rows))
            rss = spread(o['rss'] / r['rss'] for o, r in zip(other, rows))
            line += f'; separate processes use x{cpu} the CPU and x{rss} the memory'
        print(line)
    for (commands, kind, count), rows in results.items():
        if kind == 'fleet' and count >= 100:
            ok = all(r['cpu'] < 100.0 and abs(r['rate_error']) < 1.0 for r in rows)
            print(f'goal: {count} cranes in real time under one core with rate error under '
                  f'1 % (commands {commands:g} Hz): {ok}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
