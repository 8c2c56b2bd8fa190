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
The numpy path against an independent 30-digit reference, an extended-precision loop and expm.

``mp_reference`` shares no code with the package (mpmath's expm and findroot on the model
written from its parameters).  The compiled kernel is tested in test_axis_kernel.py; here
every model asks for the numpy path (``compiled=False``).
"""

import functools
import math

from mp_reference import ReferenceModel
import mpmath
import numpy as np
import pytest
from scipy.linalg import expm

from transelevator_ros.core import stop_events
from transelevator_ros.core.axis_runs import BlockRecursion
from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.model import FREE, HELD_LOWER, TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams

DT = 1e-3
STEPS = 20000
SCALE = np.array([14.0, 10.0, 4.0])


def patterns(seed=0):
    """Return the four input patterns of the benchmark, 20 s each."""
    rng = np.random.default_rng(seed)
    t = np.arange(STEPS) * DT
    reversed_every_2_s = np.where((np.arange(STEPS) // 2000) % 2 == 0, 1.0, -1.0)
    return {
        'paper experiment 14 10 4 V': np.tile(SCALE, (STEPS, 1)),
        'reversed every 2 s': np.tile(SCALE, (STEPS, 1)) * reversed_every_2_s[:, None],
        'random every 50 ms': np.repeat(rng.uniform(-1, 1, (STEPS // 50, 3)), 50, axis=0) * SCALE,
        'changing every step': (np.sin(2 * np.pi * t / 4.0)[:, None]
                                + 0.2 * rng.uniform(-1, 1, (STEPS, 3))) * SCALE,
    }


@functools.lru_cache(maxsize=None)
def reference_states(name):
    """Return the 30-digit reference's trajectory of pattern ``name`` (computed once)."""
    model = TranselevatorModel()
    return ReferenceModel(model.params, DT).simulate(model.initial_state((0.1, 0.0, 0.05)),
                                                     patterns()[name])


def assert_within_the_exactness_bounds(states, reference):
    """Assert the package's ``states`` are within 1e-12 m, 1e-12 m/s, 1e-11 A of ``reference``."""
    error = np.abs(states - reference)
    assert error[:, 0::3].max() < 1e-12   # m
    assert error[:, 1::3].max() < 1e-12   # m/s
    # an impact changes the slope of the current by c|v| (c = kb thmax / (L qmax)): the
    # 1e-14 m by which the rounding moves it moves the impact by 3e-14 s, and the current
    # after it by up to ~4e-12 A
    assert error[:, 2::3].max() < 1e-11   # A


@pytest.mark.parametrize('name', list(patterns()))
def test_every_input_pattern_gives_the_states_of_the_independent_reference(name):
    model = TranselevatorModel()
    fast = DiscreteModel(model, DT, compiled=False)
    states = fast.simulate(model.initial_state((0.1, 0.0, 0.05)), patterns()[name])
    assert fast.event_steps > 0, 'every pattern meets the stops'
    assert_within_the_exactness_bounds(states, reference_states(name))


def test_the_reference_steps_to_1e_20_of_one_exponential_over_the_whole_run():
    # mid travel of a 4 m machine, a constant input, no event: 20,000 fixed-point steps of
    # the reference against expm over 20 s in one product (both in 30 digits)
    base = TranselevatorParams()
    params = base.with_flat({
        **{f'{a}.travel': 4.0 for a in 'xzy'},
        **{f'{a}.pot_max_angle': ax.transmission * 4.0 for a, ax in zip('xzy', base.axes)}})
    model = TranselevatorModel(params)
    u = np.array([0.02, model.balance_currents[1] * params.z.resistance + 0.001, -0.03])
    x0 = model.initial_state((2.0, 2.0, 2.0))
    reference = ReferenceModel(params, DT)
    states = reference.simulate(x0, np.tile(u, (STEPS, 1)))
    assert reference.events == 0
    with mpmath.workdps(30):
        for k, axis in enumerate(reference.axes):
            z = mpmath.matrix([*(mpmath.mpf(float(c)) for c in x0[3 * k:3 * k + 3]),
                               mpmath.mpf(float(u[k])), 1])
            exact = mpmath.expm(axis.matrix * STEPS * axis.dt) * z
            for j in range(3):
                assert abs(states[-1, 3 * k + j] - exact[j]) <= 1e-20 + 2 ** -53 * abs(exact[j])


