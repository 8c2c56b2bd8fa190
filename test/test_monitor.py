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

"""The shadow monitor in process: no alarm when healthy, each class of fault found in time."""

import math
import subprocess
import sys

import numpy as np
import pytest

from transelevator_ros.core.faults import parse_faults
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.monitor import ERROR, MonitorSettings, OK, ShadowMonitor
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.tools.simulate import InputSchedule, Machine, run

NOISE = 0.005
HOLD = TranselevatorParams().z.resistance * TranselevatorParams().z.mass * 9.81 / 1000.0
# a schedule the suite in bench/bench_monitor.py does not use: other levels and times
TIMES = np.array([0.0, 1.3, 2.9, 4.1])
VOLTAGES = np.array([[-11.0, HOLD + 0.2, 1.1], [9.0, HOLD - 0.3, -1.7],
                     [-16.0, HOLD + 0.1, 2.2], [12.0, HOLD - 0.15, -0.9]])


def monitored(faults='', seconds=5.0, params=TranselevatorParams(), seed=21, noise=NOISE):
    """Simulate the schedule with ``faults``; return the monitor after the run."""
    model = TranselevatorModel(params)
    voltages = VOLTAGES.copy()   # the lift about its holding voltage with the payload told
    voltages[:, 1] += HOLD * params.payload_mass / params.z.mass
    result = run(model, InputSchedule(TIMES, voltages), seconds, 0.001, (0.3, 0.15, 0.11),
                 Machine(noise_std=noise, seed=seed), 100.0, parse_faults(faults))
    monitor = ShadowMonitor(model, MonitorSettings(noise_std=noise))
    for t, u in zip(TIMES, voltages):
        monitor.add_input(math.ceil(t * 1000 - 1e-9), u)
    steps = np.round(result.times * 1000).astype(np.int64)
    residuals = monitor.feed(steps[:150], result.outputs[:150])
    residuals = np.vstack([residuals, monitor.feed(steps[150:], result.outputs[150:])])
    return monitor, residuals


def test_a_healthy_crane_raises_no_alarm_and_its_residual_is_the_sensor_noise():
    monitor, residuals = monitored(seconds=8.0)
    assert [monitor.status(k)[0] for k in range(3)] == [OK, OK, OK]
    assert monitor.detections == [None, None, None]
    settled = residuals[60:]
    assert np.all(np.isnan(residuals[:49])), 'warming up'
    assert np.all(np.abs(np.std(settled, axis=0) / NOISE - 1.0) < 0.15)
    assert np.all(np.abs(np.mean(settled, axis=0)) < 3 * NOISE / math.sqrt(len(settled)) + 5e-4)


def test_an_announced_payload_is_no_fault():
    monitor, _ = monitored(seconds=6.0, params=TranselevatorParams(payload_mass=2.0))
    assert monitor.detections == [None, None, None] and monitor.suspected == [None] * 3


@pytest.mark.parametrize('faults, axis, kind, size, within', [
    ('[{kind: torque_loss, axis: x, start: 2.0, factor: 0.7}]', 0, 'torque_loss', 0.7, 0.5),
    ('[{kind: pot_offset, axis: y, start: 2.2, volts: 0.05}]', 2, 'pot_offset', 0.05, 1.0),
    ('[{kind: jam, axis: z, start: 1.75}]', 1, 'jam', math.nan, 0.5),
], ids=['actuator', 'sensor', 'jam'])
def test_a_fault_is_detected_in_time_and_isolated_on_its_axis(faults, axis, kind, size, within):
    monitor, _ = monitored(faults)
    found = monitor.detections[axis]
    start = parse_faults(faults)[0].start
    assert found is not None and monitor.status(axis)[0] == ERROR
    assert found.kind == kind, found.describe()
    assert start <= found.detected <= start + within, found.describe()
    if not math.isnan(size):
        assert found.magnitude == pytest.approx(size, rel=0.1)
    assert kind in monitor.status(axis)[1]
    others = [k for k in range(3) if k != axis]
    assert all(monitor.detections[k] is None for k in others), 'no alarm on the other axes'


def test_a_payload_drop_is_found_while_the_parameter_still_says_the_payload_is_there():
    monitor, _ = monitored('[{kind: payload_drop, start: 1.6}]',
                           params=TranselevatorParams(payload_mass=3.0))
    found = monitor.detections[1]
    assert found is not None and found.kind == 'payload_drop', found and found.describe()
    assert 1.6 <= found.detected <= 2.1


def test_transelevator_monitor_prints_each_detection_with_its_time(tmp_path):
    faults = tmp_path / 'faults.yaml'
    faults.write_text('- {kind: pot_offset, axis: z, start: 1.5, volts: 0.05}\n')
    csv = tmp_path / 'run.csv'
    command = [sys.executable, '-m', 'transelevator_ros.tools.cli']
    subprocess.run(command + ['simulate', '--voltages', '3', str(HOLD), '1', '--duration',
                              '4', '--noise-std', '0.005', '--output-rate', '100',
                              '--faults', str(faults), '--output', str(csv)], check=True,
                   timeout=120)
    out = subprocess.run(command + ['monitor', str(csv), '--noise-std', '0.005'], check=True,
                         capture_output=True, text=True, timeout=300).stdout
    assert out.startswith('t = 1.5') and 'z: pot_offset 0.05' in out, out
    bad = subprocess.run(command + ['monitor', str(tmp_path / 'none.csv')],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith('monitor: error:')


def test_broken_samples_are_left_out_and_a_jump_far_ahead_restarts_the_warm_up():
    monitor, _ = monitored(seconds=2.0)
    step = monitor.step
    out = monitor.feed([step + 10, step + 20], [[math.nan, 1.0, 1.0], [np.inf, 0.0, 0.0]])
    assert np.all(np.isnan(out)) and monitor.invalid_samples == 2 and monitor.step == step
    assert monitor.status(0)[0] == OK
    monitor.feed([step + 10 ** 9], [[1.0, 1.0, 1.0]])
    assert monitor.gaps == 1 and monitor.status(0)[1].startswith('warming up (1/50')
