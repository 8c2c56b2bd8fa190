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

"""Identification accuracy on perturbed rigs, its statistics, and bad recordings."""

from ident_helpers import perturbed_params, record
import numpy as np
import pytest

from transelevator_ros.core.calibration import (axis_problem, combination_rows, e_y,
                                                identify)
from transelevator_ros.core.excitation import AxisExcitation, design_schedule
from transelevator_ros.core.identifiability import (coefficients, combination_value,
                                                    identifiable)
from transelevator_ros.core.identification import AxisProblem, cramer_rao
from transelevator_ros.core.params import AXES, TranselevatorParams
from transelevator_ros.core.recording_io import RecordingError

NOISE = 0.005


def relative_errors(calibration, rig):
    return {(name, s): e.value / combination_value(s, rig, AXES.index(name)) - 1.0
            for name, result in calibration.axes.items()
            for s, e in result.estimates.items()}


@pytest.mark.parametrize('seed', [5, 6], ids=['rig5', 'rig6'])
def test_noise_free_data_of_a_rig_30_percent_off_give_the_combinations_within_0_1_percent(
        seed):
    rig = perturbed_params(seed)
    recording, clean = record(rig, design_schedule(30.0, seed=seed).u)
    calibration = identify(recording)
    errors = relative_errors(calibration, rig)
    assert {s for (_, s) in errors} >= {'a1', 'a0', 'b0', 'c'}
    assert max(abs(v) for v in errors.values()) < 1e-3, errors
    start_errors = [abs(e.start / combination_value(s, rig, AXES.index(n)) - 1.0)
                    for n, r in calibration.axes.items() for s, e in r.estimates.items()]
    assert max(start_errors) > 0.2   # the start (Table 1) was far off
    # the identified physical parameters reproduce the recording
    assert calibration.e_y_after.rmse < 1e-6 < 0.01 < calibration.e_y_before.rmse
    np.testing.assert_allclose(calibration.predicted_after, clean, atol=1e-5)


def crlb(recording, k, rig, sigma):
    fitted = axis_problem(recording, k, TranselevatorParams())
    problem = AxisProblem(fitted.data, coefficients(rig, k), fitted.free,
                          None if fitted.fit_y0 else 0.0, fitted.rails, fitted.plateau)
    x_true = problem.x0()
    if problem.fit_y0:
        x_true[-1] = 0.0
    symbols = identifiable(k, rig.gravity, 'vmax' in fitted.free)
    rows = combination_rows(problem.free, problem.fit_y0, symbols)
    return dict(zip(symbols, np.sqrt(np.diag(rows @ cramer_rao(problem, x_true, sigma)
                                             @ rows.T))))


def test_with_sensor_noise_and_an_adc_the_errors_match_the_cramer_rao_bound():
    rig = perturbed_params(2)
    recording, clean = record(rig, design_schedule(60.0, seed=1).u, noise_std=NOISE,
                              adc_bits=12, seed=7)
    calibration = identify(recording)
    errors = relative_errors(calibration, rig)
    for name, result in calibration.axes.items():
        k = AXES.index(name)
        bound = crlb(recording, k, rig, NOISE)
        assert result.fit.sigma == pytest.approx(NOISE, rel=0.05)
        for symbol, estimate in result.estimates.items():
            se = estimate.standard_error / estimate.value
            assert abs(errors[(name, symbol)]) <= 3.0 * se, (name, symbol)
            assert bound[symbol] / 1.5 <= se <= 1.5 * bound[symbol], (name, symbol)
    floor = e_y(recording, clean).rmse
    assert abs(calibration.e_y_after.rmse / floor - 1.0) < 0.1
    assert calibration.e_y_before.rmse > 10 * floor


def test_raw_noise_without_an_adc_is_fitted_without_rails():
    rig = perturbed_params(9)
    slow = {'z': AxisExcitation('steps', 3.0, 0.4, (1.0, 2.0))}   # sits at each stop 0.3 s
    recording, _ = record(rig, design_schedule(20.0, seed=4, excitations=slow).u,
                          noise_std=NOISE, seed=3)
    calibration = identify(recording, axes=('z',))
    result = calibration.axes['z']
    assert result.problem.rails == (False, False)
    assert result.upper_stop   # found from the flat, pushed run at the top
    for symbol, estimate in result.estimates.items():
        error = estimate.value - combination_value(symbol, rig, 1)
        assert abs(error) <= 3.0 * estimate.standard_error, symbol
    assert set(calibration.axes) == {'z'}
    assert calibration.params.x == TranselevatorParams().x


def test_held_parameters_stay_and_others_absorb_the_combinations():
    rig = perturbed_params(4)
    recording, _ = record(rig, design_schedule(15.0, seed=2).u)
    given = TranselevatorParams().with_flat({'x.torque_constant': rig.x.torque_constant})
    calibration = identify(recording, given, held={'x.torque_constant'}, axes=('x',))
    solved = calibration.axes['x'].solved
    assert 'x.torque_constant' not in solved and len(solved) == 3
    assert calibration.params.x.torque_constant == rig.x.torque_constant
    for symbol in ('a1', 'a0', 'b0'):
        assert combination_value(symbol, calibration.params, 0) == pytest.approx(
            combination_value(symbol, rig, 0), rel=1e-4)


def still_inputs(steps=5000):
    u = design_schedule(steps * 1e-3, seed=1).u.copy()
    u[:, 0] = 0.0
    return u


@pytest.mark.parametrize('inputs, axes, message', [
    (still_inputs(), ('x',), 'axis x never moved'),
    (np.tile([0.0, 10.0, 0.0], (5000, 1)), ('z',), 'Y2 is saturated at a stop'),
], ids=['never-moved', 'saturated'])
def test_an_axis_that_cannot_be_identified_is_named(inputs, axes, message):
    recording, _ = record(TranselevatorParams(), inputs)
    with pytest.raises(RecordingError, match=message):
        identify(recording, axes=axes)


def test_outputs_above_the_given_vomax_without_a_stop_ask_for_it():
    rig = TranselevatorParams().with_flat({'y.pot_max_voltage': 3.0})
    u = np.zeros((5000, 3))
    u[:, 2] = np.where(np.arange(5000) < 1000, 3.0, -3.0)
    recording, clean = record(rig, u)
    assert 2.1 < clean[:, 2].max() < 2.9   # y climbs past 2 V, not to its 3 V stop
    with pytest.raises(RecordingError, match='above Vomax = 2 V.*--fix y.pot_max_voltage'):
        identify(recording, axes=('y',))
