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

"""The reference controller in pure simulation: designs, goals, accuracy, stops, payloads."""

import numpy as np
import pytest

from transelevator_ros.core.closed_loop import ClosedLoop, LoopConfig
from transelevator_ros.core.control_design import servo_gain
from transelevator_ros.core.controller import GoalError, Point
from transelevator_ros.core.cycle import contact_speed, CycleSpec, run_cycle
from transelevator_ros.core.min_time import minimum_time
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.core.servo import ServoSettings
from transelevator_ros.core.trajectory import minimum_move_time

TOLERANCE = 0.5e-3
"""m: the final error every axis must stay within (true position averaged over 0.5 s)."""

CONTACT_SPEED = 0.02
"""m/s: a stop reached faster than this counts as struck at speed."""


def final_error(loop, target, seconds=0.5):
    """Mean true position over the next ``seconds`` minus ``target`` (x z y), m."""
    start = loop.time
    loop.run_for(seconds)
    held = loop.record(start)
    return np.mean(held.state[:, 0::3], axis=0) - np.asarray(target)


@pytest.mark.parametrize('payload', np.linspace(0.0, 10.0, 11))
@pytest.mark.parametrize('axis', [0, 1, 2], ids=['x', 'z', 'y'])
def test_the_lqr_design_is_stable_from_0_to_10_kg(axis, payload):
    model = TranselevatorModel(TranselevatorParams(payload_mass=payload))
    _, poles = servo_gain(model, axis, 1e-3)
    assert np.all(poles.real < -1.0)


def test_the_planner_bound_agrees_with_the_analysis_minimum_time():
    for payload in (0.0, 10.0):
        params = TranselevatorParams(payload_mass=payload)
        model = TranselevatorModel(params)
        for axis, q0, q1 in [(0, 0.0, 0.3), (1, 0.0, 0.2), (2, 0.2, 0.0), (1, 0.23, 0.2)]:
            ours = minimum_move_time(model, axis, q0, q1, 24.0)
            theirs = minimum_time(params, axis, q0, q1, 24.0).time
            assert ours == pytest.approx(theirs, rel=1e-9)


def test_the_lift_holds_at_most_about_18_8_kg_at_24_volts():
    z = TranselevatorParams().z
    limit = 24.0 / z.resistance * z.torque_constant / TranselevatorParams().gravity - z.mass
    assert limit == pytest.approx(18.79, abs=0.01)
    heavy = ClosedLoop(TranselevatorParams(payload_mass=18.5))
    with pytest.raises(GoalError, match='payload too heavy'):
        heavy.go([0.01, 0.1, 0.01])


@pytest.mark.parametrize('target, reason', [
    ((0.30, 0.20, 0.5), r'y_fork: target 0.5 m is outside the allowed range \[0.002, 0.228\]'),
    ((0.001, 0.20, 0.02), r'x_travel: target 0.001 m is outside'),
    ((0.30, -0.1, 0.02), r'z_lift: target -0.1 m'),
    ((0.30, float('nan'), 0.02), r'not a finite position'),
], ids=['beyond the travel', 'inside the margin', 'negative', 'not a number'])
def test_a_target_outside_the_allowed_range_is_refused_and_nothing_moves(target, reason):
    loop = ClosedLoop()
    loop.go([0.10, 0.10, 0.10])
    assert loop.run_until_arrived(10.0) is not None
    with pytest.raises(GoalError, match=reason):
        loop.go(target)
    before = loop.x[0::3].copy()
    loop.run_for(0.5)
    assert np.max(np.abs(loop.x[0::3] - before)) < 1e-6
    assert loop.controller.goal == 1


def test_unknown_or_repeated_joints_are_refused():
    loop = ClosedLoop()
    with pytest.raises(GoalError, match="unknown joint 'w_axis'"):
        loop.submit(['w_axis'], [Point(0.0, [0.1])])
    with pytest.raises(GoalError, match='named twice'):
        loop.submit(['x_travel', 'x_travel'], [Point(0.0, [0.1, 0.2])])


@pytest.mark.parametrize('noise', [0.0, 0.005], ids=['ideal sensor', '5 mV noise'])
@pytest.mark.parametrize('payload', [0.0, 5.0, 10.0], ids=['0 kg', '5 kg', '10 kg'])
def test_a_point_is_reached_within_half_a_millimetre_and_held(payload, noise):
    loop = ClosedLoop(TranselevatorParams(payload_mass=payload),
                      LoopConfig(sensor_noise_std=noise, seed=11))
    target = (0.05, 0.12, 0.08)
    planned = loop.go(target)
    arrival = loop.run_until_arrived(15.0)
    assert arrival is not None
    assert arrival - planned < 0.5
    assert np.all(np.abs(final_error(loop, target)) < TOLERANCE)
    assert np.all(np.abs(final_error(loop, target)) < TOLERANCE)  # and stays


