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
sim_node under attack from other processes: a 10 kHz barrage of bad commands, bad parameters.

The simulator runs as a subprocess; the barrage is a second subprocess; this process
measures over DDS (rate, values, diagnostics) and reads the simulator's memory with psutil.
"""

import math
import os
import subprocess
import sys
import threading
import time

import numpy as np
import psutil
import pytest
from rclpy.parameter import Parameter
from ros_helpers import make_executor, node_process, ros_context, SimProbe, spin_for
from ros_helpers import spin_until, stop_process

from transelevator_ros.core.params import TranselevatorParams

TIMEOUT = 60.0
BARRAGE_SECONDS = 4.0
BARRAGE_RATE = 10000.0
RSS_GROWTH_BOUND = 10 * 2 ** 20
"""Bound on the simulator's resident memory growth over the barrage (bytes): 10 MiB."""

BAD_VALUES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324, 2.2e-308,
              -2.2e-308, 3.0)

BARRAGE = """
import sys, time
import rclpy
from std_msgs.msg import Float64
from transelevator_ros.nodes.qos import command_qos
duration, rate = float(sys.argv[1]), float(sys.argv[2])
values = [float(v) for v in sys.argv[3:]]
rclpy.init()
node = rclpy.create_node('barrage')
pubs = [node.create_publisher(Float64, f'{a}/voltage_cmd', command_qos()) for a in 'xzy']
deadline = time.monotonic() + 30.0
while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < deadline:
    time.sleep(0.01)
messages = [Float64(data=v) for v in values]
print('sending', flush=True)
start = time.monotonic()
sent = 0
while True:
    now = time.monotonic()
    if now - start >= duration:
        break
    due = int((now - start) * rate)
    while sent < due:
        message = messages[sent % len(messages)]
        for pub in pubs:
            pub.publish(message)
        sent += 1
print(sent, flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


@pytest.fixture
def sim():
    """sim_node as a subprocess at 100 Hz, real time, watchdog 0.5 s."""
    process = node_process('sim_node', '-p', 'publish_rate:=100.0', '-p',
                           'diagnostics_rate:=2.0')
    yield process
    status, _, err = stop_process(process)
    assert status == 0, err


def in_range(probe, params):
    """Check every recorded output is finite and inside its physical range."""
    travel = np.array([axis.travel for axis in params.axes])
    vomax = np.array([axis.pot_max_voltage for axis in params.axes])
    for k in range(3):
        values = np.array([v for _, v in probe.pot[k]])
        assert np.all(np.isfinite(values))
        assert np.all((values >= 0.0) & (values <= vomax[k]))
    positions = np.array([list(m.position) for _, m in probe.joints])
    assert np.all(np.isfinite(positions))
    assert np.all((positions >= 0.0) & (positions <= travel))
    for _, message in probe.joints:
        assert np.all(np.isfinite(message.velocity)) and np.all(np.isfinite(message.effort))


def test_a_10_khz_barrage_of_bad_commands_does_not_hurt_the_node(sim):
    with ros_context() as context:
        executor = make_executor(context)
        probe = SimProbe(context, depth=1000)
        executor.add_node(probe.node)
        assert probe.wait_connected(executor, TIMEOUT)
        spin_for(executor, 1.0)
        memory = psutil.Process(sim.pid)
        rss_before = memory.memory_info().rss
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        barrage = subprocess.Popen(
            [sys.executable, '-c', BARRAGE, str(BARRAGE_SECONDS), str(BARRAGE_RATE),
             *[repr(v) for v in BAD_VALUES]],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # measure while the barrage runs (it starts once it sees the subscribers)
        lines = []
        reader = threading.Thread(target=lambda: lines.extend(barrage.stdout), daemon=True)
        reader.start()
        assert spin_until(executor, lambda: lines or barrage.poll() is not None, TIMEOUT)
        assert lines and lines[0].strip() == 'sending', barrage.stderr.read()
        spin_for(executor, 0.2)
        probe.clear()
        window_start = time.monotonic()
        spin_until(executor, lambda: barrage.poll() is not None, BARRAGE_SECONDS + TIMEOUT)
        window = time.monotonic() - window_start
        reader.join(timeout=TIMEOUT)
        assert barrage.wait(timeout=TIMEOUT) == 0, barrage.stderr.read()
        sent = int(lines[-1])
        rss_after = memory.memory_info().rss
        assert sim.poll() is None, 'the simulator is alive'
        arrivals = [t for t, _ in probe.joints]
        assert len(arrivals) > 10, 'published during the barrage'
        gaps = np.diff(arrivals)
        span = arrivals[-1] - arrivals[0]
        rate = (len(arrivals) - 1) / span
        assert window > 1.0 and span > 0.8 * window, 'published all through the barrage'
        # arrival gaps include this probe's own scheduling on a loaded 2-core machine (seen:
        # 0.27 s once beside a soak); the failure this guards against is the EventsExecutor's
        # multi-second stall under the same barrage (3.7 s measured)
        assert gaps.max() < 1.0, f'no stall: longest gap {gaps.max():.3f} s'
        assert rate == pytest.approx(100.0, rel=0.05), f'publish rate {rate} Hz'
        in_range(probe, TranselevatorParams())
        spin_for(executor, 1.5)
        values, _ = probe.latest_diagnostics('axis y')
        received = int(values['commands received'])
        ignored = int(values['commands ignored (non-finite)'])
        clamped = int(values['commands clamped'])
        assert sent > 0.5 * BARRAGE_SECONDS * BARRAGE_RATE, f'{sent} sent'
        # how many the node takes depends on the machine's load (994 seen beside a soak); it
        # must take many of every kind while keeping its rate
        assert received > 200 and ignored > 50 and clamped > 50
        overall, _ = probe.latest_diagnostics('simulation')
        assert int(overall['queued commands']) <= 20
        assert rss_after - rss_before < RSS_GROWTH_BOUND, (rss_before, rss_after)
        print(f'barrage: {sent} x 3 commands sent, {received} taken on y ({ignored} '
              f'non-finite, {clamped} clamped), rate {rate:.2f} Hz over {window:.2f} s, '
              f'longest gap {gaps.max() * 1e3:.1f} ms, RSS '
              f'{rss_before / 2 ** 20:.1f} -> {rss_after / 2 ** 20:.1f} MiB')
        assert probe.reset(executor).success, 'still serving its services'
        probe.destroy()
        executor.shutdown()


ATTACKS = [
    ([Parameter('x.mass', value='heavy')], 'Wrong parameter type'),
    ([Parameter('x.mass', value=True)], 'Wrong parameter type'),
    ([Parameter('x.mass', value=3)], 'Wrong parameter type'),
    ([Parameter('x.mass', value=[1.0, 2.0])], 'Wrong parameter type'),
    ([Parameter('x.mass', value=math.nan)], 'out of range'),
    ([Parameter('z.inductance', value=math.inf)], 'out of range'),
    ([Parameter('gravity', value=-math.inf)], 'out of range'),
    ([Parameter('y.travel', value=1e9)], 'out of range'),
    ([Parameter('x.travel', value=0.0)], 'out of range'),
    ([Parameter('real_time_factor', value=math.nan)], 'out of range'),
    ([Parameter('voltage_limit', value=[math.nan, 1.0, 1.0])], 'voltage_limit'),
    ([Parameter('voltage_limit', value=[1.0, 1.0, -1.0])], 'voltage_limit'),
    ([Parameter('initial_position', value=[math.nan, 0.0, 0.0])], 'outside its travel'),
    ([Parameter('initial_position', value=[0.0, 0.0])], 'initial_position'),
    ([Parameter('initial_position', value=[0.0, 0.5, 0.0])], 'outside its travel'),
    ([Parameter('publish_rate', value=2000.0)], 'exceeds physics_rate'),
    ([Parameter('physics_rate', value=2000.0)], 'read-only'),
    ([Parameter('seed', value=7)], 'read-only'),
    ([Parameter('adc_bits', value=64)], 'out of range'),
    ([Parameter('joint_names', value=['a', '', 'c'])], 'joint_names'),
    ([Parameter('output_map', value='')], 'output_map'),
]


def test_parameter_attacks_are_rejected_with_a_reason_and_change_nothing(sim):
    names = ['x.mass', 'z.inductance', 'gravity', 'y.travel', 'x.travel', 'real_time_factor',
             'voltage_limit', 'initial_position', 'publish_rate', 'physics_rate', 'seed',
             'adc_bits', 'joint_names', 'output_map']
    with ros_context() as context:
        executor = make_executor(context)
        probe = SimProbe(context, depth=1000)
        executor.add_node(probe.node)
        assert probe.wait_connected(executor, TIMEOUT)
        before = probe.get_parameters(executor, names)
        for parameters, reason in ATTACKS:
            result = probe.set_parameters(executor, parameters)
            assert result is not None, parameters
            assert not result.results[0].successful, parameters
            assert reason in result.results[0].reason, (parameters, result.results[0].reason)
        # a partial set: several good values and one bad one, atomically: nothing applied
        result = probe.set_parameters(executor, [
            Parameter('x.mass', value=4.0), Parameter('gravity', value=1.62),
            Parameter('publish_rate', value=50.0), Parameter('z.travel', value=math.nan)],
            atomically=True)
        assert not result.result.successful and result.result.reason
        assert probe.get_parameters(executor, names) == before, 'the node is unchanged'
        probe.clear()
        spin_for(executor, 2.0)
        arrivals = [t for t, _ in probe.joints]
        rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
        assert rate == pytest.approx(100.0, rel=0.05), 'still publishing at 100 Hz'
        in_range(probe, TranselevatorParams())
        probe.destroy()
        executor.shutdown()
