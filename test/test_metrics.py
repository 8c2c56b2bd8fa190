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

"""Eq. 52 and the zero-order-hold time base against cases computed by hand."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from transelevator_ros.core.metrics import (
    align, constant_signal, count_gaps, find_restarts, make_signal, NS_PER_S, overlap_window,
    rmse, shifted, squared_error_integrals, stamps_by_sequence, ValidationError, value_at,
    Window)

S = NS_PER_S


def sig(topic, times_s, values):
    return make_signal(topic, [int(round(t * S)) for t in times_s], values)


def test_a_constant_reference_against_a_held_signal_integrates_each_interval():
    # e = 1 - 0 on [0, 1) and 1 - 2 on [1, 2): integral 2, T = 2 -> RMSE 1
    measured = sig('y', [0, 1, 2], [0.0, 2.0, 1.0])
    reference = constant_signal('ref', 1.0, 0)
    result = rmse([reference], [measured])
    assert result.window == Window(0, 2 * S)
    assert result.rmse == pytest.approx(1.0, rel=1e-15)
    assert result.per_channel == pytest.approx((1.0,))
    # final value: the held value at the window's end is the sample at t = 2 s
    assert result.final_errors == pytest.approx((0.0,))


def test_three_channels_sum_their_squared_errors_over_the_union_of_sample_times():
    # channel 1: r = 1; m = 0 on [0, 1), 3 on [1, 4)
    # channel 2: r = 0 held; m = 1 from 0.5 s, 5 at 4 s
    # channel 3: r = 2 on [0, 2.5), 0 from 2.5; m = 2 held
    # window [0.5, 4] (channel 2 starts at 0.5 s):
    #   ch1: 1^2 * 0.5 + 2^2 * 3 = 12.5
    #   ch2: 1^2 * 3.5 = 3.5
    #   ch3: 0 * 2 + 2^2 * 1.5 = 6
    refs = [sig('r1', [0, 2, 4], [1, 1, 1]), constant_signal('r2', 0.0, 0),
            sig('r3', [0, 2.5, 4], [2, 0, 0])]
    meas = [sig('m1', [0, 1, 4], [0, 3, 3]), sig('m2', [0.5, 4], [1, 5]),
            sig('m3', [0, 4], [2, 2])]
    result = rmse(refs, meas)
    assert result.window == Window(S // 2, 4 * S)
    assert result.rmse == pytest.approx(math.sqrt(22.0 / 3.5), rel=1e-14)
    assert result.per_channel == pytest.approx(
        (math.sqrt(12.5 / 3.5), 1.0, math.sqrt(6.0 / 3.5)), rel=1e-14)
    assert result.final_errors == pytest.approx((1 - 3, 0 - 5, 0 - 2))
    assert result.channels == ('m1', 'm2', 'm3')
    assert sum(v ** 2 for v in result.per_channel) == pytest.approx(result.rmse ** 2)


def test_a_sampled_ramp_is_integrated_as_steps_not_as_a_line():
    # m = 0, 1, 2, 3 at t = 0..3 s, held: integral of m^2 = 0 + 1 + 4 = 5 over T = 3
    ramp = sig('ramp', [0, 1, 2, 3], [0, 1, 2, 3])
    result = rmse([constant_signal('zero', 0.0, 0)], [ramp])
    assert result.rmse == pytest.approx(math.sqrt(5.0 / 3.0), rel=1e-15)


def test_an_explicit_window_cuts_intervals_at_its_ends():
    # m = 0 on [0, 1), 4 on [1, 3): window [0.25, 1.5] -> 0 * 0.75 + 16 * 0.5 = 8, T = 1.25
    measured = sig('m', [0, 1, 3], [0, 4, 4])
    window = Window(S // 4, 3 * S // 2)
    result = rmse([constant_signal('r', 0.0, 0)], [measured], window)
    assert result.rmse == pytest.approx(math.sqrt(8.0 / 1.25), rel=1e-15)
    assert result.final_errors == pytest.approx((-4.0,))


def test_align_lists_the_union_of_breakpoints_and_held_values():
    a = sig('a', [0, 2], [1, 2])
    b = sig('b', [0, 1, 3], [5, 6, 7])
    aligned = align([a, b], Window(0, 3 * S))
    assert aligned.breakpoints.tolist() == [0, S, 2 * S, 3 * S]
    assert aligned.values.tolist() == [[1, 1, 2], [5, 6, 6]]
    assert aligned.durations.tolist() == [1.0, 1.0, 1.0]


def test_a_nanosecond_interval_counts_with_its_exact_length():
    m = make_signal('m', [0, 1, 2, S], [0.0, 1e6, 0.0, 0.0])
    integral = squared_error_integrals([constant_signal('r', 0.0, 0)], [m], Window(0, S))
    assert integral[0] == pytest.approx(1e12 * 1e-9, rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 10 ** 6), st.floats(-10, 10)), min_size=1,
                max_size=20), st.floats(-10, 10), st.data())
def test_adding_redundant_samples_never_changes_the_result(steps, reference, data):
    times = np.cumsum([0] + [dt for dt, _ in steps])
    values = [reference + 1.0] + [v for _, v in steps]
    measured = make_signal('m', times, values)
    base = rmse([constant_signal('r', reference, 0)], [measured]).rmse
    # split every interval by repeating the held value at a random inner time
    extra_t, extra_v = [], []
    for k in range(len(times) - 1):
        if times[k + 1] - times[k] > 1:
            extra_t.append(data.draw(st.integers(int(times[k]) + 1, int(times[k + 1]) - 1)))
            extra_v.append(values[k])
    order = np.argsort(np.concatenate([times, extra_t]), kind='stable')
    refined = make_signal('m', np.concatenate([times, extra_t])[order],
                          np.concatenate([values, extra_v])[order])
    assert rmse([constant_signal('r', reference, 0)], [refined]).rmse == pytest.approx(
        base, rel=1e-9, abs=1e-12)


def test_shifted_moves_a_reference_onto_a_run():
    ref = sig('r', [0, 1], [1, 2])
    moved = shifted(ref, 5 * S)
    assert moved.stamps.tolist() == [5 * S, 6 * S]
    assert value_at(moved, [5 * S + 1, 7 * S]).tolist() == [1.0, 2.0]


@pytest.mark.parametrize('stamps, values, match', [
    ([0, 1], [1.0], r'^x: 2 stamps but 1 values$'),
    ([], [], r'^x: no samples$'),
    ([0, 2, 1], [1, 2, 3], r'^x: stamps decrease at sample 2 of 3'),
    ([0, 1], [1.0, float('nan')], r'^x: value nan at sample 1 is not finite$'),
    ([0.5, 1.0], [1, 2], r'^x: stamps must be integer nanoseconds'),
    ([[0, 1]], [[1, 2]], r'^x: stamps and values must be 1-D'),
], ids=['length', 'empty', 'decreasing', 'nan', 'fractional-ns', '2-d'])
def test_a_malformed_signal_is_rejected_naming_its_topic(stamps, values, match):
    with pytest.raises(ValidationError, match=match):
        make_signal('x', stamps, values)


def test_unequal_channel_counts_are_rejected():
    m = sig('m', [0, 1], [0, 0])
    with pytest.raises(ValidationError, match=r'2 reference channel\(s\) but 1 measured'):
        rmse([m, m], [m])


def test_a_window_before_a_signal_starts_is_rejected_naming_the_signal():
    m = sig('late', [2, 3], [0, 0])
    with pytest.raises(ValidationError, match=r'^late: undefined at 1000000000 ns, before'):
        rmse([constant_signal('r', 0.0, 0)], [m], Window(S, 3 * S))


def test_signals_that_do_not_overlap_give_an_empty_window_naming_both():
    early = sig('early', [0, 1], [0, 0])
    late = sig('late', [2, 3], [0, 0])
    with pytest.raises(ValidationError, match=r'empty window: late starts at .* but early ends'):
        overlap_window([early, late])


def test_a_single_sample_cannot_span_a_window():
    with pytest.raises(ValidationError, match='empty window'):
        rmse([constant_signal('r', 0.0, 0)], [sig('m', [1], [0])])


def test_restarts_are_found_where_stamps_go_back_or_sequence_numbers_fall():
    found = find_restarts('js', [10, 20, 30, 5, 15], [1, 2, 3, 1, 2])
    assert [(r.index, r.reason.split()[0]) for r in found] == [(3, 'stamp')]
    found = find_restarts('js', [10, 20, 30, 40], [7, 8, 1, 2])
    assert [(r.index, r.reason.split()[0]) for r in found] == [(2, 'publication')]
    assert find_restarts('js', [10, 20, 30], [1, 2, 3]) == ()
    assert find_restarts('js', [10, 20, 30], [0, 0, 0]) == ()


def test_gaps_in_sequence_numbers_count_lost_messages():
    assert count_gaps([1, 2, 5, 6, 9]) == 4
    assert count_gaps([3, 4, 5]) == 0
    assert count_gaps([0, 0]) == 0


def test_samples_take_the_stamp_of_the_tick_with_their_sequence_number():
    stamps, matched = stamps_by_sequence([3, 4, 5, 9], [0, 0, 0, 999],
                                         [6, 1, 2, 3, 4, 5], [60, 10, 20, 30, 40, 50])
    assert stamps.tolist() == [30, 40, 50, 999]
    assert matched == 3
    stamps, matched = stamps_by_sequence([1], [7], [], [])
    assert stamps.tolist() == [7] and matched == 0
