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

"""Excitation schedules: levels, determinism, x and y kept off their stops, the CLI."""

import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from transelevator_ros.core.excitation import (AxisExcitation, check_schedule,
                                               DEFAULT_EXCITATION, design_schedule,
                                               ExcitationError)
from transelevator_ros.core.params import TranselevatorParams
from transelevator_ros.tools import simulate


ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(
    [str(ROOT)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
"""The subprocesses run this source tree, not an installed copy."""


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.cli', 'excite',
                           *args], capture_output=True, text=True, cwd=cwd, env=ENV,
                          timeout=300)


@pytest.mark.parametrize('signal', ['prbs', 'steps', 'chirp'])
def test_x_and_y_stay_off_their_stops_on_the_nominal_model(signal):
    excitations = {name: e._replace(signal=signal) for name, e in DEFAULT_EXCITATION.items()}
    schedule = design_schedule(20.0, seed=3, excitations=excitations)
    checks = check_schedule(schedule)
    params = TranselevatorParams()
    for name in ('x', 'y'):
        assert checks[name].contacts == 0
        travel = getattr(params, name).travel
        assert 0.0 < checks[name].lowest and checks[name].highest < travel
    assert checks['z'].highest > 0.0   # the lift moved


def test_binary_signals_take_two_levels_around_the_holding_voltage_on_the_lift():
    schedule = design_schedule(5.0, seed=0)
    hold = 0.548 * 9.81 * 126.5 / 1000.0
    assert schedule.offsets[1] == pytest.approx(hold)
    np.testing.assert_allclose(np.unique(schedule.u[:, 1]), [hold - 3.0, hold + 3.0])
    np.testing.assert_array_equal(np.unique(schedule.u[:, 0]), [-24.0, 24.0])
    np.testing.assert_array_equal(np.unique(schedule.u[:, 2]), [-12.0, 12.0])


def test_the_prbs_switches_only_on_its_bit_grid_and_the_steps_alternate():
    schedule = design_schedule(4.0, seed=5)
    changes_z = np.flatnonzero(np.diff(schedule.u[:, 1]) != 0) + 1
    assert np.all(changes_z % 20 == 0)            # 20 ms bits
    changes_x = np.flatnonzero(np.diff(schedule.u[:, 0]) != 0) + 1
    assert np.all(changes_x % 30 == 0)            # steps every 30 ms
    assert changes_x.size > 50


def test_the_same_seed_gives_the_same_schedule_and_another_seed_another():
    a = design_schedule(3.0, seed=11)
    b = design_schedule(3.0, seed=11)
    c = design_schedule(3.0, seed=12)
    np.testing.assert_array_equal(a.u, b.u)
    assert np.any(a.u[:, 1] != c.u[:, 1])


def test_rows_are_written_only_where_a_voltage_changes():
    schedule = design_schedule(2.0, seed=1)
    rows = schedule.rows()
    assert rows[0, 0] == 0.0
    steps = np.round(rows[:, 0] / schedule.dt).astype(int)
    np.testing.assert_array_equal(rows[:, 1:], schedule.u[steps])
    table = simulate.InputSchedule(rows[:, 0], rows[:, 1:])
    rebuilt = table.per_step(schedule.u.shape[0], schedule.dt)
    np.testing.assert_array_equal(rebuilt, schedule.u)


def test_an_unknown_signal_or_a_bad_amplitude_is_rejected():
    with pytest.raises(ExcitationError, match='signal must be one of'):
        design_schedule(1.0, excitations={'x': AxisExcitation('noise', 1.0, 0.1, (1, 2))})
    with pytest.raises(ExcitationError, match='positive and finite'):
        design_schedule(1.0, excitations={'y': AxisExcitation('prbs', -1.0, 0.1, (1, 2))})


def test_the_cli_writes_a_schedule_that_simulate_runs(tmp_path):
    result = run_cli('--duration', '2', '--seed', '1', '--output', str(tmp_path / 's.csv'))
    assert result.returncode == 0, result.stderr
    assert 'stop contact' in result.stderr
    header = (tmp_path / 's.csv').read_text().splitlines()[0]
    assert header == 't,U1,U2,U3'
    schedule = simulate.read_input_schedule(str(tmp_path / 's.csv'))
    expected = design_schedule(2.0, seed=1)
    np.testing.assert_array_equal(schedule.per_step(2000, 1e-3), expected.u)


def test_the_cli_refuses_a_schedule_that_drives_x_onto_a_stop(tmp_path):
    out = tmp_path / 's.csv'
    slow = ('--duration', '20', '--signal', 'chirp', 'prbs', 'prbs', '--band', '0.01', '0.02')
    result = run_cli(*slow, '--output', str(out))   # a 0.01 Hz sweep: x travels too far
    assert result.returncode == 2
    assert 'axis x reaches a stop' in result.stderr.strip().splitlines()[-1]
    assert not out.exists()
    allowed = run_cli(*slow, '--allow-stops', '--output', str(out))
    assert allowed.returncode == 0 and out.exists()


@pytest.mark.parametrize('args, message', [
    (['--amplitude', '1', '2'], 'takes 1 or 3 values'),
    (['--signal', 'noise'], 'invalid choice'),
    (['--period', '0'], 'positive and finite'),
    (['--duration', '0'], 'shorter than one step'),
], ids=['two-values', 'unknown-signal', 'zero-period', 'zero-duration'])
def test_bad_options_exit_2_with_one_line(args, message, tmp_path):
    result = run_cli(*args, '--output', str(tmp_path / 's.csv'))
    assert result.returncode == 2
    assert message in result.stderr.strip().splitlines()[-1]
    assert not (tmp_path / 's.csv').exists()
