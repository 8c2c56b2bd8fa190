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

"""The per-axis simulator in output units gives DiscreteModel's outputs, stops included."""

from hypothesis import given, settings, strategies as st
from ident_helpers import perturbed_params
import numpy as np
import pytest

from transelevator_ros.core.axis_sim import AxisSimulator
from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.identifiability import coefficients
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import TranselevatorParams

DT = 1e-3


def reference_outputs(params, inputs, position=(0.0, 0.0, 0.0)):
    model = TranselevatorModel(params)
    states = DiscreteModel(model, DT).simulate(model.initial_state(position), inputs)
    return model.output(states)


def binary_inputs(seed, steps, bits=(7, 23, 61), amplitudes=(24.0, 3.0, 6.0),
                  offsets=(0.0, 0.68, 0.0)):
    rng = np.random.default_rng(seed)
    u = np.empty((steps, 3))
    for k in range(3):
        signs = rng.choice([-1.0, 1.0], steps // bits[k] + 1)
        u[:, k] = offsets[k] + amplitudes[k] * np.repeat(signs, bits[k])[:steps]
    return u


@pytest.mark.parametrize('seed', [0, 1, 2], ids=['rig0', 'rig1', 'rig2'])
def test_each_axis_matches_the_discrete_model_through_many_stop_contacts(seed):
    params = perturbed_params(seed)
    u = binary_inputs(seed, 20000)
    expected = reference_outputs(params, u, (0.1, 0.0, 0.05))
    contacts = 0
    for k in range(3):
        vmax = params.axes[k].pot_max_voltage
        sim = AxisSimulator(coefficients(params, k), DT)
        y = sim.simulate(u[:, k], y0=expected[0, k])
        np.testing.assert_allclose(y, expected[:, k], rtol=0, atol=1e-10 * vmax)
        on_stop = (expected[:, k] <= 0.0) | (expected[:, k] >= vmax)
        contacts += int(np.sum(np.diff(on_stop.astype(int)) == 1))
    assert contacts > 20   # the comparison went through stops and releases


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.floats(0.2, 5.0), bit=st.integers(1, 200))
def test_random_rigs_and_inputs_match_the_discrete_model(seed, scale, bit):
    params = perturbed_params(seed, 0.5)
    rng = np.random.default_rng(seed)
    steps = 3000
    u = np.repeat(rng.uniform(-1.0, 1.0, (steps // bit + 1, 3)), bit, axis=0)[:steps]
    u = u * np.array([24.0, 3.0 * scale, 8.0]) + np.array([0.0, 0.7, 0.0])
    expected = reference_outputs(params, u)
    for k in range(3):
        y = AxisSimulator(coefficients(params, k), DT).simulate(u[:, k])
        np.testing.assert_allclose(y, expected[:, k], rtol=0,
                                   atol=1e-9 * params.axes[k].pot_max_voltage)


def test_a_lift_at_rest_with_no_current_falls_to_its_stop_and_stays_there():
    params = TranselevatorParams()
    sim = AxisSimulator(coefficients(params, 1), DT)
    y = sim.simulate(np.zeros(2000), y0=1.0)
    assert y[0] == 1.0 and y[-1] == 0.0
    assert np.all(np.diff(y) <= 0.0)
    landing = int(np.argmax(y == 0.0))
    assert np.all(y[landing:] == 0.0)


def test_a_held_axis_leaves_its_stop_only_when_the_net_force_turns_inward():
    params = TranselevatorParams()
    c = coefficients(params, 1)
    sim = AxisSimulator(c, DT)
    below = np.full(500, 0.9 * c.hold)   # less than the holding voltage: stays down
    assert np.all(sim.simulate(below) == 0.0)
    above = np.full(500, 1.1 * c.hold)
    assert sim.simulate(above)[-1] > 0.0


def test_a_nearly_singular_step_map_still_simulates():
    c = coefficients(TranselevatorParams(), 0)
    fast = c._replace(a1=c.a1 * 100, a0=c.a0 * 100, b0=c.b0 * 100)   # fast pole far past dt
    y = AxisSimulator(fast, DT).simulate(np.full(1000, 5.0), y0=1.0)
    assert np.all(np.isfinite(y)) and y[-1] > 1.0


def test_a_periodic_orbit_repeated_to_the_last_bits_is_not_taken_for_a_clipped_adc():
    # the machine repeats a periodic orbit to the last bits (compensated position sum): its
    # top reading recurs every period, as every other phase's does; an ADC's full scale
    # holds many readings, each code below it only a few
    from transelevator_ros.core.calibration import _plateau
    c = coefficients(TranselevatorParams(), 0)
    sim = AxisSimulator(c, DT)
    u = np.tile(np.repeat([24.0, -24.0], 30), 500)   # bang-bang, 60 ms period
    y = sim.simulate(u, y0=0.2 * c.vmax)
    obs = np.arange(0, u.size + 1, 10)
    readings = y[obs]
    top = readings.max()
    assert np.sum(readings == top) > 100, 'the top reading recurs bit for bit'
    sigma = 1e-3 * c.vmax
    assert _plateau(readings, obs, sigma, u, DT, c)[2] is False
    rng = np.random.default_rng(0)
    clipped = np.minimum(np.round((readings + rng.normal(0, sigma, readings.size)
                                   + 0.9 * c.vmax - top) / 2.4e-3) * 2.4e-3, 0.9 * c.vmax)
    assert _plateau(clipped, obs, sigma, u, DT, c)[2] is True
