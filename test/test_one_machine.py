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

"""One machine, two front ends: sim_node and ``transelevator simulate`` give the same outputs."""

import subprocess
import sys

import numpy as np
from ros_helpers import matched_by, node_process, ros_context, spin_until, stop_process

SCHEDULE = ((0.0, (14.0, 10.0, 4.0)), (0.5, (-30.0, 0.0, -2.0)), (1.0, (0.0, 10.0, 2.5)),
            (1.53, (6.0, 11.0, 0.0)))
"""Stamped commands (s, U1 U2 U3): -30 V exceeds the 24 V limit and is clamped by both."""
END = 2.0
SENSOR = ('sensor_noise_std', 0.005), ('adc_bits', 12), ('seed', 7)
TIMEOUT = 60.0
WINDOW = 0.2
"""s: how far ahead of the last sample received the schedule is sent (flow control)."""


def offline(tmp_path) -> np.ndarray:
    """Run ``transelevator simulate`` on the schedule at sim_node's grid; return t,U,Y rows."""
    inputs = tmp_path / 'inputs.csv'
    inputs.write_text('t,U1,U2,U3\n' + ''.join(
        f'{t!r},{u[0]!r},{u[1]!r},{u[2]!r}\n' for t, u in SCHEDULE))
    out = tmp_path / 'offline.csv'
    subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.cli', 'simulate',
                    '--inputs', str(inputs), '--duration', f'{END + 0.01!r}', '--dt', '0.001',
                    '--output-rate', '100', '--noise-std', '0.005', '--adc-bits', '12',
                    '--seed', '7', '--output', str(out)], check=True, timeout=TIMEOUT)
    table = np.genfromtxt(out, delimiter=',', names=True)
    return np.column_stack([table[c] for c in ('t', 'Y1', 'Y2', 'Y3')])


class WindowedSchedule:
    """Send the schedule in lockstep, a window of ``WINDOW`` s ahead of the samples received."""

    def __init__(self, publisher, vector_msg, time_msg):
        self.publisher, self.vector_msg, self.time_msg = publisher, vector_msg, time_msg
        self.sent = -1.0
        self.index = 0

    def on_sample(self, message):
        t = 0.0 if message is None else (message.header.stamp.sec
                                         + message.header.stamp.nanosec * 1e-9)
        edge = min(round((t + WINDOW) * 100) / 100, END + 0.01)
        if edge <= self.sent:
            return
        while self.index < len(SCHEDULE) and SCHEDULE[self.index][0] <= edge + 1e-9:
            self.send(*SCHEDULE[self.index])
            self.index += 1
        self.send(edge, SCHEDULE[self.index - 1][1])  # the boundary: the value held
        self.sent = edge

    def send(self, t, voltages):
        self.publisher.publish(self.vector_msg(self.time_msg(round(t * 1e9)), voltages))


def test_sim_node_in_lockstep_and_simulate_give_the_same_pot_voltages_noise_included(tmp_path):
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from transelevator_ros.nodes.qos import lossless_qos, schedule_qos
    from transelevator_ros.nodes.sim_outputs import time_msg, vector_msg

    expected = offline(tmp_path)
    args = ['-p', 'lockstep:=true', '-p', 'publish_rate:=100.0', '-p', 'command_timeout:=0.0']
    for name, value in SENSOR:
        args += ['-p', f'{name}:={value}']
    sim = node_process('sim_node', *args)
    try:
        with ros_context() as context:
            node = Node('schedule_driver', context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            pots = []
            node.create_subscription(Vector3Stamped, 'pot_voltages', pots.append, lossless_qos())
            commands = node.create_publisher(Vector3Stamped, 'voltage_cmd_stamped',
                                             schedule_qos())
            driver = WindowedSchedule(commands, vector_msg, time_msg)
            node.create_subscription(Vector3Stamped, 'pot_voltages', driver.on_sample,
                                     lossless_qos())
            matched = matched_by(node, ['/transelevator_sim'])
            assert spin_until(executor, lambda: commands.get_subscription_count() > 0
                              and matched(), TIMEOUT)
            driver.on_sample(None)

            def done():
                return pots and pots[-1].header.stamp.sec + pots[-1].header.stamp.nanosec \
                    * 1e-9 >= END + 0.01 - 1e-9
            assert spin_until(executor, done, TIMEOUT), 'the sim ran to the schedule horizon'
            executor.shutdown()
    finally:
        stop_process(sim)
    # sample 0 was published at start, before this subscriber may have matched
    got = {round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) * 100):
           (m.vector.x, m.vector.z, m.vector.y) for m in pots}
    rows = {round(t * 100): y for t, *y in expected}
    common = sorted(set(got) & set(rows))
    print(sorted(set(rows) - set(got)), sorted(set(got) - set(rows)))
    assert common[-1] == round((END + 0.01) * 100) and len(common) >= len(rows) - 1
    assert np.all(np.diff(common) == 1), 'every sample of the grid arrived'
    difference = np.array([np.subtract(got[k], rows[k]) for k in common])
    assert np.max(np.abs(difference)) <= 1e-9
    moved = np.array([got[k] for k in common])
    assert np.ptp(moved[:, 0]) > 0.01 and np.ptp(moved[:, 2]) > 0.1, 'x and y moved'
    assert np.any(moved[:, 1] >= 2.29), 'the lift reached its upper stop'
