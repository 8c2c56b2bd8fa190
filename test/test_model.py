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
The model core against an independent reference and closed forms.

The reference integrates the paper's equations 40-48 written out here from Table 1 (not
through the package's matrices) with ``solve_ivp`` (Radau, rtol 1e-10) and terminal events
for the end stops and releases: a hybrid automaton per axis.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from transelevator_ros.core.discrete import DiscreteModel
from transelevator_ros.core.model import (
    FREE, HELD_LOWER, HELD_UPPER, ModelError, TranselevatorModel)
from transelevator_ros.core.params import (
    AxisParams, ParameterError, TABLE1_AXES, TranselevatorParams)

DT = 1e-3

# Table 1, written out again for the independent reference: Rm, Rc, L, km, kb, m, thmax, qmax
TABLE1 = {
    'x': (22.8, 1.0, 42.5e-3, 10.0, 27.50, 2.9020, 12.56, 0.45),
    'z': (125.5, 1.0, 96.1e-3, 1e3, 0.014, 0.5480, 42.4115, 0.29),
    'y': (17.0, 1.0, 29.9e-3, 1.0, 0.26, 0.150, 10.9956, 0.23),
}
G = 9.81
STRONG_LIFT_KM = 20.0  # a 20 N/A lift motor: slower than Table 1's, gravity matters more


def reference_axis(constants, gravity, q0, schedule, t_end, dt=DT):
    """
    Hybrid solve_ivp reference of one axis: samples of q, v, i at k*dt, k = 0..t_end/dt.

    ``schedule`` is a list of (t_start, U) pieces; end stops are inelastic.
    """
    rm, rc, inductance, km, kb, mass, thmax, qmax = constants
    resistance = rm + rc
    n = int(round(t_end / dt))
    grid = np.arange(n + 1) * dt
    samples = np.full((n + 1, 3), np.nan)
    balance = mass * gravity / km

    def free(t, s, u):
        q, v, i = s
        return [v, km / mass * i - gravity,
                -kb * thmax / (inductance * qmax) * v - resistance / inductance * i
                + u / inductance]

    def held(t, s, u):
        return [-resistance / inductance * s[0] + u / inductance]

    # the systems are linear: Radau gets their exact Jacobians (its finite-difference
    # estimate overflowed in its step-size factor on the stiff 20 N/A lift, a warning)
    free_jacobian = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, km / mass],
                              [0.0, -kb * thmax / (inductance * qmax),
                               -resistance / inductance]])
    held_jacobian = np.array([[-resistance / inductance]])

    def record(t, sample):
        k = int(round(t / dt))
        if abs(t - grid[k]) < 1e-12 or abs(t - k * dt) < 1e-12:
            samples[k] = sample

    state = np.array([q0, 0.0, 0.0])
    released = False
    times = [piece[0] for piece in schedule] + [t_end]
    for (t0, u), t1 in zip(schedule, times[1:]):
        t = t0
        while t < t1 - 1e-15:
            q, v, i = state
            # a current within 1e-12 A of the balance at a stop counts as balanced
            at_lower = not released and q <= 0.0 and v <= 0.0 and i <= balance + 1e-12
            at_upper = not released and q >= qmax and v >= 0.0 and i >= balance - 1e-12
            released = False
            inside = grid[(grid >= t) & (grid < t1 - 1e-12)]
            t_eval = np.append(inside, t1)   # always end exactly at t1
            opts = {'method': 'Radau', 'rtol': 1e-10, 'atol': 1e-13, 't_eval': t_eval,
                    'args': (u,)}
            if at_lower or at_upper:
                def release(t, s, u, lower=at_lower):
                    return s[0] - balance
                release.terminal = True
                release.direction = 1 if at_lower else -1
                sol = solve_ivp(held, (t, t1), [i], events=release, jac=held_jacobian, **opts)
                bound = 0.0 if at_lower else qmax
                for tk, ik in zip(sol.t, sol.y[0]):
                    record(tk, (bound, 0.0, ik))
                if sol.status == 1:
                    t = sol.t_events[0][0]
                    state = np.array([bound, 0.0, balance])
                    released = True   # the net force now points inward: free from here
                else:
                    state = np.array([bound, 0.0, sol.y[0][-1]])
                    t = t1
                continue

            def hit_lower(t, s, u):
                return s[0]

            def hit_upper(t, s, u):
                return s[0] - qmax
            hit_lower.terminal = hit_upper.terminal = True
            hit_lower.direction, hit_upper.direction = -1, 1
            sol = solve_ivp(free, (t, t1), state, events=(hit_lower, hit_upper),
                            jac=free_jacobian, **opts)
            for tk, sk in zip(sol.t, sol.y.T):
                record(tk, sk)
            if sol.status == 1:
                which = 0 if sol.t_events[0].size else 1
                t = sol.t_events[which][0]
                s_hit = sol.y_events[which][0]
                state = np.array([0.0 if which == 0 else qmax, 0.0, s_hit[2]])
            else:
                state = sol.y[:, -1]
                t = t1
    assert not np.isnan(samples).any(), 'reference left samples unfilled'
    return samples


