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

Rows, one column per axis: U (recorded and reference), Y (recorded and reference), the input
error Ue and the output error Ye each on its own axes (a 14 V input error would flatten a
10 mV output error to the line), then the true positions, velocities and efforts from
``joint_states``.  Every panel names its quantity and unit; each error panel carries the
channel's RMSE (eq. 52 on one channel, from the scorer's own integral).

The recorded signals are the decimated copies of :class:`transelevator_ros.core.recording.Trace`
(at most a few thousand points each, whatever the recording's length), drawn as held steps,
on the scorer's terms (:mod:`transelevator_ros.core.metrics`): a signal holds its value on
``[stamp_i, stamp_i+1)`` from its first sample to the window's end, and the window is
right-open.  So an error is drawn only where both of its signals exist, and a sample stamped
at the window's end itself (the zero a drive sends when it stops) is not drawn: it has no
duration there and adds nothing to the RMSE.  matplotlib (Agg) is imported when a figure is
drawn; no rclpy.
"""

import math
from typing import IO, Optional, Tuple

import numpy as np

from .metrics import NS_PER_S, Window
from .recording import Recording

AXES = ('x (travel)', 'z (lift)', 'y (fork)')
STATE_ROWS = (('position', 'm'), ('velocity', 'm/s'), ('effort', 'N'))
ROWS = 4 + len(STATE_ROWS)


def _fmt(value) -> str:
    return 'n/a' if value is None else f'{value:.4f}'


def held_on(stamps: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Return the zero-order-held ``values`` at ``times`` (each at or after the first stamp)."""
    rows = np.searchsorted(stamps, times, side='right') - 1
    return values[np.maximum(rows, 0)]


def step_trace(stamps: np.ndarray, values: np.ndarray, window: Window
               ) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return a held signal on ``[max(start, first stamp), end)`` as step points (ns, value).

    The points are the window's start (or the first sample, if later), the samples strictly
    inside, and the end, which repeats the value held on the last interval (so a step plot
    ends there without a jump).  Empty arrays when the signal has no sample before the end.
    """
    stamps = np.asarray(stamps, dtype=np.int64)
    if not stamps.size or stamps[0] >= window.end:
        return np.empty(0, dtype=np.int64), np.empty(0)
    start = max(int(window.start), int(stamps[0]))
    inside = stamps[(stamps > start) & (stamps < window.end)]
    times = np.concatenate([[start], inside]).astype(np.int64)
    held = held_on(stamps, np.asarray(values, dtype=float), times)
    return np.append(times, np.int64(window.end)), np.append(held, held[-1])


def error_trace(reference: Tuple[np.ndarray, np.ndarray], measured: Tuple[np.ndarray, np.ndarray],
                window: Window) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the error ``r - m`` as step points (ns, V) where both signals exist.

    From the later of the two first samples (and the window's start) to the window's end:
    the points are the union of both signals' samples inside, the end repeating the last
    interval's error (as :func:`step_trace`).  Empty when either has no sample in time.
    """
    (ref_stamps, ref_values), (stamps, values) = reference, measured
    ref_stamps = np.asarray(ref_stamps, dtype=np.int64)
    stamps = np.asarray(stamps, dtype=np.int64)
    if not ref_stamps.size or not stamps.size:
        return np.empty(0, dtype=np.int64), np.empty(0)
    start = max(int(window.start), int(ref_stamps[0]), int(stamps[0]))
    if start >= window.end:
        return np.empty(0, dtype=np.int64), np.empty(0)
    both = np.union1d(ref_stamps, stamps)
    times = np.concatenate([[start], both[(both > start) & (both < window.end)]]).astype(
        np.int64)
    error = (held_on(ref_stamps, np.asarray(ref_values, dtype=float), times)
             - held_on(stamps, np.asarray(values, dtype=float), times))
    return np.append(times, np.int64(window.end)), np.append(error, error[-1])


def channel_rmse(recording: Recording, key: str, k: int, window: Window) -> Optional[float]:
    """Return the scorer's RMSE of one channel over ``window`` (None if it was not recorded)."""
    channel = recording.scorer.recorded(key)[k]
    if channel is None or channel.error is not None or window.end <= window.start:
        return None
    return math.sqrt(max(channel.window_integral(window.start, window.end), 0.0)
                     / window.duration)


def _seconds(times: np.ndarray, t0: int) -> np.ndarray:
    return (times - t0) / NS_PER_S


def _signal_rows(axes, recording: Recording, window: Window, t0: int, k: int) -> None:
    references = recording.scorer.references
    for row, key, name in ((0, 'u', 'U'), (1, 'y', 'Y')):
        ax, error_ax = axes[row][k], axes[row + 2][k]
        stamps, values = recording.traces[key][k].arrays()
        reference = references[key][k]
        if stamps.size:
            times, held = step_trace(stamps, values[:, 0], window)
            ax.step(_seconds(times, t0), held, where='post', color='C0', lw=1.6,
                    label=f'{name}{k + 1} model')
            error_times, error = error_trace((reference.stamps, reference.values),
                                             (stamps, values[:, 0]), window)
            rmse = channel_rmse(recording, key, k, window)
            error_ax.step(_seconds(error_times, t0), error, where='post', color='C3',
                          label=f'{name}e{k + 1} = {name}{k + 1}r - {name}{k + 1}')
            error_ax.set_title(f'{name}e{k + 1}: RMSE {_fmt(rmse)} V', fontsize=9)
        else:
            error_ax.set_title(f'{name}e{k + 1}: not recorded', fontsize=9)
        # the reference dashed over the model: both visible where they agree
        ref_times, ref_values = step_trace(reference.stamps, reference.values, window)
        ax.step(_seconds(ref_times, t0), ref_values, where='post', linestyle='--',
                color='k', lw=0.9, label=f'{name}{k + 1}r reference')
        ax.set_ylabel(f'{name}{k + 1} (V)')
        ax.legend(fontsize=7)
        error_ax.axhline(0.0, color='0.7', lw=0.6)
        error_ax.set_ylabel(f'{name}e{k + 1} (V)')
        if error_ax.has_data():
            error_ax.legend(fontsize=7)


def _state_rows(axes, recording: Recording, window: Window, t0: int) -> None:
    stamps, values = recording.states.arrays()
    inside = (stamps >= window.start) & (stamps < window.end)
    for row, (name, unit) in enumerate(STATE_ROWS, start=4):
        for k in range(3):
            axes[row][k].plot(_seconds(stamps[inside], t0), values[inside, (row - 4) * 3 + k])
            axes[row][k].set_ylabel(f'{name} ({unit})')


def build(recording: Recording, window: Window, t0: int, rmse_u: Optional[float],
          rmse_y: Optional[float], states: bool):
    """Return the figure (a matplotlib Figure on the Agg backend; the caller closes it)."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    figure, axes = pyplot.subplots(ROWS, 3, figsize=(13, 2.3 * ROWS), sharex=True)
    for k in range(3):
        _signal_rows(axes, recording, window, t0, k)
        axes[0][k].set_title(AXES[k])
        axes[ROWS - 1][k].set_xlabel('t since start of the drive/recording (s)')
    if states:
        _state_rows(axes, recording, window, t0)
    figure.suptitle('transelevator validation (after Rubio et al. 2014, Figs. 6-8): '
                    f'e_u = {_fmt(rmse_u)} V, e_y = {_fmt(rmse_y)} V')
    figure.tight_layout(rect=(0, 0, 1, 0.985))
    return figure


def draw(stream: IO, recording: Recording, window: Window, t0: int,
         rmse_u: Optional[float], rmse_y: Optional[float], states: bool) -> None:
    """Draw the figure as PNG into the binary ``stream``."""
    from matplotlib import pyplot

    figure = build(recording, window, t0, rmse_u, rmse_y, states)
    try:
        figure.savefig(stream, format='png', dpi=80)
    finally:
        pyplot.close(figure)