def test_the_reference_s_modal_motion_equals_mpmath_s_expm():
    reference = ReferenceModel(TranselevatorParams(), DT)
    with mpmath.workdps(30):
        for axis in reference.axes:
            state, u = (mpmath.mpf('0.1'), mpmath.mpf('0.3'), mpmath.mpf('2.5')), mpmath.mpf(7)
            for t in ('1e-9', '3e-4', '1e-3'):
                t = mpmath.mpf(t)
                z = mpmath.expm(axis.matrix * t) * mpmath.matrix([*state, u, 1])
                for got, want in zip(axis.modal(state, u, t), z):
                    assert abs(got - want) < 1e-25


@pytest.mark.parametrize('chunk', [1, 7, 256, 8192], ids=lambda c: f'chunk {c}')
def test_the_window_length_does_not_change_the_states(chunk):
    model = TranselevatorModel()
    inputs = patterns(1)['random every 50 ms'][:6000]
    x0 = model.initial_state((0.2, 0.1, 0.1))
    states = DiscreteModel(model, DT, chunk=chunk, compiled=False).simulate(x0, inputs)
    reference = DiscreteModel(model, DT, compiled=False).simulate(x0, inputs)
    np.testing.assert_allclose(states, reference, rtol=0, atol=1e-13)


def test_block_recursions_match_an_extended_precision_loop_of_the_same_step_map():
    # mid travel of a 4 m machine with Table 1's gearing (thmax/qmax): the recursion alone
    base = TranselevatorParams()
    params = base.with_flat({
        **{f'{a}.travel': 4.0 for a in 'xzy'},
        **{f'{a}.pot_max_angle': ax.transmission * 4.0 for a, ax in zip('xzy', base.axes)}})
    model = TranselevatorModel(params)
    discrete = DiscreteModel(model, DT, compiled=False)
    rng = np.random.default_rng(5)
    inputs = rng.uniform(-2.0, 2.0, (STEPS, 3))
    inputs[:, 1] += model.balance_currents[1] * params.z.resistance   # the lift hovers
    x0 = model.initial_state((2.0, 2.0, 2.0))
    states = discrete.simulate(x0, inputs)
    assert discrete.event_steps == 0
    phi = discrete.Phi.astype(np.longdouble)
    z = np.concatenate((x0, inputs[0], [1.0])).astype(np.longdouble)
    loop = np.empty((STEPS + 1, 9), dtype=np.longdouble)
    loop[0] = x0
    for k in range(STEPS):
        z[9:12] = inputs[k]
        z[:9] = phi[:9] @ z
        loop[k + 1] = z[:9]
    scale = np.abs(loop).max(axis=0).astype(float)
    error = np.abs(states - loop).astype(float).max(axis=0)
    assert np.all(error <= 1e-14 * np.maximum(scale, 1.0)), error


def test_a_block_recursion_of_any_length_equals_the_step_by_step_recursion():
    step_map = DiscreteModel(TranselevatorModel(), DT).axis_step_map(2, FREE)
    recursion = BlockRecursion(step_map)
    rng = np.random.default_rng(2)
    for steps in (1, 31, 32, 33, 512, 513, 9000):
        inputs = rng.uniform(-4.0, 4.0, steps)
        x = np.array([0.1, 0.05, -0.02])
        expected = np.empty((steps, 3))
        for k in range(steps):
            x = step_map[:3] @ np.array([x[0], x[1], x[2], inputs[k], 1.0])
            expected[k] = x
        got = recursion.states(np.array([0.1, 0.05, -0.02]), inputs)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13)


def axis_vector(model, axis, kind=None):
    """Return the parameter vector of ``axis`` (as Python floats), its kind forced if given."""
    p = list(DiscreteModel(model, DT, compiled=False)._runners[axis].stops.scalars)
    if kind is not None:
        p[stop_events.KIND] = kind
    return p


@pytest.mark.parametrize('kind', [stop_events.CLOSED_FORM, stop_events.SERIES],
                         ids=['closed form', 'series'])
@pytest.mark.parametrize('axis', [0, 1, 2], ids=['x', 'z', 'y'])
def test_the_free_motion_equals_expm_over_any_part_of_a_step(axis, kind):
    model = TranselevatorModel()
    matrix = model.augmented_axis_matrix(axis, FREE)
    assert axis_vector(model, axis)[stop_events.KIND] == stop_events.CLOSED_FORM, \
        'Table 1 has well separated real poles on every axis'
    p = axis_vector(model, axis, kind)
    rng = np.random.default_rng(axis)
    for t in np.concatenate((rng.uniform(0, DT, 20), [DT, 1e-12, 0.0])):
        z0 = np.array([0.1, rng.normal(), rng.normal(), rng.uniform(-24, 24), 1.0])
        exact = expm(matrix * t) @ z0
        np.testing.assert_allclose(stop_events.free_state(p, *z0[:4], t), exact[:3],
                                   rtol=1e-12, atol=1e-14)


