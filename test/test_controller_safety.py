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

"""The controller fails safe (in process): goal limits, tolerances, aborts, late loops, stalls."""

import math
import tracemalloc

import numpy as np
import pytest

from transelevator_ros.core.closed_loop import ClosedLoop, LoopConfig
from transelevator_ros.core.control_design import delay_margin, servo_gain
from transelevator_ros.core.controller import GoalError, Point
from transelevator_ros.core.cycle import stops_met
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.servo import ServoSettings
from transelevator_ros.core.simulation import Simulation
from transelevator_ros.core.trajectory import axis_constants

GOAL = (0.30, 0.20, 0.02)
"""The goal of issue 30 (x z y, m), from home."""

NAMES = ['x_travel', 'z_lift', 'y_fork']

OFF_STOPS = (0.05, 0.05, 0.05)
"""A start off every stop (timed goals may not leave a stop)."""


def loop_at(rate=1000.0, settings=None, start=(0.0, 0.0, 0.0), **config):
    """Return a loop at ``rate`` with 5 mV of sensor noise, run 0.2 s (the observer settled)."""
    loop = ClosedLoop(config=LoopConfig(publish_rate=rate, sensor_noise_std=0.005, seed=3,
                                        **config), settings=settings, initial_position=start)
    loop.run_for(0.2)
    return loop


def unsent_stops(loop, since=0.0):
    """Return the stops met since ``since`` (s): the goals here name no stop."""
    return stops_met(loop.record(since).state, loop.plant_model.upper_bounds)


def speed(loop, seconds=0.05):
    """Largest true |v| of any axis over the last ``seconds`` (m/s)."""
    record = loop.record(loop.time - seconds)
    return float(np.max(np.abs(record.state[:, 1::3])))


# --- any goal is judged cheaply ---------------------------------------------------------------
@pytest.mark.parametrize('seconds', [2.0 ** 31 - 1, 20_000.0], ids=['2^31-1 s', '20,000 s'])
def test_a_timed_goal_beyond_the_longest_duration_is_refused_with_the_limit(seconds):
    loop = loop_at(start=OFF_STOPS)
    with pytest.raises(GoalError, match=r'at most 3600 s are taken'):
        loop.submit(NAMES, [Point(1.0, [0.1, 0.1, 0.1]), Point(seconds, list(GOAL))])
    assert loop.controller.goal == 0 and loop.controller.state == 'idle'


def test_a_long_timed_goal_costs_memory_per_point_not_per_second():
    loop = loop_at(start=OFF_STOPS)
    tracemalloc.start()
    loop.submit(NAMES, [Point(10.0, [0.1, 0.1, 0.1]), Point(3000.0, list(GOAL))])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # sampled ahead, 3000 s at 1 kHz would be 3e6 samples x 4 doubles per axis, 288 MB
    assert peak < 2_000_000, f'planning took {peak / 1e6:.1f} MB'
    reference = loop.controller.servos[0].plan[0]
    assert reference.end == pytest.approx(loop.controller.goal_start + 3000.0)
    loop.run_for(1.0)
    assert loop.controller.state == 'moving', loop.controller.message


def test_more_points_than_the_limit_are_refused_before_any_is_planned():
    loop = loop_at(start=OFF_STOPS)
    points = [Point(0.001 * (k + 1), [0.1, 0.1, 0.1]) for k in range(10_001)]
    with pytest.raises(GoalError, match=r'10001 points: at most 10000 are taken'):
        loop.submit(NAMES, points)


@pytest.mark.parametrize('point, reason', [
    (Point(1.0, [math.nan, 0.1, 0.1]), 'not a finite position'),
    (Point(1.0, [0.1, 0.1, 0.1], [math.nan, 0.0, 0.0]), 'a velocity that is not finite'),
    (Point(math.nan, [0.1, 0.1, 0.1]), 'has time nan'),
    (Point(math.inf, [0.1, 0.1, 0.1]), 'has time inf'),
], ids=['NaN position', 'NaN velocity', 'NaN time', 'infinite time'])
def test_a_non_finite_timed_point_is_refused_with_the_reason(point, reason):
    loop = loop_at(start=OFF_STOPS)
    with pytest.raises(GoalError, match=reason):
        loop.submit(NAMES, [Point(0.5, [0.05, 0.05, 0.05]), point])


# --- delay margins --------------------------------------------------------------------------
@pytest.mark.parametrize('rate, margins', [
    (1000.0, (34.4, 4.55, 8.27)), (250.0, (33.1, 5.20, 7.34))], ids=['1 kHz', '250 Hz'])
def test_the_delay_margins_of_the_shipped_gains_are_those_documented(rate, margins):
    model = TranselevatorModel()
    for axis, expected in enumerate(margins):
        gain, _ = servo_gain(model, axis, 1.0 / rate)
        assert delay_margin(model, axis, 1.0 / rate, gain) * 1e3 == pytest.approx(
            expected, abs=0.05)


