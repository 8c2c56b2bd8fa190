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

The simulator runs paced, as a product does; the barrage is a second process.  What is
checked holds on any load: the crane keeps publishing (simulated time advances through the
barrage, no gap of more than a few periods in the stamps), every output is finite and in
range, the commands got through or were refused as they should, memory stays bounded, and
the services still answer.  Rates are benchmark figures (bench/bench_sim_node.py).
"""

import math
import subprocess
import sys
import threading

import numpy as np
import psutil
from rclpy.parameter import Parameter

from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.testing import between

BARRAGE_SECONDS = 4.0
BARRAGE_RATE = 10000.0
RSS_GROWTH_BOUND = 10 * 2 ** 20
"""Bound on the simulator's resident memory growth over the barrage (bytes): 10 MiB."""
MAX_GAP_PERIODS = 50
"""Longest gap between consecutive samples received, in publish periods (the sim's output
history is 100 periods: a longer gap would mean lost samples, not a slow reader)."""
PAPER = TranselevatorParams()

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
deadline = time.monotonic() + 60.0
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

PACED = {'publish_rate': 100.0}


def assert_in_range(sim, since=None):
    """Every output recorded (since ``since`` s) is finite and inside its physical range."""
    travel = np.array([axis.travel for axis in PAPER.axes])
    vomax = np.array([axis.pot_max_voltage for axis in PAPER.axes])
    pots = np.array([p.values for p in between(sim.pots, since=since)])
    states = between(sim.states, since=since)
    positions = np.array([s.position for s in states])
    assert np.all(np.isfinite(pots)) and np.all((pots >= 0.0) & (pots <= vomax))
    assert np.all(np.isfinite(positions)) and np.all((positions >= 0.0) & (positions <= travel))
    assert np.all(np.isfinite([s.velocity + s.effort for s in states]))
    applied = np.array([r.values for r in sim.applied])
    assert np.all(np.isfinite(applied)) and np.all(np.abs(applied) <= 24.0)


def assert_keeps_publishing(samples, period_ns=10_000_000):
    """Stamps increase, on the grid, with no gap longer than MAX_GAP_PERIODS periods."""
    gaps = np.diff([s.stamp for s in samples])
    assert np.all(gaps > 0) and np.all(gaps % period_ns == 0)
    assert gaps.max() <= MAX_GAP_PERIODS * period_ns, f'a gap of {gaps.max() / 1e9} s'


def test_a_10_khz_barrage_of_bad_commands_does_not_hurt_the_node(transelevator_sim_factory):
    sim = transelevator_sim_factory(PACED)
    memory = psutil.Process(sim.process.pid)
    rss_before = memory.memory_info().rss
    barrage = subprocess.Popen(
        [sys.executable, '-c', BARRAGE, str(BARRAGE_SECONDS), str(BARRAGE_RATE),
         *[repr(v) for v in BAD_VALUES]], env=sim.environment, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(barrage.stdout), daemon=True)
    reader.start()
    try:
        sim.spin_until(lambda: lines or barrage.poll() is not None, message='barrage start')
        assert lines and lines[0].strip() == 'sending', barrage.stderr.read()
        began = sim.time
        sim.spin_until(lambda: barrage.poll() is not None, message='barrage end')
        ended = sim.time
    finally:
        if barrage.poll() is None:
            barrage.kill()
        barrage.wait()
    reader.join(timeout=30.0)
    assert barrage.returncode == 0, barrage.stderr.read()
    sent = int(lines[-1])
    rss_after = memory.memory_info().rss
    during = between(sim.states, since=began, until=ended)
    assert len(during) >= 10 and ended > began, 'simulated time went on through the barrage'
    assert_keeps_publishing(between(sim.states, since=began))
    assert_in_range(sim)
    sim.wait_until(ended + 0.5)
    values, _ = sim.next_diagnostic_status('axis y')
    received = int(values['commands received'])
    ignored = int(values['commands ignored (non-finite)'])
    clamped = int(values['commands clamped'])
    assert sent >= 1000, f'only {sent} sent: the barrage did not run'
    assert received >= 50 and ignored >= 5 and clamped >= 5, values
    assert int(sim.diagnostic_status('simulation')[0]['queued commands']) <= 20
    assert rss_after - rss_before < RSS_GROWTH_BOUND, (rss_before, rss_after)
    print(f'barrage: {sent} x 3 commands sent, {received} taken on y ({ignored} non-finite, '
          f'{clamped} clamped), {len(during)} samples over {ended - began:.2f} s simulated, '
          f'RSS {rss_before / 2 ** 20:.1f} -> {rss_after / 2 ** 20:.1f} MiB')
    assert sim.reset() is not None, 'still serving its services'


ATTACKS = [
    ([Parameter('x.mass', value='heavy')], 'Wrong parameter type'),
    ([Parameter('x.mass', value=True)], 'Wrong parameter type'),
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
NAMES = ['x.mass', 'z.inductance', 'gravity', 'y.travel', 'x.travel', 'real_time_factor',
         'voltage_limit', 'initial_position', 'publish_rate', 'physics_rate', 'seed',
         'adc_bits', 'joint_names', 'output_map']


def test_parameter_attacks_are_rejected_with_a_reason_and_change_nothing(
        transelevator_sim_factory):
    sim = transelevator_sim_factory(PACED)
    before = sim.get_parameters(*NAMES)
    for parameters, reason in ATTACKS:
        result = sim.set_parameters(parameters)[0]
        assert not result.successful, parameters
        assert reason in result.reason, (parameters, result.reason)
    result = sim.set_parameters_atomically([
        Parameter('x.mass', value=4.0), Parameter('gravity', value=1.62),
        Parameter('publish_rate', value=50.0), Parameter('z.travel', value=math.nan)])
    assert not result.successful and result.reason, 'a partial set: nothing applied'
    assert sim.get_parameters(*NAMES) == before, 'the node is unchanged'
    assert before['x.mass'] == 2.902
    attacked = sim.time
    sim.wait_until(attacked + 1.0)
    assert_keeps_publishing(between(sim.states, since=attacked))
    assert_in_range(sim)