def model_for(z_km=None):
    params = TranselevatorParams()
    if z_km is not None:
        params = params.with_flat({'z.torque_constant': z_km})
    return TranselevatorModel(params)


def per_step_inputs(schedules, t_end, dt=DT):
    n = int(round(t_end / dt))
    inputs = np.zeros((n, 3))
    for k, schedule in enumerate(schedules):
        for t0, u in schedule:
            inputs[int(round(t0 / dt)):, k] = u
    return inputs


def run_both(q0, schedules, t_end, z_km=None):
    model = model_for(z_km)
    discrete = DiscreteModel(model, DT)
    states = discrete.simulate(model.initial_state(q0), per_step_inputs(schedules, t_end))
    refs = []
    for k, axis in enumerate('xzy'):
        constants = list(TABLE1[axis])
        if axis == 'z' and z_km is not None:
            constants[3] = z_km
        refs.append(reference_axis(constants, G if axis == 'z' else 0.0, q0[k],
                                   schedules[k], t_end))
    return states, refs


FREE_RUNS = {
    'x and y driven both ways, lift raised by a 20 N/A motor': (
        (0.2, 0.15, 0.1),
        ([(0.0, 6.0), (0.3, -9.0), (0.7, 2.0)], [(0.0, 35.0), (0.6, 34.0)],
         [(0.0, 1.0), (0.25, -1.5)]),
        1.0, STRONG_LIFT_KM),
    'Table 1, lift sinking at 0 V for 0.1 s from mid height, braked by back-EMF': (
        (0.3, 0.2, 0.15), ([(0.0, -3.0)], [(0.0, 0.0)], [(0.0, 0.3)]), 0.1, None),
}


