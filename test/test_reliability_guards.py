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
sim_node against lying or careless peers, over real DDS: what only the wire can show.

A stamp from another clock, a driver that vanished, a late reader, an oversized command, a
second simulator on the same names, a slow lossless reader, and the sockets of "this machine
only".  The rules themselves are tested on the core (test_reliability_rules.py); here each is
seen as a peer sees it: /diagnostics, the log, the exit status, what a late subscriber
receives.
"""

import signal
import subprocess
import sys
import time

from geometry_msgs.msg import Vector3Stamped
import psutil
import pytest
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from transelevator_ros.nodes.qos import (ACK_WINDOW, command_qos, late_applied_qos,
                                         schedule_qos)
from transelevator_ros.testing import isolated_environment, SimProcess
from transelevator_ros.testing.domains import loopback_variables

LOCKSTEP = {'lockstep': True, 'command_timeout': 0.0}


def counter(sim, key):
    """Return an integer value of the sim's latest simulation status."""
    values, _ = sim.diagnostic_status('simulation')
    return int(values[key])


def test_a_stamp_beyond_the_look_ahead_is_refused_and_a_stalled_lockstep_says_warn_once(
        transelevator_sim_factory):
    sim = transelevator_sim_factory(dict(LOCKSTEP, max_lookahead=100.0, stall_warning=0.5))
    publisher = sim.node.create_publisher(Vector3Stamped, 'voltage_cmd_stamped', schedule_qos())
    message = Vector3Stamped()
    message.header.stamp.sec = 1_800_000_000  # a wall-clock stamp
    message.vector.y = 24.0
    sim.spin_until(lambda: publisher.get_subscription_count() > 0)
    publisher.publish(message)
    values, level = None, None

    def refused():
        nonlocal values, level
        values, level = sim.next_diagnostic_status('simulation')
        return int(values['refused commands (beyond look-ahead)']) == 1
    sim.spin_until(refused, message='the refusal counted in /diagnostics')
    assert float(values['lockstep horizon [s]']) == 0.0, 'the horizon did not move'
    assert float(values['simulated time [s]']) == 0.0

    def stalled():
        nonlocal values, level
        values, level = sim.next_diagnostic_status('simulation')
        return level == 1
    sim.spin_until(stalled, message='WARN: no command for stall_warning')  # none since start
    assert float(values['waiting for commands for [s]']) >= 0.5
    since_start = 'lockstep: waiting for commands since simulated time 0.000000'
    sim.spin_until(lambda: since_start in sim.process.output(), message='the stall logged')
    logged = sim.process.output().count(since_start)
    sim.next_diagnostic_status('simulation', count=3)
    assert sim.process.output().count(since_start) == logged, 'logged once per wait'
    sim.advance(0.5, (0.0, 0.0, 0.0))  # a command ends the wait
    sim.spin_until(lambda: 'lockstep: waiting for commands since simulated time 0.5'
                   in sim.process.output(), message='the stall after 0.5 s logged')
    output = sim.process.output()
    assert 'refused a command stamped 1.8e+09 s, more than max_lookahead (100 s)' in output


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_a_late_transient_local_reader_gets_the_input_applied_now(transelevator_sim):
    sim = transelevator_sim
    sim.advance(0.2, (0.0, 0.0, 6.0))
    sim.spin_until(lambda: sim.latest_applied[2] == 6.0)
    late = Node('late_reader', context=sim.context, start_parameter_services=False)
    received = []
    late.create_subscription(Vector3Stamped, 'applied_voltages',
                             lambda m: received.append(m.vector.y), late_applied_qos())
    sim.add_node(late)
    sim.spin_until(lambda: received and received[-1] == 6.0,
                   message='the latest applied record for a late reader')


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_an_oversized_command_is_counted_and_dropped_unread(transelevator_sim):
    sim = transelevator_sim
    huge = sim.node.create_publisher(Float64MultiArray, 'voltage_cmd', command_qos())
    sim.spin_until(lambda: huge.get_subscription_count() > 0)
    huge.publish(Float64MultiArray(data=[24.0] * 1_000_000))
    huge.publish(Float64MultiArray(data=[1.0, 2.0]))
    sim.spin_until(lambda: counter(sim, 'ignored commands (oversized)') == 1
                   and counter(sim, 'ignored commands (not 3 values)') == 1,
                   message='both ignored commands counted')
    assert 'voltage_cmd: ignored a message of 8000' in sim.process.output()
    sim.advance(sim.time + 0.2, (0.0, 0.0, 24.0))
    assert sim.latest_state.velocity[2] > 0.0, 'still obeys commands'


