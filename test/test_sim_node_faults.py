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

"""sim_node's ``faults`` parameter over DDS in lockstep: the machine changes as simulate's does."""

import numpy as np
import pytest

from transelevator_ros.core.faults import parse_faults
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.tools.simulate import InputSchedule, Machine, run

LOCKSTEP = {'lockstep': True, 'command_timeout': 0.0}
SCHEDULE = """\
- {kind: torque_loss, axis: x, start: 0.3, factor: 0.7}
- {kind: driver_open, axis: z, start: 0.45}
- {kind: jam, axis: y, start: 0.2, end: 0.5}
- {kind: pot_offset, axis: x, start: 0.6, volts: 0.05}
- {kind: pot_noise, axis: y, start: 0.1, std: 0.01}
"""
START = (0.1, 0.1, 0.0)
U = (14.0, 1.0, 4.0)
SENSOR = {'sensor_noise_std': 0.005, 'seed': 11}


@pytest.mark.transelevator_sim(dict(LOCKSTEP, faults=SCHEDULE, initial_position=list(START),
                                    **SENSOR))
def test_a_schedule_from_a_params_file_gives_simulates_trajectory_and_readings(
        transelevator_sim):
    sim = transelevator_sim
    sim.advance(1.0, U)
    offline = run(TranselevatorModel(), InputSchedule(np.array([0.0]), np.array([U])), 1.0,
                  0.001, START, Machine(noise_std=0.005, seed=11), 100.0,
                  parse_faults(SCHEDULE))
    np.testing.assert_allclose([s.position for s in sim.states], offline.states[:, 0::3],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.velocity for s in sim.states], offline.states[:, 1::3],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose([p.values for p in sim.pots], offline.outputs, rtol=0, atol=1e-9)
    values, _ = sim.next_diagnostic_status('simulation')
    assert 'torque_loss x factor=0.7 from 0.3 s' in values['active faults']
    assert 'jam' not in values['active faults'], 'ended at 0.5 s'
    assert 'jam y from 0.2 s to 0.5 s' in values['fault schedule']
    assert sim.states[-1].position[1] == 0.0, 'the lift fell onto its stop'


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_faults_set_at_run_time_apply_from_their_start_and_malformed_ones_are_refused(
        transelevator_sim):
    sim = transelevator_sim
    sim.advance(0.2, (0.0, 0.0, 2.0))
    result = sim.set_parameters({'faults': '[{kind: jam, axis: y, start: 0.3, volts: 1}]'})[0]
    assert not result.successful and 'unknown key(s) volts' in result.reason
    result = sim.set_parameters({'faults': '[{kind: jam, axis: y start: 0.3}]'})[0]
    assert not result.successful and 'not valid YAML' in result.reason
    assert sim.get_parameters('faults') == {'faults': ''}
    result = sim.set_parameters({'faults': '[{kind: jam, axis: y, start: 0.3}]'})[0]
    assert result.successful, result.reason
    sim.advance(0.6)
    held = [s.position[2] for s in sim.states if s.t >= 0.3]
    assert held[0] > 0.0 and all(q == held[0] for q in held), 'jammed at 0.3 s'
    assert sim.set_parameters({'faults': ''})[0].successful
    sim.advance(0.8)
    assert sim.states[-1].position[2] > held[0] + 0.01, 'healthy again: the fork moves on'


def test_a_schedule_on_the_command_line_is_a_double_quoted_yaml_string(
        transelevator_sim_factory):
    sim = transelevator_sim_factory(LOCKSTEP, arguments=[
        '--ros-args', '-p', 'faults:="[{kind: pot_open, axis: x, start: 0.1}]"'])
    sim.advance(0.2, (10.0, 0.0, 0.0))
    assert sim.states[-1].position[0] > 0.0
    assert all(p.values[0] == 0.0 for p in sim.pots if p.t >= 0.1)
    assert sim.get_parameters('faults') == {'faults': '[{kind: pot_open, axis: x, start: 0.1}]'}
