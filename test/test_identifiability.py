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

"""What the pot voltage determines: the combinations, and what they leave free."""

from hypothesis import given, settings, strategies as st
from ident_helpers import perturbed_params
import numpy as np
import pytest

from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.identifiability import (choose_solved, coefficients,
                                                    combination_value, identifiable,
                                                    solve_axis, SolveError)
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import AXES, TranselevatorParams


def outputs(params, inputs):
    model = TranselevatorModel(params)
    states = DiscreteModel(model, 1e-3).simulate(model.initial_state((0.0, 0.0, 0.0)),
                                                 inputs)
    return model.output(states)


def stop_hitting_inputs(steps=6000):
    sign = np.where((np.arange(steps) // 700) % 2 == 0, 1.0, -1.0)
    return np.column_stack((20.0 * sign, 0.68 + 2.0 * sign, 6.0 * sign))


def test_the_combinations_of_table_1_have_the_values_of_the_model_matrices():
    params = TranselevatorParams()
    model = TranselevatorModel(params)
    for k, ax in enumerate(params.axes):
        block = model.axis_block(k)
        c = coefficients(params, k)
        vomax_per_q = ax.pot_max_voltage / ax.travel
        assert c.a1 == pytest.approx(-block[2, 2])
        assert c.a0 == pytest.approx(-block[2, 1] * block[1, 2])
        assert c.b0 == pytest.approx(vomax_per_q * block[1, 2] / ax.inductance)
    assert coefficients(params, 1).hold == pytest.approx(0.548 * 9.81 * 126.5 / 1000.0)
    assert combination_value('c', params, 1) == pytest.approx(2.3 / 0.29)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 1000),
       factors=st.lists(st.floats(0.5, 2.0), min_size=4, max_size=4))
def test_parameters_that_keep_the_combinations_give_the_same_outputs(seed, factors):
    base = perturbed_params(seed)
    f_l, f_m, f_th, f_q = factors
    changed = {}
    for axis in ('x', 'y'):
        ax = getattr(base, axis)
        # L, m, thmax and qmax move; R, km, kb and Vomax follow so that every combination
        # (R/L, km kb thmax/(qmax m L), km Vomax/(qmax m L)) stays; Vomax is kept.
        changed[f'{axis}.inductance'] = ax.inductance * f_l
        changed[f'{axis}.motor_resistance'] = ax.resistance * f_l - ax.circuit_resistance
        changed[f'{axis}.mass'] = ax.mass * f_m
        changed[f'{axis}.travel'] = ax.travel * f_q
        changed[f'{axis}.torque_constant'] = ax.torque_constant * f_l * f_m * f_q
        changed[f'{axis}.pot_max_angle'] = ax.pot_max_angle * f_th
        changed[f'{axis}.back_emf_constant'] = ax.back_emf_constant / f_th
    if min(v for k, v in changed.items() if k.endswith('motor_resistance')) <= 1e-3:
        return
    other = base.with_flat(changed)
    u = stop_hitting_inputs()
    for k in (0, 2):
        assert coefficients(other, k) == pytest.approx(coefficients(base, k), rel=1e-12)
    np.testing.assert_allclose(outputs(other, u)[:, [0, 2]], outputs(base, u)[:, [0, 2]],
                               rtol=0, atol=1e-9)


def test_on_the_lift_gravity_makes_vomax_over_qmax_visible():
    base = TranselevatorParams()
    z = base.z
    # km, L and Vomax/qmax scaled so that a1, a0 and b0 stay but Vomax/qmax changes
    other = base.with_flat({'z.travel': z.travel * 2.0, 'z.torque_constant': z.torque_constant * 2,
                            'z.pot_max_angle': z.pot_max_angle * 2.0,
                            'z.back_emf_constant': z.back_emf_constant / 2.0})
    for symbol in ('a1', 'a0', 'b0'):
        assert combination_value(symbol, other, 1) == pytest.approx(
            combination_value(symbol, base, 1))
    assert combination_value('c', other, 1) == pytest.approx(
        combination_value('c', base, 1) / 2.0)
    u = stop_hitting_inputs()
    difference = np.abs(outputs(other, u)[:, 1] - outputs(base, u)[:, 1]).max()
    assert difference > 0.1   # the holding voltage m g R / km halved: the lift moves otherwise


def test_the_identifiable_sets_follow_gravity_and_the_upper_stop():
    assert identifiable(0, 9.81, False) == ('a1', 'a0', 'b0')
    assert identifiable(1, 9.81, False) == ('a1', 'a0', 'b0', 'c')
    assert identifiable(1, 0.0, True) == ('a1', 'a0', 'b0', 'Vomax')
    assert identifiable(2, 9.81, True) == ('a1', 'a0', 'b0', 'Vomax')


@pytest.mark.parametrize('k', [0, 1, 2], ids=list(AXES))
def test_solving_for_the_default_fields_reproduces_the_combinations(k):
    given = TranselevatorParams()
    rig = perturbed_params(3)
    symbols = identifiable(k, 9.81, True)
    values = {s: combination_value(s, rig, k) for s in symbols}
    solved = choose_solved(symbols, held=())
    flat = solve_axis(given, k, values, solved)
    result = given.with_flat(flat)
    for s in symbols:
        assert combination_value(s, result, k) == pytest.approx(values[s], rel=1e-12)
    untouched = set(given.to_flat()) - set(flat)
    assert all(given.to_flat()[n] == result.to_flat()[n] for n in untouched)


def test_held_fields_are_never_solved_for_and_too_many_held_is_an_error():
    symbols = identifiable(0, 9.81, False)
    solved = choose_solved(symbols, held={'torque_constant', 'inductance'})
    assert 'torque_constant' not in solved and 'inductance' not in solved
    assert len(solved) == 3
    with pytest.raises(SolveError, match='without enough free physical parameters'):
        choose_solved(identifiable(1, 9.81, True),
                      held={'torque_constant', 'back_emf_constant', 'inductance', 'travel',
                            'pot_max_voltage', 'motor_resistance'})


def test_a_solution_outside_the_physical_range_is_an_error_naming_the_parameter():
    given = TranselevatorParams()
    values = {s: combination_value(s, given, 0) for s in ('a1', 'a0', 'b0')}
    values['a1'] = 1e-3   # R/L so small that Rm = a1 L - Rc < 0
    with pytest.raises(SolveError, match='x.motor_resistance'):
        solve_axis(given, 0, values, ('motor_resistance', 'torque_constant',
                                      'back_emf_constant'))