def unit_fork(resistance: float) -> TranselevatorParams:
    """Table 1 with a fork of unit L, km, kb, m, thmax and travel, and motor resistance R."""
    return TranselevatorParams().with_flat({
        'y.inductance': 1.0, 'y.motor_resistance': resistance, 'y.circuit_resistance': 0.0,
        'y.torque_constant': 1.0, 'y.back_emf_constant': 1.0, 'y.mass': 1.0,
        'y.pot_max_angle': 1.0, 'y.travel': 1.0})


def test_the_closed_form_is_refused_where_it_would_lose_digits_and_the_series_is_used():
    # R/L = 2, km/m = 1, kb thmax/(L qmax) = 1: the two poles of (v, i) coincide at -1
    model = TranselevatorModel(unit_fork(2.0))
    matrix = model.augmented_axis_matrix(2, FREE)
    p = axis_vector(model, 2)
    assert p[stop_events.L1] == p[stop_events.L2] == -1.0
    assert p[stop_events.KIND] == stop_events.SERIES
    for t in (DT, 0.3 * DT, 1e-9):
        z0 = np.array([0.5, 0.01, 0.2, 3.0, 1.0])
        np.testing.assert_allclose(stop_events.free_state(p, *z0[:4], t),
                                   (expm(matrix * t) @ z0)[:3], rtol=1e-15, atol=1e-16)


@pytest.mark.parametrize('kind', [stop_events.CLOSED_FORM, stop_events.SERIES],
                         ids=['Halley on the closed form', 'Newton on the series'])
def test_stop_times_are_located_to_1e_15_s(kind):
    # the lift at 10 V from mid travel, fast upwards: it reaches its upper stop in the step
    model = TranselevatorModel()
    p = axis_vector(model, 1, kind)
    matrix = model.augmented_axis_matrix(1, FREE)
    upper = model.upper_bounds[1]
    q, v, i, u = upper - 1e-4, 0.2, 1.5, 10.0
    end_q = stop_events.free_state(p, q, v, i, u, DT)[0]
    assert end_q > upper
    t, hit_q, _, _ = stop_events.stop_time(p, q, v, i, u, upper, DT, end_q)
    # the root of q(t) = upper on expm, by bisection
    lo, hi = 0.0, DT
    z0 = np.array([q, v, i, u, 1.0])
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = ((mid, hi) if (expm(matrix * mid) @ z0)[0] < upper else (lo, mid))
    assert abs(t - 0.5 * (lo + hi)) < 1e-15 + 4e-16 * t
    assert abs(hit_q - upper) < 1e-15


def test_event_steps_through_the_closed_form_equal_those_through_the_series():
    model = TranselevatorModel()
    fast = DiscreteModel(model, DT, compiled=False)
    slow = DiscreteModel(model, DT, compiled=False)
    for runner in slow._runners:   # force the series
        runner.stops.parameters[stop_events.KIND] = stop_events.SERIES
        runner.stops.scalars[stop_events.KIND] = stop_events.SERIES
    inputs = patterns(3)['changing every step'][:8000]
    x0 = model.initial_state((0.1, 0.0, 0.05))
    a, b = fast.simulate(x0, inputs), slow.simulate(x0, inputs)
    assert fast.event_steps == slow.event_steps > 10
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_a_held_axis_follows_its_first_order_current_under_per_step_inputs():
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT, compiled=False)
    rng = np.random.default_rng(4)
    inputs = np.zeros((500, 3))
    inputs[:, 0] = rng.uniform(-14.0, -1.0, 500)   # pushes x against its lower stop
    states = discrete.simulate(model.initial_state((0.0, 0.0, 0.0)), inputs)
    assert np.all(states[:, 0] == 0.0) and np.all(states[:, 1] == 0.0)
    assert all(discrete.modes(s)[0] == HELD_LOWER for s in states[1:])
    ax = model.params.x
    rate = ax.resistance / ax.inductance
    i = 0.0
    for k in range(500):   # i' = -(R/L) i + U/L, exact over each step
        held = inputs[k, 0] / ax.resistance
        i = held + (i - held) * math.exp(-rate * DT)
        assert states[k + 1, 2] == pytest.approx(i, rel=1e-12, abs=1e-15)