@pytest.mark.parametrize('q0, schedules, t_end, z_km', FREE_RUNS.values(), ids=FREE_RUNS)
def test_positions_match_the_reference_within_1e9_m_on_runs_without_stops(
        q0, schedules, t_end, z_km):
    states, refs = run_both(q0, schedules, t_end, z_km)
    for k, ref in enumerate(refs):
        assert np.all(ref[:, 0] > 0.0) and np.all(ref[:, 0] < TABLE1['xzy'[k]][7]), \
            'this run must not meet a stop'
        np.testing.assert_allclose(states[:, 3 * k], ref[:, 0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(states[:, 3 * k + 1], ref[:, 1], rtol=0, atol=1e-8)
        np.testing.assert_allclose(states[:, 3 * k + 2], ref[:, 2], rtol=0, atol=1e-8)


STOP_RUNS = {
    'x hits qmax, is held, leaves; y hits both ends; lift sinks onto its floor': (
        (0.44, 0.05, 0.2),
        ([(0.0, 14.0), (0.9, -14.0)], [(0.0, 0.0)],
         [(0.0, 4.0), (0.3, -4.0), (1.2, 4.0)]),
        1.6, None),
    'a 20 N/A lift rises to its ceiling, is held, then drops back to the floor': (
        (0.003, 0.2, 0.02),
        ([(0.0, -5.0), (0.8, 3.0)], [(0.0, 400.0), (0.5, 0.0)],
         [(0.0, -2.0), (0.4, 0.5)]),
        1.5, STRONG_LIFT_KM),
}


@pytest.mark.parametrize('q0, schedules, t_end, z_km', STOP_RUNS.values(), ids=STOP_RUNS)
def test_positions_match_the_reference_within_1e6_m_at_every_sample_through_stops(
        q0, schedules, t_end, z_km):
    states, refs = run_both(q0, schedules, t_end, z_km)
    touched = 0
    for k, ref in enumerate(refs):
        qmax = TABLE1['xzy'[k]][7]
        touched += int(np.any(ref[:, 0] <= 0.0) or np.any(ref[:, 0] >= qmax))
        error = np.abs(states[:, 3 * k] - ref[:, 0])
        assert error.max() < 1e-6, f'axis {"xzy"[k]}: max error {error.max():.3g} m'
        assert np.all(states[:, 3 * k] >= 0.0) and np.all(states[:, 3 * k] <= qmax)
    assert touched == 3, 'every axis of this run must meet a stop'


def test_a_stop_inside_a_step_is_located_inside_that_step():
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT)
    # the fork at 0.32 m/s reaches ymax between two samples; the velocity is lost there
    x = model.initial_state((0.0, 0.0, 0.0))
    x = discrete.advance(x, [0.0, 0.0, 4.0], 300)[-1]
    assert x[7] > 0.2
    x[6] = 0.23 - 0.4 * DT * x[7]   # the stop is reached 40 % into the next step
    after = discrete.step(x, [0.0, 0.0, 4.0])
    assert after[6] == 0.23 and after[7] == 0.0
    # the current evolved 60 % of the step with no back emf, as the closed form says
    rm, rc, inductance = 17.0, 1.0, 29.9e-3
    z_hit = discrete.axis_event_step(2, x[6], x[7], x[8], 4.0, 0.4 * DT)
    i_ss = 4.0 / (rm + rc)
    expected = i_ss + (z_hit[2] - i_ss) * math.exp(-(rm + rc) / inductance * 0.6 * DT)
    assert after[8] == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize('axis, voltage', [(0, 14.0), (0, -5.0), (2, 4.0), (2, -1.0)],
                         ids=['x +14 V', 'x -5 V', 'y +4 V', 'y -1 V'])
def test_terminal_velocity_is_u_qmax_over_kb_thmax(axis, voltage):
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT)
    ax = model.params.axes[axis]
    position = [0.0, 0.0, 0.0]
    position[axis] = ax.travel / 2
    u = np.zeros(3)
    u[axis] = voltage
    x = model.initial_state(position)
    x[3 * axis] = ax.travel / 2
    states = discrete.advance(x, u, 40)   # slowest pole: 1/152.85 s on x
    x = discrete.check_state(states[-1])
    # restart from mid travel with the reached velocity to settle without meeting a stop
    for _ in range(150):   # 6 s: the slowest pole is 1/4.64 s on y
        x[3 * axis] = ax.travel / 2
        x = discrete.advance(x, u, 40)[-1]
    expected = voltage * ax.travel / (ax.back_emf_constant * ax.pot_max_angle)
    assert x[3 * axis + 1] == pytest.approx(expected, rel=1e-9)
    assert x[3 * axis + 2] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize('axis, voltage, bound', [
    (0, 14.0, 'upper'), (0, -14.0, 'lower'), (2, 4.0, 'upper'), (2, -4.0, 'lower')])
def test_a_held_axis_draws_u_over_r(axis, voltage, bound):
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT)
    ax = model.params.axes[axis]
    position = [0.0, 0.0, 0.0]
    position[axis] = ax.travel if bound == 'upper' else 0.0
    u = np.zeros(3)
    u[axis] = voltage
    states = discrete.advance(model.initial_state(position), u, 200)
    assert np.all(states[:, 3 * axis] == position[axis])
    assert np.all(states[:, 3 * axis + 1] == 0.0)
    assert states[-1, 3 * axis + 2] == pytest.approx(voltage / ax.resistance, rel=1e-9)
    assert discrete.modes(states[-1])[axis] == (HELD_UPPER if bound == 'upper' else HELD_LOWER)


