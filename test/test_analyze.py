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

"""The analysis tool: eigenvalues, the paper's polynomial, the verdict, ranks, gains."""

import cmath
import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.stats import ortho_group

from transelevator_ros.core import analysis, axis_response, paper, stability
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.params import AXES, TranselevatorParams
from transelevator_ros.tools.simulate import constant_schedule, run

TABLE1 = TranselevatorParams()
# Table 1 misread as km2 = 1e-3 (the lift cannot lift itself): keeps the weak-lift branches tested
WEAK_LIFT = TABLE1.with_flat({'z.torque_constant': 1e-3})
# an underdamped fork (small resistance): complex (v, i) poles
UNDERDAMPED = TABLE1.with_flat({'y.motor_resistance': 0.5, 'y.circuit_resistance': 0.0})
PARAMETER_SETS = [TABLE1, WEAK_LIFT, UNDERDAMPED]
PARAMETER_IDS = ['table1', 'km2=1e-3', 'underdamped-y']


def quadratic_roots(axis):
    """Roots of s^2 + (R/L) s + km kb thmax / (m L qmax), by the quadratic formula."""
    r = (axis.motor_resistance + axis.circuit_resistance) / axis.inductance
    k = (axis.torque_constant * axis.back_emf_constant * axis.pot_max_angle
         / (axis.mass * axis.inductance * axis.travel))
    disc = cmath.sqrt(r * r - 4.0 * k)
    first = (-r - disc) / 2.0        # no cancellation: both terms negative
    return [0j, first, k / first]     # product of the two roots is k


def close_sets(got, expected, scale):
    got = sorted((complex(v) for v in got), key=lambda v: (v.real, v.imag))
    expected = sorted((complex(v) for v in expected), key=lambda v: (v.real, v.imag))
    assert len(got) == len(expected)
    for g, e in zip(got, expected):
        assert abs(g - e) <= 1e-9 * max(abs(e), 1.0) + 1e-13 * scale, (got, expected)


def values(entries):
    return [e['value'] for e in entries]


@pytest.fixture(scope='module')
def table1_report():
    return analysis.analyze(TABLE1, windows=(1.0, 5.0))


@pytest.mark.parametrize('params', PARAMETER_SETS, ids=PARAMETER_IDS)
def test_eigenvalues_of_each_block_match_the_closed_form_quadratic(params):
    report = analysis.analyze(params, windows=())
    model = TranselevatorModel(params)
    scale = np.linalg.norm(model.A, 2)
    expected_all = []
    for k, name in enumerate(AXES):
        expected = quadratic_roots(params.axes[k])
        expected_all += expected
        close_sets(values(report['eigenvalues']['per_axis'][name]), expected, scale)
        close_sets(report['eigenvalues']['closed_form_per_axis'][name], expected, scale)
    close_sets(values(report['eigenvalues']['together']), expected_all, scale)


def test_the_lift_has_a_slow_pole_near_minus_30_and_no_near_integrator(table1_report):
    z = sorted(values(table1_report['eigenvalues']['per_axis']['z']), key=lambda v: -v.real)
    assert z[0] == 0
    # closed form of the lift block: s^2 + (R/L) s + km kb thmax / (m L qmax)
    r, k = 126.5 / 0.0961, 1e3 * 0.014 * 42.4115 / (0.548 * 0.0961 * 0.29)
    slow = (-r + math.sqrt(r * r - 4.0 * k)) / 2.0
    assert z[1].real == pytest.approx(slow, rel=1e-9)
    assert z[1].real == pytest.approx(-30.2296, rel=1e-5)
    assert z[2].real == pytest.approx(k / slow, rel=1e-9)
    assert table1_report['stability']['near_integrators'] == []


def test_the_misread_lift_of_km2_1e_minus_3_has_a_near_integrator_of_about_minus_3e_5():
    report = analysis.analyze(WEAK_LIFT, windows=())
    z = sorted(values(report['eigenvalues']['per_axis']['z']), key=lambda v: -v.real)
    assert z[0] == 0
    assert z[1].real == pytest.approx(-2.9535e-5, rel=1e-4)
    near = report['stability']['near_integrators']
    assert [item['axis'] for item in near] == ['z']
    assert near[0]['time_constant'] == pytest.approx(1.0 / 2.9535e-5, rel=1e-4)