def test_a_delay_beyond_the_margin_drives_the_unguarded_lift_into_a_stop():
    # the margin is real: with late commands not aborted, 12 ms at 1 kHz meets a stop
    settings = ServoSettings(late_samples=10 ** 9, path_tolerance=(0.0, 0.0, 0.0))
    loop = loop_at(settings=settings, delay_steps=12)
    loop.go(GOAL)
    loop.run_for(3.0)
    assert unsent_stops(loop, 0.2), 'the lift did not oscillate into its stops'


# --- tolerances -------------------------------------------------------------------------------
def test_a_path_error_beyond_the_tolerance_aborts_and_stops_the_crane():
    loop = loop_at(settings=ServoSettings(path_tolerance=(1e-5, 0.08, 0.03)))
    loop.go(GOAL)
    loop.run_for(1.0)
    c = loop.controller
    assert c.state == 'aborted' and c.abort.axis == 'x_travel', c.message
    assert abs(c.abort.error) > 1e-5 and c.abort.limit == 1e-5
    assert 'path error' in c.abort.reason and 'path_tolerance 0.01 mm' in c.abort.reason
    assert c.status().level == 'error'
    loop.run_for(2.0)
    assert speed(loop) < 1e-4, 'the crane did not come to rest'
    assert not unsent_stops(loop, 0.2)


def test_an_axis_outside_the_goal_tolerance_at_the_goal_time_aborts_with_its_error():
    settings = ServoSettings(settle_position=1e-8, goal_tolerance=(1e-8, 5e-4, 5e-4),
                             goal_time=0.5)
    loop = loop_at(settings=settings)
    end = loop.go(GOAL)
    assert loop.run_until_arrived(20.0) is None
    c = loop.controller
    assert c.state == 'aborted' and c.abort.axis == 'x_travel', c.message
    assert c.abort.time == pytest.approx(end + 0.5, abs=2e-3)
    assert 'goal_tolerance 0.00 mm' in c.abort.reason and abs(c.abort.error) > 1e-8


def test_a_goal_within_its_tolerance_at_the_goal_time_is_reached_though_not_settled():
    settings = ServoSettings(settle_position=1e-8, goal_time=0.5)
    loop = loop_at(settings=settings)
    end = loop.go(GOAL)
    arrival = loop.run_until_arrived(20.0)
    assert arrival == pytest.approx(end + 0.5, abs=2e-3), loop.controller.message
    assert 'reached within goal_tolerance' in loop.controller.message


def test_arrival_is_not_latched_an_axis_pushed_off_its_goal_is_reported():
    loop = loop_at()
    loop.go(GOAL)
    assert loop.run_until_arrived(20.0) is not None
    loop.set_payload(plant=1.0)  # an untold kilogram: the lift sags, its integral lifts it
    states = []
    for _ in range(1000):
        loop.sample()
        states.append(loop.controller.status())
    left = [s for s in states if s.state == 'left the goal']
    assert left, 'the sag was not reported'
    assert left[0].level == 'warn' and 'z_lift -' in left[0].message
    assert 'goal_tolerance 0.50 mm' in left[0].message and left[0].arrival is not None
    first = states.index(left[0])
    assert any(s.state == 'arrived' for s in states[first:]), 'back within it: arrived again'


# --- late, lost and stalled commands ------------------------------------------------------------
@pytest.mark.parametrize('rate, steps', [(1000.0, 2), (1000.0, 3), (250.0, 2)],
                         ids=['1 kHz 2 ms', '1 kHz 3 ms', '250 Hz 2 ms'])
def test_a_delay_within_the_limit_completes_the_goal(rate, steps):
    loop = loop_at(rate, delay_steps=steps)
    loop.go(GOAL)
    assert loop.run_until_arrived(20.0) is not None, loop.controller.message
    assert loop.controller.delays.worst == pytest.approx(steps * 1e-3)
    assert not unsent_stops(loop, 0.2)


@pytest.mark.parametrize('rate, steps', [(1000.0, 5), (1000.0, 20), (250.0, 6), (250.0, 40)],
                         ids=['1 kHz 5 ms', '1 kHz 20 ms', '250 Hz 6 ms', '250 Hz 40 ms'])
def test_a_delay_beyond_the_limit_aborts_and_no_axis_meets_a_stop(rate, steps):
    loop = loop_at(rate, delay_steps=steps)
    loop.go(GOAL)
    loop.run_for(5.0)
    c = loop.controller
    assert c.state == 'aborted' and c.abort.reason.startswith('late:'), c.message
    assert c.abort.axis == 'z_lift' and c.abort.error == pytest.approx(steps * 1e-3)
    assert c.abort.limit == pytest.approx(0.75 * c.servos[1].delay_margin)
    assert not unsent_stops(loop, 0.2)
    assert speed(loop) < 1e-3, 'the crane is not at rest'
    held = loop.x[0::3].copy()
    loop.run_for(2.0)
    assert np.all(np.abs(loop.x[0::3] - held) < 1e-4), 'the stopped crane drifts'


