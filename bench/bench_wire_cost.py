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
CPU per message of the middleware path sim_node's outputs take: a publisher, a Python reader.

``python bench/bench_wire_cost.py [--count 60000] [--rate 10000]``

This process publishes ``--count`` serialized messages (as sim_node does: bytes made in
batches) at ``--rate`` per second on a RELIABLE KEEP_LAST 100,000 writer (sim_node's output
QoS); a child process reads them with ``lossless_qos()`` on an EventsExecutor, either
deserialized into Python messages (what a plain rclpy callback gets) or as serialized bytes
(``raw=True``, what a recorder takes).  Printed per case: the publisher's and the reader's CPU
per message (all their threads), the rate the reader sustained, what it received, and how
much the writer's resident memory grew (its history of samples not yet acknowledged: with
``--rate 0`` the reader lags and that pool grows once, then is reused).  It explains the
fast-mode figures and the memory of docs/sim_node.md: at 200x real time and 100 Hz, 40,000
stamped messages per second must fit in the reader's core.
"""

import argparse
import os
import subprocess
import sys
import time

from bench_common import isolate, ROOT

KINDS = ('joint_states', 'pot_voltages')


def message(kind: str):
    """Return a message like sim_node's on topic ``kind``."""
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import JointState
    if kind == 'joint_states':
        return JointState(name=['x_travel', 'z_lift', 'y_fork'], position=[0.1, 0.2, 0.3],
                          velocity=[0.4, 0.5, 0.6], effort=[0.7, 0.8, 0.9])
    return Vector3Stamped()


def read(kind: str, count: int, raw: bool) -> None:
    """Child: take ``count`` messages; print 'rate cpu_per_message received'."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from transelevator_ros.nodes.qos import lossless_qos

    rclpy.init()
    node = Node('wire_reader')
    received = [0]

    def take(_):
        received[0] += 1
    node.create_subscription(type(message(kind)), kind, take, lossless_qos(), raw=raw)
    executor = EventsExecutor()
    executor.add_node(node)
    first = cpu = None
    deadline = time.monotonic() + 300.0
    while received[0] < count and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
        if first is None and received[0]:
            first, cpu = time.monotonic(), time.process_time()
    wall, used = time.monotonic() - first, time.process_time() - cpu
    print(f'{received[0] / wall:.0f} {used / received[0] * 1e6:.2f} {received[0]}', flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def rss_mb() -> float:
    """Resident memory of this process, MB."""
    import psutil
    return psutil.Process().memory_info().rss / 1e6


def publish(kind: str, count: int, rate: float, raw: bool):
    """Publish to a reader; return (writer us/msg, reader us/msg, rate, received, MB)."""
    import rclpy
    from rclpy.node import Node
    from rclpy.serialization import serialize_message

    from transelevator_ros.nodes.qos import output_qos

    rclpy.init()
    node = Node('wire_writer')
    publisher = node.create_publisher(type(message(kind)), kind, output_qos())
    reader = subprocess.Popen([sys.executable, __file__, '--child', kind, str(count),
                               str(int(raw))], stdout=subprocess.PIPE, text=True,
                              env=dict(os.environ, PYTHONPATH=str(ROOT)))
    deadline = time.monotonic() + 60.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)   # discovery settles
    data = serialize_message(message(kind))
    memory = rss_mb()
    cpu, start = time.process_time(), time.monotonic()
    for k in range(count):
        publisher.publish(data)
        if rate and k % 100 == 99:
            ahead = start + (k + 1) / rate - time.monotonic()
            if ahead > 0.0:
                time.sleep(ahead)
    writer = (time.process_time() - cpu) / count * 1e6
    out, _ = reader.communicate(timeout=330)
    grown = rss_mb() - memory
    node.destroy_node()
    rclpy.try_shutdown()
    achieved, per_message, received = out.split()
    return writer, float(per_message), float(achieved), int(received), grown


def main() -> int:
    """Run every case once, each publisher in a process of its own; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--count', type=int, default=60000)
    parser.add_argument('--rate', type=float, default=10000.0,
                        help='messages/s offered (0: as fast as the writer goes)')
    parser.add_argument('--child', nargs=3, help=argparse.SUPPRESS)
    parser.add_argument('--case', nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        read(args.child[0], int(args.child[1]), bool(int(args.child[2])))
        return 0
    if args.case:
        print(*publish(args.case[0], args.count, args.rate, bool(int(args.case[1]))))
        return 0
    isolate()
    offered = f'{args.rate:g}/s' if args.rate else 'an unlimited rate'
    print(f'{args.count} messages at {offered}, RELIABLE KEEP_LAST 100000 writer, '
          'lossless reader on an EventsExecutor in another process')
    print(f'{"topic":14s} {"reader":13s} {"writer us/msg":>14s} {"reader us/msg":>14s} '
          f'{"reader msg/s":>13s} {"received":>9s} {"writer RSS +MB":>15s}')
    for kind in KINDS:
        for raw in (False, True):
            out = subprocess.run([sys.executable, __file__, '--case', kind, str(int(raw)),
                                  '--count', str(args.count), '--rate', str(args.rate)],
                                 capture_output=True, text=True, timeout=600,
                                 env=dict(os.environ, PYTHONPATH=str(ROOT)))
            writer, reader, achieved, received, grown = out.stdout.split()[-5:]
            print(f'{kind:14s} {"bytes (raw)" if raw else "deserialized":13s} '
                  f'{float(writer):14.1f} {float(reader):14.1f} {float(achieved):13.0f} '
                  f'{received:>9s} {float(grown):15.1f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