def test_under_table_1_the_lift_rises_to_its_upper_stop_and_at_0_v_sinks_onto_its_floor():
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT)
    states = discrete.simulate(model.initial_state((0.0, 0.0, 0.0)),
                               np.tile([14.0, 10.0, 4.0], (3000, 1)))
    k_top = int(np.argmax(states[:, 3] == 0.29))
    assert 0.05 < k_top * DT < 0.12   # under 10 V the lift reaches zmax in about 0.1 s
    assert np.all(states[k_top:, 3] == 0.29) and np.all(states[k_top:, 4] == 0.0)
    assert states[-1, 5] == pytest.approx(10.0 / 126.5, rel=1e-9)
    assert 1e3 * states[-1, 5] > 0.548 * 9.81   # motor force far above the weight
    assert discrete.modes(states[-1])[1] == HELD_UPPER
    # at 0 V from mid height it sinks at the speed where back-EMF current balances gravity
    states = discrete.simulate(model.initial_state((0.0, 0.2, 0.0)),
                               np.tile([0.0, 0.0, 0.0], (1000, 1)))
    sink_speed = 126.5 * 0.548 * 9.81 * 0.29 / (1e3 * 0.014 * 42.4115)
    assert sink_speed == pytest.approx(0.33, abs=0.005)
    assert states[500, 4] == pytest.approx(-sink_speed, rel=1e-5)   # slow pole -30 1/s
    k_floor = int(np.argmax(states[:, 3] == 0.0))
    lag = 1.0 / 30.23   # starting from rest it trails the terminal speed by the slow pole
    assert k_floor * DT == pytest.approx(0.2 / sink_speed + lag, abs=0.005)
    assert np.all(states[k_floor:, 3] == 0.0) and np.all(states[k_floor:, 4] == 0.0)
    assert discrete.modes(states[-1])[1] == HELD_LOWER


def test_an_axis_leaves_its_stop_as_soon_as_the_net_force_points_inward():
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT)
    x = discrete.advance(model.initial_state((0.45, 0.0, 0.0)), [5.0, 0.0, 0.0], 100)[-1]
    assert discrete.modes(x)[0] == HELD_UPPER
    # reversed, the held current i0 = 5/R decays towards -5/R through 0 at (L/R) ln 2
    t_release = 42.5e-3 / 23.8 * math.log(2.0)
    assert DT < t_release < 2 * DT
    one, two = discrete.advance(x, [-5.0, 0.0, 0.0], 2)
    assert discrete.modes(one)[0] == HELD_UPPER and one[0] == 0.45 and one[1] == 0.0
    assert one[2] > 0.0
    assert discrete.modes(two)[0] == FREE
    assert two[0] < 0.45 and two[1] < 0.0 and two[2] < 0.0


def test_eigenvalues_of_a_are_the_closed_form_roots_of_each_block():
    model = TranselevatorModel()
    expected = []
    for rm, rc, inductance, km, kb, mass, thmax, qmax in TABLE1.values():
        b = (rm + rc) / inductance
        c = km * kb * thmax / (mass * inductance * qmax)
        root = math.sqrt(b * b - 4 * c)
        expected += [0.0, (-b + root) / 2, (-b - root) / 2]
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(model.A).real), np.sort(expected),
                               rtol=1e-9, atol=1e-9)
    assert np.trace(model.A) == pytest.approx(-2478.34, abs=0.01)


def test_matrices_follow_eqs_40_to_54():
    model = TranselevatorModel()
    assert model.A.shape == (9, 9) and model.B.shape == (9, 3) and model.C.shape == (3, 9)
    assert model.A[1, 2] == pytest.approx(10.0 / 2.902)
    assert model.A[2, 1] == pytest.approx(-27.5 * 12.56 / (42.5e-3 * 0.45))
    assert model.A[5, 5] == pytest.approx(-126.5 / 96.1e-3)
    assert model.B[8, 2] == pytest.approx(1 / 29.9e-3)
    np.testing.assert_array_equal(model.F, [0, 0, 0, 0, -9.81, 0, 0, 0, 0])
    assert model.C[0, 0] == pytest.approx(2.36 / 0.45)
    printed = TranselevatorModel(output_map='printed')
    assert printed.C[0, 0] == pytest.approx(2.36 / 12.56)
    assert printed.output(model.initial_state((0.45, 0.29, 0.23)))[0] < 0.085
    np.testing.assert_allclose(model.output(model.initial_state((0.45, 0.29, 0.23))),
                               [2.36, 2.3, 2.0])


