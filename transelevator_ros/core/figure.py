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
The validator's figure (report.png, after the paper's Figs. 6-8), from bounded traces.

Rows: U (recorded and reference), Y (recorded and reference), the errors Ue and Ye, then
the true positions, velocities and efforts from ``joint_states``; one column per axis.  The
recorded signals are the decimated copies of :class:`transelevator_ros.core.recording.Trace`
(at most a few thousand points each, whatever the recording's length), drawn as held steps.
matplotlib (Agg) is imported when a figure is drawn; no rclpy.
"""

from typing import IO, Optional

import numpy as np

from .metrics import NS_PER_S, Window
from .recording import Recording

AXES = ('x (travel)', 'z (lift)', 'y (fork)')


def _fmt(value) -> str:
    return 'n/a' if value is None else f'{value:.4f}'


def _held(stamps: np.ndarray, values: np.ndarray, window: Window):
    """Return the times (window ends, samples inside) and the held values there."""
    times = np.concatenate([[window.start], stamps[(stamps > window.start)
                                                   & (stamps < window.end)], [window.end]])
    rows = np.maximum(np.searchsorted(stamps, times, side='right') - 1, 0)
    return times.astype(np.int64), values[rows]


def _signal_rows(axes, recording: Recording, window: Window, t0: int, k: int) -> None:
    references = recording.scorer.references
    for row, key, name in ((0, 'u', 'U'), (1, 'y', 'Y')):
        ax = axes[row][k]
        stamps, values = recording.traces[key][k].arrays()
        reference = references[key][k]
        ref_times, ref_values = _held(reference.stamps, reference.values, window)
        if stamps.size:
            times, held = _held(stamps, values[:, 0], window)
            ax.step((times - t0) / NS_PER_S, held, where='post', label=f'{name}{k + 1} model')
            ref_rows = np.maximum(np.searchsorted(reference.stamps, times, side='right') - 1,
                                  0)
            axes[2][k].step((times - t0) / NS_PER_S, reference.values[ref_rows] - held,
                            where='post',
                            label=f'{name}e{k + 1} = {name}{k + 1}r - {name}{k + 1}')
        ax.step((ref_times - t0) / NS_PER_S, ref_values, where='post', linestyle='--',
                label=f'{name}{k + 1}r reference')
        ax.set_ylabel(f'{name}{k + 1} (V)')
        ax.legend(fontsize=7)
    axes[2][k].set_ylabel('error (V)')
    axes[2][k].legend(fontsize=7)


def _state_rows(axes, recording: Recording, window: Window, t0: int) -> None:
    stamps, values = recording.states.arrays()
    inside = (stamps >= window.start) & (stamps <= window.end)
    for row, (name, unit) in enumerate((('position', 'm'), ('velocity', 'm/s'),
                                        ('effort', 'N')), start=3):
        for k in range(3):
            axes[row][k].plot((stamps[inside] - t0) / NS_PER_S,
                              values[inside, (row - 3) * 3 + k])
            axes[row][k].set_ylabel(f'{name} ({unit})')


def draw(stream: IO, recording: Recording, window: Window, t0: int,
         rmse_u: Optional[float], rmse_y: Optional[float], states: bool) -> None:
    """Draw the figure as PNG into the binary ``stream``."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    figure, axes = pyplot.subplots(6, 3, figsize=(13, 16), sharex=True)
    try:
        for k in range(3):
            _signal_rows(axes, recording, window, t0, k)
            axes[0][k].set_title(AXES[k])
            axes[5][k].set_xlabel('t since start of the drive/recording (s)')
        if states:
            _state_rows(axes, recording, window, t0)
        figure.suptitle('transelevator validation (after Rubio et al. 2014, Figs. 6-8): '
                        f'e_u = {_fmt(rmse_u)}, e_y = {_fmt(rmse_y)}')
        figure.tight_layout(rect=(0, 0, 1, 0.98))
        figure.savefig(stream, format='png', dpi=80)
    finally:
        pyplot.close(figure)
