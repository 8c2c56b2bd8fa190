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

"""The machine compiled (numba) and interpreted: one source, the reference path, the fallbacks."""

import os
import subprocess
import sys

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from test_model_exactness import (assert_within_the_exactness_bounds, DT, patterns,
                                  reference_states, unit_fork)
from test_model_properties import (assert_finite_in_travel_and_held_still, fraction,
                                   FUZZ_EXAMPLES, params_strategy, voltage)

from transelevator_ros.core import kernel_loader, stop_events
from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.model import FREE, ModelError, TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams


def test_the_kernel_loads_where_numba_is_installed():
    # numba is a declared dependency (setup.py, requirements/runtime.txt): every test run has it
    assert kernel_loader.compiled_kernel() is not None, kernel_loader.compiled_failure()


@pytest.mark.parametrize('name', list(patterns()))
def test_every_input_pattern_gives_the_states_of_the_independent_reference(name):
    model = TranselevatorModel()
    inputs = patterns()[name]
    x0 = model.initial_state((0.1, 0.0, 0.05))
    compiled = DiscreteModel(model, DT, compiled=True)
    states = compiled.simulate(x0, inputs)
    numpy_path = DiscreteModel(model, DT, compiled=False)
    fallback = numpy_path.simulate(x0, inputs)
    assert compiled.event_steps == numpy_path.event_steps > 0
    # the bounds of the numpy path in test_model_exactness.py (the current after an impact
    # moves with the impact time, which moves with the last bits of the position)
    assert_within_the_exactness_bounds(states, reference_states(name))
    # the two paths: within the documented rounding (docs/model.md)
    error = np.abs(states - fallback)
    assert error[:, 0::3].max() <= 6.0e-14   # m
    assert error[:, 1::3].max() <= 8.8e-13   # m/s
    assert error[:, 2::3].max() <= 1.4e-11   # A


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


def test_the_compiled_functions_are_numba_s_of_the_very_functions_the_interpreter_runs():
    from transelevator_ros.core import axis_kernel
    assert set(axis_kernel.COMPILED) == {fn.__name__ for fn in stop_events.PHYSICS}
    for fn in stop_events.PHYSICS:
        assert axis_kernel.COMPILED[fn.__name__].py_func is fn
        assert getattr(stop_events, fn.__name__) is fn
    assert axis_kernel.run_axis is kernel_loader.compiled_kernel()
    assert axis_kernel.run_axis.py_func is stop_events.run_axis


@pytest.mark.parametrize('params, axis, pattern', [
    (TranselevatorParams(), 1, 'changing every step'),
    (unit_fork(2.0), 2, 'reversed every 2 s')], ids=['closed form (lift)', 'series (y)'])
def test_the_compiled_run_does_the_arithmetic_of_the_interpreted_one_bit_for_bit(
        params, axis, pattern):
    # no fast-math reordering: the same function, compiled or interpreted, gives the same bits
    model = TranselevatorModel(params)
    discrete = DiscreteModel(model, DT, compiled=True)
    inputs = np.ascontiguousarray(patterns(8)[pattern][:12000, axis])
    stops = discrete._runners[axis].stops
    outs = [np.empty((inputs.shape[0], 3)) for _ in range(2)]
    kernel = kernel_loader.compiled_kernel()
    results = [kernel(stops.parameters, 0.1, 0.0, 0.0, 0.0, inputs, outs[0], 0,
                      inputs.shape[0], 0),
               stop_events.run_axis(stops.scalars, 0.1, 0.0, 0.0, 0.0, inputs.tolist(),
                                    outs[1], 0, inputs.shape[0], 0)]
    assert results[0][5] > 3, 'events inside the run'
    assert results[0] == results[1]
    np.testing.assert_array_equal(outs[0], outs[1])


def test_an_axis_without_the_real_closed_form_is_run_by_the_kernel_events_included():
    # R/L = 2, km/m = 1, kb thmax/(L qmax) = 1 on y: coincident poles, the series
    model = TranselevatorModel(unit_fork(2.0))
    inputs = patterns(9)['reversed every 2 s'][:12000]
    x0 = model.initial_state((0.1, 0.0, 0.5))
    compiled = DiscreteModel(model, DT, compiled=True)
    numpy_path = DiscreteModel(model, DT, compiled=False)
    assert not compiled._runners[2].stops.closed_form
    a, b = compiled.simulate(x0, inputs), numpy_path.simulate(x0, inputs)
    assert compiled._runners[2].event_steps == numpy_path._runners[2].event_steps > 0
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-11)


