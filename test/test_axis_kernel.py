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

"""The compiled per-axis kernel (numba) against the reference path, Python steps and fallbacks."""

from hypothesis import given, HealthCheck, settings, strategies as st
from legacy_discrete import DiscreteModel as LegacyModel
import numpy as np
import pytest
from test_model_exactness import DT, patterns, unit_fork
from test_model_properties import (assert_finite_in_travel_and_held_still, fraction,
                                   FUZZ_EXAMPLES, params_strategy, voltage)

from transelevator_ros.core import axis_runs
from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.model import FREE, ModelError, TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams


def test_the_kernel_loads_where_numba_is_installed():
    # numba is a declared dependency (setup.py, requirements/runtime.txt): every test run has it
    assert axis_runs.compiled_kernel() is not None, axis_runs.compiled_failure()


@pytest.mark.parametrize('name', list(patterns()))
def test_every_input_pattern_gives_the_states_of_the_reference_path(name):
    model = TranselevatorModel()
    inputs = patterns()[name]
    x0 = model.initial_state((0.1, 0.0, 0.05))
    compiled = DiscreteModel(model, DT, compiled=True)
    states = compiled.simulate(x0, inputs)
    reference = LegacyModel(model, DT).simulate(x0, inputs)
    numpy_path = DiscreteModel(model, DT, compiled=False)
    numpy_path.simulate(x0, inputs)
    assert compiled.event_steps == numpy_path.event_steps > 0
    error = np.abs(states - reference)
    # the bounds of the numpy path in test_model_exactness.py (the current after an impact
    # moves with the impact time, which moves with the last bits of the position)
    assert error[:, 0::3].max() < 1e-12   # m
    assert error[:, 1::3].max() < 1e-12   # m/s
    assert error[:, 2::3].max() < 1e-11   # A


def test_the_kernel_takes_the_steps_python_s_event_solver_takes_one_by_one():
    model = TranselevatorModel()
    inputs = patterns(7)['changing every step'][:3000]
    x0 = model.initial_state((0.1, 0.0, 0.05))
    compiled = DiscreteModel(model, DT, compiled=True)
    states = compiled.simulate(x0, inputs)
    assert compiled.event_steps > 20, 'the lift and the fork meet their stops'
    x = x0.copy()
    for k in range(inputs.shape[0]):   # AxisStops.step every step, every axis
        x = compiled.event_step(x, inputs[k])
        error = np.abs(states[k + 1] - x)
        assert error[0::3].max() < 1e-13 and error[1::3].max() < 1e-13, k
        assert error[2::3].max() < 1e-12, k


def test_the_compiled_loop_does_the_arithmetic_of_its_python_source():
    # the same function run by the interpreter (its helpers compiled in both): no
    # fast-math reordering, bit for bit
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT, compiled=True)
    inputs = np.ascontiguousarray(patterns(8)['changing every step'][:5000, 1])
    parameters = discrete._runners[1].kernel_parameters()
    kernel = axis_runs.compiled_kernel()
    outs = [np.empty((inputs.shape[0], 3)) for _ in range(2)]
    results = [run(parameters, 0.1, 0.0, 0.0, inputs, out, 0)
               for run, out in zip((kernel, kernel.py_func), outs)]
    assert results[0][4] > 10, 'events inside the run'
    assert results[0] == results[1]
    np.testing.assert_array_equal(outs[0], outs[1])


def test_an_axis_without_the_real_closed_form_takes_its_events_in_python():
    # R/L = 2, km/m = 1, kb thmax/(L qmax) = 1 on y: coincident poles, expm for the events
    model = TranselevatorModel(unit_fork(2.0))
    inputs = patterns(9)['reversed every 2 s'][:12000]
    x0 = model.initial_state((0.1, 0.0, 0.5))
    compiled = DiscreteModel(model, DT, compiled=True)
    numpy_path = DiscreteModel(model, DT, compiled=False)
    assert not compiled._runners[2].stops.motion.closed_form
    a, b = compiled.simulate(x0, inputs), numpy_path.simulate(x0, inputs)
    assert compiled._runners[2].event_steps == numpy_path._runners[2].event_steps > 0
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-11)


