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
What a ROS user sees of the crane's state: watchdog diagnostics, --help, robot model, markers.

From outside, as in :mod:`test_ros_user`: sim_node processes, the installed console scripts,
and a probe node on the crane's topics.
"""

import os
from pathlib import Path
import shutil
import subprocess

import pytest

from transelevator_ros.core import description
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.nodes.sim_parameters import parameter_table
from user_probe import crane, stamp_ns, TIMEOUT

ROOT = Path(__file__).resolve().parent.parent
OK, WARN = b'\x00', b'\x01'


def test_a_timed_out_axis_gets_0_v_warns_while_it_moves_then_says_idle_and_is_logged():
    # the lift holds its upper stop under 10 V; cut to 0 V it rests there a few ms while its
    # current decays (not settled: WARN), then sinks (~0.9 s) to its lower stop (settled: idle)
    with crane('-p', 'diagnostics_rate:=20.0', '-p', 'command_timeout:=0.5') as probe:
        assert probe.wait_matched() and probe.spin_until(lambda: probe.joints)
        probe.send((0.0, 10.0, 0.0))
        assert probe.spin_until(lambda: probe.positions()[1] == 0.29), 'the lift rose'
        rise = next(m for m in probe.applied if m.vector.z == 10.0)

        def cut():
            return [m for m in probe.applied if m.vector.z == 0.0 and stamp_ns(m) > stamp_ns(rise)]
        assert probe.spin_until(cut), 'applied_voltages shows the cut to 0 V'
        assert abs(stamp_ns(cut()[0]) - stamp_ns(rise) - 500_000_000) <= 1_000_000, (
            'cut to 0 V command_timeout after the command, in simulated time')
        assert probe.spin_until(lambda: any(
            level == OK and message == 'idle' for _, level, message, _ in
            probe.axis_status('z')))
        z = list(probe.axis_status('z'))
        warned = [(t, v) for t, level, message, v in z
                  if level == WARN and message == 'command timed out: 10 V cut to 0 V']
        assert warned, [(level, message) for _, level, message, _ in z]
        assert all(v['input voltage [V]'] == '0' and float(v['velocity [m/s]']) <= 0
                   and float(v['position [m]']) > 0 for _, v in warned), (
            'WARN only until the cut-off lift settles on its lower stop')
        assert any(float(v['velocity [m/s]']) < 0 for _, v in warned), 'WARN as it falls'
        idle = [(t, v) for t, level, message, v in z if level == OK and message == 'idle']
        assert min(t for t, _ in idle) > max(t for t, _ in warned)
        assert all(float(v['position [m]']) == 0.0 and v['timed out'] == 'true'
                   for _, v in idle), 'idle: at rest on the lower stop, 0 V'
        x = list(probe.axis_status('x'))
        assert all(level == OK for _, level, _, _ in x), 'a 0 V command timing out is no WARN'
    status, out, err = probe.result
    assert status == 0, err
    logged = [line for line in (out + err).splitlines() if 'command_timeout' in line]
    assert logged and 'z axis 10 V cut to 0 V' in logged[0], logged
    assert 'x axis' not in logged[0], 'only the axis whose non-zero command was cut'


def executable(name):
    path = shutil.which(name)
    assert path is not None, f'the console script {name} is not on PATH (pip install .)'
    return path


HELP = {
    'sim_node': ['sim_node', '--help'],
    'sim_node -h': ['sim_node', '-h'],
    'validator_node': ['validator_node', '--help'],
    'transelevator': ['transelevator', '--help'],
    'transelevator simulate': ['transelevator', 'simulate', '--help'],
    'transelevator analyze': ['transelevator', 'analyze', '--help'],
}


@pytest.mark.parametrize('command', HELP.values(), ids=HELP.keys())
def test_help_prints_usage_and_exits_0_without_side_effects(tmp_path, command):
    work, logs = tmp_path / 'cwd', tmp_path / 'ros_log'
    work.mkdir()
    env = dict(os.environ, ROS_LOG_DIR=str(logs), ROS_HOME=str(tmp_path / 'ros_home'))
    result = subprocess.run([executable(command[0]), *command[1:]], cwd=work, env=env,
                            capture_output=True, text=True, timeout=TIMEOUT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.startswith('usage:'), result.stdout
    assert list(work.iterdir()) == [], 'nothing created in the working directory'
    assert not logs.exists() and not (tmp_path / 'ros_home').exists(), 'no rclpy.init'
    assert '[INFO]' not in result.stdout + result.stderr, 'no node started'


def test_sim_node_help_lists_every_parameter(tmp_path):
    result = subprocess.run([executable('sim_node'), '--help'], capture_output=True,
                            text=True, timeout=TIMEOUT, cwd=tmp_path)
    for entry in parameter_table():
        assert f'  {entry.name} = ' in result.stdout, entry.name


def test_validator_node_help_lists_its_parameters(tmp_path):
    from transelevator_ros.nodes.validator_node import PARAMETERS
    result = subprocess.run([executable('validator_node'), '--help'], capture_output=True,
                            text=True, timeout=TIMEOUT, cwd=tmp_path)
    for name in PARAMETERS:
        assert name in result.stdout, name


def test_sim_node_publishes_its_urdf_on_robot_description_for_late_subscribers():
    with crane('-r', '__ns:=/aisle7', '-p', 'use_sim_time:=true', namespace='/aisle7') as probe:
        assert probe.wait_matched() and probe.spin_until(lambda: probe.descriptions)
        text = probe.descriptions[-1].data
        assert text == description.urdf_text()
        assert text == (ROOT / 'urdf' / 'transelevator.urdf').read_text(encoding='utf-8')
        probe.send((14.0, 10.0, 4.0))
        assert probe.spin_until(lambda: probe.positions()[2] > 0.05 and len(probe.markers) > 2)
        by_stamp = {stamp_ns(m): list(m.position) for m in probe.joints}
        # the first array may be the latched one from before joint_states matched
        # ... and the last ones may show a sample whose joint_states has not arrived yet
        moving = [a for a in probe.markers
                  if min(by_stamp) <= stamp_ns(a.markers[0]) <= max(by_stamp)]
        assert moving and any(by_stamp.get(stamp_ns(a.markers[0]), [0.0] * 3)[2] > 0
                              for a in moving), 'markers of the moving crane'
        for array in moving:
            stamp = stamp_ns(array.markers[0])
            assert all(stamp_ns(m) == stamp and m.header.frame_id == 'base_link'
                       for m in array.markers)
            assert stamp in by_stamp, 'every marker array shows a published sample'
            origins = description.link_origins(TranselevatorParams(),
                                               by_stamp[stamp])
            crane_parts = [m for m in array.markers if m.ns == 'crane']
            for marker, box in zip(crane_parts, description.link_boxes(
                    TranselevatorParams())):
                expected = [o + c for o, c in zip(origins[box.link], box.centre)]
                got = [marker.pose.position.x, marker.pose.position.y, marker.pose.position.z]
                assert got == pytest.approx(expected, abs=1e-12), box.part
        assert {m.ns for m in moving[-1].markers} == {'crane', 'rack'}


def test_robot_description_and_markers_switch_off_at_start_and_at_run_time():
    from rclpy.parameter import Parameter

    with crane('-p', 'publish_markers:=false') as probe:
        others = {'/joint_states', '/pot_voltages', '/applied_voltages', '/diagnostics'}
        assert probe.spin_until(lambda: others <= probe.sim_publishers())
        assert probe.spin_until(lambda: '/robot_description' in probe.sim_publishers())
        assert '/markers' not in probe.sim_publishers()
        results = probe.set_parameters([Parameter('publish_robot_description', value=False),
                                        Parameter('publish_markers', value=True)])
        assert all(r.successful for r in results)
        assert probe.spin_until(lambda: '/robot_description' not in probe.sim_publishers()
                                and '/markers' in probe.sim_publishers())
        assert probe.spin_until(lambda: probe.markers), 'markers once switched on'
