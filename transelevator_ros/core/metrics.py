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
The paper's error measure (eq. 52) on recorded signals, pure numpy (never imports rclpy).

Eq. 52 of Rubio et al. (2014)::

    RMSE = sqrt( (1/T) * integral_0^T e^2 dt ),   e^2 = sum_i (r_i - m_i)^2

with ``r_i`` the real (reference) and ``m_i`` the model's (recorded) signal of channel ``i``,
summed over the three channels (U1..U3 for e_u, Y1..Y3 for e_y).

Common time base and integration (the choice this package makes, tested against hand
computations in ``test/test_metrics.py``):

- every signal is a list of samples ``(stamp_i, value_i)`` with stamps in integer
  nanoseconds on one clock (the validator uses the simulator's time, see
  :mod:`transelevator_ros.validator_node`);
- between samples a signal holds its last value (zero-order hold, right-continuous: the
  value on ``[stamp_i, stamp_i+1)`` is ``value_i``; the last sample holds to the window's
  end).  Before its first sample a signal is undefined, so a window may not start before it;
- the error is therefore piecewise constant on the intervals between consecutive points of
  the union of all sample times inside the window (plus the window's ends), and the integral
  is the exact finite sum ``sum_k e_k^2 * (t_k+1 - t_k)``: no resampling, no interpolation,
  no dependence on a chosen grid;
- ``T`` is the window length; per-channel values use the same formula with one channel, so
  ``rmse**2 == sum(per_channel**2)``;
- the final-value error of a channel is ``r_i(t_end) - m_i(t_end)`` (real minus model, the
  paper's sign), the held values at the window's end.

A reference with only final values (the paper's) is a constant signal: one sample at the
window's start, held, exactly as the paper compares its constant reference with the model.
"""

import math
from typing import Iterable, NamedTuple, Optional, Sequence, Tuple

import numpy as np

NS_PER_S = 1_000_000_000


class ValidationError(ValueError):
    """A signal or window that cannot be scored (names the topic, the length or the window)."""


class Signal(NamedTuple):
    """One recorded scalar signal: ``values[i]`` sampled at ``stamps[i]`` (int ns)."""

    topic: str
    stamps: np.ndarray
    values: np.ndarray


class Window(NamedTuple):
    """A time window ``[start, end]`` in integer nanoseconds."""

    start: int
    end: int

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return (self.end - self.start) / NS_PER_S


class Aligned(NamedTuple):
    """Signals on a common piecewise-constant time base (see the module docstring)."""

    breakpoints: np.ndarray
    """int64 (M+1,): interval k is [breakpoints[k], breakpoints[k+1])."""
    values: np.ndarray
    """float (n_signals, M): each signal's held value on each interval."""
    durations: np.ndarray
    """float (M,): interval lengths in seconds."""


class ErrorMeasure(NamedTuple):
    """Eq. 52 over a window: total, per channel, and final-value errors."""

    rmse: float
    per_channel: Tuple[float, ...]
    final_errors: Tuple[float, ...]
    window: Window
    channels: Tuple[str, ...]


def make_signal(topic: str, stamps, values) -> Signal:
    """
    Build a validated :class:`Signal`.

    :param stamps: integer nanoseconds, non-decreasing (equal stamps: the later sample wins)
    :param values: finite floats, one per stamp
    :raises ValidationError: lengths differ, not 1-D, non-integer or decreasing stamps,
        non-finite values, no samples
    """
    stamp_array = np.asarray(stamps)
    value_array = np.asarray(values, dtype=float)
    if stamp_array.ndim != 1 or value_array.ndim != 1:
        msg = (f'{topic}: stamps and values must be 1-D, got shapes {stamp_array.shape} and '
               f'{value_array.shape}')
        raise ValidationError(msg) from None
    if stamp_array.shape[0] != value_array.shape[0]:
        msg = (f'{topic}: {stamp_array.shape[0]} stamps but {value_array.shape[0]} values')
        raise ValidationError(msg) from None
    if stamp_array.shape[0] == 0:
        msg = f'{topic}: no samples'
        raise ValidationError(msg) from None
    if stamp_array.dtype.kind not in 'iu':
        if stamp_array.dtype.kind != 'f' or not np.all(np.isfinite(stamp_array)) or np.any(
                stamp_array != np.round(stamp_array)):
            msg = f'{topic}: stamps must be integer nanoseconds, got dtype {stamp_array.dtype}'
            raise ValidationError(msg) from None
    stamp_array = stamp_array.astype(np.int64)
    if np.any(np.diff(stamp_array) < 0):
        where = int(np.argmax(np.diff(stamp_array) < 0)) + 1
        msg = (f'{topic}: stamps decrease at sample {where} of {stamp_array.shape[0]} '
               f'({stamp_array[where - 1]} -> {stamp_array[where]} ns)')
        raise ValidationError(msg) from None
    if not np.all(np.isfinite(value_array)):
        where = int(np.argmax(~np.isfinite(value_array)))
        msg = f'{topic}: value {float(value_array[where])!r} at sample {where} is not finite'
        raise ValidationError(msg) from None
    return Signal(topic, stamp_array, value_array)


def constant_signal(topic: str, value: float, start: int) -> Signal:
    """Return a signal holding ``value`` from ``start`` (ns) on: a final-value-only reference."""
    return make_signal(topic, [int(start)], [float(value)])


def shifted(signal: Signal, offset: int) -> Signal:
    """``signal`` with ``offset`` ns added to every stamp (moves a reference onto a run)."""
    return Signal(signal.topic, signal.stamps + np.int64(offset), signal.values)


def value_at(signal: Signal, times) -> np.ndarray:
    """
    Return the zero-order-hold values of ``signal`` at ``times`` (int ns).

    :raises ValidationError: a time before the signal's first sample
    """
    times = np.asarray(times, dtype=np.int64)
    rows = np.searchsorted(signal.stamps, times, side='right') - 1
    if np.any(rows < 0):
        first = int(times[rows < 0].min()) if times.ndim else int(times)
        msg = (f'{signal.topic}: undefined at {first} ns, before its first sample at '
               f'{int(signal.stamps[0])} ns')
        raise ValidationError(msg) from None
    return signal.values[rows]


def overlap_window(signals: Iterable[Signal], held: Iterable[Signal] = (),
                   start: Optional[int] = None, end: Optional[int] = None) -> Window:
    """
    Return the window on which all signals are defined, optionally narrowed to ``[start, end]``.

    It starts at the latest first sample of ``signals`` and ``held`` and ends at the earliest
    last sample of ``signals``; ``held`` signals (constant references) hold their last value
    for ever, so they do not limit the end.

    :raises ValidationError: the window is empty (names the signal that limits it)
    """
    signals = list(signals)
    held = list(held)
    everything = signals + held
    if not everything:
        msg = 'no signals to define a window'
        raise ValidationError(msg) from None
    first = max(everything, key=lambda s: int(s.stamps[0]))
    lo = int(first.stamps[0])
    limiting_start = first.topic
    if start is not None and int(start) > lo:
        lo, limiting_start = int(start), 'the requested start'
    if signals:
        last = min(signals, key=lambda s: int(s.stamps[-1]))
        hi, limiting_end = int(last.stamps[-1]), last.topic
    else:
        hi, limiting_end = None, 'the requested end'
    if end is not None and (hi is None or int(end) < hi):
        hi, limiting_end = int(end), 'the requested end'
    if hi is None:
        msg = 'the window has no end: only held signals and no end given'
        raise ValidationError(msg) from None
    if hi <= lo:
        msg = (f'empty window: {limiting_start} starts at {lo} ns but {limiting_end} ends at '
               f'{hi} ns')
        raise ValidationError(msg) from None
    return Window(lo, hi)


def align(signals: Sequence[Signal], window: Window) -> Aligned:
    """
    Put ``signals`` on the union of their sample times inside ``window`` (zero-order hold).

    :raises ValidationError: an empty window, or a signal undefined at the window's start
    """
    if window.end <= window.start:
        msg = f'empty window [{window.start}, {window.end}] ns'
        raise ValidationError(msg) from None
    points = [np.array([window.start, window.end], dtype=np.int64)]
    for signal in signals:
        inside = signal.stamps[(signal.stamps > window.start) & (signal.stamps < window.end)]
        points.append(inside)
    breakpoints = np.unique(np.concatenate(points))
    starts = breakpoints[:-1]
    values = np.empty((len(signals), starts.shape[0]))
    for row, signal in enumerate(signals):
        values[row] = value_at(signal, starts)
    durations = np.diff(breakpoints).astype(float) / NS_PER_S
    return Aligned(breakpoints, values, durations)


def _check_channels(reference: Sequence[Signal], measured: Sequence[Signal]) -> None:
    if len(reference) != len(measured) or not measured:
        msg = (f'{len(reference)} reference channel(s) but {len(measured)} measured '
               f'channel(s); need the same number, at least one')
        raise ValidationError(msg) from None


def squared_error_integrals(reference: Sequence[Signal], measured: Sequence[Signal],
                            window: Window) -> np.ndarray:
    """Per channel, the exact integral over ``window`` of (reference - measured)^2 (V^2 s)."""
    _check_channels(reference, measured)
    aligned = align(list(reference) + list(measured), window)
    n = len(measured)
    errors = aligned.values[:n] - aligned.values[n:]
    return (errors ** 2) @ aligned.durations


def rmse(reference: Sequence[Signal], measured: Sequence[Signal],
         window: Optional[Window] = None) -> ErrorMeasure:
    """
    Eq. 52 between paired channels ``reference[i]`` (real) and ``measured[i]`` (model).

    :param window: default: where all are defined (:func:`overlap_window`; references with a
        single sample count as held constants)
    :raises ValidationError: unequal channel counts, an empty window, a signal undefined
        at the window's start
    """
    _check_channels(reference, measured)
    if window is None:
        constants = [s for s in reference if s.stamps.shape[0] == 1]
        series = [s for s in reference if s.stamps.shape[0] > 1] + list(measured)
        window = overlap_window(series, held=constants)
    integrals = squared_error_integrals(reference, measured, window)
    duration = window.duration
    per_channel = tuple(math.sqrt(float(v) / duration) for v in integrals)
    total = math.sqrt(float(np.sum(integrals)) / duration)
    finals = tuple(float(value_at(r, window.end) - value_at(m, window.end))
                   for r, m in zip(reference, measured))
    return ErrorMeasure(total, per_channel, finals, window, tuple(m.topic for m in measured))


class Restart(NamedTuple):
    """A discontinuity in a recorded stream that means the publisher started again."""

    topic: str
    index: int
    """Index of the first sample after the discontinuity."""
    reason: str


def find_restarts(topic: str, stamps, sequence=None) -> Tuple[Restart, ...]:
    """
    Where a stream of received samples shows a publisher restart.

    A restart is a stamp that goes backwards (the simulator's time was reset or a new
    simulator started at time 0) or a publication sequence number that does not increase
    (a new DDS writer counts from 1 again).  ``stamps`` and ``sequence`` are in arrival order.
    """
    found = []
    stamps = np.asarray(stamps, dtype=np.int64)
    back = np.nonzero(np.diff(stamps) < 0)[0] + 1
    for index in back:
        found.append(Restart(topic, int(index), f'stamp went back from {int(stamps[index - 1])} '
                             f'to {int(stamps[index])} ns'))
    if sequence is not None:
        numbers = np.asarray(sequence, dtype=np.int64)
        known = numbers > 0
        for index in np.nonzero(np.diff(numbers) <= 0)[0] + 1:
            if known[index] and known[index - 1] and index not in back:
                found.append(Restart(topic, int(index), 'publication sequence number fell from '
                                     f'{int(numbers[index - 1])} to {int(numbers[index])}'))
    return tuple(sorted(found, key=lambda r: r.index))


def count_gaps(sequence) -> int:
    """Messages missing from a stream of publication sequence numbers (one writer)."""
    numbers = np.asarray(sequence, dtype=np.int64)
    numbers = numbers[numbers > 0]
    if numbers.shape[0] < 2:
        return 0
    steps = np.diff(numbers)
    return int(np.sum(steps[steps > 1] - 1))


def stamps_by_sequence(sequence, fallback, tick_sequence, tick_stamps) -> Tuple[np.ndarray, int]:
    """
    Give each sample the stamp of the tick it was published in.

    The simulator publishes its potentiometer voltages (no header) and ``joint_states``
    (stamped) in the same ticks, one message per topic per tick, so the n-th message of
    each of its writers belongs to the same tick: a sample with publication sequence number
    n gets the stamp of the ``joint_states`` message with number n.  Samples without a match
    keep ``fallback`` (their receive time).  Return (stamps, number matched).
    """
    sequence = np.asarray(sequence, dtype=np.int64)
    stamps = np.array(fallback, dtype=np.int64, copy=True)
    tick_sequence = np.asarray(tick_sequence, dtype=np.int64)
    tick_stamps = np.asarray(tick_stamps, dtype=np.int64)
    if sequence.shape[0] == 0 or tick_sequence.shape[0] == 0:
        return stamps, 0
    order = np.argsort(tick_sequence, kind='stable')
    sorted_seq = tick_sequence[order]
    position = np.clip(np.searchsorted(sorted_seq, sequence), 0, sorted_seq.shape[0] - 1)
    matched = (sorted_seq[position] == sequence) & (sequence > 0)
    stamps[matched] = tick_stamps[order][position[matched]]
    return stamps, int(np.sum(matched))
