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
Soak of sim_node and validator_node (run by hand; numbers for the closing note).

``python bench/soak.py fast [--sim-seconds 3600] [--factor 20]``: the simulator faster than
real time (real_time_factor 20 by default, /clock), random commands on all axes changing every
50 ms of simulated time (a commander on the simulated clock), the validator recording
passively (pot_voltages, applied_voltages, joint_states and the per-axis topics).  Reports
non-finite values and bound violations seen on joint_states, the messages the simulator
published (its /diagnostics count, read while paused; the applied record as a lossless
subscriber counted it) against the messages in the validator's bag, and the resident memory
of both nodes at start, every tenth of the run and at the end.

``python bench/soak.py drive [--sim-seconds 3600]``: the simulator in lockstep, the validator
in drive mode applying a random schedule (levels changing every 50 ms of simulated time) for
the whole run: the crane waits for the validator, so nothing may be lost.  Reports the
samples in the bag against the publish grid from the reset to the end, the validator's own
loss count, and the resident memory of both nodes from the start of the drive on.

``python bench/soak.py realtime [--wall-seconds 3600]``: physics 1000 Hz, publish 100 Hz,
real time: drift of the simulated time (joint_states stamps are simulated time with /clock)
against the wall clock, and missed publish periods (gaps between consecutive samples).

Each run takes its own ROS_DOMAIN_ID (flock, as the tests do) with localhost-only discovery.
"""

import argparse
import json
import math
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from bench_common import isolate  # before numpy: it sets OPENBLAS_NUM_THREADS

isolate()

from geometry_msgs.msg import Vector3Stamped  # noqa: E402
import numpy as np  # noqa: E402
import psutil  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from transelevator_ros.nodes.qos import command_qos, lossless_qos  # noqa: E402

TRAVEL = (0.45, 0.29, 0.23)


def start(module, *ros_args):
    """Start ``python -m transelevator_ros.nodes.<module> --ros-args ...``."""
    return subprocess.Popen([sys.executable, '-m', f'transelevator_ros.nodes.{module}',
                             '--ros-args', *ros_args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def rss_mb(process):
    """Resident memory of a process, MB."""
    return psutil.Process(process.pid).memory_info().rss / 1e6


def stop(process, timeout=60.0):
    """SIGINT, wait; return the exit status."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    return process.returncode