@pytest.mark.parametrize('params', PARAMETER_SETS, ids=PARAMETER_IDS)
def test_the_characteristic_polynomial_from_eigenvalues_equals_the_closed_form(params):
    poly = analysis.analyze(params, windows=())['characteristic_polynomial']
    ours = np.array(poly['closed_form'])
    from_eig = np.array(poly['from_eigenvalues'])
    assert ours[0] == 1.0 and np.all(ours[-3:] == 0.0)
    np.testing.assert_allclose(from_eig[:7], ours[:7], rtol=1e-8)
    np.testing.assert_allclose(from_eig[7:], 0.0, atol=1e-6 * abs(ours[6]))
    model = TranselevatorModel(params)
    assert ours[1] == pytest.approx(-np.trace(model.A), rel=1e-12)


def test_the_printed_roots_are_the_roots_of_the_printed_coefficients():
    roots = np.roots(paper.SECTION6_POLYNOMIAL)
    for printed in paper.SECTION6_ROOTS:
        nearest = roots[np.argmin(np.abs(roots - printed))]
        # the paper prints 5 significant digits
        assert abs(nearest - printed) <= 5e-5 * max(abs(printed), 1.0), (printed, nearest)
    report = analysis.analyze(TABLE1, windows=())['paper_roots']
    assert max(report['relative_difference']) < 5e-5


def test_the_printed_roots_are_not_eigenvalues_of_table1(table1_report):
    ours = values(table1_report['eigenvalues']['together'])
    assert max(v.real for v in ours) == 0.0
    assert all(v.imag == 0.0 for v in ours)
    for printed in paper.SECTION6_ROOTS:
        if printed.real > 0.0 or printed.imag != 0.0:   # the "unstable" and complex ones
            assert min(abs(v - printed) for v in ours) > 100.0
    verdict = stability.stability_verdict(np.diag(paper.SECTION6_ROOTS)).verdict
    assert verdict == stability.UNSTABLE
    diff = table1_report['characteristic_polynomial']['relative_difference_paper_vs_ours']
    assert abs(diff[1]) < 5e-5          # s^8 = trace: agrees
    assert abs(diff[5]) < 5e-5          # s^4: agrees to the printed 5 digits
    assert diff[6] == pytest.approx(1051.26, rel=1e-4)   # s^3: the misprint 7056e12


def test_the_printed_polynomial_is_table1_with_a_lift_constant_of_1e3(table1_report):
    fx = table1_report['paper_forensics']
    assert fx['implied_z_torque_constant'] == pytest.approx(1000.0, rel=1e-3)
    model = TranselevatorModel(TABLE1)
    ours = np.poly(model.A).real
    printed = np.array(paper.SECTION6_POLYNOMIAL)
    # s^8 .. s^4 agree to the printed 5 digits; the printed s^3 is 1052 times too large
    np.testing.assert_allclose(printed[1:6], ours[1:6], rtol=5e-5)
    assert printed[6] / ours[6] == pytest.approx(1052.26, rel=1e-4)
    corrected = printed.copy()
    corrected[6] = ours[6]
    assert max(np.roots(corrected).real) < 1e-6
    assert fx['verdict_with_rounded'] == stability.MARGINALLY_STABLE


def rotated(matrix, seed=3):
    q = ortho_group.rvs(matrix.shape[0], random_state=seed)
    return q @ matrix @ q.T


JORDAN_ZERO = np.array([[0.0, 1.0], [0.0, 0.0]])
OSCILLATOR = np.array([[0.0, 1.0], [-4.0, 0.0]])


@pytest.mark.parametrize('matrix, verdict', [
    (np.diag([-1.0, -2.0, -3.0]), stability.ASYMPTOTICALLY_STABLE),
    (np.array([[-0.1, 1.0], [-1.0, -0.1]]), stability.ASYMPTOTICALLY_STABLE),
    (rotated(np.diag([-1e-3, -5.0, -200.0])), stability.ASYMPTOTICALLY_STABLE),
    (OSCILLATOR, stability.MARGINALLY_STABLE),
    (np.zeros((2, 2)), stability.MARGINALLY_STABLE),
    (rotated(np.diag([0.0, 0.0, -1.0])), stability.MARGINALLY_STABLE),
    (np.block([[OSCILLATOR, np.zeros((2, 2))], [np.zeros((2, 2)), OSCILLATOR]]),
     stability.MARGINALLY_STABLE),
    (TranselevatorModel().A, stability.MARGINALLY_STABLE),
    (np.diag([-1.0, 1e-3]), stability.UNSTABLE),
    (np.array([[0.1, 1.0], [-1.0, 0.1]]), stability.UNSTABLE),
    (JORDAN_ZERO, stability.UNSTABLE),
    (rotated(np.block([[JORDAN_ZERO, np.zeros((2, 1))], [np.zeros((1, 2)), -np.ones((1, 1))]])),
     stability.UNSTABLE),
    (np.block([[OSCILLATOR, np.eye(2)], [np.zeros((2, 2)), OSCILLATOR]]), stability.UNSTABLE),
    (np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]), stability.UNSTABLE),
], ids=['diagonal-stable', 'damped-oscillator', 'rotated-stable', 'harmonic-oscillator',
        'semisimple-double-zero', 'rotated-semisimple-double-zero', 'two-equal-oscillators',
        'table1', 'positive-eigenvalue', 'growing-oscillation', 'double-integrator',
        'rotated-double-integrator', 'resonant-jordan-block', 'triple-integrator'])