def test_without_numba_compiled_true_is_refused_and_the_numpy_path_runs(monkeypatch):
    monkeypatch.setattr(axis_runs, '_KERNEL', {'failure': 'numba is not installed (test)'})
    monkeypatch.setattr(axis_runs, 'COMPILED_MIN_STEPS', 10)
    model = TranselevatorModel()
    with pytest.raises(ModelError, match='numba is not installed .test.*pip install numba'):
        DiscreteModel(model, DT, compiled=True)
    inputs = patterns()['random every 50 ms'][:2000]
    x0 = model.initial_state((0.1, 0.0, 0.05))
    states = DiscreteModel(model, DT).simulate(x0, inputs)   # long enough to ask for it
    np.testing.assert_array_equal(
        states, DiscreteModel(model, DT, compiled=False).simulate(x0, inputs))


def test_runs_of_compiled_min_steps_take_the_kernel_and_shorter_ones_the_numpy_path(monkeypatch):
    monkeypatch.setattr(axis_runs, '_KERNEL', {})   # as in a new process
    monkeypatch.setattr(axis_runs, 'COMPILED_MIN_STEPS', 1000)
    model = TranselevatorModel()
    x0 = model.initial_state((0.1, 0.0, 0.05))
    DiscreteModel(model, DT).simulate(x0, np.full((999, 3), 4.0))
    assert axis_runs.compiled_kernel(load=False) is None
    long_run = DiscreteModel(model, DT).simulate(x0, np.full((1000, 3), 4.0))
    assert axis_runs.compiled_kernel(load=False) is not None
    assert axis_runs.compiled_failure() is None
    np.testing.assert_array_equal(
        long_run, DiscreteModel(model, DT, compiled=True).simulate(x0, np.full((1000, 3), 4.0)))
    # loaded or not, a shorter run takes the numpy path: its bits do not depend on the process
    inputs = patterns(5)['changing every step'][:999]
    np.testing.assert_array_equal(
        DiscreteModel(model, DT).simulate(x0, inputs),
        DiscreteModel(model, DT, compiled=False).simulate(x0, inputs))


def test_compiled_must_be_none_true_or_false():
    with pytest.raises(ModelError, match='compiled must be None, True or False'):
        DiscreteModel(TranselevatorModel(), DT, compiled='yes')


@settings(max_examples=FUZZ_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(flat=params_strategy, fractions=st.tuples(fraction, fraction, fraction),
       voltages=st.lists(st.tuples(voltage, voltage, voltage), min_size=1, max_size=4),
       dt=st.sampled_from([1e-5, 1e-4, 1e-3, 1e-2, 0.1]),
       steps=st.integers(1, 60))
def test_any_accepted_run_of_the_kernel_stays_in_travel_and_follows_python_s_steps(
        flat, fractions, voltages, dt, steps):
    model = TranselevatorModel(TranselevatorParams.from_flat(flat))
    compiled = DiscreteModel(model, dt, compiled=True)
    x0 = model.initial_state([f * q for f, q in zip(fractions, model.upper_bounds)])
    inputs = np.repeat(np.array(voltages), steps, axis=0)
    states = compiled.simulate(x0, inputs)
    assert_finite_in_travel_and_held_still(compiled, states)
    reference = np.empty_like(states)   # Python's event solver at every step
    reference[0] = x0
    for k in range(inputs.shape[0]):
        reference[k + 1] = compiled.event_step(reference[k], inputs[k])
    # natural sizes: the travel, and the terminal speed and held current under the run's
    # largest voltage (a velocity of a few 1e-8 m/s under 5 kV is a difference of big terms)
    largest = max(np.abs(inputs).max(), 1.0)
    scale = np.array([[ax.travel, largest / (ax.back_emf_constant * ax.transmission),
                       largest / ax.resistance] for ax in model.params.axes]).ravel()
    scale = np.maximum(scale, np.abs(reference).max(axis=0))
    assert np.all(np.abs(states - reference) <= 1e-9 * scale)


def test_a_held_axis_whose_release_lies_beyond_700_time_constants_stays_held():
    # found by the property above: a held current of 77 A on the upper stop of y (no
    # gravity, balance 0) under -5e-324 V leaves only after ln(77 / 5e-324) = 748 time
    # constants; the ratio in the release time underflowed to 0 and math.log raised
    model = TranselevatorModel(unit_fork(1.0))
    discrete = DiscreteModel(model, 0.1)
    q, v, i = discrete.axis_event_step(2, 1.0, 0.0, 77.06751784981932, -5e-324, 3.6e-5)
    assert (q, v) == (1.0, 0.0)
    assert i == pytest.approx(77.06751784981932 * np.exp(-3.6e-5), rel=1e-12)
    assert discrete.modes(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, q, v, i]))[2] != FREE
