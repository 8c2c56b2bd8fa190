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
sim_node in the test process: real rclpy nodes over real DDS, a private Context per test.

Every check goes over the node's topics, services and parameter services; the node object is
only looked at to know when a command has arrived and from which step it acts, so that the
topic data can be compared sample for sample with the offline simulator.
"""

import math
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_helpers import make_executor, ros_context, SimProbe, spin_for, spin_until

from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.nodes.sim_node import SimulationCore, StartupError, TranselevatorSimulator
from transelevator_ros.tools.simulate import InputSchedule, run

TIMEOUT = 30.0
PAPER_U = (14.0, 10.0, 4.0)


@pytest.fixture
def ros():
    """Yield a private context, one executor and a list of nodes destroyed afterwards."""
    with ros_context() as context:
        executor = make_executor(context)
        nodes = []
        yield context, executor, nodes
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()


def start(ros, namespace='', **params):
    """Start a sim_node with ``params`` and a probe beside it; wait until they see each other."""
    context, executor, nodes = ros
    overrides = [Parameter(name.replace('__', '.'), value=value)
                 for name, value in params.items()]
    sim = TranselevatorSimulator(context=context, namespace=namespace or '/',
                                 parameter_overrides=overrides)
    probe = SimProbe(context, namespace)
    nodes.extend([sim, probe.node])
    executor.add_node(sim)
    executor.add_node(probe.node)
    assert probe.wait_connected(executor, TIMEOUT), 'probe and sim_node did not connect'
    return sim, probe


def stamp_step(message, rate=1000.0):
    """Physics step of a JointState stamped in simulated time (publish_clock)."""
    stamp = message.header.stamp
    return round((stamp.sec + stamp.nanosec * 1e-9) * rate)


def start_paused_with(ros, probe, sim, voltages):
    """Pause, send ``voltages`` on all axes, wait until they arrived; return the pause step."""
    _, executor, _ = ros
    assert probe.pause(executor, True).success
    before = list(sim._received)
    for k, value in enumerate(voltages):
        if value is not None:
            probe.send(k, value)
    expected = [b + (v is not None) for b, v in zip(before, voltages)]
    assert spin_until(executor, lambda: sim._received == expected, TIMEOUT)
    spin_for(executor, 0.1)
    probe.clear()
    return sim.core.step


def offline(voltages_from_step, steps, initial_position=(0.0, 0.0, 0.0)):
    """Offline simulator run of piecewise-constant voltages [(from step, (U1 U2 U3)), ...]."""
    times = np.array([s / 1000.0 for s, _ in voltages_from_step])
    values = np.array([u for _, u in voltages_from_step], dtype=float)
    return run(TranselevatorModel(), InputSchedule(times, values), steps / 1000.0, 0.001,
               initial_position)


def test_a_step_response_over_the_topics_equals_the_offline_simulator(ros):
    _, executor, _ = ros
    sim, probe = start(ros, publish_clock=True, command_timeout=0.0)
    start_step = start_paused_with(ros, probe, sim, PAPER_U)
    assert probe.pause(executor, False).success
    assert spin_until(executor, lambda: len(probe.joints) >= 120, TIMEOUT)
    assert probe.pause(executor, True).success
    spin_for(executor, 0.2)
    steps = [stamp_step(message) - start_step for _, message in probe.joints]
    reference = offline([(0, PAPER_U)], steps[-1])
    positions = np.array([list(message.position) for _, message in probe.joints])
    velocities = np.array([list(message.velocity) for _, message in probe.joints])
    assert steps[0] >= 0
    assert np.all(np.diff(steps) == 10), 'samples every 10 ms of simulated time, none lost'
    np.testing.assert_allclose(positions, reference.states[steps][:, 0::3], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(velocities, reference.states[steps][:, 1::3], rtol=1e-9,
                               atol=1e-12)
    pot = np.array([[value for _, value in series[:len(steps)]] for series in probe.pot]).T
    np.testing.assert_allclose(pot, reference.outputs[steps], rtol=1e-9, atol=1e-12)
    assert positions[-1, 0] > 0.01 and positions[-1, 2] > 0.1, 'x and y moved'


def test_potentiometer_voltage_is_vomax_q_over_qmax_of_the_joint_position(ros):
    _, executor, _ = ros
    sim, probe = start(ros, command_timeout=0.0)
    start_paused_with(ros, probe, sim, (24.0, 0.0, 3.0))
    assert probe.pause(executor, False).success
    assert spin_until(executor, lambda: len(probe.joints) >= 50, TIMEOUT)
    assert probe.pause(executor, True).success
    spin_for(executor, 0.2)
    params = TranselevatorParams()
    count = len(probe.joints)
    positions = np.array([list(message.position) for _, message in probe.joints])
    for k, axis in enumerate(params.axes):
        pot = np.array([value for _, value in probe.pot[k][:count]])
        np.testing.assert_allclose(pot, axis.pot_max_voltage * positions[:, k] / axis.travel,
                                   rtol=1e-12, atol=1e-15)
    assert positions[-1, 0] > 0.0 and positions[-1, 2] > 0.0
    names = list(probe.joints[-1][1].name)
    assert names == ['x_travel', 'z_lift', 'y_fork']
    km = np.array([axis.torque_constant for axis in params.axes])
    message = probe.joints[-1][1]
    assert np.all(np.isfinite(message.effort)) and message.effort[0] != 0.0
    assert message.effort[0] / km[0] == pytest.approx(sim.core.x[2], rel=1e-3)


def test_the_lift_rests_on_its_lower_bound_under_table_1(ros):
    _, executor, _ = ros
    sim, probe = start(ros, command_timeout=0.0, diagnostics_rate=10.0)
    start_paused_with(ros, probe, sim, PAPER_U)
    assert probe.pause(executor, False).success
    assert spin_until(executor, lambda: len(probe.joints) >= 60, TIMEOUT)
    assert all(value == 0.0 for _, value in probe.pot[1])
    assert all(message.position[1] == 0.0 and message.velocity[1] == 0.0
               for _, message in probe.joints)
    assert probe.joints[-1][1].effort[1] > 0.0, 'the lift motor pushes, below the weight'
    probe.diagnostics.clear()
    assert spin_until(executor, lambda: probe.latest_diagnostics('axis z')[0] is not None,
                      TIMEOUT)
    values, _ = probe.latest_diagnostics('axis z')
    assert values['held at bound'] == 'true'
    assert values['mode'] == 'held at lower bound'
    assert float(values['input voltage [V]']) == 10.0
    assert probe.latest_diagnostics('axis x')[0]['held at bound'] == 'false'


def test_the_end_stops_hold_the_fork_at_its_travel_and_at_zero(ros):
    _, executor, _ = ros
    sim, probe = start(ros, real_time_factor=5.0, command_timeout=0.0, publish_clock=True)
    probe.send(2, 24.0)
    assert spin_until(executor, lambda: probe.joints and probe.joints[-1][1].position[2] >= 0.23,
                      TIMEOUT)
    spin_for(executor, 0.3)
    last = probe.joints[-1][1]
    assert last.position[2] == 0.23 and last.velocity[2] == 0.0
    assert probe.pot[2][-1][1] == 2.0
    assert max(message.position[2] for _, message in probe.joints) == 0.23
    probe.send(2, -24.0)
    assert spin_until(executor, lambda: probe.joints[-1][1].position[2] == 0.0, TIMEOUT)
    spin_for(executor, 0.3)
    assert probe.joints[-1][1].velocity[2] == 0.0
    assert min(message.position[2] for _, message in probe.joints) == 0.0
    assert probe.pot[2][-1][1] == 0.0


def test_reset_returns_to_the_initial_position_with_commands_zeroed(ros):
    _, executor, _ = ros
    sim, probe = start(ros, initial_position=[0.1, 0.0, 0.05], command_timeout=0.0,
                       real_time_factor=5.0, publish_clock=True)
    assert probe.joints[0][1].position[0] == 0.1
    probe.send(0, 24.0)
    probe.send(2, 24.0)
    assert spin_until(executor, lambda: probe.joints[-1][1].position[2] > 0.1, TIMEOUT)
    response = probe.reset(executor)
    assert response.success and 'at simulated time' in response.message
    reset_step = round(float(response.message.split('at simulated time ')[1].split()[0]) * 1e3)

    def after_reset():
        return [message for _, message in probe.joints if stamp_step(message) > reset_step]

    assert spin_until(executor, lambda: len(after_reset()) >= 20, TIMEOUT)
    assert max(message.position[0] for _, message in probe.joints) > 0.1, 'it had moved'
    for message in after_reset():
        assert list(message.position) == [0.1, 0.0, 0.05]
        assert list(message.velocity) == [0.0, 0.0, 0.0]
        assert list(message.effort) == [0.0, 0.0, 0.0]
    assert list(sim.core.u) == [0.0, 0.0, 0.0]


def test_pause_freezes_simulated_time_and_resume_continues_it(ros):
    _, executor, _ = ros
    sim, probe = start(ros, publish_clock=True, command_timeout=0.0)
    probe.send(2, 3.0)
    assert spin_until(executor, lambda: len(probe.joints) >= 10, TIMEOUT)
    assert probe.pause(executor, True).success
    spin_for(executor, 0.1)
    frozen_step = sim.core.step
    last = stamp_step(probe.joints[-1][1])
    probe.clear()
    spin_for(executor, 0.6)
    assert probe.joints == [] and probe.clock == [], 'nothing published while paused'
    assert sim.core.step == frozen_step
    assert 'already paused' in probe.pause(executor, True).message
    assert probe.pause(executor, False).success
    assert spin_until(executor, lambda: len(probe.joints) >= 10, TIMEOUT)
    steps = [stamp_step(message) for _, message in probe.joints]
    assert steps[0] == last + 10, 'simulated time continues where it stopped'
    assert np.all(np.diff(steps) == 10)


def test_the_watchdog_drops_an_axis_to_zero_volts_after_command_timeout(ros):
    _, executor, _ = ros
    sim, probe = start(ros, publish_clock=True, command_timeout=0.2, diagnostics_rate=10.0)
    start_step = start_paused_with(ros, probe, sim, (None, None, 4.0))
    assert probe.pause(executor, False).success
    assert spin_until(executor, lambda: len(probe.joints) >= 70, TIMEOUT)
    steps = [stamp_step(message) - start_step for _, message in probe.joints]
    reference = offline([(0, (0.0, 0.0, 4.0)), (200, (0.0, 0.0, 0.0))], steps[-1])
    positions = np.array([message.position[2] for _, message in probe.joints])
    np.testing.assert_allclose(positions, reference.states[steps][:, 6], rtol=1e-9, atol=1e-12)
    assert reference.states[199, 8] > 0.05 and reference.states[-1, 7] < 0.2 * max(
        reference.states[:, 7]), 'the fork slows down once the watchdog cut the voltage'
    probe.diagnostics.clear()
    assert spin_until(executor, lambda: probe.latest_diagnostics('axis y')[0] is not None,
                      TIMEOUT)
    values, level = probe.latest_diagnostics('axis y')
    assert values['timed out'] == 'true' and float(values['input voltage [V]']) == 0.0
    assert level == b'\x01'
    assert probe.latest_diagnostics('axis x')[0]['timed out'] == 'false'


def test_non_finite_commands_are_ignored_and_huge_ones_clamped(ros):
    _, executor, _ = ros
    sim, probe = start(ros, command_timeout=0.0, voltage_limit=[24.0, 24.0, 5.0],
                       diagnostics_rate=10.0)

    def input_after(*values):
        for value in values:
            probe.send(2, value)
        spin_for(executor, 0.4)
        probe.diagnostics.clear()
        assert spin_until(executor, lambda: probe.latest_diagnostics('axis y')[0], TIMEOUT)
        return probe.latest_diagnostics('axis y')[0]

    values = input_after(3.0)
    assert float(values['input voltage [V]']) == 3.0
    values = input_after(math.nan, math.inf, -math.inf)
    assert float(values['input voltage [V]']) == 3.0, 'the last valid command stays'
    assert values['commands ignored (non-finite)'] == '3'
    values = input_after(1e308)
    assert float(values['input voltage [V]']) == 5.0 and values['clamped'] == 'true'
    values = input_after(-1e308)
    assert float(values['input voltage [V]']) == -5.0
    values = input_after(4.0)
    assert float(values['input voltage [V]']) == 4.0 and values['clamped'] == 'false'
    assert values['commands clamped'] == '2'
    assert all(np.all(np.isfinite(message.position)) for _, message in probe.joints)


def test_a_command_flood_keeps_the_queue_bounded_and_the_rate(ros):
    _, executor, _ = ros
    sim, probe = start(ros, command_timeout=0.0)
    probe.clear()
    longest = 0
    began = time.monotonic()
    for burst in range(40):
        for value in range(100):
            probe.send(burst % 3, float(value % 7) - 3.0)
        executor.spin_once(timeout_sec=0.0)
        longest = max(longest, sim.core.pending_count())
    elapsed_steps = (time.monotonic() - began) * 1000.0
    spin_for(executor, 0.5)
    assert longest <= elapsed_steps + 20, 'at most one entry per physics step not simulated'
    assert sim.core.pending_count() <= 20, 'the queue empties at every sample'
    assert len(probe.joints) > 20
    assert sum(sim._received) >= 30 and list(sim.core.u) == [-2.0, -2.0, -2.0], \
        'the newest command of each axis got through'


def test_rejected_parameters_leave_the_node_unchanged(ros):
    _, executor, _ = ros
    sim, probe = start(ros, command_timeout=0.0, real_time_factor=5.0)
    probe.send(2, 24.0)
    assert spin_until(executor, lambda: probe.joints[-1][1].position[2] == 0.23, TIMEOUT)
    cases = [
        ([Parameter('x.mass', value=-1.0)], 'out of range'),
        ([Parameter('x.mass', value='heavy')], 'Wrong parameter type'),
        ([Parameter('x.mass', value=3)], 'Wrong parameter type'),
        ([Parameter('y.travel', value=0.1)], 'beyond the new travel'),
        ([Parameter('initial_position', value=[1.0, 0.0, 0.0])], 'outside its travel'),
        ([Parameter('publish_rate', value=5000.0)], 'exceeds physics_rate'),
        ([Parameter('physics_rate', value=500.0)], 'read-only'),
        ([Parameter('voltage_limit', value=[1.0, 2.0])], 'voltage_limit'),
        ([Parameter('joint_names', value=['a', 'a', 'b'])], 'joint_names'),
        ([Parameter('output_map', value='linear')], 'output_map'),
    ]
    for parameters, reason in cases:
        result = probe.set_parameters(executor, parameters)
        assert result is not None
        assert not result.results[0].successful, parameters
        assert reason in result.results[0].reason, result.results[0].reason
    # all or nothing: one bad value in an atomic set rejects the good one too
    result = probe.set_parameters(executor, [Parameter('x.mass', value=5.0),
                                             Parameter('z.travel', value=-2.0)],
                                  atomically=True)
    assert not result.result.successful
    values = probe.get_parameters(executor, ['x.mass', 'y.travel', 'z.travel'])
    assert [v.double_value for v in values] == [2.902, 0.23, 0.29]
    assert sim.core.model.params.x.mass == 2.902
    # an accepted change rebuilds the model and keeps the state
    state = sim.core.x.copy()
    step = sim.core.step
    result = probe.set_parameters(executor, [Parameter('x.mass', value=5.8),
                                             Parameter('y.pot_max_voltage', value=4.0)],
                                  atomically=True)
    assert result.result.successful, result.result.reason
    assert sim.core.model.params.x.mass == 5.8
    assert sim.core.x[6] == state[6] == 0.23 and sim.core.step >= step
    assert spin_until(executor, lambda: probe.pot[2][-1][1] == 4.0, TIMEOUT), \
        'new Vomax applied to the same y position'


def test_two_namespaced_instances_run_side_by_side(ros):
    _, executor, _ = ros
    sim_a, probe_a = start(ros, namespace='/aisle1', command_timeout=0.0, real_time_factor=5.0)
    sim_b, probe_b = start(ros, namespace='/aisle2', command_timeout=0.0, real_time_factor=5.0,
                           initial_position=[0.2, 0.0, 0.0])
    assert sim_a.get_fully_qualified_name() == '/aisle1/transelevator_sim'
    probe_a.send(2, 24.0)
    assert spin_until(executor, lambda: probe_a.joints[-1][1].position[2] == 0.23, TIMEOUT)
    spin_for(executor, 0.2)
    assert all(list(message.position) == [0.2, 0.0, 0.0] for _, message in probe_b.joints)
    assert probe_a.joints[-1][1].position[0] == 0.0
    names = {status.name for _, message in probe_a.diagnostics for status in message.status}
    assert spin_until(executor, lambda: any(
        status.name.startswith('/aisle2/') for _, message in probe_a.diagnostics
        for status in message.status), TIMEOUT)
    names = {status.name for _, message in probe_a.diagnostics for status in message.status}
    assert '/aisle1/transelevator_sim: axis y' in names
    assert '/aisle2/transelevator_sim: axis y' in names


def test_fast_mode_publishes_clock_and_runs_faster_than_real_time(ros):
    context, executor, nodes = ros
    sim, probe = start(ros, real_time_factor=0.0, publish_clock=True, command_timeout=0.0)
    follower = SimProbe(context, '/elsewhere', depth=10, use_sim_time=True)
    nodes.append(follower.node)
    executor.add_node(follower.node)
    probe.clear()
    spin_for(executor, 2.0)
    assert len(probe.clock) > 10
    (wall0, first), (wall1, last) = probe.clock[0], probe.clock[-1]
    simulated = (last.clock.sec + last.clock.nanosec * 1e-9
                 - first.clock.sec - first.clock.nanosec * 1e-9)
    print('fast mode in the test process:', simulated / (wall1 - wall0), 'sim s per wall s')
    assert simulated / (wall1 - wall0) > 5.0, 'well faster than real time even when loaded'
    clock_steps = [round(m.clock.sec * 1000 + m.clock.nanosec * 1e-6) for _, m in probe.clock]
    assert np.all(np.diff(clock_steps) > 0) and np.all(np.diff(clock_steps) % 10 == 0)
    # a subscriber slower than the simulator loses samples in fast mode (KEEP_LAST writer)
    joint_steps = [stamp_step(message) for _, message in probe.joints]
    assert np.all(np.diff(joint_steps) > 0) and np.all(np.diff(joint_steps) % 10 == 0)
    assert max(joint_steps) <= sim.core.step, 'stamps carry the simulated time'
    assert len(set(joint_steps) & set(clock_steps)) > 5
    now = follower.node.get_clock().now().nanoseconds
    assert now >= (first.clock.sec * 10 ** 9), 'a use_sim_time node follows /clock'
    assert now <= sim.core.step * 10 ** 6 + 10 ** 9


def test_the_simulation_core_splits_runs_at_commands_and_watchdog_expiries():
    core = SimulationCore(TranselevatorModel(), 1000.0, (0.0, 0.0, 0.0), command_timeout=0.05)
    core.command(2, 4.0, 10)
    core.command(0, 14.0, 30)
    core.command(2, 2.0, 30)
    core.advance_to(200)
    reference = offline([(0, (0.0, 0.0, 0.0)), (10, (0.0, 0.0, 4.0)), (30, (14.0, 0.0, 2.0)),
                         (80, (0.0, 0.0, 0.0))], 200)
    np.testing.assert_allclose(core.x, reference.states[200], rtol=1e-12, atol=1e-15)
    assert core.timed_out == [True, False, True]
    core.command(1, 1.0, 5)  # in the past: applies from the current step
    assert core.pending_count() == 1
    core.rebase(150)
    core.reset((0.1, 0.0, 0.0))
    assert core.pending_count() == 0 and list(core.u) == [0.0, 0.0, 0.0]
    core.x[1] = 0.01
    core.set_model(TranselevatorModel(TranselevatorParams().with_flat({'x.travel': 0.05})))
    assert core.x[0] == 0.05 and core.x[1] == 0.0, 'put on the shortened end stop, at rest'


def test_an_impossible_initial_position_stops_the_node_from_starting(ros):
    context, _, _ = ros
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


def test_a_late_executor_is_caught_up_without_losing_samples(ros):
    _, executor, _ = ros
    sim, probe = start(ros, publish_clock=True, command_timeout=0.0)
    spin_for(executor, 0.3)
    time.sleep(0.4)  # the executor is blocked: ticks are late
    probe.clear()
    assert spin_until(executor, lambda: len(probe.joints) >= 60, TIMEOUT)
    steps = [stamp_step(message) for _, message in probe.joints]
    assert np.all(np.diff(steps) == 10), 'the backlog is published, sample by sample'
    assert sim._slips == 0 and sim._late_ticks >= 1
    behind = sim._due_step(time.monotonic()) - sim.core.step
    assert 0 <= behind <= 20, 'caught up with the wall clock'


def test_a_backlog_beyond_max_lag_slips_and_says_so(ros):
    _, executor, _ = ros
    sim, probe = start(ros, publish_clock=True, command_timeout=0.0, max_lag=0.05,
                       diagnostics_rate=10.0)
    spin_for(executor, 0.3)
    step_before, wall_before = sim.core.step, time.monotonic()
    time.sleep(0.5)
    spin_for(executor, 0.3)
    wall = time.monotonic() - wall_before
    simulated = (sim.core.step - step_before) / 1000.0
    assert sim._slips >= 1
    assert simulated < wall - 0.3, 'simulated time slipped behind the wall clock'
    probe.diagnostics.clear()
    assert spin_until(executor, lambda: probe.latest_diagnostics('simulation')[0], TIMEOUT)
    values, level = probe.latest_diagnostics('simulation')
    assert int(values['slips (backlog dropped)']) >= 1 and level == b'\x01'
    assert float(values['simulated time dropped [s]']) > 0.3


def test_sensor_noise_and_adc_are_seeded_and_quantised(ros):
    _, executor, _ = ros
    sim, probe = start(ros, publish_clock=True, initial_position=[0.2, 0.0, 0.1],
                       sensor_noise_std=0.01, adc_bits=8, seed=42)

    def sequence_after_reset():
        response = probe.reset(executor)
        reset_step = round(float(response.message.split('at simulated time ')[1].split()[0])
                           * 1e3)
        probe.clear()
        assert spin_until(executor, lambda: len(probe.joints) >= 30, TIMEOUT)
        first = next(j for j, (_, m) in enumerate(probe.joints)
                     if stamp_step(m) > reset_step)
        return [value for _, value in probe.pot[0][first:first + 20]]

    one, two = sequence_after_reset(), sequence_after_reset()
    assert one == two, 'the same seed gives the same noise after a reset'
    vomax, ideal = 2.36, 2.36 * 0.2 / 0.45
    levels = np.array(one) / vomax * 255
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-9)
    assert len(set(one)) > 1, 'noisy'
    assert max(abs(v - ideal) for v in one) < 0.06
