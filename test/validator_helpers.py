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

"""Helpers of the validator tests: runs, reports, bags, schedules, a topic watcher."""

import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import node_process

from transelevator_ros.core.metrics import NS_PER_S

VALIDATOR_TIMEOUT = 180.0
LOCKSTEP_SIM = ('-p', 'lockstep:=true', '-p', 'publish_rate:=100.0')
PACED_SIM = ('-p', 'real_time_factor:=2.0', '-p', 'publish_rate:=100.0')


def start_sim(*params):
    """Start sim_node (lockstep at 100 Hz unless told otherwise)."""
    return node_process('sim_node', *(params or LOCKSTEP_SIM))


def run_validator(output_dir, *params, timeout=VALIDATOR_TIMEOUT, ros_args=()):
    """Run validator_node to its end; return (exit status, combined log)."""
    args = list(ros_args) + ['-p', f'output_dir:={output_dir}']
    for param in params:
        args += ['-p', param]
    process = node_process('validator_node', *args)
    try:
        out, err = process.communicate(timeout=timeout)
    except Exception:
        process.kill()
        out, err = process.communicate()
        raise
    return process.returncode, out + err


def read_report(output_dir):
    """Return report.json of a run."""
    return json.loads((output_dir / 'report.json').read_text())


def read_bag(path):
    """Messages per topic from a bag: {topic: [(log time, message), ...]}, and the counts."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    messages = {}
    with Reader(path) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for connection, stamp, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                (stamp, typestore.deserialize_cdr(raw, connection.msgtype)))
    return messages, counts


def stamp_ns(message):
    """Return the header stamp of a message, ns."""
    return message.header.stamp.sec * NS_PER_S + message.header.stamp.nanosec


def by_stamp(messages, topic, t0, end, field):
    """{k: values} of a stamped topic in [t0, end], k = (stamp - t0) in 10 ms; last wins."""
    rows = {}
    for _, message in messages.get(topic, []):
        stamp = stamp_ns(message)
        if t0 <= stamp <= end:
            rows[int(round((stamp - t0) / 1e7))] = field(message)
    return rows


def prbs_csv(path, duration, seed=3, longest_ms=40):
    """Write a PRBS-like schedule t,U1,U2,U3: levels change at random physics steps (1 ms)."""
    rng = np.random.default_rng(seed)
    t_ms, rows = 0, []
    while t_ms < duration * 1000:
        levels = [float(v) for v in rng.choice([-12.0, 12.0, 30.0], size=3,
                                               p=[0.45, 0.45, 0.1])]
        rows.append(f'{t_ms / 1000!r},{levels[0]!r},{levels[1]!r},{levels[2]!r}')
        t_ms += int(rng.integers(1, longest_ms + 1))
    path.write_text('t,U1,U2,U3\n' + '\n'.join(rows) + '\n')
    return path


def simulate_csv(inputs, duration, out, rate=100.0):
    """Run ``transelevator simulate`` on ``inputs``; return its table (structured array)."""
    subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.cli', 'simulate',
                    '--inputs', str(inputs), '--duration', f'{duration!r}', '--output-rate',
                    f'{rate!r}', '--output', str(out)], check=True, timeout=120)
    return np.genfromtxt(out, delimiter=',', names=True)


class Output:
    """Collects a child's stdout and stderr lines in background threads."""

    def __init__(self, process):
        self.process = process
        self.lines = []
        self.threads = [threading.Thread(target=self._read, args=(stream,), daemon=True)
                        for stream in (process.stdout, process.stderr) if stream is not None]
        for thread in self.threads:
            thread.start()

    def _read(self, stream):
        for line in iter(stream.readline, ''):
            self.lines.append(line)

    def text(self):
        return ''.join(self.lines)

    def wait_for(self, text, timeout=90.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in list(self.lines)):
                return
            if self.process.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'{text!r} not seen in: {self.text()}')

    def wait(self, timeout=90.0):
        """Wait for the process to end by itself; return the exit status."""
        self.process.wait(timeout=timeout)
        for thread in self.threads:
            thread.join(timeout=5)
        return self.process.returncode

    def stop(self, sig=signal.SIGINT, timeout=90.0):
        """Send ``sig`` (unless it ended), wait; return the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
        try:
            self.process.wait(timeout=timeout)
        except Exception:
            self.process.kill()
            self.process.wait()
            raise
        for thread in self.threads:
            thread.join(timeout=5)
        return self.process.returncode


class Watcher:
    """An independent subscriber in a thread: pot_voltages stamps, the applied record."""

    def __init__(self, context, namespace='/'):
        from geometry_msgs.msg import Vector3Stamped

        from transelevator_ros.nodes.qos import record_qos
        self.node = rclpy.create_node('stamp_watcher', namespace=namespace, context=context)
        self.stamps = []
        self.applied = []
        self.last_message = time.monotonic()
        self.node.create_subscription(Vector3Stamped, 'pot_voltages', self._on_pots,
                                      record_qos())
        self.node.create_subscription(Vector3Stamped, 'applied_voltages', self._on_applied,
                                      record_qos())
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on_pots(self, message):
        self.stamps.append(stamp_ns(message))
        self.last_message = time.monotonic()

    def _on_applied(self, message):
        self.applied.append((stamp_ns(message), (message.vector.x, message.vector.z,
                                                 message.vector.y)))

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def subscribers(self, topic):
        return self.node.count_subscribers(topic)

    def wait(self, predicate, timeout=120.0):
        """Wait until ``predicate(self)`` holds; return whether it did."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate(self):
                return True
            time.sleep(0.02)
        return bool(predicate(self))

    def wait_quiet(self, seconds=1.0, timeout=30.0):
        """Wait until nothing arrived for ``seconds`` (the simulator stopped publishing)."""
        return self.wait(lambda w: time.monotonic() - w.last_message > seconds, timeout)

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
