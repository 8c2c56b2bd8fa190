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

"""The minimum-time bound: analytic facts, the exact model driven by it, nothing faster."""

import json
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import linprog

from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.min_time import minimum_time
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import AXES, TranselevatorParams
from transelevator_ros.core.stability import AnalysisError
from transelevator_ros.tools import analyze

TABLE1 = TranselevatorParams()
MOVES = [('x', 0.0, 0.3), ('x', 0.3, 0.0), ('z', 0.0, 0.2), ('z', 0.2, 0.0), ('z', 0.0, 0.29),
         ('y', 0.0, 0.2), ('y', 0.23, 0.0), ('x', 0.1, 0.1001), ('z', 0.1, 0.1 + 1e-7)]
MOVE_IDS = [f'{a}-{q0:g}-{q1:g}' for a, q0, q1 in MOVES]


def drive(params, result):
    """Apply the bang-bang input to DiscreteModel, segment by segment; return the end state."""
    model = TranselevatorModel(params)
    k = AXES.index(result.axis)
    x = model.initial_state([result.q0 if n == k else 0.0 for n in range(3)])
    x[3 * k + 2] = model.balance_currents[k]          # at rest: the lift holds its weight
    for duration, voltage in result.segments:
        steps = max(1, math.ceil(duration / 0.25))
        u = np.zeros(3)
        u[k] = voltage
        x = DiscreteModel(model, duration / steps).advance(x, u, steps)[-1]
    return model, k, x


@pytest.mark.parametrize('axis, q0, q1', MOVES, ids=MOVE_IDS)
def test_the_bang_bang_input_drives_the_exact_model_to_rest_at_the_target(axis, q0, q1):
    result = minimum_time(TABLE1, axis, q0, q1, 24.0)
    model, k, x = drive(TABLE1, result)
    assert x[3 * k] == pytest.approx(q1, abs=1e-10)
    assert abs(x[3 * k + 1]) <= 1e-9 * max(1.0, result.peak_speed)
    assert x[3 * k + 2] == pytest.approx(model.balance_currents[k], abs=1e-10)
    assert max(abs(e) for e in result.final_state_error) < 1e-10
    # the other axes did not move
    assert all(x[3 * n] == 0.0 for n in range(3) if n != k)


@pytest.mark.parametrize('axis, q0, q1', MOVES, ids=MOVE_IDS)
def test_the_input_is_bang_bang_with_two_switches_inside_the_move(axis, q0, q1):
    result = minimum_time(TABLE1, axis, q0, q1, 24.0)
    t1, t2 = result.switching_times
    assert 0.0 < t1 < t2 < result.time
    sign = 1.0 if q1 > q0 else -1.0
    assert result.voltages == (24.0 * sign, -24.0 * sign, 24.0 * sign)
    # the shortest time ignores the lags: the whole move at the terminal speed of the limit
    ax = TABLE1.axes[AXES.index(axis)]
    hold = result.holding_voltage
    no_lag = abs(q1 - q0) * ax.back_emf_constant * ax.transmission / (24.0 - sign * hold)
    assert result.time > no_lag
    low, high = sorted((q0, q1))
    assert low - 1e-12 <= result.position_range[0] and result.position_range[1] <= high + 1e-12
    assert result.inside_travel


def test_a_long_travel_move_grows_by_the_extra_distance_over_the_terminal_speed():
    # for T >> 1/152 s the braking tail no longer depends on the distance (the modes'
    # conditions lose their exp(-mu T) term), so T(d) - T(d') = (d - d') kb thmax/qmax / U
    ax = TABLE1.x
    long_move = minimum_time(TABLE1, 'x', 0.0, 0.3, 24.0)
    short_move = minimum_time(TABLE1, 'x', 0.0, 0.2, 24.0)
    per_volt = ax.travel / (ax.back_emf_constant * ax.pot_max_angle)
    extra = 0.1 / (24.0 * per_volt)
    assert long_move.time - short_move.time == pytest.approx(extra, rel=1e-9)
    tails = [np.diff(m.switching_times + (m.time,)) for m in (long_move, short_move)]
    np.testing.assert_allclose(tails[0], tails[1], rtol=1e-7)


