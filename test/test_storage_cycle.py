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

"""storage_cycle as a user runs it: sim_node in lockstep, controller_node, the cycle, exit 0."""

import json
import subprocess
import sys

import pytest
from ros_helpers import node_process, stop_process

TIMEOUT = 1200.0


@pytest.mark.parametrize('module', ['storage_cycle', 'controller_node', 'observer_node'])
def test_help_prints_usage_and_exits_zero_without_starting(module):
    result = subprocess.run([sys.executable, '-m', f'transelevator_ros.nodes.{module}',
                             '--help'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: {module}')


def test_a_bad_argument_is_one_line_and_status_2():
    result = subprocess.run([sys.executable, '-m', 'transelevator_ros.nodes.storage_cycle',
                             '--payload', '-1'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert 'payload and dwell must be >= 0' in result.stderr


def test_a_short_cycle_with_a_load_completes_within_half_a_millimetre(tmp_path):
    sim = node_process('sim_node', '-p', 'lockstep:=true', '-p', 'publish_rate:=1000.0',
                       '-p', 'sensor_noise_std:=0.002', args=('--executor', 'events'))
    controller = node_process('controller_node')
    report = tmp_path / 'cycle.json'
    try:
        cycle = subprocess.run(
            [sys.executable, '-m', 'transelevator_ros.nodes.storage_cycle', '--shelf', '0.05',
             '0.10', '--reach', '0.05', '--lift', '0.02', '--payload', '2', '--dwell', '0.2',
             '--json', str(report)], capture_output=True, text=True, timeout=TIMEOUT)
    finally:
        results = [stop_process(p) for p in (controller, sim)]
    assert cycle.returncode == 0, cycle.stdout + cycle.stderr
    assert 'cycle time' in cycle.stdout
    data = json.loads(report.read_text())
    assert [leg['leg'] for leg in data['legs']] == [
        'to shelf', 'fork out', 'lift', 'fork in', 'to home', 'fork out', 'lower', 'fork in']
    assert [leg['payload'] for leg in data['legs']] == [0, 0, 2, 2, 2, 2, 2, 0]
    for leg in data['legs']:
        assert leg['error_source'] == 'true'
        assert max(abs(e) for e in leg['final_error_m']) < 0.5e-3, leg
        assert leg['time'] > leg['bound'] > 0.0
    assert data['bound'] < data['total']
    for _, _, err in results:
        assert 'Traceback' not in err, err