def test_without_numba_compiled_true_is_refused_and_the_numpy_path_runs(monkeypatch):
    monkeypatch.setattr(kernel_loader, '_KERNEL', {'failure': 'numba is not installed (test)'})
    model = TranselevatorModel()
    with pytest.raises(ModelError, match='numba is not installed .test.*pip install numba'):
        DiscreteModel(model, DT, compiled=True)
    inputs = patterns()['random every 50 ms'][:2000]
    x0 = model.initial_state((0.1, 0.0, 0.05))
    default = DiscreteModel(model, DT)
    assert not default.compiled
    np.testing.assert_array_equal(
        default.simulate(x0, inputs),
        DiscreteModel(model, DT, compiled=False).simulate(x0, inputs))


def test_with_numba_the_default_is_the_kernel_for_every_run_length():
    model = TranselevatorModel()
    x0 = model.initial_state((0.1, 0.0, 0.05))
    for steps in (1, 7, 999):
        inputs = patterns(5)['changing every step'][:steps]
        default = DiscreteModel(model, DT)
        assert default.compiled
        np.testing.assert_array_equal(
            default.simulate(x0, inputs),
            DiscreteModel(model, DT, compiled=True).simulate(x0, inputs))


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


def random_schedule(steps, seed=11):
    """Voltages redrawn every 50 ms up to +-24 V on every axis: stops met again and again."""
    rng = np.random.default_rng(seed)
    held = rng.uniform(-24.0, 24.0, (steps // 50 + 1, 3))
    return np.repeat(held, 50, axis=0)[:steps]


SCHEDULES = {
    'paper experiment 14 10 4 V': lambda steps: np.broadcast_to([14.0, 10.0, 4.0], (steps, 3)),
    'random every 50 ms, +-24 V': random_schedule,
}


@pytest.mark.parametrize('name', list(SCHEDULES))
def test_a_run_of_n_steps_is_the_first_n_steps_of_a_longer_one_across_2e6_steps(name):
    # 2,000,000 steps was the length from which the kernel took over (COMPILED_MIN_STEPS)
    model = TranselevatorModel()
    x0 = model.initial_state((0.1, 0.0, 0.05))
    inputs = np.ascontiguousarray(SCHEDULES[name](2_000_001))
    longer = DiscreteModel(model, DT).simulate(x0, inputs)
    discrete = DiscreteModel(model, DT)
    shorter = discrete.simulate(x0, inputs[:1_999_999])
    if name.startswith('random'):
        assert discrete.event_steps > 10_000, 'stops met all along'
    assert np.array_equal(shorter, longer[:2_000_000])


@pytest.mark.parametrize('name', list(SCHEDULES))
def test_short_runs_are_prefixes_of_each_other(name):
    model = TranselevatorModel()
    x0 = model.initial_state((0.1, 0.0, 0.05))
    inputs = np.ascontiguousarray(SCHEDULES[name](5000))
    longest = DiscreteModel(model, DT).simulate(x0, inputs)
    for steps in (1, 2, 17, 255, 256, 257, 4999):
        np.testing.assert_array_equal(
            DiscreteModel(model, DT).simulate(x0, inputs[:steps]), longest[:steps + 1])


@pytest.mark.parametrize('name', list(SCHEDULES))
def test_k_calls_that_continue_each_other_equal_one_call_bit_for_bit(name):
    model = TranselevatorModel()
    x0 = model.initial_state((0.1, 0.0, 0.05))
    inputs = np.ascontiguousarray(SCHEDULES[name](60_000))
    whole = DiscreteModel(model, DT).simulate(x0, inputs)
    discrete = DiscreteModel(model, DT)
    cuts = np.sort(np.random.default_rng(3).choice(np.arange(1, 60_000), 40, replace=False))
    pieces, x = [x0[None, :]], x0
    for start, end in zip(np.r_[0, cuts], np.r_[cuts, 60_000]):
        part = discrete.simulate(x, inputs[start:end])[1:]
        pieces.append(part)
        x = part[-1]
    assert np.array_equal(np.concatenate(pieces), whole)
    # held inputs by advance, as the simulation calls it: the same run
    steps = [1, 5, 250, 3000, 7, 1]
    u = np.array([14.0, 10.0, 4.0])
    held = DiscreteModel(model, DT).simulate(x0, np.broadcast_to(u, (sum(steps), 3)))
    x, rows = x0, []
    for n in steps:
        part = discrete.advance(x, u, n)
        rows.append(part)
        x = part[-1]
    assert np.array_equal(np.concatenate(rows), held[1:])


def test_a_run_from_a_state_no_run_ended_in_starts_afresh():
    # the carry is kept for the exact end state only: any other start is a new run
    model = TranselevatorModel()
    x0 = model.initial_state((0.1, 0.0, 0.05))
    inputs = random_schedule(3000)
    discrete = DiscreteModel(model, DT)
    end = discrete.simulate(x0, inputs[:1000])[-1]
    moved = end.copy()
    moved[0] = np.nextafter(moved[0], 1.0)
    np.testing.assert_array_equal(discrete.simulate(moved, inputs[1000:]),
                                  DiscreteModel(model, DT).simulate(moved, inputs[1000:]))


HIDE_NUMBA = """
import importlib.abc, sys
class HideNumba(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == 'numba' or name.startswith('numba.'):
            raise ImportError('numba hidden by the test')
sys.meta_path.insert(0, HideNumba())
"""

RUN_PATTERN = """
import sys
import numpy as np
from transelevator_ros.core import kernel_loader
from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.model import TranselevatorModel
model = TranselevatorModel()
notes = []
kernel_loader.on_kernel_note(notes.append)   # as sim_node logs it
discrete = DiscreteModel(model, 1e-3)   # the kernel loads in the background
states = discrete.simulate(model.initial_state((0.1, 0.0, 0.05)), np.load(sys.argv[1]))
np.save(sys.argv[2], states)
print(discrete.compiled)
print(kernel_loader.compiled_failure())
print(kernel_loader.kernel_note())
print(notes)
"""


def run_pattern_in_a_child(tmp_path, name, prelude='', env=None):
    """Run pattern ``name`` by DiscreteModel's default in a new process; (states, lines)."""
    np.save(tmp_path / 'inputs.npy', patterns()[name])
    result = subprocess.run(
        [sys.executable, '-c', prelude + RUN_PATTERN, str(tmp_path / 'inputs.npy'),
         str(tmp_path / 'states.npy')], capture_output=True, text=True, timeout=600,
        env=dict(os.environ, **(env or {})))
    assert result.returncode == 0, result.stderr
    return np.load(tmp_path / 'states.npy'), result.stdout.splitlines()


@pytest.mark.parametrize('name', ['random every 50 ms', 'changing every step'])
def test_an_install_without_numba_runs_the_fallback_to_the_documented_rounding(tmp_path, name):
    states, (compiled, failure, note, notes) = run_pattern_in_a_child(tmp_path, name,
                                                                      HIDE_NUMBA)
    assert compiled == 'False' and 'numba is not installed' in failure and note == 'None'
    assert notes == '[]'
    model = TranselevatorModel()
    here = DiscreteModel(model, DT).simulate(model.initial_state((0.1, 0.0, 0.05)),
                                             patterns()[name])
    error = np.abs(states - here)
    assert 0.0 < error.max(), 'two paths: rounding differs somewhere'
    assert error[:, 0::3].max() <= 6.0e-14   # m
    assert error[:, 1::3].max() <= 8.8e-13   # m/s
    assert error[:, 2::3].max() <= 1.4e-11   # A


def test_where_no_cache_directory_is_writable_the_kernel_compiles_in_memory_and_says_so(
        tmp_path):
    # numba's cache only in NUMBA_CACHE_DIR, and that under a regular file: not writable
    # whoever runs the test (a read-only install whose other cache places fail the same way)
    (tmp_path / 'a file').write_text('')
    env = {'NUMBA_CACHE_DIR': str(tmp_path / 'a file' / 'cache'),
           'NUMBA_CACHE_LOCATOR_CLASSES': 'UserProvidedCacheLocator'}
    states, (compiled, failure, note, notes) = run_pattern_in_a_child(
        tmp_path, 'random every 50 ms', env=env)
    assert compiled == 'True' and failure == 'None'
    assert note.startswith('numba cannot cache the axis kernel (cannot cache function')
    assert 'compiled in memory in' in note and 'again in every process' in note
    assert notes == repr([note]), 'said once, to who listens'
    model = TranselevatorModel()
    np.testing.assert_array_equal(states, DiscreteModel(model, DT).simulate(
        model.initial_state((0.1, 0.0, 0.05)), patterns()['random every 50 ms']))
