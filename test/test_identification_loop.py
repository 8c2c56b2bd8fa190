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
The loop over ROS, end to end: a rig in sim_node, the validator's bag, identify, the fit scored.

``transelevator excite`` writes a schedule; sim_node runs a rig (Table 1 with R, L, km, kb, m
of every axis 15-20 % off, 5 mV sensor noise, a 12-bit ADC) in lockstep and the validator
drives it and records its bag; ``transelevator identify`` fits the bag; a second sim_node
runs the fitted parameters (noise-free: the model's prediction) and a third Table 1, each
driven with the same schedule and scored by the validator against the rig's bag (eq. 52).
The samples are at 1 kHz: at sim_node's default 100 Hz the travel's fast poles (150, 400
rad/s) do not show and its R/L, a0, b0 are not determined (750 % SE in 20 s; docs).
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest
from ros_helpers import stop_process

from transelevator_ros.core.identifiability import combination_value
from transelevator_ros.core.params import AXES, TranselevatorParams
from validator_helpers import read_report, run_validator, start_sim
import yaml

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(
    [str(ROOT)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
"""The tools run this source tree, not an installed copy."""

RIG = {
    'x': {'motor_resistance': 27.36, 'inductance': 0.0361, 'torque_constant': 11.5,
          'back_emf_constant': 23.375, 'mass': 3.482},      # +20 -15 +15 -15 +20 %
    'z': {'motor_resistance': 106.7, 'inductance': 0.1153, 'torque_constant': 850.0,
          'back_emf_constant': 0.0161, 'mass': 0.63},       # -15 +20 -15 +15 +15 %
    'y': {'motor_resistance': 20.4, 'inductance': 0.0254, 'torque_constant': 0.8,
          'back_emf_constant': 0.312, 'mass': 0.18},        # +20 -15 -20 +20 +20 %
}
"""The rig's parameters that differ from Table 1 (kb moves the velocity gains too)."""
NOISE = 0.005
"""V: the rig's sensor noise std."""
DURATION = 10.0
"""s of simulated time per drive: each costs about 10-15 s of wall time at 1 kHz."""
SAMPLES = ('-p', 'publish_rate:=1000.0', '-p', 'publish_axis_topics:=false')
DEADLINE = 600.0
"""s (wall): longest wait for a drive or a tool, a generous bound on a loaded machine."""


def cli(*args, cwd):
    result = subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.cli', *args],
                            capture_output=True, text=True, cwd=cwd, env=ENV,
                            timeout=DEADLINE)
    assert result.returncode == 0, (args[0], result.stdout, result.stderr)
    return result


def drive(out, schedule, reference, *sim_params):
    """Run a lockstep sim_node with ``sim_params``, drive it with ``schedule``; the report."""
    sim = start_sim('-p', 'lockstep:=true', *SAMPLES, *sim_params)
    try:
        code, log = run_validator(out, 'drive:=true', f'inputs:={schedule}',
                                  f'duration:={DURATION!r}', f'reference:={reference}',
                                  'startup_timeout:=60.0', timeout=DEADLINE)
    finally:
        stop_process(sim)
    assert code == 0, log
    report = read_report(out)
    assert report['status'] == 'ok' and report['time_base_kind'] == 'stamped', report
    assert report['messages']['/pot_voltages']['lost'] == 0
    return report


def write_rig(path):
    tree = {axis: dict(values) for axis, values in RIG.items()}
    tree.update(sensor_noise_std=NOISE, adc_bits=12, seed=7)
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': tree}}))
    table = TranselevatorParams()
    return table.with_flat({f'{axis}.{name}': value for axis, values in RIG.items()
                            for name, value in values.items()})


def check_fit(report, rig):
    """Every identifiable combination within 4 of its standard errors of the rig's value."""
    assert report['samples'] == round(DURATION * 1000) + 1   # the bag from the reset, 1 kHz
    for k, name in enumerate(AXES):
        axis = report['axes'][name]
        assert len(axis['combinations']) == (5 if name == 'z' else 3), axis['identifiable']
        for combination in axis['combinations'].values():
            truth = combination_value(combination['symbol'], rig, k)
            error = combination['estimate'] - truth
            assert abs(error) <= 4.0 * combination['standard_error'], (name, truth,
                                                                       combination)
            assert combination['relative_standard_error'] < 0.5, (name, combination)
        gain = axis['derived']['velocity_gain']
        physical = rig.axes[k]
        truth = physical.pot_max_voltage / (physical.back_emf_constant * physical.pot_max_angle)
        assert abs(gain['estimate'] - truth) <= 4.0 * gain['standard_error'], (name, gain)


def test_a_rig_identified_from_the_validators_bag_predicts_it_to_the_noise(tmp_path):
    rig = write_rig(tmp_path / 'rig.yaml')
    cli('excite', '--duration', f'{DURATION!r}', '--seed', '1', '--output', 'sched.csv',
        cwd=tmp_path)
    schedule = tmp_path / 'sched.csv'
    drive(tmp_path / 'rig', schedule, 'paper', '--params-file', str(tmp_path / 'rig.yaml'))
    cli('identify', '--data', 'rig/bag', '--output', 'fit.yaml', '--json', 'fit.json',
        '--figure', 'none', cwd=tmp_path)
    check_fit(json.loads((tmp_path / 'fit.json').read_text()), rig)

    rig_bag = str(tmp_path / 'rig' / 'bag')
    after = drive(tmp_path / 'fitted', schedule, rig_bag,
                  '--params-file', str(tmp_path / 'fit.yaml'))
    before = drive(tmp_path / 'table1', schedule, rig_bag)
    for report in (after, before):
        assert report['reference']['kind'] == 'bag'
        assert report['rmse_u'] == pytest.approx(0.0, abs=1e-12)   # the rig's inputs, exactly
        assert report['window']['end_ns'] - report['window']['t0_ns'] == DURATION * 1e9
    # the fitted model's prediction misses the rig's readings by their noise: 5 mV a channel
    # (less on a channel that sits on a stop, where the ADC clips half the noise), plus a
    # model error far below it; 1.25 x leaves room for neither to be hidden
    assert after['rmse_y'] <= 1.25 * NOISE * 3 ** 0.5, after['rmse_y_per_channel']
    for channel, value in after['rmse_y_per_channel'].items():
        assert 0.5 * NOISE < value <= 1.25 * NOISE, (channel, value)
        assert before['rmse_y_per_channel'][channel] > 5.0 * value, (channel, before)
