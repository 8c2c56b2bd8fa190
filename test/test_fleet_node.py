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

"""fleet_node as a process: one crane of it is a lone sim_node; a flood on one spares the rest."""

import os
import subprocess
import sys
import textwrap

import numpy as np
from ros_helpers import matched_by, node_process, ros_context, spin_until, stop_process

TIMEOUT = 90.0
RATE = 100.0
SENSOR = ('-p', 'sensor_noise_std:=0.004', '-p', 'adc_bits:=12', '-p', 'seed:=11')
SCHEDULES = {
    'a': ((0.0, (14.0, 10.0, 4.0)), (0.37, (-30.0, 0.0, -2.0)), (0.81, (0.0, 10.0, 2.5)),
          (1.235, (6.0, 11.0, 0.0))),
    'b': ((0.0, (-5.0, 24.0, 0.0)), (0.5, (9.0, 3.0, 6.0))),
}
"""Stamped commands (s, U1 U2 U3); -30 V is clamped to the 24 V limit."""
END = 1.6
WINDOW = 0.2


def seconds(stamp) -> float:
    """Return a builtin_interfaces/Time in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


class Windowed:
    """Drive one crane in lockstep: its schedule, a window ahead of the samples received."""

    def __init__(self, publisher, schedule, vector_msg, time_msg):
        self.publisher, self.schedule = publisher, schedule
        self.vector_msg, self.time_msg = vector_msg, time_msg
        self.sent, self.index = -1.0, 0

    def on_sample(self, message):
        t = 0.0 if message is None else seconds(message.header.stamp)
        edge = min(round((t + WINDOW) * RATE) / RATE, END)
        if edge <= self.sent:
            return
        while self.index < len(self.schedule) and self.schedule[self.index][0] <= edge + 1e-9:
            self.send(*self.schedule[self.index])
            self.index += 1
        self.send(edge, self.schedule[self.index - 1][1])
        self.sent = edge

    def send(self, t, voltages):
        self.publisher.publish(self.vector_msg(self.time_msg(round(t * 1e9)), voltages))


def record_lockstep(namespaces):
    """Drive each namespace with its schedule to END; return {ns: {k: (pots, joint)}}."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from transelevator_ros.nodes.qos import lossless_qos, schedule_qos
    from transelevator_ros.nodes.sim_outputs import time_msg, vector_msg

    with ros_context() as context:
        node = Node('fleet_driver', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        got = {ns: {'pots': [], 'joints': [], 'applied': []} for ns in namespaces}
        clocks = []
        node.create_subscription(Clock, '/clock', clocks.append, lossless_qos())
        drivers = {}
        for ns, schedule in namespaces.items():
            node.create_subscription(Vector3Stamped, f'{ns}/pot_voltages',
                                     got[ns]['pots'].append, lossless_qos())
            node.create_subscription(JointState, f'{ns}/joint_states',
                                     got[ns]['joints'].append, lossless_qos())
            node.create_subscription(Vector3Stamped, f'{ns}/applied_voltages',
                                     got[ns]['applied'].append, lossless_qos())
            publisher = node.create_publisher(Vector3Stamped, f'{ns}/voltage_cmd_stamped',
                                              schedule_qos())
            drivers[ns] = Windowed(publisher, SCHEDULES[schedule], vector_msg, time_msg)
            node.create_subscription(JointState, f'{ns}/joint_states', drivers[ns].on_sample,
                                     lossless_qos())
        # a crane publishes its first window's samples once: it must have matched the readers
        matched = matched_by(node, [f'{ns}/transelevator_sim' for ns in drivers])
        assert spin_until(executor, lambda: matched() and all(
            d.publisher.get_subscription_count() > 0 for d in drivers.values()), TIMEOUT)
        for driver in drivers.values():
            driver.on_sample(None)

        def done():
            return all(g[t] and seconds(g[t][-1].header.stamp) >= END - 1e-9
                       for g in got.values() for t in ('pots', 'joints'))
        assert spin_until(executor, done, TIMEOUT), (
            'every crane ran to the end of its schedule; last stamps (s) and window sent: '
            + repr({ns: ([seconds(g[t][-1].header.stamp) if g[t] else None
                          for t in ('pots', 'joints')], drivers[ns].sent)
                    for ns, g in got.items()}))
        spin_until(executor, lambda: clocks and seconds(clocks[-1].clock) >= END - 1e-9, 5.0)
        executor.shutdown()
        node.destroy_node()
    return got, clocks


def by_step(messages, values):
    """Map the sample index (stamp x RATE) to ``values(message)``."""
    return {round(seconds(m.header.stamp) * RATE): values(m) for m in messages}


def test_a_crane_of_a_fleet_publishes_what_a_lone_sim_node_does_for_the_same_schedule():
    common = ('-p', 'lockstep:=true', '-p', f'publish_rate:={RATE}', '-p',
              'command_timeout:=0.0', *SENSOR)
    fleet = node_process('fleet_node', '-p', 'cranes:=2', *common)
    lone = node_process('sim_node', '-r', '__ns:=/lone', '-p', 'publish_clock:=false', *common)
    try:
        got, clocks = record_lockstep({'/lone': 'a', '/aisle2': 'a', '/aisle1': 'b'})
    finally:
        fleet_status = stop_process(fleet)
        stop_process(lone)
    assert fleet_status[0] == 0, fleet_status[2]
    for topic, values in (('pots', lambda m: (m.vector.x, m.vector.y, m.vector.z)),
                          ('joints', lambda m: (*m.position, *m.velocity, *m.effort))):
        lone_samples = by_step(got['/lone'][topic], values)
        crane = by_step(got['/aisle2'][topic], values)
        common_steps = sorted(set(lone_samples) & set(crane))
        assert common_steps[-1] == round(END * RATE) and len(common_steps) >= END * RATE - 1
        assert np.all(np.diff(common_steps) == 1), 'every sample of the grid arrived'
        assert all(lone_samples[k] == crane[k] for k in common_steps), f'{topic} identical'
    other = by_step(got['/aisle1']['pots'], lambda m: m.vector.x)
    crane = by_step(got['/aisle2']['pots'], lambda m: m.vector.x)
    assert any(other[k] != crane[k] for k in set(other) & set(crane)), 'aisle1 ran its own'

    def applied(ns):
        return [(round(seconds(m.header.stamp) * 1000), m.vector.x, m.vector.y, m.vector.z)
                for m in got[ns]['applied'] if seconds(m.header.stamp) > 0.0]
    assert applied('/lone') == applied('/aisle2') and applied('/aisle2')
    assert any(abs(v[1]) == 24.0 for v in applied('/aisle2')), 'clamped to the limit'
    stamps = [seconds(c.clock) for c in clocks]
    assert stamps == sorted(stamps) and stamps[-1] == END, 'one /clock: the time all reached'


FLOOD_SECONDS = 6.0
MAX_LAG = 2.0
"""s: a slip (backlog beyond it) means the stepping stalled that long.  With the stepping on an
executor timer a flood stalls it for seconds (this test then fails); a process the machine
freezes for a moment (seen here: up to 1.3 s on a loaded machine) must not fail it."""

FLOOD = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    from transelevator_ros.nodes.qos import command_qos
    rclpy.init()
    node = rclpy.create_node('flood')
    publishers = [node.create_publisher(Float64, f'/aisle1/{a}/voltage_cmd', command_qos())
                  for a in 'xzy']
    while any(p.get_subscription_count() == 0 for p in publishers):
        time.sleep(0.01)
    values = [serialize_message(Float64(data=v)) for v in
              (float('nan'), 1e308, -3.0, 5e-324, 4.0, float('-inf'))]
    print('flooding', flush=True)
    start, sent = time.monotonic(), 0
    while time.monotonic() - start < float(sys.argv[1]):
        for publisher in publishers:
            publisher.publish(values[sent % len(values)])
        sent += 1
    print(sent * 3, flush=True)
    rclpy.shutdown()
""")


def test_a_command_flood_on_one_crane_leaves_the_others_publishing_every_sample():
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from transelevator_ros.nodes.qos import lossless_qos

    fleet = node_process('fleet_node', '-p', 'cranes:=3', '-p', 'publish_rate:=50.0',
                         '-p', 'command_timeout:=0.0', '-p', 'diagnostics_rate:=4.0',
                         '-p', f'max_lag:={MAX_LAG}')
    flood = None
    try:
        with ros_context() as context:
            node = Node('flood_probe', context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            joints = {k: [] for k in (1, 2, 3)}
            for k in joints:
                node.create_subscription(JointState, f'/aisle{k}/joint_states',
                                         joints[k].append, lossless_qos())
            applied = []
            node.create_subscription(Vector3Stamped, '/aisle1/applied_voltages', applied.append,
                                     lossless_qos())
            diagnostics = []
            node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 100)
            assert spin_until(executor, lambda: all(joints.values()), TIMEOUT)
            flood = subprocess.Popen([sys.executable, '-c', FLOOD, str(FLOOD_SECONDS)], env=dict(
                os.environ, PYTHONPATH=os.pathsep.join(sys.path)), stdout=subprocess.PIPE,
                text=True)
            assert spin_until(executor, lambda: flood.poll() is not None, TIMEOUT)
            sent = int(flood.stdout.read().split()[-1])
            flood_stamps = [seconds(m.header.stamp) for m in applied if m.vector.x != 0.0]
            begin, end = min(flood_stamps), max(flood_stamps)
            spin_until(executor, lambda: all(seconds(j[-1].header.stamp) > end + 1.0
                                             for j in joints.values()), TIMEOUT)
            count = len(diagnostics)
            assert spin_until(executor, lambda: len(diagnostics) > count + 6, TIMEOUT)
            executor.shutdown()
            node.destroy_node()
    finally:
        if flood is not None and flood.poll() is None:
            flood.kill()
        status, _, err = stop_process(fleet)
    assert status == 0, err
    assert sent > 10_000 and end - begin > 1.0, f'{sent} commands over {end - begin:.2f} s'
    for k, messages in joints.items():
        steps = sorted({round(seconds(m.header.stamp) * 50.0) for m in messages})
        inside = [s for s in steps if begin * 50.0 - 1 <= s <= end * 50.0 + 1]
        assert np.all(np.diff(inside) == 1) and len(inside) >= (end - begin) * 50.0, \
            f'aisle{k} published every sample through the flood'
    latest = {}
    for message in diagnostics:
        for status in message.status:
            latest[status.name] = {kv.key: kv.value for kv in status.values}
    for k in (1, 2, 3):
        values = latest[f'/aisle{k}/transelevator_sim: simulation']
        assert values['slips (backlog dropped)'] == '0', f'aisle{k} never fell behind'
    received = int(latest['/aisle1/transelevator_sim: axis x']['commands received'])
    assert received > 50, 'the flood reached aisle1 (the newest commands of each burst)'
    assert int(latest['/aisle2/transelevator_sim: axis x']['commands received']) == 0
    assert 'Traceback' not in err


def test_fleet_node_says_how_to_use_it_and_refuses_what_cannot_work(tmp_path):
    usage = subprocess.run([sys.executable, '-m', 'transelevator_ros.nodes.fleet_node',
                            '--help'], capture_output=True, text=True, timeout=TIMEOUT)
    assert usage.returncode == 0 and 'cranes = 4' in usage.stdout
    assert 'namespace_prefix' in usage.stdout and 'x.mass' in usage.stdout
    path = tmp_path / 'aisles.yaml'
    path.write_text('/aisle2/transelevator_sim:\n  ros__parameters:\n    physics_rate: 500.0\n',
                    encoding='utf-8')
    for ros_args, message in ((('--params-file', str(path)), 'physics_rate must be the same'),
                              (('-r', '__ns:=/x'), 'use -p namespace_prefix')):
        process = node_process('fleet_node', '-p', 'cranes:=2', *ros_args)
        try:
            out, err = process.communicate(timeout=TIMEOUT)
        finally:
            if process.poll() is None:
                process.kill()
        status = process.returncode
        lines = [line for line in (out + err).splitlines() if line.strip()]
        assert status == 1 and len(lines) == 1, lines
        assert 'cannot start' in lines[0] and message in lines[0]
