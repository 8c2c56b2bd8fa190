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

"""identify's fit.png reads right: the measured trace above the models, residual panels."""

from matplotlib import pyplot
import numpy as np
import pytest

from transelevator_ros.tools.identify_report import fit_figure


@pytest.fixture
def figure():
    times = np.linspace(0.0, 2.0, 201)
    measured = np.column_stack([np.sin(times + k) for k in range(3)])
    before = measured + 0.1
    after = measured - 0.001 * times[:, None]
    fig = fit_figure(times, measured, before, after, 0.17, 0.001)
    yield fig, times, measured, before, after
    pyplot.close(fig)


def by_label(axes, start):
    return [line for line in axes.get_lines() if line.get_label().startswith(start)]


def test_the_measured_trace_is_drawn_above_both_model_traces(figure):
    fig, _, measured, _, _ = figure
    for k in range(3):
        panel = fig.axes[2 * k]
        (trace,) = by_label(panel, 'measured')
        models = by_label(panel, 'model')
        assert len(models) == 2
        assert all(trace.get_zorder() > m.get_zorder() for m in models)
        # and it is the measured data, visible in its own colour
        assert np.array_equal(trace.get_ydata(), measured[:, k])
        assert trace.get_color() not in {m.get_color() for m in models}


def test_each_axis_has_a_residual_panel_before_and_after(figure):
    fig, times, measured, before, after = figure
    assert len(fig.axes) == 6
    for k in range(3):
        panel = fig.axes[2 * k + 1]
        assert panel.get_ylabel() == f'residual Y{k + 1}, V'
        (residual_before,) = by_label(panel, 'measured - model before')
        (residual_after,) = by_label(panel, 'measured - model after')
        assert np.allclose(residual_before.get_ydata(), -0.1)
        assert np.allclose(residual_after.get_ydata(), 0.001 * times)
        assert 'RMS 0.1 V' in residual_before.get_label()
