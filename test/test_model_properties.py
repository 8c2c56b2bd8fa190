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
Property-based fuzzing of the model core (hypothesis).

For any voltages the model accepts (finite, within +-MAX_INPUT_VOLTAGE), initial positions
inside the travel, parameter sets inside their declared ranges and steps dt in the range the
nodes allow: the state stays finite, positions stay inside [0, qmax], and an axis held at a
stop has zero velocity.
"""

import os

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.model import (
    FREE, MAX_INPUT_VOLTAGE, ModelError, TranselevatorModel)
from transelevator_ros.core.params import (
    AXES, AXIS_FIELDS, GRAVITY_SPEC, TranselevatorParams)


def log_uniform(spec):
    """Values across the declared range of ``spec``, spread over its decades."""
    low = spec.lower if spec.lower > 0 else 1e-6
    exponents = st.floats(np.log10(low), np.log10(spec.upper))
    values = exponents.map(lambda e: float(min(max(10.0 ** e, spec.lower), spec.upper)))
    if spec.lower == 0.0:
        values = st.one_of(st.just(0.0), values)
    return values


params_strategy = st.fixed_dictionaries({
    **{f'{axis}.{name}': log_uniform(spec) for axis in AXES
       for name, spec in AXIS_FIELDS.items()},
    'gravity': st.floats(GRAVITY_SPEC.lower, GRAVITY_SPEC.upper),
})
FUZZ_EXAMPLES = int(os.environ.get('FUZZ_EXAMPLES', '150'))
"""Examples per property (CI: 150; a longer hunt: FUZZ_EXAMPLES=3000)."""

voltage = st.floats(-MAX_INPUT_VOLTAGE, MAX_INPUT_VOLTAGE, allow_nan=False)
fraction = st.floats(0.0, 1.0)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(flat=params_strategy, fractions=st.tuples(fraction, fraction, fraction),
       voltages=st.lists(st.tuples(voltage, voltage, voltage), min_size=1, max_size=4),
       dt=st.sampled_from([1e-5, 1e-4, 1e-3, 1e-2, 0.1]),
       steps=st.integers(1, 60))
def test_any_accepted_run_stays_finite_inside_the_travel_and_held_axes_are_still(
        flat, fractions, voltages, dt, steps):
    params = TranselevatorParams.from_flat(flat)
    model = TranselevatorModel(params)
    discrete = DiscreteModel(model, dt)
    x0 = model.initial_state([f * q for f, q in zip(fractions, model.upper_bounds)])
    inputs = np.repeat(np.array(voltages), steps, axis=0)
    assert_finite_in_travel_and_held_still(discrete, discrete.simulate(x0, inputs))


def assert_finite_in_travel_and_held_still(discrete, states):
    """Assert every state is finite, inside the travel, and still where an axis is held."""
    assert np.all(np.isfinite(states))
    positions = states[:, 0::3]
    assert np.all(positions >= 0.0) and np.all(positions <= discrete.model.upper_bounds)
    for state in states[1:]:
        for k, mode in enumerate(discrete.modes(state)):
            if mode != FREE:
                assert state[3 * k + 1] == 0.0


@settings(max_examples=50, deadline=None)
@given(u=st.one_of(st.floats(allow_nan=True, allow_infinity=True).filter(
    lambda v: not np.isfinite(v) or abs(v) > MAX_INPUT_VOLTAGE)))
def test_voltages_the_model_does_not_accept_raise_a_model_error_and_change_nothing(u):
    model = TranselevatorModel()
    discrete = DiscreteModel(model, 1e-3)
    x0 = model.initial_state((0.1, 0.0, 0.1))
    before = x0.copy()
    with pytest.raises(ModelError, match='input voltages must be'):
        discrete.step(x0, [0.0, u, 0.0])
    np.testing.assert_array_equal(x0, before)
