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

"""A fleet in the test process: cranes that do not cross-talk, pause and rejoin, start checks."""

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_helpers import ros_context, spin_until
from sim_probe import SimProbe

from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.core.simulation import Simulation
from transelevator_ros.nodes.fleet_node import Fleet
from transelevator_ros.nodes.sim_parameters import StartupError

TIMEOUT = 60.0
START = [0.1, 0.0, 0.02]
"""Initial position of aisle3 (x z y, m): at rest, the lift on its lower stop."""


def seconds(stamp) -> float:
    """Return a builtin_interfaces/Time in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


@pytest.fixture
def fleet():
    """Yield a running fleet of 3 cranes, an executor spinning it, and a probe per crane."""
    with ros_context() as context:
        fleet = Fleet(context=context, cranes=3, overrides=[
            Parameter('publish_rate', value=50.0), Parameter('command_timeout', value=0.0),
            Parameter('real_time_factor', value=2.0), Parameter('diagnostics_rate', value=5.0)],
            crane_overrides={3: [Parameter('initial_position', value=START)]})
        executor = SingleThreadedExecutor(context=context)
        for node in fleet.nodes:
            executor.add_node(node)
        probes = {k: SimProbe(context, f'/aisle{k}') for k in (1, 2, 3)}
        for probe in probes.values():
            executor.add_node(probe.node)
        fleet.start()
        assert all(p.wait_connected(executor, TIMEOUT) for p in probes.values())
        yield fleet, executor, probes
        fleet.stop()
        executor.shutdown()
        for probe in probes.values():
            probe.destroy()
        fleet.destroy()


def positions(probe):
    """Return the joint positions of every sample received, array (n, 3)."""
    return np.array([list(m.position) for _, m in probe.joints])


def test_each_crane_answers_only_its_own_commands_services_and_parameters(fleet):
    _, executor, probes = fleet
    probes[2].send(0, 12.0)
    assert spin_until(executor, lambda: probes[2].joints[-1][1].position[0] > 0.01, TIMEOUT)
    assert np.all(positions(probes[1]) == 0.0), 'aisle1 stays at rest at 0'
    assert np.all(positions(probes[3]) == START), 'aisle3 stays at rest where it started'
    results = probes[3].set_parameters(executor, [Parameter('voltage_limit',
                                                            value=[5.0, 5.0, 5.0])])
    assert results.results[0].successful
    limits = {k: list(p.get_parameters(executor, ['voltage_limit'])[0].double_array_value)
              for k, p in probes.items()}
    assert limits == {1: [24.0] * 3, 2: [24.0] * 3, 3: [5.0] * 3}
    markers = probes[2].get_parameters(executor, ['publish_markers'])[0].bool_value
    assert markers is False, 'no markers in a fleet unless asked'
    refused = probes[1].set_parameters(executor, [Parameter('real_time_factor', value=1.0)])
    assert not refused.results[0].successful and 'fleet' in refused.results[0].reason
    assert probes[2].reset(executor).success
    assert spin_until(executor, lambda: probes[2].joints[-1][1].position[0] == 0.0, TIMEOUT)
    assert np.all(positions(probes[3]) == START) and np.all(positions(probes[1]) == 0.0)
    names = {k: f'/aisle{k}/transelevator_sim: simulation' for k in probes}
    assert spin_until(executor, lambda: all(probes[1].latest_diagnostics(n)[0] is not None
                                            for n in names.values()), TIMEOUT)
    counts = {k: probes[k].latest_diagnostics(f'/aisle{k}/transelevator_sim: axis x')[0]
              ['commands received'] for k in probes}
    assert counts == {1: '0', 2: '1', 3: '0'}
    assert probes[1].node.count_publishers('/clock') == 1, 'one /clock for the fleet'
    assert ('transelevator_sim', '/aisle3') in probes[1].node.get_node_names_and_namespaces()


def test_a_paused_crane_rejoins_the_fleets_time_from_the_state_it_froze_in(fleet):
    _, executor, probes = fleet
    probes[1].send(0, 12.0)
    assert spin_until(executor, lambda: probes[1].joints[-1][1].position[0] > 0.01, TIMEOUT)
    paused = probes[1].pause(executor, True)
    frozen = float(paused.message.split()[-2])
    spin_until(executor, lambda: False, 0.2)
    before = len(probes[1].joints)
    x_before = probes[1].joints[-1][1].position[0]
    assert spin_until(executor, lambda: seconds(probes[2].joints[-1][1].header.stamp)
                      > frozen + 1.0, TIMEOUT), 'the fleet goes on'
    assert len(probes[1].joints) == before, 'a paused crane publishes nothing'
    resumed = float(probes[1].pause(executor, False).message.split()[-2])
    assert resumed > frozen + 1.0, 'resumed at the fleet time'
    assert spin_until(executor, lambda: len(probes[1].joints) > before + 3, TIMEOUT)
    after = [m for _, m in probes[1].joints[before:]]
    assert seconds(after[0].header.stamp) == pytest.approx(resumed, abs=1e-9)
    assert after[0].position[0] >= x_before and after[0].velocity[0] > 0.0, 'the frozen state'
    # in integer ns: the rejoin step is any physics step, so stamp x 50 Hz may be n + 0.5
    # (resumed at 1.850 s: 92.5, 93.5, ... which round() takes to 92, 94, 94, 96)
    gaps = np.diff([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in after])
    assert np.all(gaps == 20_000_000), 'the grid restarts at the rejoin step, 50 Hz from it'
    latest = seconds(probes[2].joints[-1][1].header.stamp)
    assert abs(seconds(after[-1].header.stamp) - latest) < 0.5, 'on the fleet time again'


def test_a_fleet_refuses_cranes_that_disagree_on_its_time_and_impossible_settings():
    with ros_context() as context:
        with pytest.raises(StartupError, match=r'physics_rate .*/aisle2 has 500'):
            Fleet(context=context, cranes=2,
                  crane_overrides={2: [Parameter('physics_rate', value=500.0)]})
        with pytest.raises(StartupError, match=r'cranes must be an integer in \[1, 1000\]'):
            Fleet(context=context, cranes=0)
        with pytest.raises(StartupError, match=r'/aisle1/transelevator_sim: .*initial'):
            Fleet(context=context, cranes=1,
                  overrides=[Parameter('initial_position', value=[0.0, 0.0, 5.0])])
        with pytest.raises(StartupError, match=r"namespace '/bad-name1'"):
            Fleet(context=context, cranes=1, prefix='bad-name')
        nested = Fleet(context=context, cranes=2, prefix='/warehouse/aisle/')
        names = [crane.get_fully_qualified_name() for crane in nested.cranes]
        nested.destroy()
        assert names == ['/warehouse/aisle1/transelevator_sim',
                         '/warehouse/aisle2/transelevator_sim']


def test_skipping_steps_keeps_the_state_and_applies_what_fell_due_at_the_new_step():
    model = TranselevatorModel(TranselevatorParams())
    sim = Simulation(model, 1000.0, (0.1, 0.0, 0.0))
    sim.command([5.0, None, None], 10)
    sim.advance_to(20)
    state = sim.x.copy()
    sim.command([None, None, 3.0], 50, immediate=False)
    sim.drain_applied()
    sim.skip_to(400)
    assert sim.step == 400 and np.array_equal(sim.x, state)
    assert sim.drain_applied() == [(400, (5.0, 0.0, 3.0))]
    assert sim.late_commands == 1
    sim.skip_to(300)
    assert sim.step == 400, 'never back'