def test_the_verdict_classifies_state_matrices(matrix, verdict):
    result = stability.stability_verdict(matrix)
    assert result.verdict == verdict, result.reason
    assert result.reason


def test_the_verdict_of_a_jordan_block_names_the_multiplicities():
    result = stability.stability_verdict(JORDAN_ZERO)
    assert 'algebraic multiplicity 2 > geometric 1' in result.reason
    assert result.clusters == ((0j, 2, 1),)
    semisimple = stability.stability_verdict(np.zeros((2, 2)))
    assert semisimple.clusters == ((0j, 2, 2),)


@pytest.mark.parametrize('matrix, message', [
    (np.zeros((2, 3)), 'square'),
    (np.zeros((0, 0)), 'square'),
    (np.array([[np.nan]]), 'finite'),
])
def test_the_verdict_rejects_what_is_not_a_finite_square_matrix(matrix, message):
    with pytest.raises(stability.AnalysisError, match=message):
        stability.stability_verdict(matrix)


def test_the_verdict_rejects_a_tolerance_outside_0_1():
    with pytest.raises(stability.AnalysisError, match='tolerance'):
        stability.stability_verdict(np.eye(2), tol=0.0)


def test_each_axis_is_a_stable_velocity_current_pair_plus_a_position_integrator(table1_report):
    st = table1_report['stability']
    assert st['verdict'] == stability.MARGINALLY_STABLE
    assert st['on_axis_clusters'] == [{'centre': 0j, 'algebraic': 3, 'geometric': 3}]
    for name in AXES:
        assert st['per_axis'][name]['verdict'] == stability.MARGINALLY_STABLE
        assert st['velocity_current_per_axis'][name]['verdict'] == (
            stability.ASYMPTOTICALLY_STABLE)


def test_the_model_is_controllable_and_observable_from_either_output_map(table1_report):
    ctrl = table1_report['controllability']
    assert ctrl['rank'] == 9
    assert ctrl['pbh_full_rank'] is True
    for name in AXES:
        assert ctrl['per_axis'][name]['staircase'] == 3
        assert ctrl['per_axis'][name]['kalman']['rank'] == 3
        assert ctrl['per_axis'][name]['pbh']['rank'] == 3
    # the 9x27 Kalman matrix spans ~23 decades: its default-threshold SVD rank is not 9
    assert ctrl['whole_kalman']['rank'] < 9
    assert ctrl['whole_kalman']['sigma_min_over_max'] < 1e-20
    for output_map in ('sensor', 'printed'):
        obs = table1_report['observability'][output_map]
        assert obs['rank'] == 9
        assert all(obs['per_axis'][n]['kalman']['rank'] == 3 for n in AXES)


def test_the_rank_tests_detect_an_unreachable_axis_and_an_unmeasured_position():
    model = TranselevatorModel()
    b = model.B.copy()
    b[:, 1] = 0.0                                     # no voltage on the lift
    assert stability.controllable_dimension(model.A, b)[0] == 6
    assert stability.pbh_rank(model.A, b, 'input')['rank'] < 9
    c = np.zeros((3, 9))
    c[[0, 1, 2], [1, 4, 7]] = 1.0                     # velocities only: positions unobservable
    assert stability.observable_dimension(model.A, c)[0] == 6
    assert stability.pbh_rank(model.A, c, 'output')['rank'] < 9
    x_observability = stability.observability_matrix(model.axis_block(0), c[:1, :3])
    assert stability.svd_rank(x_observability)[0] == 2
    assert stability.observable_dimension(model.A, model.C)[0] == 9
    assert stability.pbh_rank(model.A, model.C, 'output')['rank'] == 9
    # one input driving two identical axes cannot steer them apart
    twin = np.zeros((6, 6))
    twin[:3, :3] = twin[3:, 3:] = model.axis_block(0)
    assert stability.controllable_dimension(twin, np.r_[model.B[:3, 0], model.B[:3, 0]])[0] == 3


