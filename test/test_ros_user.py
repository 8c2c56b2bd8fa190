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
sim_node from outside, as a ROS user drives it: commands, QoS, params files, namespaces.

Each test starts a sim_node process and talks to it over topics and parameter services
only (:mod:`user_probe`).  Waits are on conditions (samples, stamps, matches) with generous
deadlines; assertions are on simulated time and message content.
"""

from pathlib import Path

import pytest
from ros_helpers import node_process
from user_probe import crane, NS_PER_S, stamp_ns, TIMEOUT

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / 'config' / 'transelevator.yaml'
EXPERIMENT = (14.0, 10.0, 4.0)
"""U1..U3 of the paper's experiment (V)."""


def assert_on_grid(stamps, period):
    """
    Check that stamps lie on a grid of ``period`` ns from t = 0, mostly adjacent.

    (A reliable KEEP_LAST writer may drop for a reader over a second behind: not a rate.)
    """
    assert all(s % period == 0 for s in stamps), 'every stamp on the publish grid'
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert steps and min(steps) == period, steps
    assert sum(d == period for d in steps) >= 0.9 * len(steps), steps


def drive_until(probe, voltages, predicate, axis=None):
    """
    Answer every new joint_states sample with a command until ``predicate()`` holds.

    The command is ``voltages`` [U1, U2, U3] on voltage_cmd, or, with ``axis``, the value
    ``voltages`` on that axis' Float64 topic.
    """
    answered = [0]

    def done():
        if len(probe.joints) > answered[0]:
            answered[0] = len(probe.joints)
            if axis is None:
                probe.send(voltages)
            else:
                probe.send_axis(axis, voltages)
        return predicate()
    return probe.spin_until(done)


def test_a_float64_multi_array_on_voltage_cmd_moves_all_three_axes():
    with crane() as probe:
        assert probe.wait_matched() and probe.spin_until(lambda: probe.joints)
        assert probe.positions() == [0.0, 0.0, 0.0]

        def moved():
            q = probe.positions()
            return q[0] > 0.005 and q[1] >= 0.29 and q[2] > 0.1
        assert drive_until(probe, EXPERIMENT, moved), probe.positions()
        assert probe.spin_until(lambda: any(
            (m.vector.x, m.vector.z, m.vector.y) == EXPERIMENT for m in probe.applied))
        assert probe.positions()[1] == 0.29, 'the lift is held at its upper stop'