def test_home_is_reached_on_the_stops_at_low_speed_and_left_at_low_speed():
    loop = ClosedLoop(TranselevatorParams(payload_mass=5.0), LoopConfig(sensor_noise_std=0.005))
    loop.go([0.03, 0.05, 0.05])
    assert loop.run_until_arrived(10.0) is not None
    loop.go([0.0, 0.0, 0.0])
    assert loop.run_until_arrived(10.0) is not None
    loop.run_for(0.2)
    assert np.all(loop.x[0::3] == 0.0)
    assert all(mode.startswith('seated') for mode in loop.controller.status().modes)
    states = loop.record().state
    assert 0.0 < contact_speed(states, loop.plant_model.upper_bounds) < CONTACT_SPEED
    leaving = loop.record().state[:100]  # the first 0.1 s, from the stops
    assert np.max(np.abs(leaving[:, 1::3][np.all(leaving[:, 0::3] < 5e-4, axis=1)])) < \
        CONTACT_SPEED


def test_timed_points_are_followed_and_an_impossible_timing_is_refused():
    loop = ClosedLoop()
    loop.go([0.05, 0.05, 0.05])
    assert loop.run_until_arrived(10.0) is not None
    start = loop.time
    loop.submit(['x_travel', 'z_lift'], [Point(1.0, [0.06, 0.10]), Point(2.0, [0.07, 0.05])])
    loop.run_for(1.0)
    assert abs(loop.x[0] - 0.06) < 2e-4 and abs(loop.x[3] - 0.10) < 2e-4
    loop.run_for(1.5)
    assert abs(loop.x[0] - 0.07) < 2e-4 and abs(loop.x[3] - 0.05) < 2e-4
    assert loop.controller.arrival is not None and loop.controller.arrival - start < 2.2
    with pytest.raises(GoalError, match='x_travel: the timing needs'):
        # 0.23 m in 0.5 s needs about 0.5 m/s: 16 times what 24 V give
        loop.submit(['x_travel'], [Point(0.25, [0.2]), Point(0.5, [0.30])])


def test_a_command_applied_one_physics_step_late_still_reaches_the_point():
    loop = ClosedLoop(config=LoopConfig(physics_rate=2000.0, publish_rate=1000.0,
                                        sensor_noise_std=0.002, delay_steps=1))
    target = (0.04, 0.15, 0.1)
    loop.go(target)
    assert loop.run_until_arrived(10.0) is not None
    assert np.all(np.abs(final_error(loop, target)) < TOLERANCE)


@pytest.mark.parametrize('rate', [100.0, 250.0, 500.0])
def test_slower_control_rates_still_reach_the_point(rate):
    loop = ClosedLoop(config=LoopConfig(publish_rate=rate, sensor_noise_std=0.005))
    target = (0.04, 0.15, 0.1)
    loop.go(target)
    assert loop.run_until_arrived(10.0) is not None
    assert np.all(np.abs(final_error(loop, target)) < TOLERANCE)


def test_a_payload_told_mid_hold_is_carried_without_losing_the_position():
    loop = ClosedLoop()
    target = (0.05, 0.15, 0.1)
    loop.go(target)
    assert loop.run_until_arrived(10.0) is not None
    loop.set_payload(plant=10.0, told=10.0)
    loop.run_for(0.2)
    assert np.all(np.abs(final_error(loop, target)) < TOLERANCE)


def test_the_storage_cycle_with_a_load_and_sensor_noise_meets_its_targets():
    loop = ClosedLoop(config=LoopConfig(sensor_noise_std=0.005, seed=5),
                      settings=ServoSettings())
    results = run_cycle(loop, CycleSpec(payload=5.0), dwell=0.5)
    assert [r.name for r in results] == ['to shelf', 'fork out', 'lift', 'fork in', 'to home',
                                         'fork out', 'lower', 'fork in']
    for leg in results:
        assert np.all(np.abs(leg.final_error) < TOLERANCE), leg
        assert leg.contact_speed < CONTACT_SPEED, leg
    total = sum(r.time for r in results)
    bound = sum(r.bound for r in results)
    assert bound < total < 1.15 * bound
    assert np.all(loop.x[0::3] == 0.0)