def test_static_gains_follow_from_the_parameters(table1_report):
    gains = table1_report['static_gains']
    for k, name in enumerate(AXES):
        ax = TABLE1.axes[k]
        assert gains[name]['terminal_velocity_per_volt'] == pytest.approx(
            ax.travel / (ax.back_emf_constant * ax.pot_max_angle), rel=1e-12)
        assert gains[name]['held_current_per_volt'] == pytest.approx(
            1.0 / (ax.motor_resistance + ax.circuit_resistance), rel=1e-12)
    z = gains['z']
    assert z['weight'] == pytest.approx(0.548 * 9.81)
    assert z['current_to_hold'] == pytest.approx(0.548 * 9.81 / 1e3)
    assert z['voltage_to_hold'] == pytest.approx(126.5 * 0.548 * 9.81 / 1e3)   # 0.680 V
    assert z['voltage_to_hold'] == pytest.approx(0.680049, rel=1e-6)
    assert z['max_force_at_limit'] == pytest.approx(1e3 * 24.0 / 126.5)
    assert z['can_hold_own_weight'] is True
    # 24 V holds 189.7 N: 19.34 kg moved, 18.79 kg of it payload
    assert z['max_payload_at_limit'] == pytest.approx(1e3 * 24.0 / 126.5 / 9.81 - 0.548)
    assert z['max_payload_at_limit'] == pytest.approx(18.79, abs=0.005)
    weak = analysis.analyze(WEAK_LIFT, windows=())['static_gains']['z']
    assert weak['can_hold_own_weight'] is False
    assert weak['voltage_to_hold'] == pytest.approx(126.5 * 0.548 * 9.81 / 1e-3)


def test_with_0_v_the_lift_would_sink_at_about_a_third_of_a_metre_per_second():
    gains = analysis.analyze(TABLE1, voltages=(0.0, 0.0, 0.0), windows=())['static_gains']['z']
    # steady state of eqs. 40-48 at v' = i' = 0: km i = m g, kb thmax/qmax v = U - R i
    expected = -126.5 * 0.548 * 9.81 / 1e3 * 0.29 / (0.014 * 42.4115)
    assert gains['free_steady_velocity_at_input'] == pytest.approx(expected, rel=1e-12)
    assert gains['free_steady_velocity_at_input'] == pytest.approx(-0.332, abs=0.001)
    result = run(TranselevatorModel(), constant_schedule((0.0, 0.0, 0.0)), 1.2, 1e-3,
                 initial_position=(0.0, 0.29, 0.0))
    # tau = 1/30.23 s: after 0.5 s (15 tau) the lift sinks at its steady speed
    assert result.states[500, 4] == pytest.approx(expected, rel=1e-5)
    assert result.states[-1, 3] == 0.0 and result.states[-1, 4] == 0.0  # on its lower stop


def test_the_terminal_velocity_is_what_the_simulator_reaches():
    model = TranselevatorModel()
    result = run(model, constant_schedule((1.0, 0.0, 1.0)), 0.2, 1e-4)
    per_volt = analysis.analyze(TABLE1, windows=())['static_gains']['x'][
        'terminal_velocity_per_volt']
    assert result.states[-1, 1] == pytest.approx(per_volt, rel=1e-4)


def two_pole_step(p1, p2, t):
    """Unit-final step response of 1/((1 + s/p1)(1 + s/p2)), real poles p1 != p2 > 0."""
    return 1.0 - (p2 * math.exp(-p1 * t) - p1 * math.exp(-p2 * t)) / (p2 - p1)


@pytest.mark.parametrize('axis', [0, 2], ids=['x', 'y'])
def test_the_velocity_rise_time_matches_the_two_pole_formula(axis):
    roots = quadratic_roots(TABLE1.axes[axis])
    p1, p2 = -roots[2].real, -roots[1].real
    t10 = brentq(lambda t: two_pole_step(p1, p2, t) - 0.1, 0.0, 100.0 / p1)
    t90 = brentq(lambda t: two_pole_step(p1, p2, t) - 0.9, 0.0, 100.0 / p1)
    rise = axis_response.velocity_rise_time(TABLE1.axes[axis])
    assert rise['t10'] == pytest.approx(t10, rel=1e-7)
    assert rise['rise_time'] == pytest.approx(t90 - t10, rel=1e-7)
    assert rise['ramp_lag'] == pytest.approx(1.0 / p1 + 1.0 / p2, rel=1e-9)


