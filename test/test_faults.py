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

"""Fault injection: each fault's physics against its stated equation; schedules and errors."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from transelevator_ros.core.faulted_machine import FaultedPlant, FaultySensor
from transelevator_ros.core.faults import (dump_faults, FaultError, FaultSchedule, parse_faults,
                                           read_faults_file)
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.core.sensor import PotSensor
from transelevator_ros.core.simulation import Simulation
from transelevator_ros.tools.simulate import InputSchedule, Machine, run

RATE = 1000.0
DT = 1.0 / RATE
PARAMS = TranselevatorParams()
G = PARAMS.gravity


def plant_run(text, position, voltages, seconds, params=PARAMS):
    """Run the faulted plant from rest at ``position`` under constant ``voltages``."""
    model = TranselevatorModel(params)
    plant = FaultedPlant(model, FaultSchedule(parse_faults(text), RATE), DT)
    steps = round(seconds * RATE)
    return plant.simulate(model.initial_state(position), np.tile(voltages, (steps, 1)))


def oracle(axis, state, u, seconds, km_factor=1.0, r_factor=1.0, damping=0.0, opened=False,
           payload=0.0):
    """Integrate the stated faulted equations of one free axis (Radau), no stops."""
    ax = PARAMS.axes[axis]
    m = ax.mass + payload
    g = G if axis == 1 else 0.0
    km, kb = ax.torque_constant * km_factor, ax.back_emf_constant * km_factor
    r, n = ax.resistance * r_factor, ax.transmission

    def rhs(t, s):
        q, v, i = s
        di = -r * i / ax.inductance if opened else (-r * i - kb * n * v + u) / ax.inductance
        return [v, (km * i - damping * v) / m - g, di]
    sol = solve_ivp(rhs, (0.0, seconds), state, method='Radau', rtol=1e-11, atol=1e-13)
    return sol.y[:, -1]


def test_torque_loss_scales_km_and_kb_together_so_the_travel_runs_1_over_f_faster():
    states = plant_run('[{kind: torque_loss, axis: x, start: 0.2, factor: 0.7}]',
                       (0.1, 0.0, 0.0), (14.0, 0.0, 0.0), 0.6)
    at_onset = states[200, 0:3]
    expected = oracle(0, at_onset, 14.0, 0.4, km_factor=0.7)
    np.testing.assert_allclose(states[600, 0:3], expected, rtol=1e-7, atol=1e-10)
    ax = PARAMS.x
    assert states[600, 1] == pytest.approx(14.0 / (0.7 * ax.back_emf_constant * ax.transmission),
                                           rel=1e-9), 'terminal speed U / (f kb thmax/qmax)'


def test_winding_resistance_scales_r_which_slows_the_fork_but_keeps_its_terminal_speed():
    states = plant_run('[{kind: winding_resistance, axis: y, start: 0.0, factor: 2.0}]',
                       (0.0, 0.0, 0.02), (0.0, 0.0, 2.0), 0.1)
    expected = oracle(2, [0.02, 0.0, 0.0], 2.0, 0.1, r_factor=2.0)
    np.testing.assert_allclose(states[-1, 6:9], expected, rtol=1e-7, atol=1e-10)
    healthy = oracle(2, [0.02, 0.0, 0.0], 2.0, 0.1)
    assert states[-1, 7] < 0.8 * healthy[1], 'a slower start (the time constant m R/(km kb n))'


def test_friction_adds_viscous_damping_b_v_to_the_axis_equation():
    states = plant_run('[{kind: friction, axis: y, start: 0.0, damping: 3.0}]',
                       (0.0, 0.0, 0.01), (0.0, 0.0, 4.0), 0.05)
    expected = oracle(2, [0.01, 0.0, 0.0], 4.0, 0.05, damping=3.0)
    np.testing.assert_allclose(states[-1, 6:9], expected, rtol=1e-7, atol=1e-10)


def test_an_open_driver_has_no_current_the_lift_falls_freely_and_lands_on_its_stop():
    states = plant_run('[{kind: driver_open, axis: z, start: 0.1}]',
                       (0.0, 0.2, 0.0), (0.0, 10.0, 0.0), 0.4)
    assert np.all(np.abs(states[101:, 5]) < 1e-15), 'i = 0 (to rounding) once open, whatever U'
    q0, v0 = states[100, 3], states[100, 4]
    t = 0.05
    assert states[150, 3] == pytest.approx(q0 + v0 * t - 0.5 * G * t * t, abs=1e-12)
    assert states[-1, 3] == 0.0 and states[-1, 4] == 0.0, 'on the lower stop, held'
    assert states[150, 4] == pytest.approx(v0 - G * t, abs=1e-12)


def test_an_open_driver_lets_the_travel_coast_at_its_speed():
    states = plant_run('[{kind: driver_open, axis: x, start: 0.1}]',
                       (0.1, 0.0, 0.0), (20.0, 0.0, 0.0), 0.3)
    np.testing.assert_allclose(states[101:, 1], states[100, 1], rtol=1e-12)
    assert states[-1, 0] == pytest.approx(states[100, 0] + 0.2 * states[100, 1], rel=1e-12)


def test_a_jam_holds_the_axis_where_it_is_while_its_current_follows_the_held_dynamics():
    states = plant_run('[{kind: jam, axis: y, start: 0.2, end: 0.5}]',
                       (0.0, 0.0, 0.0), (0.0, 0.0, 4.0), 0.7)
    ax = PARAMS.y
    q_jam = states[200, 6]
    assert 0.0 < q_jam < ax.travel
    assert np.all(states[200:501, 6] == q_jam) and np.all(states[200:501, 7] == 0.0)
    i0 = states[200, 8]
    held = 4.0 / ax.resistance + (i0 - 4.0 / ax.resistance) * math.exp(
        -ax.resistance / ax.inductance * 0.1)
    assert states[300, 8] == pytest.approx(held, rel=1e-9), "L i' = -R i + U"
    assert states[-1, 6] > q_jam + 0.01, 'free again after the end'


def test_a_payload_drop_takes_the_payload_off_every_moved_mass():
    params = TranselevatorParams(payload_mass=2.0)
    hold = PARAMS.z.resistance * (PARAMS.z.mass + 2.0) * G / PARAMS.z.torque_constant
    states = plant_run('[{kind: payload_drop, start: 0.0}]', (0.0, 0.1, 0.0),
                       (0.0, hold, 0.0), 0.02, params)
    expected = oracle(1, [0.1, 0.0, 0.0], hold, 0.02)
    np.testing.assert_allclose(states[-1, 3:6], expected, rtol=1e-7, atol=1e-10)
    assert states[-1, 4] > 0.0, 'the lift, relieved of 2 kg at the holding voltage, rises'


SENSOR_FAULTS = """
- {kind: pot_offset, axis: x, start: 0.5, volts: 0.05}
- {kind: pot_gain, axis: z, start: 0.5, end: 1.0, factor: 1.1}
- {kind: pot_noise, axis: y, start: 0.0, std: 0.02}
- {kind: pot_stuck, axis: z, start: 1.5}
- {kind: pot_open, axis: x, start: 1.5}
"""


def sensor_readings(seed=3):
    model = TranselevatorModel()
    schedule = FaultSchedule(parse_faults(SENSOR_FAULTS), RATE)
    sensor = FaultySensor(PotSensor(model, seed=seed), schedule, model)
    steps = np.arange(0, 2000, 10)
    states = np.zeros((len(steps), 9))
    states[:, 0] = 0.2
    states[:, 3] = np.linspace(0.05, 0.25, len(steps))
    states[:, 6] = 0.1
    return steps, PotSensor(model).ideal(states), sensor.read(states, steps)


def test_sensor_faults_change_the_reading_as_stated():
    steps, ideal, got = sensor_readings()
    before, offset = steps < 500, (steps >= 500) & (steps < 1500)
    np.testing.assert_array_equal(got[before, 0], ideal[before, 0])
    np.testing.assert_allclose(got[offset, 0], ideal[offset, 0] + 0.05, rtol=1e-12)
    gain = (steps >= 500) & (steps < 1000)
    np.testing.assert_allclose(got[gain, 1], 1.1 * ideal[gain, 1], rtol=1e-12)
    stuck = steps >= 1500
    assert np.all(got[stuck, 1] == ideal[stuck, 1][0]), 'frozen at its first reading'
    assert np.all(got[stuck, 0] == 0.0), 'open: 0 V'
    noise = got[:, 2] - ideal[:, 2]
    assert 0.015 < np.std(noise) < 0.025 and abs(np.mean(noise)) < 0.006


def test_the_same_seed_gives_the_same_noisy_faulted_readings_and_another_seed_others():
    assert np.array_equal(sensor_readings(3)[2], sensor_readings(3)[2])
    assert not np.array_equal(sensor_readings(3)[2], sensor_readings(4)[2])


def test_a_fault_starts_at_the_first_step_at_or_after_its_start():
    schedule = FaultSchedule(parse_faults(
        '[{kind: jam, axis: x, start: 0.0105, end: 0.02}]'), RATE)
    assert schedule.onsets == [11] and schedule.ends == [20]
    assert schedule.active(10) == () and schedule.active(11) == (0,)
    assert schedule.active(19) == (0,) and schedule.active(20) == ()


MIXED = """
- {kind: torque_loss, axis: x, start: 0.3, end: 0.9, factor: 0.6}
- {kind: jam, axis: y, start: 0.25, end: 0.6}
- {kind: driver_open, axis: z, start: 0.4}
- {kind: friction, axis: y, start: 0.7, damping: 1.5}
- {kind: pot_noise, axis: x, start: 0.2, std: 0.01}
"""


def test_the_simulation_core_and_simulate_step_the_same_faulted_machine():
    faults = parse_faults(MIXED)
    model = TranselevatorModel()
    sim = Simulation(model, RATE, (0.1, 0.1, 0.05))
    sim.set_faults(faults)
    sim.command((14.0, 2.0, 4.0), 0)
    sim.command((-8.0, 5.0, 2.0), 500)
    keep = list(range(0, 1201, 10))
    core = sim.advance_to(1200, keep)
    schedule = InputSchedule(np.array([0.0, 0.5]), np.array([[14.0, 2.0, 4.0], [-8.0, 5.0, 2.0]]))
    offline = run(model, schedule, 1.2, DT, (0.1, 0.1, 0.05), Machine(noise_std=0.002, seed=5),
                  100.0, faults)
    np.testing.assert_allclose(core, offline.states, rtol=0, atol=1e-12)
    again = run(model, schedule, 1.2, DT, (0.1, 0.1, 0.05), Machine(noise_std=0.002, seed=5),
                100.0, faults)
    assert np.array_equal(again.outputs, offline.outputs), 'deterministic under a seed'
    assert [f.kind for f in sim.active_faults()] == ['driver_open', 'friction', 'pot_noise']


def test_a_reset_under_a_jam_jams_the_axis_where_it_is_put():
    sim = Simulation(TranselevatorModel(), RATE, (0.1, 0.1, 0.1))
    sim.set_faults(parse_faults('[{kind: jam, axis: x, start: 0.0}]'))
    sim.command((10.0, 0.0, 0.0), 0)
    sim.advance_to(100)
    assert sim.x[0] == 0.1
    sim.reset((0.2, 0.0, 0.0))
    sim.command((10.0, 0.0, 0.0), sim.step)
    sim.advance_to(200)
    assert sim.x[0] == 0.2


@pytest.mark.parametrize('text, reason', [
    ('[{kind: bend, axis: x, start: 0}]', 'kind must be one of'),
    ('[{kind: jam, axis: w, start: 0}]', 'axis must be one of x, z, y'),
    ('[{kind: jam, axis: x}]', 'start .* is missing'),
    ('[{kind: jam, axis: x, start: -1}]', 'start must be in'),
    ('[{kind: jam, axis: x, start: .nan}]', 'start must be finite'),
    ('[{kind: jam, axis: x, start: 2, end: 1}]', 'end must be after start'),
    ('[{kind: torque_loss, axis: x, start: 0}]', 'factor .* is missing'),
    ('[{kind: torque_loss, axis: x, start: 0, factor: 1.5}]', r'factor must be in \(0, 1\]'),
    ('[{kind: friction, axis: x, start: 0, damping: yes}]', 'damping must be a number'),
    ('[{kind: payload_drop, axis: z, start: 0}]', 'takes no axis'),
    ('[{kind: jam, axis: x, start: 0, volts: 1}]', 'unknown key'),
    ('{kind: jam}', 'must be a list'),
    ('[jam]', 'must be a mapping'),
    ('[{kind: jam, axis: x, start: 0}, {kind: jam, axis: x, start: 1}]', 'overlaps fault 0'),
    ('[{kind: jam, axis: x, start: [}', 'not valid YAML'),
], ids=['kind', 'axis', 'no-start', 'negative-start', 'nan', 'end-before-start',
        'no-magnitude', 'factor-range', 'not-a-number', 'payload-axis', 'unknown-key',
        'not-a-list', 'not-a-mapping', 'overlap', 'yaml'])
def test_a_malformed_schedule_is_refused_with_the_reason(text, reason):
    with pytest.raises(FaultError, match=reason):
        parse_faults(text)


def test_a_schedule_reads_back_from_its_dump_and_from_a_file(tmp_path):
    faults = parse_faults(MIXED)
    assert parse_faults(dump_faults(faults)) == faults
    path = tmp_path / 'faults.yaml'
    path.write_text(dump_faults(faults))
    assert read_faults_file(path) == faults
    path.write_text('faults:\n' + ''.join(f'  {line}\n' for line in MIXED.strip().split('\n')))
    assert read_faults_file(path) == faults
    assert parse_faults('') == () and parse_faults('[]') == ()