class Watcher:
    """Subscriber node: checks every joint_states sample, drives random commands."""

    def __init__(self, use_sim_time, command_period=None, seed=1):
        self.node = rclpy.create_node('soak_watcher', parameter_overrides=[
            Parameter('use_sim_time', value=use_sim_time)])
        self.samples = 0
        self.non_finite = 0
        self.out_of_bounds = 0
        self.stamps = []
        self.receipts = []
        self.node.create_subscription(JointState, 'joint_states', self.on_joints,
                                      QoSProfile(depth=1000,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        self.applied = 0
        self.node.create_subscription(Vector3Stamped, 'applied_voltages', self.on_applied,
                                      lossless_qos())
        self.publishers = [self.node.create_publisher(Float64, f'{a}/voltage_cmd',
                                                      command_qos()) for a in 'xzy']
        self.rng = np.random.default_rng(seed)
        self.commands = 0
        if command_period:
            self.node.create_timer(command_period, self.on_command)

    def on_joints(self, message):
        """Check one sample: finite, inside the travel."""
        self.samples += 1
        values = list(message.position) + list(message.velocity) + list(message.effort)
        if not all(math.isfinite(v) for v in values):
            self.non_finite += 1
        if any(q < 0.0 or q > t for q, t in zip(message.position, TRAVEL)):
            self.out_of_bounds += 1
        self.stamps.append(message.header.stamp.sec + message.header.stamp.nanosec * 1e-9)
        self.receipts.append(time.monotonic())

    def on_applied(self, message):
        """Count an entry of the simulator's applied record."""
        self.applied += 1

    def on_command(self):
        """Publish random voltages in [-24, 24] V on every axis."""
        for publisher, value in zip(self.publishers, self.rng.uniform(-24.0, 24.0, 3)):
            publisher.publish(Float64(data=float(value)))
        self.commands += 1


def sim_samples_published(node, executor, timeout=10.0):
    """Read 'samples published' from the simulator's /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    found = []

    def on_diagnostics(message):
        for status in message.status:
            for kv in status.values:
                if kv.key == 'samples published':
                    found.append(int(kv.value))
    subscription = node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    deadline = time.monotonic() + timeout
    while len(found) < 2 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    node.destroy_subscription(subscription)
    return found[-1] if found else None


def call_pause(node, executor, paused):
    """Pause or resume the simulator."""
    from std_srvs.srv import SetBool
    client = node.create_client(SetBool, 'pause')
    client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(SetBool.Request(data=paused))
    deadline = time.monotonic() + 10.0
    while not future.done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    node.destroy_client(client)
    return future.done() and future.result().success


def bag_counts(bag):
    """Messages per topic in a rosbag2 directory (rosbags)."""
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def soak_fast(args):
    """One hour of simulated time in fast mode, recorded by the validator."""
    out = Path(tempfile.mkdtemp(prefix='soak_fast_'))
    sim = start('sim_node', '-p', f'real_time_factor:={args.factor}', '-p', 'publish_clock:=true',
                '-p', f'publish_rate:={args.publish_rate}', '-p', 'command_timeout:=0.0')
    rclpy.init()
    watcher = Watcher(use_sim_time=True, command_period=0.05, seed=args.seed)
    executor = SingleThreadedExecutor()
    executor.add_node(watcher.node)
    start_wall = time.monotonic()
    while not watcher.samples and time.monotonic() - start_wall < 60:
        executor.spin_once(timeout_sec=0.1)
    # hold the simulator, then start the validator: every message from here on must be in
    # its bag, and none from before can be
    paused = call_pause(watcher.node, executor, True)
    validator = start('validator_node', '-p', 'use_sim_time:=true', '-p', 'duration:=0.0',
                      '-p', f'output_dir:={out}', '-p', 'executor:=events',
                      '-p', 'startup_timeout:=60.0')
    node = watcher.node
    while (node.count_subscribers('joint_states') < 2 or node.count_subscribers(
            'x/voltage_cmd') < 2 or node.count_subscribers('applied_voltages') < 2) and \
            time.monotonic() - start_wall < 120:
        executor.spin_once(timeout_sec=0.1)
    time.sleep(1.0)
    published_before = sim_samples_published(node, executor)
    commands_before = watcher.commands
    applied_before = watcher.applied
    rss_start = {'sim_node': rss_mb(sim), 'validator_node': rss_mb(validator)}
    paused = call_pause(node, executor, False) and paused
    run_wall = time.monotonic()
    first_stamp = watcher.stamps[-1] if watcher.stamps else 0.0
    sim_time = 0.0
    samples = []  # (simulated s, sim_node MB, validator_node MB) every tenth of the run
    while sim_time < args.sim_seconds:
        executor.spin_once(timeout_sec=0.1)
        if watcher.stamps:
            sim_time = watcher.stamps[-1] - first_stamp
        if sim.poll() is not None or validator.poll() is not None:
            break
        if sim_time >= len(samples) * args.sim_seconds / 10:
            samples.append((round(sim_time, 1), round(rss_mb(sim), 1),
                            round(rss_mb(validator), 1)))
    wall = time.monotonic() - run_wall
    paused = call_pause(node, executor, True) and paused
    rss_end = {'sim_node': rss_mb(sim), 'validator_node': rss_mb(validator)}
    published = sim_samples_published(node, executor) - published_before
    commands = watcher.commands - commands_before
    time.sleep(3.0)   # let the validator drain its queues
    applied = watcher.applied - applied_before
    codes = {'validator_node': stop(validator), 'sim_node': stop(sim)}
    executor.shutdown()
    watcher.node.destroy_node()
    rclpy.try_shutdown()
    counts = bag_counts(out / 'bag')
    report = json.loads((out / 'report.json').read_text()) if (
        out / 'report.json').exists() else {}
    expected = {f'/{a}/pot_voltage': published for a in 'xzy'}
    expected['/joint_states'] = expected['/pot_voltages'] = published
    expected['/applied_voltages'] = applied
    expected.update({f'/{a}/voltage_cmd': commands for a in 'xzy'})
    result = {
        'simulated seconds': round(sim_time, 3), 'wall seconds': round(wall, 1),
        'simulated s per wall s': round(sim_time / wall, 1),
        'real_time_factor': args.factor, 'publish rate (Hz sim)': args.publish_rate,
        'command sets sent (every 50 ms sim, 3 topics)': commands,
        'joint_states checked by the watcher': watcher.samples,
        'non-finite samples': watcher.non_finite,
        'samples outside travel': watcher.out_of_bounds, 'paused for counting': paused,
        'messages expected in the bag per topic': expected,
        'messages in bag per topic': counts,
        'missing from the bag': {t: expected[t] - counts.get(t, 0) for t in expected},
        'lost by the stamp grid (validator report)': {
            t: m['lost'] for t, m in report.get('messages', {}).items()
            if m.get('lost') is not None},
        'validator time base': report.get('time_base_kind'),
        'rss start MB': {k: round(v, 1) for k, v in rss_start.items()},
        'rss end MB': {k: round(v, 1) for k, v in rss_end.items()},
        'rss growth MB': {k: round(rss_end[k] - rss_start[k], 1) for k in rss_start},
        'rss every tenth of the run (sim s, sim_node MB, validator_node MB)': samples,
        'rss growth after the first tenth MB (bounded buffers full)': {
            'sim_node': round(rss_end['sim_node'] - samples[1][1], 1),
            'validator_node': round(rss_end['validator_node'] - samples[1][2], 1),
        } if len(samples) > 1 else None,
        'validator report status': report.get('status'), 'exit codes': codes,
        'output': str(out),
    }
    print(json.dumps(result, indent=2))


def random_schedule(path, seconds, seed, period=0.05):
    """Write a t,U1,U2,U3 schedule whose levels change every ``period`` s."""
    rng = np.random.default_rng(seed)
    steps = int(round(seconds / period))
    levels = rng.uniform(-24.0, 24.0, size=(steps, 3)).tolist()
    with open(path, 'w') as stream:
        stream.write('t,U1,U2,U3\n')
        for k, (u1, u2, u3) in enumerate(levels):
            stream.write(f'{k * period:.3f},{u1!r},{u2!r},{u3!r}\n')


def soak_drive(args):
    """Drive a lockstep simulator with the validator for ``--sim-seconds`` of simulated time."""
    out = Path(tempfile.mkdtemp(prefix='soak_drive_'))
    random_schedule(out / 'schedule.csv', args.sim_seconds, args.seed)
    sim = start('sim_node', '-p', 'lockstep:=true', '-p', f'publish_rate:={args.publish_rate}')
    rclpy.init()
    watcher = Watcher(use_sim_time=False)
    executor = SingleThreadedExecutor()
    executor.add_node(watcher.node)
    validator = start('validator_node', '-p', 'drive:=true', '-p',
                      f'duration:={args.sim_seconds}', '-p', f'output_dir:={out / "run"}',
                      '-p', f'inputs:={out / "schedule.csv"}', '-p', 'write_figure:=false',
                      '-p', f'schedule_window:={args.window}', '-p',
                      f'executor:={args.executor}', '-p', 'startup_timeout:=60.0')
    start_wall = time.monotonic()
    while not watcher.samples and time.monotonic() - start_wall < 120:
        executor.spin_once(timeout_sec=0.1)
    rss_start = {'sim_node': rss_mb(sim), 'validator_node': rss_mb(validator)}
    run_wall = time.monotonic()
    first_stamp = watcher.stamps[-1] if watcher.stamps else 0.0
    samples = []
    rss_end = dict(rss_start)
    while validator.poll() is None and sim.poll() is None:
        executor.spin_once(timeout_sec=0.1)
        sim_time = watcher.stamps[-1] - first_stamp if watcher.stamps else 0.0
        try:   # the last reading while both run is the end's (an exited process reads 0)
            reading = {'sim_node': rss_mb(sim), 'validator_node': rss_mb(validator)}
        except psutil.NoSuchProcess:
            break
        if not all(reading.values()):
            break
        rss_end = reading
        if sim_time >= len(samples) * args.sim_seconds / 10:
            samples.append((round(sim_time, 1), round(rss_end['sim_node'], 1),
                            round(rss_end['validator_node'], 1)))
    wall = time.monotonic() - run_wall
    codes = {'validator_node': validator.wait(timeout=600), 'sim_node': stop(sim)}
    executor.shutdown()
    watcher.node.destroy_node()
    rclpy.try_shutdown()
    report = json.loads((out / 'run' / 'report.json').read_text())
    counts = bag_counts(out / 'run' / 'bag')
    grid = int(round(args.sim_seconds * args.publish_rate)) + 1
    print(json.dumps({
        'simulated seconds': args.sim_seconds, 'wall seconds': round(wall, 1),
        'publish rate (Hz sim)': args.publish_rate, 'schedule window s': args.window,
        'executor': args.executor,
        'stamped commands sent': report['drive'].get('commands_sent'),
        'samples on the grid from the reset to the end': grid,
        'pot_voltages in the bag (two at the reset step)': counts.get('/pot_voltages'),
        'joint_states in the bag': counts.get('/joint_states'),
        'lost by the stamp grid (validator report)': {
            t: m['lost'] for t, m in report['messages'].items() if m['lost'] is not None},
        'non-finite samples': watcher.non_finite, 'samples outside travel': watcher.out_of_bounds,
        'rss start MB': {k: round(v, 1) for k, v in rss_start.items()},
        'rss end MB': {k: round(v, 1) for k, v in rss_end.items()},
        'rss growth MB': {k: round(rss_end[k] - rss_start[k], 1) for k in rss_start},
        'rss every tenth of the run (sim s, sim_node MB, validator_node MB)': samples,
        'rss growth after the first tenth MB (bounded buffers full)': {
            'sim_node': round(rss_end['sim_node'] - samples[1][1], 1),
            'validator_node': round(rss_end['validator_node'] - samples[1][2], 1),
        } if len(samples) > 1 else None,
        'e_y': report['rmse_y'], 'validator report status': report['status'],
        'exit codes': codes, 'output': str(out),
    }, indent=2))


def soak_realtime(args):
    """Real time, physics 1000 Hz, publish 100 Hz: drift and missed periods."""
    sim = start('sim_node', '-p', 'publish_clock:=true', '-p', 'publish_rate:=100.0',
                '-p', 'command_timeout:=0.0')
    rclpy.init()
    watcher = Watcher(use_sim_time=False)
    executor = SingleThreadedExecutor()
    executor.add_node(watcher.node)
    start_wall = time.monotonic()
    while not watcher.samples and time.monotonic() - start_wall < 60:
        executor.spin_once(timeout_sec=0.1)
    rss_start = rss_mb(sim)
    first_stamp, first_receipt = watcher.stamps[0], watcher.receipts[0]
    while time.monotonic() - first_receipt < args.wall_seconds and sim.poll() is None:
        executor.spin_once(timeout_sec=0.1)
    rss_end = rss_mb(sim)
    code = stop(sim)
    executor.shutdown()
    watcher.node.destroy_node()
    rclpy.try_shutdown()
    stamps = np.array(watcher.stamps) - first_stamp
    receipts = np.array(watcher.receipts) - first_receipt
    lag = receipts - stamps      # wall minus simulated time, at each sample
    gaps = np.diff(stamps)
    result = {
        'wall seconds': round(float(receipts[-1]), 1), 'samples': int(stamps.size),
        'expected samples': int(round(float(receipts[-1]) * 100.0)) + 1,
        'drift: (wall - sim) at end minus at start, ms': round(
            float(np.median(lag[-100:]) - np.median(lag[:100])) * 1e3, 3),
        'receive lag p50/p99 ms': [round(float(np.percentile(lag - lag.min(), p)) * 1e3, 3)
                                   for p in (50, 99)],
        'missed publish periods (sim-time gaps > 1.5 periods)': int(np.sum(gaps > 0.015)),
        'non-finite samples': watcher.non_finite, 'outside travel': watcher.out_of_bounds,
        'rss start/end MB': [round(rss_start, 1), round(rss_end, 1)], 'exit code': code,
    }
    print(json.dumps(result, indent=2))


def main():
    """Run one soak."""
    parser = argparse.ArgumentParser(description='sim_node / validator_node soak')
    parser.add_argument('mode', choices=('fast', 'drive', 'realtime'))
    parser.add_argument('--sim-seconds', type=float, default=3600.0)
    parser.add_argument('--wall-seconds', type=float, default=3600.0)
    parser.add_argument('--publish-rate', type=float, default=20.0,
                        help='fast mode: Hz of simulated time, also the /clock rate, so at '
                        'least 20 for commands every 50 ms (default 20)')
    parser.add_argument('--factor', type=float, default=20.0,
                        help='fast mode: real_time_factor (default 20; 0 = unpaced, about '
                        '150x here, faster than a Python recorder takes 4 topics)')
    parser.add_argument('--window', type=float, default=1.0,
                        help="drive mode: the validator's schedule_window, s (default 1)")
    parser.add_argument('--executor', default='single', choices=('single', 'events'),
                        help="drive mode: the validator's executor (default single)")
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()
    {'fast': soak_fast, 'drive': soak_drive, 'realtime': soak_realtime}[args.mode](args)


if __name__ == '__main__':
    main()