def first_time_at(result, axis, level):
    q = result.states[:, 3 * axis]
    hit = np.flatnonzero(q >= level - 1e-12)
    return result.times[hit[0]] if hit.size else None


def test_the_times_to_the_bounds_agree_with_the_simulator(table1_report):
    dt = 1e-3
    result = run(TranselevatorModel(), constant_schedule((14.0, 10.0, 4.0)), 25.0, dt)
    steps = table1_report['step_response']
    for k, name in enumerate(AXES):
        closed = steps[name]['time_to_upper_bound']['time']
        simulated = first_time_at(result, k, TABLE1.axes[k].travel)
        assert closed <= simulated < closed + dt + 1e-9, (name, closed, simulated)
        after = result.times > closed + dt
        assert np.all(result.states[after, 3 * k] == TABLE1.axes[k].travel)  # stays on it
    assert steps['x']['time_to_upper_bound']['time'] == pytest.approx(24.68, abs=0.01)
    assert steps['x']['time_to_paper_output']['time'] == pytest.approx(21.14, abs=0.01)
    assert steps['y']['time_to_upper_bound']['time'] == pytest.approx(0.929, abs=0.001)
    assert steps['y']['time_to_paper_output']['time'] == pytest.approx(0.744, abs=0.001)
    # the lift rises to its upper stop in about 0.1 s under 10 V
    assert steps['z']['time_to_upper_bound']['time'] == pytest.approx(0.0957, abs=0.0001)
    assert steps['z']['time_to_paper_output']['time'] == pytest.approx(0.0951, abs=0.0001)
    assert steps['z']['final_output'] == pytest.approx(2.3)
    assert steps['y']['final_output'] == pytest.approx(2.0)
    weak = analysis.analyze(WEAK_LIFT, windows=())['step_response']['z']
    assert weak['time_to_upper_bound']['time'] is None
    assert weak['final_output'] == 0.0


def test_the_lift_is_released_then_reaches_its_bound_as_simulated():
    steps = analysis.analyze(TABLE1, windows=())['step_response']['z']
    to_bound = steps['time_to_upper_bound']
    ax = TABLE1.z
    resistance = ax.motor_resistance + ax.circuit_resistance
    balance = ax.mass * 9.81 / ax.torque_constant
    assert to_bound['release_time'] == pytest.approx(
        -ax.inductance / resistance * math.log(1.0 - balance * resistance / 10.0), rel=1e-12)
    dt = 1e-4
    result = run(TranselevatorModel(TABLE1), constant_schedule((0.0, 10.0, 0.0)), 0.2, dt)
    simulated = first_time_at(result, 1, ax.travel)
    assert to_bound['time'] <= simulated < to_bound['time'] + dt + 1e-9


def test_the_output_rmse_is_eq52_of_the_simulated_run_with_samples_held(table1_report):
    windows = table1_report['paper_experiment']['windows']
    assert [row['T'] for row in windows] == [1.0, 5.0]
    dt = 1e-3
    result = run(TranselevatorModel(), constant_schedule((14.0, 10.0, 4.0)), 5.0, dt)
    errors = np.array(paper.FIG6_FINAL_OUTPUTS) - result.outputs
    for row in windows:
        n = int(round(row['T'] / dt))
        assert row['e_u'] == 0.0
        # each sample held for one step: sqrt(sum_k e_k^2 dt / T)
        assert row['e_y'] == pytest.approx(
            math.sqrt(np.sum(errors[:n] ** 2) * dt / row['T']), rel=1e-12)
        np.testing.assert_allclose(row['e_y_per_channel'], np.sqrt(
            np.sum(errors[:n] ** 2, axis=0) * dt / row['T']), rtol=1e-12)
        np.testing.assert_allclose(row['outputs_at_T'], result.outputs[n], rtol=1e-12)
        # x rises towards 2.0216 V for 21 s: its error alone is a floor under e_y
        assert row['e_y'] >= paper.FIG6_FINAL_OUTPUTS[0] - row['outputs_at_T'][0]
        assert row['outputs_at_T'][1] == pytest.approx(2.3)   # the lift on its upper stop
    assert windows[0]['outputs_at_T'][2] == pytest.approx(2.0)
