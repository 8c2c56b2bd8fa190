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
The example controller against the crane, in lockstep: the pytest test to copy for your own.

The ``transelevator_sim`` fixture (installed with the package) starts a sim_node process on a
domain of this test's own and stops it afterwards.  In lockstep the crane and the controller
take turns, so simulated times and values do not depend on the machine's load.
"""

from proportional_controller import ProportionalController
import pytest
from transelevator_ros.testing import between

LOCKSTEP = {'lockstep': True, 'publish_rate': 50.0}
"""Turn by turn, a sample (and a command) every 20 ms of simulated time."""

TARGET = 0.2
END = 9.0


def drive_to_target(sim) -> float:
    """Start the controller against ``sim``; return the simulated time x is within 1 mm."""
    controller = ProportionalController(context=sim.context)
    sim.start_turns(controller)
    return sim.wait_for(lambda: abs(sim.latest_position[0] - TARGET) < 0.001, sim_timeout=20.0)


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_the_controller_brings_x_to_0_2_m_in_7_s_without_overshoot(transelevator_sim):
    sim = transelevator_sim
    arrival = drive_to_target(sim)
    assert 6.8 <= arrival <= 7.1, f'arrived at {arrival} s'
    final = sim.wait_until(END)
    assert final.t == END
    assert abs(final.position[0] - TARGET) < 1e-4, 'final error under 0.1 mm'
    assert max(s.position[0] for s in sim.states) <= TARGET + 1e-6, 'no overshoot'
    assert final.position[1:] == (0.0, 0.0), 'lift and fork stayed on their lower stops'


def test_two_runs_give_the_same_joint_states_bit_for_bit(transelevator_sim_factory):
    runs = []
    for _ in range(2):
        sim = transelevator_sim_factory(LOCKSTEP)
        drive_to_target(sim)
        sim.wait_until(END)
        runs.append(between(sim.states, until=END))
        sim.close()
    assert len(runs[0]) == END * 50 + 2, 'the start sample twice (connect, start), then 450'
    assert runs[0] == runs[1], 'values and stamps identical'