def test_a_second_simulator_on_a_namespace_is_refused_or_reported_and_a_second_clock_too(
        transelevator_sim_factory, tmp_path):
    first = transelevator_sim_factory(LOCKSTEP, namespace='/aisle1')
    twin = SimProcess(first.domain_id, LOCKSTEP, namespace='/aisle1',
                      log_dir=tmp_path / 'twin').start()
    # found within the start's discovery wait: refused; found later (a loaded machine, where
    # discovery took 3 s): both say ERROR, naming the publishers
    refused = '/aisle1/pot_voltages is already published by /aisle1/transelevator_sim'
    reported = 'another simulator here: 2 publishers of /aisle1/pot_voltages'
    first.spin_until(lambda: twin.poll() is not None or reported in twin.output(),
                     message='the twin refused or reported')
    if twin.poll() is not None:
        assert twin.returncode == 1 and refused in twin.output(), twin.output()
    else:
        first.spin_until(lambda: reported in first.process.output(),
                         message='the first crane reports the twin too')
        assert twin.stop() == 0
    beside = transelevator_sim_factory(LOCKSTEP, namespace='/aisle2', domain_id=first.domain_id)

    def clocks_reported():
        values, level = first.next_diagnostic_status('simulation')
        return level == 2 and '/clock' in first.process.output()
    first.spin_until(clocks_reported, message='ERROR for a second /clock')
    assert 'another simulator here: 2 publishers of /clock' in first.process.output()
    beside.close()


def test_the_quick_starts_simulator_binds_every_socket_to_loopback_and_is_reached(
        transelevator_sim_factory):
    # the quick start's environment (SYSTEM_DEFAULT with the package's profile), beside a test
    # process on LOCALHOST (what every test sets): it is reached, and binds only loopback
    sim = transelevator_sim_factory({'lockstep': True}, env=loopback_variables())
    assert sim.process.environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    sim.advance(0.1, [1.0, 0.0, 0.0])   # turns with this LOCALHOST process, both ways
    assert sim.time >= 0.1 and sim.latest_applied[0] == 1.0
    # what `ss -ulpn` lists for the process, read through psutil (the same /proc tables)
    addresses = {conn.laddr.ip for conn in psutil.Process(sim.process.pid)
                 .net_connections(kind='inet')}
    assert addresses, 'the simulator has sockets'
    assert addresses <= {'127.0.0.1'}, addresses


SLOW_READER = """
import sys, time
import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState
from transelevator_ros.nodes.qos import lossless_qos
rclpy.init()
node = rclpy.create_node('slow_reader')
stamps = []
def on_joints(message):
    stamps.append(message.header.stamp.sec * 10**9 + message.header.stamp.nanosec)
    time.sleep(0.005)
node.create_subscription(JointState, 'joint_states', on_joints, lossless_qos())
print('ready', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
breaks = sum(1 for a, b in zip(stamps, stamps[1:]) if b - a != 10**7)
print(f'received {len(stamps)} breaks {breaks}', flush=True)
"""
SOAK_SECONDS = 20.0
RSS_BOUND = 20 * 2 ** 20
"""Bytes the simulator may grow by with a slow lossless reader (the former code: 70 MB in
20 s, 855 MB in 3 minutes)."""


def test_fast_mode_waits_for_a_slow_lossless_reader_and_neither_loses_nor_grows(
        transelevator_sim_factory):
    sim = transelevator_sim_factory({'real_time_factor': 0.0, 'command_timeout': 0.0,
                                     'publish_axis_topics': False, 'publish_markers': False})
    reader = subprocess.Popen([sys.executable, '-c', SLOW_READER],
                              env=isolated_environment(sim.domain_id), stdout=subprocess.PIPE,
                              text=True)
    try:
        assert reader.stdout.readline().strip() == 'ready'
        sim.spin_until(lambda: sim.node.count_subscribers('joint_states') >= 2)
        process = psutil.Process(sim.process.pid)
        sim.spin_until(lambda: counter(sim, 'waits for readers (window full)') >= 1,
                       message='the output window filled: the simulator waits for the reader')
        start = process.memory_info().rss
        end = time.monotonic() + SOAK_SECONDS
        peak = start
        while time.monotonic() < end:
            sim.spin_until(lambda: True)
            sim.next_diagnostic_status('simulation')
            peak = max(peak, process.memory_info().rss)
        assert peak - start < RSS_BOUND, f'grew by {(peak - start) / 2 ** 20:.1f} MiB'
        assert counter(sim, 'samples published') > ACK_WINDOW, 'a window was acknowledged'
    finally:
        reader.send_signal(signal.SIGINT)
        output, _ = reader.communicate(timeout=60)
    received, breaks = (int(w) for w in output.split()[-3::2])
    assert received > 0, output
    assert breaks == 0, 'a lossless reader lost no sample (consecutive stamps)'
