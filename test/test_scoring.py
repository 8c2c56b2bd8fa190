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

"""The streaming eq. 52 against hand computations and against the batch one (metrics.rmse)."""

import math
import tracemalloc

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from transelevator_ros.core.metrics import (
    constant_signal, make_signal, NS_PER_S, overlap_window, rmse, shifted, ValidationError,
    Window)
from transelevator_ros.core.recording import Recording, TickStamper, Trace
from transelevator_ros.core.scoring import HeldChannel, StreamingScorer

S = NS_PER_S


def sig(topic, times_s, values):
    return make_signal(topic, [int(round(t * S)) for t in times_s], values)


def stream(scorer, key, signals, order=None):
    """Feed ``signals`` channel by channel in ``order`` (a list of channel indices)."""
    positions = [0] * len(signals)
    if order is None:  # by stamp, ties by channel
        events = sorted((int(t), k, j) for k, s in enumerate(signals)
                        for j, t in enumerate(s.stamps))
        order = [k for _, k, _ in events]
    for k in order:
        j = positions[k]
        scorer.add(key, k, int(signals[k].stamps[j]), float(signals[k].values[j]))
        positions[k] += 1


def batch(references, measured, t0, end):
    """metrics.rmse on the window the validator uses (its report's definition)."""
    moved = [shifted(s, t0) for s in references]
    series = [s for s in moved if s.stamps.shape[0] > 1]
    held = [s for s in moved if s.stamps.shape[0] == 1]
    window = overlap_window(series, held=held + list(measured), start=t0, end=end)
    return rmse(moved, measured, window)