def test_after_an_abort_the_next_goal_is_planned_from_where_the_crane_is_and_reached():
    loop = loop_at(delay_steps=5)
    loop.go(GOAL)
    loop.run_for(1.0)
    assert loop.controller.state == 'aborted'
    loop.delay_steps = 1  # the machine is quiet again
    loop.go((0.1, 0.1, 0.1))
    assert loop.run_until_arrived(20.0) is not None, loop.controller.message
    assert np.all(np.abs(loop.x[0::3] - (0.1, 0.1, 0.1)) < 5e-4)
    assert not unsent_stops(loop, 0.2)


@pytest.mark.parametrize('rate', [1000.0, 250.0], ids=['1 kHz', '250 Hz'])
def test_dropped_commands_never_drive_an_axis_into_a_stop(rate):
    loop = loop_at(rate, drop_probability=0.3, delay_steps=1)
    loop.go(GOAL)
    arrival = loop.run_until_arrived(20.0)
    c = loop.controller
    assert arrival is not None or c.abort is not None, c.message
    assert loop.dropped > 0
    assert not unsent_stops(loop, 0.2)


@pytest.mark.parametrize('seconds', [0.3, 1.0])
def test_a_stall_mid_move_is_answered_with_an_abort_and_the_braked_lift_holds(seconds):
    loop = loop_at(250.0, command_timeout=0.02, lift_brake=True, delay_steps=1)
    loop.go(GOAL)
    loop.run_for(2.0)  # the lift and the fork are there, the travel is on its way
    assert loop.controller.state == 'moving'
    lift = loop.x[3]
    loop.stall(seconds)
    assert abs(loop.x[3] - lift) < 2e-3, 'the brake did not hold the lift'
    loop.sample()
    c = loop.controller
    assert c.state == 'aborted' and c.abort.reason.startswith('stalled:'), c.message
    assert c.abort.error == pytest.approx(seconds + 0.004, abs=1e-9)
    loop.run_for(2.0)
    assert speed(loop) < 1e-3 and abs(loop.x[3] - lift) < 2e-3
    assert not unsent_stops(loop, 0.2)
    loop.go(GOAL)  # the goal again, from where the crane is
    assert loop.run_until_arrived(20.0) is not None, c.message
    assert np.all(np.abs(loop.x[0::3] - GOAL) < 5e-4)


def test_a_goal_planned_while_the_crane_holds_its_last_goal_is_not_a_stall():
    # the legs of a storage cycle in real time: each new goal comes while the crane holds the
    # last one, and planning it takes longer than the loop tolerates (0.2 s of CPU here)
    loop = loop_at(250.0, delay_steps=1)
    loop.go((0.1, 0.1, 0.02))
    assert loop.run_until_arrived(20.0) is not None, loop.controller.message
    loop.go(GOAL)
    loop.stall(0.3)   # the planning pause: no sample answered meanwhile
    assert loop.run_until_arrived(20.0) is not None, loop.controller.message
    assert np.all(np.abs(loop.x[0::3] - GOAL) < 5e-4)
    assert not unsent_stops(loop, 0.2)


def test_a_goal_given_while_the_crane_moves_counts_a_planning_pause_as_a_stall():
    loop = loop_at(250.0, delay_steps=1)
    loop.go(GOAL)
    loop.run_for(0.5)
    assert loop.controller.state == 'moving'
    loop.go((0.1, 0.1, 0.02))
    loop.stall(0.3)
    loop.sample()
    assert loop.controller.abort.reason.startswith('stalled:'), loop.controller.message
    loop.run_for(2.0)
    assert speed(loop) < 1e-3
    assert not unsent_stops(loop, 0.2)


def test_a_stall_shorter_than_the_watchdog_runs_on_the_last_command_then_aborts():
    loop = loop_at(250.0, command_timeout=0.5, delay_steps=1)
    loop.go(GOAL)
    loop.run_for(2.0)
    loop.stall(0.3)
    loop.sample()
    assert loop.controller.abort.reason.startswith('stalled:')
    loop.run_for(2.0)
    assert speed(loop) < 1e-3
    assert not unsent_stops(loop, 0.2)


# --- the simulator's side -----------------------------------------------------------------------
@pytest.mark.parametrize('brake', [False, True], ids=['no brake', 'brake'])
def test_a_lift_cut_to_zero_volts_sinks_at_a_third_of_a_metre_per_second_unless_braked(brake):
    model = TranselevatorModel()
    sim = Simulation(model, 1000.0, (0.0, 0.2, 0.0), command_timeout=0.05)
    sim.set_lift_brake(brake)
    c = axis_constants(model, 1)
    hold = c.resistance * c.balance
    sim.x[5] = c.balance  # holding at rest
    sim.command([0.0, hold, 0.0], 0)
    sim.advance_to(40)
    assert abs(sim.x[3] - 0.2) < 1e-6 and not sim.brake_engaged
    sim.advance_to(350)  # cut at step 50
    if brake:
        assert sim.brake_engaged and sim.x[3] == pytest.approx(0.2, abs=1e-6) and sim.x[4] == 0
        assert abs(sim.x[5]) < 1e-9, 'the coil current decays at 0 V'
        sim.command([0.0, hold, 0.0], sim.step)
        sim.advance_to(sim.step + 1)
        assert not sim.brake_engaged
    else:
        assert sim.x[4] == pytest.approx(-0.33, abs=0.01)
