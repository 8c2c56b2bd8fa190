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
sim_node over real DDS in lockstep: physics, outputs, reset, parameters, sensor, the core.

Each test starts a sim_node process with the public ``transelevator_sim`` fixture and drives
it turn by turn or by stamped schedule, so every sample arrives and simulated times and values
are exact on any load: the topics are compared sample for sample with the offline simulator.
"""

import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_helpers import ros_context

from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.core.simulation import Simulation
from transelevator_ros.nodes.sim_node import TranselevatorSimulator
from transelevator_ros.nodes.sim_parameters import StartupError
from transelevator_ros.testing import between
from transelevator_ros.tools.simulate import constant_schedule, InputSchedule, run

PAPER_U = (14.0, 10.0, 4.0)
LOCKSTEP = {'lockstep': True, 'command_timeout': 0.0}
PARAMS = TranselevatorParams()
KM = np.array([axis.torque_constant for axis in PARAMS.axes])
VOMAX = np.array([axis.pot_max_voltage for axis in PARAMS.axes])
TRAVEL = np.array([axis.travel for axis in PARAMS.axes])


def stamps(samples):
    """Stamps of samples, int ns."""
    return [s.stamp for s in samples]


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_a_step_response_over_the_topics_equals_the_offline_simulator(transelevator_sim):
    sim = transelevator_sim
    last = sim.advance(1.2, PAPER_U)
    assert last.t == 1.2
    assert stamps(sim.states) == [k * 10_000_000 for k in range(121)], 'every 10 ms, no loss'
    assert stamps(sim.pots) == stamps(sim.states)
    assert [(r.t, r.values) for r in sim.applied] == [(0.0, (0.0, 0.0, 0.0)), (0.0, PAPER_U)]
    reference = run(TranselevatorModel(), constant_schedule(PAPER_U), 1.2, 0.001,
                    output_rate=100.0)
    states = reference.states
    np.testing.assert_allclose([s.position for s in sim.states], states[:, 0::3], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose([s.velocity for s in sim.states], states[:, 1::3], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose([s.effort for s in sim.states], states[:, 2::3] * KM,
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose([p.values for p in sim.pots], reference.outputs, rtol=1e-9,
                               atol=1e-12)
    assert last.position[0] > 0.01 and last.position[2] > 0.1, 'x and y moved'


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_pot_voltages_are_vomax_q_over_qmax_and_equal_the_per_axis_topics(transelevator_sim):
    from std_msgs.msg import Float64

    from transelevator_ros.nodes.qos import lossless_qos
    sim = transelevator_sim
    axis = [[], [], []]
    for k, name in enumerate('xzy'):
        sim.node.create_subscription(Float64, f'{name}/pot_voltage',
                                     lambda m, k=k: axis[k].append(m.data), lossless_qos())
    sim.wait_matched()
    start = len(sim.pots)
    sim.advance(0.6, (24.0, 0.0, 3.0))
    sim.spin_until(lambda: min(len(values) for values in axis) >= 60, message='per-axis pots')
    positions = np.array([s.position for s in sim.states])
    pots = np.array([p.values for p in sim.pots])
    np.testing.assert_allclose(pots, VOMAX * positions / TRAVEL, rtol=1e-12, atol=1e-15)
    assert [tuple(v) for v in zip(*axis)] == [p.values for p in sim.pots[start:]], \
        'x/pot_voltage, z/..., y/... equal pot_voltages sample for sample'
    assert len(axis[0]) == 60
    assert positions[-1, 0] > 0.0 and positions[-1, 2] > 0.0
    assert sim.latest_state.names == ('x_travel', 'z_lift', 'y_fork')
    efforts = np.array([s.effort for s in sim.states])
    assert np.all(np.isfinite(efforts)) and efforts[:, 0].max() > 1.0, 'km1 i1 pushes x'


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_the_lift_rises_to_its_upper_stop_under_10_v_and_sinks_back_to_its_lower_one(
        transelevator_sim):
    sim = transelevator_sim
    sim.advance(0.3, (0.0, 10.0, 0.0))
    lift = [(s.t, s.position[1], s.velocity[1]) for s in sim.states]
    top = next(t for t, z, _ in lift if z == 0.29)
    assert 0.05 <= top <= 0.15, f'at the upper stop at {top} s (km2 = 1e3: about 0.1 s)'
    assert all(z == 0.29 and v == 0.0 for t, z, v in lift if t >= top), 'held there'
    values, _ = sim.next_diagnostic_status('axis z')
    assert values['mode'] == 'held at upper bound' and values['held at bound'] == 'true'
    assert float(values['input voltage [V]']) == 10.0
    sim.advance(2.0, (0.0, 0.0, 0.0))
    sinking = [s.velocity[1] for s in between(sim.states, since=0.31)]
    assert -0.4 < min(sinking) < -0.25, 'sinks at about 0.33 m/s, braked by the back-EMF'
    assert sim.latest_state.position[1] == 0.0 and sim.latest_state.velocity[1] == 0.0
    values, _ = sim.next_diagnostic_status('axis z')
    assert values['mode'] == 'held at lower bound'
    assert all(s.position[0] == 0.0 for s in sim.states), 'x never moved'


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_the_end_stops_hold_the_fork_at_its_travel_and_at_zero(transelevator_sim):
    sim = transelevator_sim
    last = sim.advance(1.0, (0.0, 0.0, 24.0))
    assert last.position[2] == 0.23 and last.velocity[2] == 0.0
    assert sim.latest_pots[2] == 2.0
    assert max(s.position[2] for s in sim.states) == 0.23
    last = sim.advance(2.0, (0.0, 0.0, -24.0))
    assert last.position[2] == 0.0 and last.velocity[2] == 0.0
    assert min(s.position[2] for s in sim.states) == 0.0 and sim.latest_pots[2] == 0.0


@pytest.mark.transelevator_sim(dict(LOCKSTEP, initial_position=[0.1, 0.0, 0.05]))
def test_reset_returns_to_the_initial_position_with_commands_zeroed(transelevator_sim):
    sim = transelevator_sim
    assert sim.states[0].position == (0.1, 0.0, 0.05)
    sim.advance(0.5, (24.0, 0.0, 24.0))
    assert sim.latest_position[0] > 0.1 and sim.latest_position[2] > 0.1, 'it had moved'
    assert sim.reset() == 0.5, 'simulated time does not rewind'
    reset = sim.states[-1]
    assert (reset.t, reset.position, reset.velocity, reset.effort) == (
        0.5, (0.1, 0.0, 0.05), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    sim.spin_until(lambda: sim.applied[-1].t >= 0.5, message='the applied record of the reset')
    assert (sim.applied[-1].t, sim.applied[-1].values) == (0.5, (0.0, 0.0, 0.0))
    after = sim.advance(0.7)
    assert stamps(between(sim.states, since=0.5)) == [500_000_000] + [
        round((0.5 + 0.01 * k) * 1e9) for k in range(21)], 'the grid restarts at the reset'
    assert after.position == (0.1, 0.0, 0.05) and after.velocity == (0.0, 0.0, 0.0)


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_in_lockstep_the_crane_waits_and_a_voltage_cmd_moves_it_one_period(transelevator_sim):
    sim = transelevator_sim
    values, _ = sim.next_diagnostic_status('simulation', count=3)
    assert values['simulated time [s]'] == '0.000000' and values['lockstep'] == 'true'
    assert stamps(sim.states) == [0], 'nothing published without a command'
    sample = sim.step((0.0, 0.0, 5.0))
    assert sample.t == 0.01 and sample.velocity[2] > 0.0
    values, _ = sim.next_diagnostic_status('simulation', count=2)
    assert values['simulated time [s]'] == '0.010000'
    assert stamps(sim.states) == [0, 10_000_000]


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_stamped_commands_apply_at_their_stamp_and_late_ones_on_arrival(transelevator_sim):
    sim = transelevator_sim
    sim.run_schedule([(0.0123, (0.0, 0.0, 5.0))], 0.1)
    # applied_voltages is a topic of its own: its record may come after the samples
    sim.spin_until(lambda: sim.applied and sim.applied[-1].stamp >= 13_000_000,
                   message='the applied record of the schedule')
    assert (sim.applied[-1].stamp, sim.applied[-1].values) == (13_000_000, (0.0, 0.0, 5.0)), \
        'rounded up to the physics grid'
    sim.send_stamped(0.05, (0.0, 0.0, 1.0))  # in the past: applies at the current step
    sim.run_schedule([], 0.2, window=2)
    sim.spin_until(lambda: sim.applied[-1].stamp >= 120_000_000,
                   message='the applied records of the late command and the schedule')
    assert [(r.stamp, r.values) for r in sim.applied[-2:]] == [
        (100_000_000, (0.0, 0.0, 1.0)), (120_000_000, (0.0, 0.0, 5.0))], \
        'the late command at 0.1 s, then the schedule held from the window edge'
    values, _ = sim.next_diagnostic_status('simulation')
    assert values['late stamped commands'] == '1'
    reference = run(TranselevatorModel(), InputSchedule(
        np.array([0.0, 0.013, 0.1, 0.12]), np.array(
            [[0.0] * 3, [0.0, 0.0, 5.0], [0.0, 0.0, 1.0], [0.0, 0.0, 5.0]])), 0.2, 0.001,
        output_rate=100.0)
    np.testing.assert_allclose([s.position for s in sim.states], reference.states[:, 0::3],
                               rtol=1e-9, atol=1e-12)


REJECTED = [
    ([Parameter('x.mass', value=-1.0)], 'out of range'),
    ([Parameter('x.mass', value='heavy')], 'Wrong parameter type'),
    ([Parameter('y.travel', value=0.1)], 'beyond the new travel'),
    ([Parameter('initial_position', value=[1.0, 0.0, 0.0])], 'outside its travel'),
    ([Parameter('publish_rate', value=5000.0)], 'exceeds physics_rate'),
    ([Parameter('physics_rate', value=500.0)], 'read-only'),
    ([Parameter('lockstep', value=False)], 'read-only'),
    ([Parameter('voltage_limit', value=[1.0, 2.0])], 'voltage_limit'),
    ([Parameter('joint_names', value=['a', 'a', 'b'])], 'joint_names'),
    ([Parameter('output_map', value='linear')], 'output_map'),
]


@pytest.mark.transelevator_sim(LOCKSTEP)
def test_rejected_parameters_change_nothing_and_accepted_ones_rebuild_the_model(
        transelevator_sim):
    sim = transelevator_sim
    sim.advance(1.0, (0.0, 0.0, 24.0))
    assert sim.latest_position[2] == 0.23
    for parameters, reason in REJECTED:
        result = sim.set_parameters(parameters)[0]
        assert not result.successful, parameters
        assert reason in result.reason, result.reason
    result = sim.set_parameters_atomically({'x.mass': 5.0, 'z.travel': -2.0})
    assert not result.successful, 'all or nothing: one bad value rejects the good one too'
    assert sim.get_parameters('x.mass', 'y.travel', 'z.travel') == {
        'x.mass': 2.902, 'y.travel': 0.23, 'z.travel': 0.29}
    assert sim.set_parameters([Parameter('x.mass', value=3)])[0].successful
    assert sim.get_parameters('x.mass') == {'x.mass': 3.0}, 'an integer is taken as a double'
    result = sim.set_parameters_atomically({'x.mass': 5.8, 'y.pot_max_voltage': 4.0})
    assert result.successful, result.reason
    sample = sim.step()
    assert sample.position[2] == 0.23, 'the state is kept'
    assert sim.latest_pots[2] == 4.0, 'the new Vomax applies to the same fork position'
    assert sim.get_parameters('x.mass') == {'x.mass': 5.8}


SENSOR = dict(LOCKSTEP, initial_position=[0.2, 0.0, 0.1], sensor_noise_std=0.01, adc_bits=8,
              seed=42)


def test_sensor_noise_and_adc_are_seeded_and_quantised(transelevator_sim_factory):
    one, other = transelevator_sim_factory(SENSOR), transelevator_sim_factory(SENSOR)
    for sim in (one, other):
        sim.advance(0.2)
    assert one.pots == other.pots, 'the same seed, the same noise: values and stamps'
    first = [p.values[0] for p in one.pots]
    assert one.reset() == 0.2
    one.advance(0.4)
    assert [p.values[0] for p in between(one.pots, since=0.2)][-21:] == first, \
        'a reset restarts the noise sequence'
    levels = np.array(first) / VOMAX[0] * 255
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-9)
    ideal = VOMAX[0] * 0.2 / TRAVEL[0]
    assert len(set(first)) > 1, 'noisy'
    assert max(abs(v - ideal) for v in first) < 0.06


def test_the_simulation_core_splits_runs_at_commands_and_watchdog_expiries():
    core = Simulation(TranselevatorModel(), 1000.0, (0.0, 0.0, 0.0), command_timeout=0.05)
    core.command([None, None, 4.0], 10)
    core.command([14.0, None, None], 30)
    core.command([None, None, 2.0], 30)
    core.advance_to(200)
    reference = run(TranselevatorModel(), InputSchedule(
        np.array([0.0, 0.01, 0.03, 0.08]), np.array(
            [[0.0] * 3, [0.0, 0.0, 4.0], [14.0, 0.0, 2.0], [0.0] * 3])), 0.2, 0.001)
    np.testing.assert_allclose(core.x, reference.states[200], rtol=1e-12, atol=1e-15)
    assert core.timed_out == [True, False, True]
    assert core.drain_applied() == [(0, (0.0, 0.0, 0.0)), (10, (0.0, 0.0, 4.0)),
                                    (30, (14.0, 0.0, 2.0)), (80, (0.0, 0.0, 0.0))]
    core.command([None, 1.0, None], 5)  # in the past: applies from the current step
    assert core.pending_count() == 1
    core.rebase(150)
    core.reset((0.1, 0.0, 0.0))
    assert core.pending_count() == 0 and list(core.u) == [0.0, 0.0, 0.0]
    core.x[1] = 0.01
    core.set_model(TranselevatorModel(TranselevatorParams().with_flat({'x.travel': 0.05})))
    assert core.x[0] == 0.05 and core.x[1] == 0.0, 'put on the shortened end stop, at rest'


def test_an_axis_has_settled_only_at_rest_for_good_under_the_input_it_has():
    core = Simulation(TranselevatorModel(), 1000.0, (0.0, 0.0, 0.0), command_timeout=0.5)
    assert [core.settled(k) for k in range(3)] == [True, True, True], 'at rest, 0 V'
    core.command([14.0, 10.0, None], 0)
    core.advance_to(400)
    assert core.x[4] == 0.0 and core.modes()[1] == 1, 'the lift holds its upper stop'
    assert core.settled(1), '10 V keeps it there for good'
    assert not core.settled(0), 'the travel axis moves'
    core.advance_to(501)  # the watchdog cut both to 0 V at step 500
    assert core.timed_out[:2] == [True, True] and core.x[4] == 0.0 and core.x[3] == 0.29
    assert not core.settled(1), 'on its upper stop with a decaying current: it will fall'
    falling = []
    while core.modes()[1] != -1:
        core.advance_to(core.step + 1)
        falling.append(core.settled(1))
    assert not any(falling[:-1]) and falling[-1], 'settled once it lands on the lower stop'
    core.advance_to(core.step + 6000)
    assert abs(core.x[1]) <= 1e-9 and core.settled(0), 'the travel axis coasts to rest: settled'


def test_an_impossible_initial_position_stops_the_node_from_starting():
    with ros_context() as context:
        with pytest.raises(StartupError, match='initial position of axis y = 0.3 m is outside'):
            TranselevatorSimulator(context=context, parameter_overrides=[
                Parameter('initial_position', value=[0.0, 0.0, 0.3])])
        with pytest.raises(StartupError, match='x.mass must be a double, got string'):
            TranselevatorSimulator(context=context, parameter_overrides=[
                Parameter('x.mass', value='heavy')])
        sim = TranselevatorSimulator(context=context, parameter_overrides=[
            Parameter('x.mass', value=3), Parameter('initial_position', value=[0, 0, 0])])
        assert sim.get_parameter('x.mass').value == 3.0, 'an integer is accepted for a double'
        sim.destroy_node()