def test_the_stamped_pot_voltages_equal_the_per_axis_ones_sample_for_sample():
    # lockstep: after sample 0 (published at start, maybe before a subscription matched)
    # each voltage_cmd releases exactly one sample; noise makes every sample's values unique
    with crane('-p', 'lockstep:=true', '-p', 'sensor_noise_std:=0.01', '-p', 'seed:=3',
               '-p', 'adc_bits:=12', '-p', 'command_timeout:=0.0') as probe:
        assert probe.wait_matched()
        for n in range(1, 61):
            probe.send(EXPERIMENT)
            assert probe.spin_until(lambda: sum(stamp_ns(m) > 0 for m in probe.pots) >= n)
        stamped = [m for m in probe.pots if stamp_ns(m) > 0]
        assert [stamp_ns(m) for m in stamped] == [n * NS_PER_S // 100 for n in range(1, 61)]
        rows = [(m.vector.x, m.vector.z, m.vector.y) for m in stamped]
        for k, series in enumerate(probe.axis_pots):
            assert probe.spin_until(lambda: series and series[-1] == rows[-1][k]), (
                f'axis {"xzy"[k]}: the per-axis pot_voltage of the last sample never came')
            assert series[-60:] == [row[k] for row in rows], f'axis {"xzy"[k]}'
        assert rows[-1][0] > 0.01 and rows[-1][1] > 2.2 and rows[-1][2] > 0.5, 'all rose'


def second_file(tmp_path, text):
    path = tmp_path / 'override.yaml'
    path.write_text(text, encoding='utf-8')
    return str(path)


def edited_copy(tmp_path, old, new):
    text = SHIPPED.read_text(encoding='utf-8')
    assert text.count(old) == 1, old
    path = tmp_path / 'edited.yaml'
    path.write_text(text.replace(old, new), encoding='utf-8')
    return str(path)


RATE_SOURCES = {
    'a second /** file': lambda tmp: ['--params-file', str(SHIPPED), '--params-file',
                                      second_file(tmp, '/**:\n  ros__parameters:\n'
                                                  '    publish_rate: 25.0\n')],
    'a -p after the file': lambda tmp: ['--params-file', str(SHIPPED),
                                        '-p', 'publish_rate:=25.0'],
    'an edited copy': lambda tmp: ['--params-file', edited_copy(
        tmp, '    publish_rate: 100.0\n', '    publish_rate: 25.0\n')],
}


@pytest.mark.parametrize('source', RATE_SOURCES.values(), ids=RATE_SOURCES.keys())
def test_a_namespaced_crane_with_the_shipped_params_file_publishes_at_the_changed_rate(
        tmp_path, source):
    with crane('-r', '__ns:=/aisle7', *source(tmp_path), namespace='/aisle7') as probe:
        assert probe.wait_matched()
        assert probe.spin_until(lambda: len(probe.joints) >= 30 and len(probe.pots) >= 30)
        for series in (probe.joints, probe.pots):
            assert_on_grid([stamp_ns(m) for m in series], NS_PER_S // 25)
        value = probe.get_parameters(['publish_rate'])[0]
        assert value.double_value == 25.0
        assert ('transelevator_sim', '/aisle7') in probe.node.get_node_names_and_namespaces()


TYPOS = {
    'a setting': ('    publish_rate: 100.0\n', '    publish_rat: 100.0\n', 'publish_rat'),
    'a physical parameter': ('      mass: 2.902\n', '      mas: 2.902\n', 'x.mas'),
}


@pytest.mark.parametrize('old, new, name', TYPOS.values(), ids=TYPOS.keys())
def test_a_typo_in_the_shipped_file_fails_a_namespaced_start_naming_the_key(
        tmp_path, old, new, name):
    process = node_process('sim_node', '-r', '__ns:=/aisle7', '--params-file',
                           edited_copy(tmp_path, old, new))
    try:
        out, err = process.communicate(timeout=TIMEOUT)
    finally:
        if process.poll() is None:
            process.kill()
    lines = [line for line in (out + err).splitlines() if line.strip()]
    assert process.returncode == 1, lines
    assert len(lines) == 1 and 'cannot start' in lines[0] and name in lines[0], lines


def test_with_best_effort_command_qos_a_best_effort_publisher_drives_the_crane():
    with crane('-p', 'command_reliability:=best_effort', reliability='best_effort') as probe:
        assert probe.wait_matched() and probe.spin_until(lambda: probe.joints)
        assert drive_until(probe, (6.0, 0.0, 4.0),
                           lambda: probe.positions()[0] > 0.002 and probe.positions()[2] > 0.1)
        assert drive_until(probe, -4.0, lambda: probe.positions()[2] == 0.0, axis=2), (
            'a per-axis Float64 drives it too')
        assert not probe.incompatible


def test_by_default_a_best_effort_publisher_is_told_the_qos_is_incompatible():
    with crane(reliability='best_effort') as probe:
        assert probe.spin_until(lambda: probe.incompatible), 'no incompatible-QoS event'
        assert probe.command.get_subscription_count() == 0


def test_an_integer_for_a_double_is_accepted_at_start_and_at_run_time():
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import Parameter

    with crane('-r', '__ns:=/aisle7', '-p', 'x.mass:=3', '-p', 'voltage_limit:=[20, 20, 20]',
               '-p', 'command_timeout:=0', namespace='/aisle7') as probe:
        assert probe.wait_matched()
        mass, limit = probe.get_parameters(['x.mass', 'voltage_limit'])
        assert (mass.type, mass.double_value) == (ParameterType.PARAMETER_DOUBLE, 3.0)
        assert limit.type == ParameterType.PARAMETER_DOUBLE_ARRAY
        assert list(limit.double_array_value) == [20.0, 20.0, 20.0]
        results = probe.set_parameters([Parameter('x.mass', Parameter.Type.INTEGER, 4),
                                        Parameter('voltage_limit', Parameter.Type.INTEGER_ARRAY,
                                                  [12, 12, 12])])
        assert all(r.successful for r in results), [r.reason for r in results]
        mass, limit = probe.get_parameters(['x.mass', 'voltage_limit'])
        assert (mass.type, mass.double_value) == (ParameterType.PARAMETER_DOUBLE, 4.0)
        assert list(limit.double_array_value) == [12.0, 12.0, 12.0]
        probe.send((20.0, 0.0, 0.0))
        assert probe.spin_until(lambda: any(m.vector.x == 12.0 for m in probe.applied)), (
            'the new limit (given as integers) clamps the command')
        refused = probe.set_parameters([Parameter('x.mass', Parameter.Type.STRING, 'heavy')])
        assert not refused[0].successful


def test_sim_node_runs_on_its_own_clock_under_use_sim_time_as_the_launch_files_start_it():
    with crane('-p', 'use_sim_time:=true') as probe:
        assert probe.wait_matched() and probe.spin_until(lambda: probe.joints)
        assert drive_until(probe, (0.0, 0.0, 4.0), lambda: probe.positions()[2] > 0.1)
        assert_on_grid([stamp_ns(m) for m in probe.joints], NS_PER_S // 100)
        assert probe.get_parameters(['use_sim_time'])[0].bool_value is True
