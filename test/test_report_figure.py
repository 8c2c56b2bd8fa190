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

"""The validator's report.png reads right: no end-of-run spike, errors on their own axes."""

import io

import numpy as np
import pytest

from transelevator_ros.core import figure, paper
from transelevator_ros.core.metrics import constant_signal, NS_PER_S, Window
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.recording import Recording
from transelevator_ros.tools.simulate import constant_schedule, run

TOPICS = {'applied': '/applied', 'pots': '/pots', 'joints': '/js',
          'commands': ['/u1', '/u2', '/u3'], 'command_array': '/u', 'axis_pots':
          ['/y1', '/y2', '/y3']}
DURATION = 2.0


def paper_drive(duration=DURATION):
    """Record the paper's inputs on the model, and the zero a drive sends at its end."""
    refs = {'u': [constant_signal(f'U{k + 1}r', v, 0)
                  for k, v in enumerate(paper.EXPERIMENT_INPUTS)],
            'y': [constant_signal(f'Y{k + 1}r', v, 0)
                  for k, v in enumerate(paper.FIG6_FINAL_OUTPUTS)]}
    recording = Recording(refs, TOPICS)
    recording.start('stamp', 0)
    model = TranselevatorModel()
    result = run(model, constant_schedule(paper.EXPERIMENT_INPUTS), duration, 1e-3)
    stamps = np.rint(result.times * NS_PER_S).astype(np.int64)
    recording.take_applied(0, paper.EXPERIMENT_INPUTS)
    for stamp, y, x in zip(stamps, result.outputs, result.states):
        recording.take_outputs(int(stamp), int(stamp), y)
        recording.take_state(int(stamp), x[0::3], x[1::3], x[2::3])
    end = int(stamps[-1])
    recording.take_applied(end, (0.0, 0.0, 0.0))   # the drive's stop, at the window's end
    scores, end = recording.finish({'stamp': end, 'receive': None})
    return recording, scores


def error_lines(axes):
    return [line for line in axes.get_lines() if line.get_label().startswith(('Ue', 'Ye'))]


def test_an_input_error_of_zero_is_drawn_flat_to_the_end_of_the_run():
    recording, scores = paper_drive()
    assert scores.measures['u'].rmse == 0.0
    fig = figure.build(recording, scores.window, 0, scores.measures['u'].rmse,
                       scores.measures['y'].rmse, True)
    try:
        for k in range(3):
            (line,) = error_lines(fig.axes[2 * 3 + k])
            times, errors = line.get_data()
            assert np.all(np.asarray(errors) == 0.0), f'Ue{k + 1} spikes to {max(errors)} V'
            assert max(times) <= scores.window.end / NS_PER_S
    finally:
        from matplotlib import pyplot
        pyplot.close(fig)


def test_input_and_output_errors_have_their_own_labelled_axes_with_their_rmse():
    recording, scores = paper_drive()
    fig = figure.build(recording, scores.window, 0, 0.0, scores.measures['y'].rmse, True)
    try:
        axes = np.reshape(fig.axes, (figure.ROWS, 3))
        for k in range(3):
            u_error, y_error = axes[2][k], axes[3][k]
            assert u_error is not y_error
            assert [line.get_label()[:3] for line in error_lines(u_error)] == [f'Ue{k + 1}']
            assert [line.get_label()[:3] for line in error_lines(y_error)] == [f'Ye{k + 1}']
            assert y_error.get_ylabel() == f'Ye{k + 1} (V)'
            rmse = scores.measures['y'].per_channel[k]
            assert y_error.get_title() == f'Ye{k + 1}: RMSE {rmse:.4f} V'
            assert u_error.get_title() == f'Ue{k + 1}: RMSE 0.0000 V'
            # the output error fills its own axes: not flattened by a volts-sized input error
            low, high = y_error.get_ylim()
            errors = np.append(error_lines(y_error)[0].get_ydata(), 0.0)  # and its zero line
            assert high - low < 1.2 * (max(errors) - min(errors))
        for ax in fig.axes:
            assert ax.get_ylabel().endswith(('(V)', '(m)', '(m/s)', '(N)')), ax.get_ylabel()
    finally:
        from matplotlib import pyplot
        pyplot.close(fig)


def test_the_figure_is_a_png():
    recording, scores = paper_drive(0.5)
    stream = io.BytesIO()
    figure.draw(stream, recording, scores.window, 0, 0.0, 0.1, True)
    assert stream.getvalue()[:8] == b'\x89PNG\r\n\x1a\n'


S = NS_PER_S


@pytest.mark.parametrize(('reference', 'measured', 'window', 'expected'), [
    # a measured signal stamped at the window's end: its value there is not drawn
    (([0], [14.0]), ([0, 10 * S], [14.0, 0.0]), Window(0, 10 * S), ([0, 10 * S], [0.0, 0.0])),
    # both exist only from the later first sample on
    (([0, 2 * S], [1.0, 3.0]), ([S, 3 * S], [0.5, 1.0]), Window(0, 4 * S),
     ([S, 2 * S, 3 * S, 4 * S], [0.5, 2.5, 2.0, 2.0])),
    # nothing beyond the window's end (the shorter of the scored signals)
    (([0, S, 2 * S], [0.0, 1.0, 2.0]), ([0, 5 * S], [0.0, 9.0]), Window(0, 2 * S),
     ([0, S, 2 * S], [0.0, 1.0, 1.0])),
], ids=['end-sample', 'later-start', 'window-end'])
def test_the_error_is_evaluated_only_where_both_signals_exist(reference, measured, window,
                                                              expected):
    times, errors = figure.error_trace(reference, measured, window)
    assert times.tolist() == expected[0]
    assert errors.tolist() == pytest.approx(expected[1])


def test_a_signal_with_no_sample_before_the_end_draws_nothing():
    times, errors = figure.error_trace(([5 * S], [1.0]), ([0], [1.0]), Window(0, 5 * S))
    assert times.size == 0 and errors.size == 0
