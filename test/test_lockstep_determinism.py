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
Lockstep is deterministic: the same inputs and seed give bit-identical recordings, on any load.

Runs are compared with ``==`` on values and stamps, once on the machine as it is and once
beside two busy loops (one per core) started by the test itself.
"""

import importlib.util
from pathlib import Path

import numpy as np
import psutil

from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.simulation import Simulation
from transelevator_ros.testing import between, busy_loops

SCHEDULE = [(0.0, (14.0, 10.0, 4.0)), (0.5, (-30.0, 0.0, -2.0)), (1.0, (0.0, 10.0, 2.5)),
            (1.53, (6.0, 11.0, 0.0))]
"""Stamped commands (s, U1 U2 U3); -30 V is clamped to the 24 V limit."""
NOISY = {'lockstep': True, 'sensor_noise_std': 0.005, 'adc_bits': 12, 'seed': 7}
END = 2.0
CONTROLLED = {'lockstep': True, 'publish_rate': 50.0}
EXAMPLE = Path(__file__).resolve().parent.parent / 'examples' / 'proportional_controller.py'


def example_controller():
    """Return the ProportionalController class of examples/ (not an installed module)."""
    spec = importlib.util.spec_from_file_location('proportional_controller', EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.ProportionalController


def scheduled_run(factory):
    """Drive a noisy crane through SCHEDULE to END; return its joint states, pots, inputs."""
    sim = factory(NOISY)
    sim.run_schedule(SCHEDULE, END)
    recording = (between(sim.states, until=END), between(sim.pots, until=END),
                 between(sim.applied, until=END))
    sim.close()
    return recording


def controlled_run(factory, end: float):
    """Let the example controller drive a crane to ``end`` s; return its joint states."""
    sim = factory(CONTROLLED)
    sim.start_turns(example_controller()(context=sim.context))
    sim.wait_until(end)
    recording = between(sim.states, until=end)
    sim.close()
    return recording


def test_a_stamped_schedule_gives_bit_identical_recordings_quiet_and_loaded(
        transelevator_sim_factory):
    quiet = scheduled_run(transelevator_sim_factory)
    with busy_loops(2) as loops:
        loaded = scheduled_run(transelevator_sim_factory)
        assert all(psutil.Process(pid).is_running() for pid in loops), 'the load was on'
    assert quiet == loaded, 'joint states, pots and applied voltages, values and stamps'
    states, pots, applied = quiet
    assert [s.stamp for s in states] == [k * 10_000_000 for k in range(201)]
    assert [p.stamp for p in pots] == [s.stamp for s in states]
    assert (500_000_000, (-24.0, 0.0, -2.0)) in [(r.stamp, r.values) for r in applied]
    assert len({p.values for p in pots}) > 100, 'noisy, and the noise is the same'


def test_the_example_controller_takes_the_same_turns_quiet_and_loaded(
        transelevator_sim_factory):
    quiet = controlled_run(transelevator_sim_factory, 3.0)
    with busy_loops(2):
        loaded = controlled_run(transelevator_sim_factory, 3.0)
    assert quiet == loaded, 'joint states identical, values and stamps'
    assert len(quiet) == 3 * 50 + 2, 'the start sample twice (connect, start), then 150 turns'


def test_turn_taking_over_dds_equals_the_same_closed_loop_run_on_the_core(
        transelevator_sim_factory):
    recorded = controlled_run(transelevator_sim_factory, 2.0)
    core = Simulation(TranselevatorModel(), 1000.0)
    km = np.array([axis.torque_constant for axis in core.model.params.axes])
    expected = [(0, tuple(core.x[0::3]))]
    for step in range(0, 2000, 20):
        u1 = max(-24.0, min(24.0, 2000.0 * (0.2 - float(core.x[0]))))
        core.command([u1, 0.0, 0.0], step)
        state = core.advance_to(step + 20, [step + 20])[0]
        expected.append((step + 20, tuple(state[0::3]), tuple(state[1::3]),
                         tuple(state[2::3] * km)))
    got = [(round(s.stamp / 1e6),) + (s.position, s.velocity, s.effort) for s in recorded[2:]]
    assert got == expected[1:], 'bit for bit: lockstep adds nothing of its own'
    assert recorded[0].position == recorded[1].position == expected[0][1]
