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

"""The Kalman filter of the crane, in pure simulation (core.simulation and core.sensor)."""

import numpy as np
import pytest

from transelevator_ros.core.closed_loop import ClosedLoop, LoopConfig
from transelevator_ros.core.control_design import (kalman_gain, kalman_model,
                                                   measurement_variance, ObserverTuning)
from transelevator_ros.core.model import FREE, HELD_LOWER, HELD_UPPER, TranselevatorModel
from transelevator_ros.core.observer import CraneObserver
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.core.sensor import PotSensor
from transelevator_ros.core.simulation import Simulation

RATE = 1000.0


def open_loop(voltages, seconds, noise=0.0, adc_bits=0, payload=0.0, start=(0.0, 0.0, 0.0),
              late_inputs=False):
    """Run the machine under a voltage schedule [(t, (U1, U2, U3))]; return truth, estimates."""
    model = TranselevatorModel(TranselevatorParams(payload_mass=payload))
    sim = Simulation(model, RATE, start)
    sensor = PotSensor(model, noise, adc_bits, seed=7)
    observer = CraneObserver(model, 1.0 / RATE, 1.0 / RATE, noise, adc_bits)
    schedule = list(voltages)
    truth, estimates, modes = [], [], []
    pending = []
    for step in range(int(seconds * RATE)):
        while schedule and schedule[0][0] <= step / RATE + 1e-12:
            sim.command(list(schedule.pop(0)[1]), step)
        stamp = step * 1_000_000
        estimate = observer.update(stamp, sensor.read(sim.x[None])[0])
        truth.append(sim.x.copy())
        estimates.append(np.concatenate((estimate.position, estimate.velocity)))
        modes.append(estimate.modes)
        for applied_step, u in pending:
            observer.add_input(applied_step * 1_000_000, u)
        sim.advance_to(step + 1)
        pending = sim.drain_applied()
        if not late_inputs:
            for applied_step, u in pending:
                observer.add_input(applied_step * 1_000_000, u)
            pending = []
    return np.array(truth), np.array(estimates), modes, observer


@pytest.mark.parametrize('payload', [0.0, 10.0], ids=['empty', '10 kg'])
@pytest.mark.parametrize('axis', [0, 1, 2], ids=['x', 'z', 'y'])
def test_the_steady_state_gain_makes_the_estimation_error_decay(axis, payload):
    model = TranselevatorModel(TranselevatorParams(payload_mass=payload))
    variance = measurement_variance(model, axis, 0.005, 0, ObserverTuning().noise_floor)
    gain = kalman_gain(model, axis, 1e-3, variance)
    a, h, _ = kalman_model(model, axis, 1e-3)
    error_map = (np.eye(4) - np.outer(gain, h)) @ a
    assert max(abs(np.linalg.eigvals(error_map))) < 1.0


def test_the_measurement_noise_counts_the_adc_step_as_a_uniform_error():
    model = TranselevatorModel()
    step = model.params.x.pot_max_voltage / (2 ** 10 - 1)
    variance = measurement_variance(model, 0, 0.002, 10, 0.0)
    assert variance == pytest.approx(0.002 ** 2 + step ** 2 / 12.0, rel=1e-12)


def test_with_an_ideal_sensor_the_estimate_is_the_true_state_also_on_the_stops():
    # the paper's experiment inputs: x and y drift, the lift rises onto its upper stop
    truth, estimates, modes, _ = open_loop([(0.0, (14.0, 10.0, 4.0))], 0.6)
    assert np.max(np.abs(estimates[:, :3] - truth[:, 0::3])) < 1e-6
    assert np.max(np.abs(estimates[:, 3:] - truth[:, 1::3])) < 1e-4
    assert modes[-1][1] == HELD_UPPER and modes[-1][0] == FREE
    assert estimates[-1, 1] == TranselevatorModel().upper_bounds[1]
    assert estimates[-1, 4] == 0.0


def test_an_axis_resting_on_its_stop_is_estimated_held_there_with_noise():
    truth, estimates, modes, _ = open_loop([(0.0, (0.0, 0.0, 0.0))], 0.5, noise=0.005)
    assert all(m == (HELD_LOWER, HELD_LOWER, HELD_LOWER) for m in modes)
    assert np.all(estimates == 0.0)


def test_with_five_millivolts_of_noise_the_estimate_is_far_better_than_the_raw_reading():
    schedule = [(0.0, (20.0, 2.0, 6.0)), (0.3, (-20.0, 0.0, -6.0)), (0.6, (0.0, 0.68, 0.0))]
    start = (0.2, 0.1, 0.1)
    truth, estimates, _, _ = open_loop(schedule, 1.0, noise=0.005, start=start)
    model = TranselevatorModel()
    raw_std = 0.005 / np.array([model.C[k, 3 * k] for k in range(3)])
    error = estimates[100:, :3] - truth[100:, 0::3]
    rmse = np.sqrt(np.mean(error ** 2, axis=0))
    assert np.all(rmse < 0.25 * raw_std), (rmse, raw_std)
    velocity_rmse = np.sqrt(np.mean((estimates[100:, 3:] - truth[100:, 1::3]) ** 2, axis=0))
    assert np.all(velocity_rmse < [0.005, 0.05, 0.02]), velocity_rmse


def test_an_input_that_arrives_after_the_sample_gives_the_same_estimate_by_replay():
    schedule = [(0.0, (20.0, 2.0, 6.0)), (0.1, (-20.0, 0.0, -6.0))]
    _, in_order, _, _ = open_loop(schedule, 0.3, noise=0.005, start=(0.2, 0.1, 0.1))
    _, late, _, observer = open_loop(schedule, 0.3, noise=0.005, start=(0.2, 0.1, 0.1),
                                     late_inputs=True)
    assert observer.replays > 0
    # the estimate published at a sample uses what was known then; the replayed history
    # converges to the in-order one as soon as the late input is in
    assert np.max(np.abs(late[-100:] - in_order[-100:])) < 1e-9


def test_a_jump_of_the_machine_reinitialises_the_filter():
    model = TranselevatorModel()
    observer = CraneObserver(model, 1e-3, 1e-3)
    scale = np.array([model.C[k, 3 * k] for k in range(3)])
    for k in range(10):
        observer.update(k * 1_000_000, scale * np.array([0.2, 0.0, 0.1]))
    observer.update(10_000_000, scale * np.array([0.05, 0.0, 0.1]))
    assert observer.resets == 0  # one sample could be an input record still on its way
    for k in range(11, 15):
        observer.update(k * 1_000_000, scale * np.array([0.05, 0.0, 0.1]))
    assert observer.resets == 1
    assert observer.estimate().position[0] == pytest.approx(0.05)


def test_an_untold_payload_shows_in_the_lifts_disturbance_estimate():
    loop = ClosedLoop(TranselevatorParams(), LoopConfig(sensor_noise_std=0.002))
    loop.go([0.01, 0.15, 0.01])
    assert loop.run_until_arrived(5.0) is not None
    loop.set_payload(plant=1.0)  # on the fork, but nobody tells the controller
    loop.run_for(3.0)
    assert loop.controller.model.params.payload_mass == 0.0
    assert loop.controller.payload_estimate() == pytest.approx(1.0, abs=0.05)
    held = loop.record(loop.time - 0.5)
    assert abs(np.mean(held.state[:, 3]) - 0.15) < 5e-4