def test_zoh_matrices_equal_the_matrix_exponential_of_the_augmented_system():
    from scipy.linalg import expm
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT)
    aug = np.zeros((13, 13))
    aug[:9, :9], aug[:9, 9:12], aug[:9, 12] = model.A, model.B, model.F
    phi = expm(aug * DT)
    np.testing.assert_allclose(discrete.Ad, phi[:9, :9], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(discrete.Bd, phi[:9, 9:12], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(discrete.Fd, phi[:9, 12], rtol=1e-12, atol=1e-16)


def test_a_run_is_deterministic_and_advance_equals_repeated_steps():
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT, chunk=7)
    rng = np.random.default_rng(3)
    inputs = np.repeat(rng.uniform(-20, 20, size=(30, 3)), 50, axis=0)
    x0 = model.initial_state((0.2, 0.1, 0.1))
    first = discrete.simulate(x0, inputs)
    second = DiscreteModel(model, DT).simulate(x0, inputs)
    np.testing.assert_allclose(first, second, rtol=0, atol=1e-12)
    x = x0
    for k in range(200):
        x = discrete.step(x, inputs[k])
    np.testing.assert_allclose(x, first[200], rtol=0, atol=1e-12)


@pytest.mark.parametrize('field, value, message', [
    ('inductance', 0.0, r'x\.inductance = 0\.0 H is outside'),
    ('mass', -1.0, r'x\.mass = -1\.0 kg is outside'),
    ('motor_resistance', float('nan'), r'x\.motor_resistance must be finite, got nan'),
    ('travel', float('inf'), r'x\.travel must be finite, got inf'),
    ('torque_constant', 'ten', r"x\.torque_constant must be a number, got 'ten'"),
], ids=['zero inductance', 'negative mass', 'nan resistance', 'infinite travel',
        'text constant'])
def test_an_impossible_parameter_is_rejected_with_its_name_axis_and_value(
        field, value, message):
    values = TABLE1_AXES['x'].__dict__ | {field: value}
    with pytest.raises(ParameterError, match=message):
        TranselevatorParams(x=AxisParams(**values))


def test_flat_parameters_round_trip_and_unknown_names_are_rejected():
    params = TranselevatorParams.from_flat({'y.mass': 0.2, 'gravity': 9.80665})
    assert params.y.mass == 0.2 and params.gravity == 9.80665
    assert TranselevatorParams.from_flat(params.to_flat()) == params
    with pytest.raises(ParameterError, match=r"unknown parameter 'y\.weight'"):
        params.with_flat({'y.weight': 1.0})
    with pytest.raises(ParameterError, match=r'gravity = -1\.0'):
        params.with_flat({'gravity': -1.0})
    assert params.x.resistance == pytest.approx(23.8)
    assert params.x.transmission == pytest.approx(12.56 / 0.45)


@pytest.mark.parametrize('call, message', [
    (lambda d, m: d.step(m.initial_state((0, 0, 0)), [float('nan'), 0, 0]), 'finite'),
    (lambda d, m: d.step(np.full(9, 0.5), [0, 0, 0]), r'axis x = 0\.5 m is outside'),
    (lambda d, m: m.initial_state((0.0, -0.01, 0.0)), r'axis z = -0\.01 m is outside'),
    (lambda d, m: DiscreteModel(m, 0.0), 'positive finite'),
    (lambda d, m: d.simulate(m.initial_state((0, 0, 0)), np.zeros((4, 2))), r'\(N, 3\)'),
], ids=['nan input', 'state outside travel', 'initial position below floor', 'zero dt',
        'inputs of wrong shape'])
def test_bad_states_inputs_and_steps_raise_model_errors(call, message):
    model = TranselevatorModel()
    with pytest.raises(ModelError, match=message):
        call(DiscreteModel(model, DT), model)


def test_a_step_ending_exactly_on_a_bound_stops_there_and_loses_its_outward_speed():
    # the travel moves 6e-17 m in this step, pushed out by 1 nV: the position rounds onto
    # xmax, not past it.  That is reaching the stop: the state is held there, so its velocity
    # must be zero (it used to keep 7e-14 m/s, as only q > xmax counted as an impact)
    model = TranselevatorModel()
    discrete = DiscreteModel(model, DT)
    x = model.initial_state((np.nextafter(0.45, 0.0), 0.0, 0.1))
    x[1] = 4e-14
    after = discrete.step(x, [1e-9, 0.0, 0.0])
    assert after[0] == 0.45
    assert discrete.modes(after)[0] == HELD_UPPER
    assert after[1] == 0.0