def test_travel_and_fork_are_symmetric_and_the_lift_is_faster_going_down():
    for axis in ('x', 'y'):
        up = minimum_time(TABLE1, axis, 0.0, 0.2, 24.0)
        down = minimum_time(TABLE1, axis, 0.2, 0.0, 24.0)
        shifted = minimum_time(TABLE1, axis, 0.02, 0.22, 24.0)
        assert down.time == pytest.approx(up.time, rel=1e-10)
        assert shifted.time == pytest.approx(up.time, rel=1e-10)
        assert up.holding_voltage == 0.0
    up = minimum_time(TABLE1, 'z', 0.0, 0.2, 24.0)
    down = minimum_time(TABLE1, 'z', 0.2, 0.0, 24.0)
    assert up.holding_voltage == pytest.approx(126.5 * 0.548 * 9.81 / 1e3)
    assert down.time < up.time                        # gravity helps: 24.68 V net, not 23.32


def test_the_known_moves_take_the_times_the_model_gives():
    # values of this implementation; the brentq root agrees with the exact solution to 1e-13
    assert minimum_time(TABLE1, 'x', 0.0, 0.3, 24.0).time == pytest.approx(9.607494, rel=1e-6)
    assert minimum_time(TABLE1, 'z', 0.0, 0.2, 24.0).time == pytest.approx(0.0510571, rel=1e-5)
    assert minimum_time(TABLE1, 'y', 0.0, 0.2, 24.0).time == pytest.approx(0.313278, rel=1e-5)


def reach_matrix(params, result, edges):
    """Return the final (q, v, i - i_h) per volt held on each piece [edges[j], edges[j+1])."""
    model = TranselevatorModel(params)
    k = AXES.index(result.axis)
    block = model.axis_block(k)
    b = model.B[3 * k:3 * k + 3, k]
    aug = np.zeros((4, 4))
    aug[:3, :3] = block
    aug[:3, 3] = b
    total = edges[-1]
    columns = [expm(block * (total - hi)) @ expm(aug * (hi - lo))[:3, 3]
               for lo, hi in zip(edges[:-1], edges[1:])]
    return np.array(columns).T


def reachable(params, result, edges):
    """Is rest at q1 reachable with |U| <= limit, U piecewise constant on ``edges``? (an LP)."""
    matrix = reach_matrix(params, result, edges)
    ax = params.axes[AXES.index(result.axis)]
    limit, hold = result.voltage_limit, result.holding_voltage
    scale = np.array([1.0 / abs(result.q1 - result.q0),
                      ax.back_emf_constant * ax.transmission / limit, ax.resistance / limit])
    target = np.array([result.q1 - result.q0, 0.0, 0.0])
    solution = linprog(np.zeros(matrix.shape[1]), A_eq=matrix * scale[:, None],
                       b_eq=target * scale, bounds=[(-limit - hold, limit - hold)] *
                       matrix.shape[1], method='highs')
    return solution.status == 0


@pytest.mark.parametrize('axis, q0, q1', MOVES[:7], ids=MOVE_IDS[:7])
def test_no_piecewise_constant_input_within_the_limit_arrives_earlier(axis, q0, q1):
    result = minimum_time(TABLE1, axis, q0, q1, 24.0)
    rng = np.random.default_rng(7)
    for _ in range(3):     # every input piecewise constant on a random partition
        edges = np.r_[0.0, np.sort(rng.uniform(0.0, 0.99 * result.time, 400)),
                      0.99 * result.time]
        assert not reachable(TABLE1, result, edges)
    # the LP can say yes: with 1 % more time a uniform grid reaches rest at the target
    assert reachable(TABLE1, result, np.linspace(0.0, 1.01 * result.time, 2001))


@settings(deadline=None, max_examples=40)
@given(axis=st.sampled_from(AXES), start=st.floats(0.0, 1.0), end=st.floats(0.0, 1.0),
       limit=st.floats(8.0, 48.0), payload=st.floats(0.0, 5.0))