def test_three_channels_streamed_give_the_hand_computed_sum():
    # the case of test_metrics: window [0.5, 4]; integrals 12.5, 3.5, 6 -> sqrt(22 / 3.5)
    refs = [sig('r1', [0, 2, 4], [1, 1, 1]), constant_signal('r2', 0.0, 0),
            sig('r3', [0, 2.5, 4], [2, 0, 0])]
    meas = [sig('m1', [0, 1, 4], [0, 3, 3]), sig('m2', [0.5, 4], [1, 5]),
            sig('m3', [0, 4], [2, 2])]
    scorer = StreamingScorer({'y': refs}, {'y': ['m1', 'm2', 'm3']})
    scorer.start(0)
    stream(scorer, 'y', meas)
    result = scorer.finish(4 * S)
    measure = result.measures['y']
    assert result.window == Window(S // 2, 4 * S)
    assert measure.rmse == pytest.approx(math.sqrt(22.0 / 3.5), rel=1e-14)
    assert measure.per_channel == pytest.approx(
        (math.sqrt(12.5 / 3.5), 1.0, math.sqrt(6.0 / 3.5)), rel=1e-14)
    assert measure.final_errors == pytest.approx((1 - 3, 0 - 5, 0 - 2))
    assert result.final_values['y'] == ((1.0, 3.0), (0.0, 5.0), (0.0, 2.0))


def test_a_held_channel_integrates_each_interval_and_holds_to_the_end():
    # r = 1; m = 0 on [0, 1), 2 on [1, 2), then held at 1 to t = 3: (1 + 1 + 0) / 3
    channel = HeldChannel('y', constant_signal('r', 1.0, 0))
    for t, v in ((0, 0.0), (S, 2.0), (2 * S, 1.0)):
        channel.add(t, v)
    assert channel.integral(0, 3 * S) == pytest.approx(2.0, rel=1e-15)
    assert channel.integral(0, S // 2) == pytest.approx(0.5, rel=1e-15)
    assert channel.integral(S // 2, 3 * S) == pytest.approx(1.5, rel=1e-15)
    assert channel.value_at(S + 1) == 2.0 and channel.value_at(10 * S) == 1.0


def test_nothing_is_integrated_beyond_the_horizon():
    channel = HeldChannel('y', constant_signal('r', 0.0, 0), horizon=2 * S)
    for t in range(5):
        channel.add(t * S, 1.0)
    assert channel.integral(0, 4 * S) == pytest.approx(2.0, rel=1e-15)


def test_a_non_finite_sample_makes_its_group_unscorable_naming_the_topic():
    scorer = StreamingScorer({'y': [constant_signal('r', 0.0, 0)]}, {'y': ['/y1']})
    scorer.start(0)
    scorer.add('y', 0, 0, 1.0)
    scorer.add('y', 0, S, float('nan'))
    result = scorer.finish(2 * S)
    assert result.measures == {}
    assert result.problems == ['e_y: /y1: value nan at sample 1 is not finite']


def test_reading_before_the_kept_history_is_refused_not_guessed():
    channel = HeldChannel('/y1', constant_signal('r', 0.0, 0), history=10)
    for t in range(100):
        channel.add(t * S, float(t))
    assert channel.integral(95 * S, 100 * S) == pytest.approx(
        sum(k * k for k in range(95, 100)), rel=1e-15)
    with pytest.raises(ValidationError, match=r'^/y1: 5000000000 ns is before the oldest'):
        channel.integral(5 * S, 6 * S)


def test_a_short_window_after_a_long_lead_in_keeps_every_digit():
    # y3: r = 5 for 2442 ns, then 0.015625; m = 0 throughout.  y2 starts at 2792 ns, so the
    # window is [2792, 2812] ns: e_y3 = 0.015625 exactly, not a difference of two totals
    refs = [constant_signal('r1', 0.0, 0), constant_signal('r2', 0.0, 0),
            make_signal('r3', [0, 2442, 2812], [5.0, 0.015625, 0.0])]
    meas = [make_signal('m1', [0], [0.0]), make_signal('m2', [2792, 2812], [1.0, 0.0]),
            make_signal('m3', [0], [0.0])]
    scorer = StreamingScorer({'y': refs}, {'y': ['m1', 'm2', 'm3']})
    scorer.start(0)
    stream(scorer, 'y', meas, order=[0, 1, 1, 2])
    result = scorer.finish(2812)
    assert result.window == Window(2792, 2812)
    assert result.measures['y'].per_channel == (0.0, 1.0, 0.015625)


def test_samples_before_the_time_origin_wait_and_count_from_it():
    # drive mode: the first command (2 V) arrives while the simulator is paused, t0 = 1 s
    scorer = StreamingScorer({'u': [constant_signal('r', 0.0, 0)]}, {'u': ['/u1']})
    scorer.add('u', 0, S // 2, 2.0)
    scorer.start(S)
    scorer.add('u', 0, 2 * S, 0.0)
    result = scorer.finish(3 * S)
    assert result.window == Window(S, 3 * S)
    assert result.measures['u'].rmse == pytest.approx(math.sqrt(4.0 / 2.0), rel=1e-15)


def test_a_channel_that_starts_late_moves_the_window_start_of_every_channel():
    refs = [constant_signal('r1', 0.0, 0), constant_signal('r2', 0.0, 0)]
    meas = [sig('m1', [k * 0.01 for k in range(500)], [k % 7 for k in range(500)]),
            sig('m2', [3.0, 4.0, 4.99], [1.0, 2.0, 3.0])]
    scorer = StreamingScorer({'y': refs}, {'y': ['m1', 'm2']})
    scorer.start(0)
    stream(scorer, 'y', meas)
    expected = batch(refs, meas, 0, int(4.99 * S))
    result = scorer.finish(int(4.99 * S))
    assert result.window == expected.window == Window(3 * S, int(4.99 * S))
    assert result.measures['y'].rmse == pytest.approx(expected.rmse, rel=1e-12)


times = st.lists(st.integers(0, 3 * S), min_size=1, max_size=25).map(sorted)


@st.composite
def references(draw):
    if draw(st.booleans()):
        return constant_signal('r', draw(st.floats(-20, 20)), 0)
    stamps = sorted(set(draw(st.lists(st.integers(0, 3 * S), min_size=2, max_size=15))))
    if len(stamps) < 2:
        stamps = [0, S]
    values = draw(st.lists(st.floats(-20, 20), min_size=len(stamps), max_size=len(stamps)))
    return make_signal('r', stamps, values)


@settings(max_examples=150, deadline=None)
@given(st.lists(references(), min_size=3, max_size=3),
       st.lists(times, min_size=3, max_size=3), st.integers(0, S), st.data())
def test_streaming_equals_batch_for_any_signals_and_any_interleaving(refs, stamps, t0, data):
    measured = [make_signal(f'm{k}', s, data.draw(st.lists(
        st.floats(-20, 20), min_size=len(s), max_size=len(s)))) for k, s in enumerate(stamps)]
    order = data.draw(st.permutations([k for k, s in enumerate(stamps) for _ in s]))
    # samples keep their order within a channel; channels interleave arbitrarily
    use_duration = data.draw(st.booleans())
    duration = data.draw(st.integers(1, 3 * S)) if use_duration else 0
    end = t0 + duration if use_duration else max(int(m.stamps[-1]) for m in measured)
    scorer = StreamingScorer({'y': refs}, {'y': [m.topic for m in measured]})
    scorer.start(t0, duration)
    stream(scorer, 'y', measured, order)
    result = scorer.finish(end)
    try:
        expected = batch(refs, measured, t0, end)
    except ValidationError:
        assert result.window is None and result.problems[0].startswith('no common window')
        return
    measure = result.measures['y']
    assert result.window == expected.window
    assert measure.rmse == pytest.approx(expected.rmse, rel=1e-9, abs=1e-12)
    assert measure.per_channel == pytest.approx(expected.per_channel, rel=1e-9, abs=1e-12)
    assert measure.final_errors == pytest.approx(expected.final_errors, abs=1e-12)


def test_a_trace_stays_bounded_and_keeps_the_first_and_latest_samples():
    trace = Trace(capacity=64)
    for k in range(100_000):
        trace.add(k, float(k))
    stamps, values = trace.arrays()
    assert stamps.shape[0] <= 65 and stamps[0] == 0 and stamps[-1] == 99_999
    assert np.all(np.diff(stamps) > 0) and np.array_equal(values[:, 0], stamps.astype(float))


def test_pot_samples_take_the_stamp_of_their_tick_whichever_arrives_first():
    stamper = TickStamper(channels=1)
    out = []
    for tick in range(1, 60):  # samples before their tick, then after it
        if tick % 2:
            out += stamper.on_sample(0, tick, float(tick))
            out += stamper.on_tick(tick, 10 ** 6 * tick)
        else:
            out += stamper.on_tick(tick, 10 ** 6 * tick)
            out += stamper.on_sample(0, tick, float(tick))
    out += stamper.flush()
    assert out == [(0, 10 ** 6 * t, float(t)) for t in range(1, 60)]
    assert stamper.by_tick == [59] and stamper.unstamped == [0]


def test_a_sample_whose_tick_was_lost_is_counted_unstamped():
    stamper = TickStamper(channels=1)
    for tick in range(1, 60):
        if tick != 30:
            stamper.on_tick(tick, tick)
    assert stamper.on_sample(0, 30, 1.0) == []
    assert stamper.on_sample(0, 31, 2.0) == [(0, 31, 2.0)]
    assert stamper.on_sample(0, 99, 3.0) == []  # waits for its tick
    assert stamper.flush() == []
    assert stamper.unstamped == [2] and stamper.by_tick == [1]


def feed_ticks(recording, ticks, offset):
    """Joint states and pot voltages of ``ticks`` ticks, received ``offset(tick)`` ns late."""
    for tick in range(1, ticks + 1):
        stamp = tick * 10 ** 7
        received = stamp + offset(tick)
        recording.on_joint_states(received, tick, stamp, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
        for k in range(3):
            recording.on_pot_voltage(k, received + 1, tick, float(tick))


def paper_like_recording():
    refs = {'u': [constant_signal(f'r{k}', 0.0, 0) for k in range(3)],
            'y': [constant_signal(f'q{k}', 0.0, 0) for k in range(3)]}
    topics = {'u': ['/u1', '/u2', '/u3'], 'y': ['/y1', '/y2', '/y3'], 'joints': '/js'}
    recording = Recording(refs, topics, use_sequence=True)
    recording.start(0)
    return recording


def test_a_validator_that_falls_behind_is_not_taken_for_a_clock_difference():
    # on time for the first 20 ticks, then 0.6 s behind (a backlog under load): the ticks are
    # kept (the least-delayed messages give the offset), scored exactly on their stamps
    recording = paper_like_recording()
    feed_ticks(recording, 260, lambda tick: 1000 if tick <= 20 else 6 * S // 10)
    scores, end = recording.finish(None)
    assert recording.use_ticks and recording.offset == 1000
    assert end == 260 * 10 ** 7
    expected = math.sqrt(sum(t * t * 10 ** 7 for t in range(1, 260)) / (259 * 10 ** 7))
    assert scores.measures['y'].rmse == pytest.approx(math.sqrt(3) * expected, rel=1e-12)


def test_clocks_that_differ_give_receive_times():
    # a validator on another clock (wall time against simulated time, say)
    recording = paper_like_recording()
    feed_ticks(recording, 100, lambda tick: 60 * S)
    scores, end = recording.finish(None)
    assert not recording.use_ticks and recording.offset == 60 * S
    assert end == 100 * 10 ** 7 + 60 * S + 1  # the last receive time


def test_the_recording_keeps_flat_memory_however_long_it_runs():
    refs = {'u': [constant_signal(f'r{k}', 1.0, 0) for k in range(3)],
            'y': [constant_signal(f'q{k}', 1.0, 0) for k in range(3)]}
    topics = {'u': ['/u1', '/u2', '/u3'], 'y': ['/y1', '/y2', '/y3'], 'joints': '/js'}
    recording = Recording(refs, topics, use_sequence=True)
    recording.start(0)

    def run(ticks, first):
        for tick in range(first, first + ticks):
            stamp = tick * 10 ** 6
            recording.on_joint_states(stamp + 100, tick, stamp, (0.1, 0.2, 0.3),
                                      (0.0, 0.0, 0.0), (1.0, 2.0, 3.0))
            for k in range(3):
                recording.on_pot_voltage(k, stamp + 200, tick, 0.5)
                if tick % 2 == 0:
                    recording.on_command(k, stamp + 300, tick // 2, 2.0)

    tracemalloc.start()
    run(20_000, 1)  # the bounded buffers fill up
    before = tracemalloc.get_traced_memory()[0]
    run(100_000, 20_001)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert grown < 100_000, f'{grown} bytes more after 100k more ticks'
    scores, end = recording.finish(None)
    assert end == 120_000 * 10 ** 6
    assert scores.measures['y'].rmse == pytest.approx(math.sqrt(3 * 0.25), rel=1e-12)
