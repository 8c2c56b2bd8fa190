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

"""monitor_node over DDS beside sim_node in lockstep: faults found, no alarm when healthy."""

import numpy as np
import pytest
from ros_helpers import node_process, stop_process

from transelevator_ros.core.params import TranselevatorParams

NOISE = {'sensor_noise_std': 0.005, 'seed': 5}
LOCKSTEP = dict({'lockstep': True, 'command_timeout': 0.0,
                 'initial_position': [0.2, 0.12, 0.08]}, **NOISE)
MONITOR = '/transelevator_monitor: monitor axis '


def holding(payload: float) -> float:
    """Return the lift's holding voltage with ``payload`` on the fork (V)."""
    z = TranselevatorParams().z
    return z.resistance * (z.mass + payload) * 9.81 / z.torque_constant


def schedule(payload: float, seconds: float):
    """
    Return steps moving every axis (the lift about its holding voltage).

    Other levels and times than bench/bench_monitor.py's suite, which the monitor's
    thresholds were chosen on.
    """
    hold = holding(payload)
    return [(round(float(t), 2), (11.0 * s, hold + 0.2 * s, 1.2 * s))
            for t, s in zip(np.arange(0.0, seconds, 0.8), [1, 1, -1, 1, -1, -1] * 100)]


def monitor_status(sim, axis: str):
    """Return (level, message, values) of the monitor's latest status of ``axis``."""
    for message in reversed(sim.diagnostics):
        for status in message.status:
            if status.name == MONITOR + axis:
                return (int.from_bytes(status.level, 'little') if isinstance(
                    status.level, bytes) else int(status.level), status.message,
                    {v.key: v.value for v in status.values})
    return None, '', {}


def start_monitor(sim):
    """Start monitor_node on the sim's domain; wait until it follows it and is matched."""
    monitor = node_process('monitor_node', '-p', 'diagnostics_rate:=10.0',
                           env=sim.environment)
    sim.wait_matched()
    sim.spin_until(lambda: monitor_status(sim, 'x')[2].get('crane parameters') == 'known',
                   message='the monitor follows the sim')
    sim.reset()   # one input record and one sample: both topics reach the monitor
    sim.spin_until(lambda: int(monitor_status(sim, 'x')[2].get('inputs', 0)) >= 1 and int(
        monitor_status(sim, 'x')[2].get('samples', 0)) >= 1,
        message='the monitor has the input record and the sample of the reset')
    return monitor


def wait_for_samples(sim):
    """Wait until the monitor has taken every sample the sim published."""
    count = len(sim.pots)
    sim.spin_until(lambda: int(monitor_status(sim, 'x')[2].get('samples', 0)) >= count - 1,
                   message=f'the monitor took the {count} samples')


@pytest.mark.transelevator_sim(dict(LOCKSTEP, payload_mass=2.0, faults=(
    '[{kind: torque_loss, axis: x, start: 1.7, factor: 0.7},'
    ' {kind: pot_offset, axis: z, start: 1.9, volts: 0.05}]')))
def test_an_actuator_and_a_sensor_fault_are_found_on_their_axes(transelevator_sim):
    sim = transelevator_sim
    monitor = start_monitor(sim)
    try:
        sim.run_schedule(schedule(2.0, 4.0), 3.8)
        wait_for_samples(sim)
        sim.spin_until(lambda: monitor_status(sim, 'x')[0] == 2 and monitor_status(
            sim, 'z')[0] == 2, message='ERROR on x and z')
        level, text, values = monitor_status(sim, 'x')
        assert values['kind'] == 'torque_loss' and 'torque_loss' in text, text
        assert 1.7 <= float(values['detected [s]']) <= 2.2, 'within 0.5 s'
        assert abs(float(values['magnitude']) - 0.7) < 0.07
        level, text, values = monitor_status(sim, 'z')
        assert values['kind'] == 'pot_offset' and abs(float(values['magnitude']) - 0.05) < 0.005
        assert 1.9 <= float(values['detected [s]']) <= 2.9, 'within 1 s'
        assert monitor_status(sim, 'y')[0] == 0, 'the announced payload is no fault'
    finally:
        stop_process(monitor)


@pytest.mark.transelevator_sim(dict(LOCKSTEP, payload_mass=3.0,
                                    faults='[{kind: payload_drop, start: 1.2}]'))
def test_a_payload_drop_is_found_though_the_parameter_still_says_3_kg(transelevator_sim):
    sim = transelevator_sim
    monitor = start_monitor(sim)
    try:
        sim.run_schedule(schedule(3.0, 3.5), 3.3)
        wait_for_samples(sim)
        sim.spin_until(lambda: monitor_status(sim, 'z')[0] == 2, message='ERROR on z')
        level, text, values = monitor_status(sim, 'z')
        assert values['kind'] == 'payload_drop', text
        assert 1.2 <= float(values['detected [s]']) <= 1.7
    finally:
        stop_process(monitor)


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_a_healthy_crane_with_a_payload_announced_at_run_time_raises_no_alarm(
        transelevator_sim):
    sim = transelevator_sim
    monitor = start_monitor(sim)
    try:
        sim.run_schedule(schedule(0.0, 4.0), 4.0)
        wait_for_samples(sim)
        assert sim.set_parameters({'payload_mass': 1.5})[0].successful
        sim.spin_until(lambda: monitor_status(sim, 'x')[2].get('payload_mass [kg]') == '1.5',
                       message='the monitor follows the payload')
        sim.run_schedule([(t + 4.0, u) for t, u in schedule(1.5, 6.0)], 10.0)
        wait_for_samples(sim)
        for axis in 'xzy':
            level, text, _ = monitor_status(sim, axis)
            assert level == 0 and text.startswith('healthy'), (axis, text)
    finally:
        stop_process(monitor)
