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
sim_node paced against the wall clock (its default): only facts that hold on any load.

When a command takes effect depends on the load; what happens then does not.  So these tests
read the honest record of the inputs (``applied_voltages``, stamped in simulated time) and
check the samples against the offline simulator of that record, the watchdog's cut-off to the
step, the grid of stamps, the counters; never rates or latencies.
"""

import math

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import offline_reference, suspend_for

from transelevator_ros.testing import between


PAPER_U = (14.0, 10.0, 4.0)
PERIOD_NS = 10_000_000
NO_WATCHDOG = {'command_timeout': 0.0}


def on_grid(samples):
    """Whether consecutive samples are exactly one 10 ms period apart (none lost)."""
    return all(b.stamp - a.stamp == PERIOD_NS for a, b in zip(samples, samples[1:]))


def assert_follows_the_applied_record(sim):
    """
    Every sample received equals the offline simulator run on the applied record.

    The record of a change comes before the samples after it, but on another topic: the
    comparison stops 0.3 s of simulated time before the latest sample received, so that every
    record it needs has arrived.
    """
    end = sim.time
    sim.wait_until(end + 0.3)
    state_at = offline_reference(sim.applied, end)
    for sample in between(sim.states, until=end):
        expected = state_at(sample.t)
        np.testing.assert_allclose(sample.position, expected[0::3], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(sample.velocity, expected[1::3], rtol=1e-9, atol=1e-12)


@pytest.mark.transelevator_sim(NO_WATCHDOG)
def test_a_paced_step_response_is_the_offline_simulator_of_the_applied_record(
        transelevator_sim):
    sim = transelevator_sim
    sim.send(PAPER_U)
    sim.wait_for(lambda: sim.latest_applied == PAPER_U, sim_timeout=5.0)
    switched_on = sim.applied[-1].t
    sim.wait_until(switched_on + 1.0)
    assert on_grid(sim.states) and sim.states[0].stamp % PERIOD_NS == 0
    assert_follows_the_applied_record(sim)
    assert sim.latest_position[2] > 0.1, 'the fork moved'


@pytest.mark.transelevator_sim(NO_WATCHDOG)
def test_pause_freezes_simulated_time_and_resume_continues_on_the_grid(transelevator_sim):
    sim = transelevator_sim
    sim.send_axis('y', 3.0)
    sim.wait_for(lambda: len(sim.states) >= 10, sim_timeout=5.0)
    message = sim.pause(True)
    frozen = float(message.split('at simulated time ')[1].split()[0])
    values, _ = sim.next_diagnostic_status('simulation', count=3, since=frozen)
    assert values['paused'] == 'true' and float(values['simulated time [s]']) == frozen
    assert sim.time <= frozen + 1e-9, 'nothing published after the pause'
    assert 'already paused' in sim.pause(True)
    assert 'resumed' in sim.pause(False)
    sim.wait_until(frozen + 0.3)
    assert on_grid(sim.states), 'simulated time continues where it stopped, on its grid'
    assert_follows_the_applied_record(sim)


@pytest.mark.transelevator_sim({'command_timeout': 0.2})
def test_the_watchdog_cuts_an_axis_exactly_command_timeout_after_its_last_command(
        transelevator_sim):
    sim = transelevator_sim
    sim.send_axis('y', 4.0)
    sim.wait_for(lambda: sim.latest_applied[2] == 4.0, sim_timeout=5.0)
    switched_on = sim.applied[-1]
    sim.wait_for(lambda: sim.latest_applied[2] == 0.0, sim_timeout=5.0)
    cut = sim.applied[-1]
    assert cut.stamp - switched_on.stamp == 200_000_000, 'cut 0.2 s of simulated time later'
    sim.wait_until(cut.t + 0.5)
    assert_follows_the_applied_record(sim)
    assert sim.latest_state.velocity[2] < 0.2 * max(s.velocity[2] for s in sim.states)
    values, _ = sim.next_diagnostic_status('axis y')
    assert values['timed out'] == 'true' and float(values['input voltage [V]']) == 0.0
    assert sim.diagnostic_status('axis x')[0]['timed out'] == 'false'


@pytest.mark.transelevator_sim({'command_timeout': 0.0, 'voltage_limit': [24.0, 24.0, 5.0]})
def test_non_finite_commands_are_ignored_and_huge_ones_clamped(transelevator_sim):
    sim = transelevator_sim

    def applied_after(*values, expect):
        for value in values:
            sim.send_axis('y', value)
        sim.wait_for(lambda: sim.latest_applied[2] == expect, sim_timeout=5.0)
        # a status from the simulated time the record says the command applied on: one
        # stamped at the latest sample may predate it (the record can arrive first)
        return sim.next_diagnostic_status('axis y', since=sim.applied[-1].t)[0]

    assert float(applied_after(3.0, expect=3.0)['input voltage [V]']) == 3.0
    values = applied_after(math.nan, math.inf, -math.inf, 1e308, expect=5.0)
    assert values['commands ignored (non-finite)'] == '3' and values['clamped'] == 'true'
    assert applied_after(-1e308, expect=-5.0)['commands clamped'] == '2'
    values = applied_after(4.0, expect=4.0)
    assert values['clamped'] == 'false' and values['commands received'] == '7'
    # the combined command: non-finite ignored per axis, clamped per axis, wrong length ignored
    sim.send([math.nan, 1e308, 2.0])
    sim.wait_for(lambda: sim.latest_applied == (0.0, 24.0, 2.0), sim_timeout=5.0)
    sim.send([1.0, 2.0])
    sim.send([0.5, 0.5, 0.5])
    sim.wait_for(lambda: sim.latest_applied == (0.5, 0.5, 0.5), sim_timeout=5.0)
    assert [r.values[2] for r in sim.applied] == [0.0, 3.0, 5.0, -5.0, 4.0, 2.0, 0.5][
        -len(sim.applied):], 'nothing else was applied'
    assert all(np.all(np.isfinite(s.position)) for s in sim.states)


@pytest.mark.transelevator_sim(NO_WATCHDOG)
def test_a_command_flood_keeps_the_queue_short_and_the_newest_command_wins(transelevator_sim):
    sim = transelevator_sim
    for burst in range(40):
        for value in range(100):
            sim.send_axis(burst % 3, float(value % 7) - 3.0)
        sim.executor.spin_once(timeout_sec=0.0)
    sim.wait_for(lambda: sim.latest_applied == (-2.0, -2.0, -2.0), sim_timeout=10.0)
    values, _ = sim.next_diagnostic_status('simulation')
    assert int(values['queued commands']) <= 20
    received = sum(int(sim.diagnostic_status(f'axis {a}')[0]['commands received'])
                   for a in 'xzy')
    assert 30 <= received <= 4000
    assert_follows_the_applied_record(sim)


@pytest.mark.transelevator_sim({'command_timeout': 0.0, 'max_lag': 5.0})
def test_a_late_sim_catches_up_without_losing_a_sample(transelevator_sim):
    sim = transelevator_sim
    sim.send_axis('y', 2.0)
    sim.wait_for(lambda: len(sim.states) >= 10, sim_timeout=5.0)
    before = sim.time
    suspend_for(sim, 0.3)
    sim.wait_until(before + 1.0)
    assert on_grid(sim.states), 'the backlog is published, sample by sample'
    values, _ = sim.next_diagnostic_status('simulation')
    assert int(values['late ticks (caught up)']) >= 1
    assert values['slips (backlog dropped)'] == '0'
    assert_follows_the_applied_record(sim)


@pytest.mark.transelevator_sim({'command_timeout': 0.0, 'max_lag': 0.05})
def test_a_backlog_beyond_max_lag_slips_and_says_so(transelevator_sim):
    sim = transelevator_sim
    sim.wait_for(lambda: len(sim.states) >= 10, sim_timeout=5.0)
    before = sim.time
    suspend_for(sim, 0.5)
    sim.wait_until(before + 0.5)

    def slipped():
        values, _ = sim.diagnostic_status('simulation')
        return values is not None and int(values['slips (backlog dropped)']) >= 1
    sim.spin_until(slipped, message='no slip reported')
    values, level = sim.next_diagnostic_status('simulation')
    assert float(values['simulated time dropped [s]']) > 0.3 and level == 1
    assert on_grid(sim.states), 'a slip drops wall time, not samples: stamps stay contiguous'


FAST = {'command_timeout': 0.0, 'real_time_factor': 0.0, 'publish_rate': 10.0,
        'publish_axis_topics': False}
"""As fast as the machine can: a client takes what it can of the flood (lockstep for all)."""


@pytest.mark.transelevator_sim(FAST)
def test_fast_mode_publishes_clock_on_the_grid_and_use_sim_time_nodes_follow_it(
        transelevator_sim):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from transelevator_ros.testing.recording import stamp_ns
    sim = transelevator_sim
    clock = []
    sim.node.create_subscription(Clock, '/clock', lambda m: clock.append(stamp_ns(m.clock)),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    follower = Node('follower', context=sim.context,
                    parameter_overrides=[Parameter('use_sim_time', value=True)])
    sim.add_node(follower)
    sim.wait_matched()
    sim.spin_until(lambda: len(clock) >= 5, message='5 /clock messages')
    message = sim.pause(True)
    frozen = round(float(message.split('at simulated time ')[1].split()[0]) * 1e9)
    assert frozen % 100_000_000 == 0, 'fast mode pauses on a sample'
    sim.spin_until(lambda: follower.get_clock().now().nanoseconds >= clock[0],
                   message='a use_sim_time node follows /clock')
    now = follower.get_clock().now().nanoseconds
    assert now <= frozen and now % 100_000_000 == 0, 'its time is a sample time'
    assert all(b > a for a, b in zip(clock, clock[1:])) and clock[-1] <= frozen
    assert all(t % 100_000_000 == 0 for t in clock), '/clock is on the sample grid'
    joints = [s.stamp for s in sim.states]
    assert all(b > a for a, b in zip(joints, joints[1:]))
    assert all(t % 100_000_000 == 0 for t in joints) and joints[-1] <= frozen