def test_any_move_reaches_rest_and_a_higher_limit_is_never_slower(
        axis, start, end, limit, payload):
    params = TABLE1.with_flat({'payload_mass': payload})
    travel = params.axes[AXES.index(axis)].travel
    q0, q1 = start * travel, end * travel
    if abs(q1 - q0) < 1e-6:
        return
    result = minimum_time(params, axis, q0, q1, limit)
    assert max(abs(e) for e in result.final_state_error[:1]) < 1e-9
    assert abs(result.final_state_error[1]) < 1e-9 * max(1.0, result.peak_speed)
    assert result.inside_travel
    faster = minimum_time(params, axis, q0, q1, limit * 1.5)
    assert faster.time < result.time


def test_a_move_of_zero_length_takes_no_time():
    result = minimum_time(TABLE1, 'z', 0.1, 0.1, 24.0)
    assert result.time == 0.0 and result.switching_times == () and result.segments == ()


@pytest.mark.parametrize('params, args, message', [
    (TABLE1, ('w', 0.0, 0.1, 24.0), 'axis must be one of'),
    (TABLE1, ('x', 0.0, 0.5, 24.0), 'outside its travel'),
    (TABLE1, ('y', -0.01, 0.1, 24.0), 'outside its travel'),
    (TABLE1, ('x', 0.0, math.nan, 24.0), 'finite'),
    (TABLE1, ('x', 0.0, 0.1, 0.0), 'voltage limit'),
    (TABLE1.with_flat({'payload_mass': 20.0}), ('z', 0.0, 0.1, 24.0), 'cannot stop at rest'),
    (TABLE1.with_flat({'y.motor_resistance': 0.5, 'y.circuit_resistance': 0.0}),
     ('y', 0.0, 0.1, 24.0), 'complex poles'),
], ids=['bad-axis', 'beyond-travel', 'below-travel', 'nan', 'zero-limit', 'lift-too-heavy',
        'complex-poles'])
def test_a_bad_move_is_refused_with_a_reason(params, args, message):
    with pytest.raises(AnalysisError, match=message):
        minimum_time(params, *args)


def test_analyze_reports_the_moves_as_text_and_json(tmp_path, capsys):
    out = tmp_path / 'a.json'
    assert analyze.main(['--windows', '--json', str(out), '--move', 'x', '0', '0.3',
                         '--move', 'z', '0.2', '0', '--voltage-limit', '12']) == 0
    text = capsys.readouterr().out
    entries = json.loads(out.read_text())['minimum_time']
    assert [(e['axis'], e['q0'], e['q1'], e['voltage_limit']) for e in entries] == [
        ('x', 0.0, 0.3, 12.0), ('z', 0.2, 0.0, 12.0)]
    expected = minimum_time(TABLE1, 'x', 0.0, 0.3, 12.0)
    assert entries[0]['time'] == expected.time
    assert entries[0]['switching_times'] == list(expected.switching_times)
    assert [s['voltage'] for s in entries[1]['segments']] == [-12.0, 12.0, -12.0]
    assert f'T = {expected.time:.6g} s' in text
    # without --voltage-limit each axis uses the file's voltage_limit (24 V)
    assert analyze.main(['--windows', '--json', str(out), '--overwrite', '--quiet', '--move',
                         'y', '0', '0.2']) == 0   # the same file again: asked for
    entry = json.loads(out.read_text())['minimum_time'][0]
    assert entry['voltage_limit'] == 24.0
    assert entry['time'] == minimum_time(TABLE1, 'y', 0.0, 0.2, 24.0).time


@pytest.mark.parametrize('argv, message', [
    (['--move', 'w', '0', '0.1'], 'axis must be one of'),
    (['--move', 'x', '0', 'far'], 'positions must be numbers'),
    (['--move', 'x', '0', '0.9'], 'outside its travel'),
    (['--move', 'z', '0', '0.1', '--voltage-limit', '0.5'], 'cannot stop at rest'),
], ids=['bad-axis', 'not-a-number', 'beyond-travel', 'limit-below-holding'])
def test_a_bad_move_option_exits_2_with_one_line(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        analyze.main(['--windows'] + argv)
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('analyze: error: ') and message in lines[0]
