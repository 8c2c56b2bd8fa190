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

"""The rules that keep the simulator honest under a lying peer, on the pure core (no rclpy)."""

import pytest

from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.pacing import CommandWait
from transelevator_ros.core.simulation import Simulation, SimulationError

RATE = 1000.0


@pytest.fixture
def sim():
    core = Simulation(TranselevatorModel(), RATE)
    core.set_lookahead(3600.0)
    return core


def test_a_stamp_within_the_look_ahead_is_queued_and_one_beyond_is_refused_and_counted(sim):
    schedule = [sim.command((1.0, None, None), step, immediate=False)
                for step in range(1, 10_001)]  # a whole schedule ahead (SCHEDULE_DEPTH)
    assert not any(o.refused for o in schedule)
    assert sim.pending_count() == 10_000
    last = sim.command((2.0, None, None), round(3600.0 * RATE), immediate=False)
    assert not last.refused
    wall_clock = sim.command((3.0, None, None), round(1.8e9 * RATE), immediate=False)
    assert wall_clock.refused and wall_clock.beyond
    assert sim.beyond_lookahead == 1
    assert sim.pending_count() == 10_001, 'nothing queued for the refused stamp'


def test_the_look_ahead_is_counted_from_the_current_step(sim):
    sim.advance_to(round(10.0 * RATE))
    assert not sim.command((1.0, 0.0, 0.0), round(3610.0 * RATE), immediate=False).refused
    assert sim.command((1.0, 0.0, 0.0), round(3610.0 * RATE) + 1, immediate=False).beyond


def test_no_look_ahead_bounds_nothing_and_a_negative_one_is_refused():
    core = Simulation(TranselevatorModel(), RATE)
    assert not core.command((1.0, 0.0, 0.0), round(1.8e9 * RATE), immediate=False).refused
    with pytest.raises(SimulationError, match='max_lookahead'):
        core.set_lookahead(-1.0)
    with pytest.raises(SimulationError, match='max_lookahead'):
        core.set_lookahead(float('nan'))


def test_a_wait_at_the_horizon_becomes_a_stall_after_the_limit_and_is_reported_once():
    wait = CommandWait(5.0)
    assert not wait.stalled(100.0) and wait.waited(100.0) == 0.0
    wait.waiting(step=42, wall=100.0)
    wait.waiting(step=43, wall=103.0)  # still the same wait: its start stays
    assert wait.since_step == 42
    assert not wait.stalled(104.9) and not wait.report_due(104.9)
    assert wait.stalled(105.0) and wait.waited(106.0) == pytest.approx(6.0)
    assert wait.report_due(105.0)
    assert not wait.report_due(200.0), 'logged once per wait'
    wait.moved()
    assert not wait.stalled(300.0)
    wait.waiting(step=50, wall=300.0)
    assert wait.report_due(306.0), 'a new wait is reported again'
