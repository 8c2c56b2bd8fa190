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
Eq. 52 accumulated while the recording streams: constant memory, no rclpy.

The same integral as :func:`transelevator_ros.core.metrics.rmse` (the batch reference: zero-
order hold, right-continuous, exact sum of ``e^2 * dt`` over the pieces between sample times),
computed sample by sample so that a recording of any length keeps O(1) memory per channel.

Why this is exact, not an approximation: the error of eq. 52 is a sum over channels, so each
channel's integral ``F_i(t) = integral (r_i - m_i)^2 dt`` is accumulated on its own, in its
own sample order (no merge of the channels' streams is needed).  The window ``[start, end]``
the batch computation would choose is only known at the end (``start`` is the latest first
sample of all recorded signals, ``end`` the end of the recording), so each channel remembers

- the integral from the latest candidate for ``start`` on (re-marked when the candidate
  rises: when a channel's first sample comes later than every earlier one), and
- a bounded history of its last :data:`HISTORY` breakpoints (stamp, value), from which the
  integral and ``m_i(end)`` are recomputed piece by piece for a window whose ends lie a
  little in the past (samples received after the end of the recording was decided).

Nothing is integrated beyond a known ``horizon`` (the end of the reference's time series or
of the recording's duration).  Sums use Neumaier compensation, so a 1 h recording at 1 kHz
loses no digits to rounding.
"""

from array import array
import bisect
from collections import deque
import math
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .metrics import ErrorMeasure, NS_PER_S, overlap_window, Signal, ValidationError, Window

HISTORY = 4096
"""Breakpoints each channel keeps for reading its integral and value a little in the past."""


class _Sum:
    """Neumaier-compensated running sum."""

    __slots__ = ('total', 'compensation')

    def __init__(self):
        self.total = 0.0
        self.compensation = 0.0

    def add(self, value: float) -> None:
        total = self.total + value
        if abs(self.total) >= abs(value):
            self.compensation += (self.total - total) + value
        else:
            self.compensation += (value - total) + self.total
        self.total = total

    @property
    def value(self) -> float:
        return self.total + self.compensation


class _Ring:
    """The last ``size`` breakpoints (stamp, value) of a channel, in flat arrays."""

    def __init__(self, size: int):
        self.size = size
        self.stamps = array('q', bytes(8 * size))
        self.values = array('d', bytes(8 * size))
        self.written = 0

    def append(self, stamp: int, value: float) -> None:
        row = self.written % self.size
        self.stamps[row], self.values[row] = stamp, value
        self.written += 1

    def ordered(self):
        """Return (stamps, values), oldest first."""
        if self.written <= self.size:
            return self.stamps[:self.written], self.values[:self.written]
        row = self.written % self.size
        return (self.stamps[row:] + self.stamps[:row], self.values[row:] + self.values[:row])


class HeldChannel:
    """
    One channel of eq. 52, fed sample by sample: ``integral (r(t) - m(t))^2 dt``.

    The integral is accumulated from a marked time on (the window's start, see
    :meth:`mark`), never as a difference of two running totals, so a short window after a
    long lead-in keeps every digit.

    :param topic: names the channel in messages
    :param reference: the reference signal ``r`` (stamps int ns, already on the run's clock)
    :param horizon: no integration beyond this stamp (ns); None = no limit
    """

    def __init__(self, topic: str, reference: Signal, horizon: Optional[int] = None,
                 history: int = HISTORY):
        self.topic = topic
        self._ref_stamps: List[int] = [int(s) for s in reference.stamps]
        self._ref_values: List[float] = [float(v) for v in reference.values]
        self.horizon = horizon
        self.first: Optional[int] = None
        self.last: Optional[int] = None
        self.value = math.nan
        self.count = 0
        self.reordered = 0
        self.error: Optional[str] = None
        self._history = _Ring(history)
        self._mark: Optional[int] = None
        self._since: Optional[_Sum] = None

    def _piece(self, a: int, b: int, value: float) -> float:
        """Exact integral over [a, b) of (r - value)^2, r held between its samples (V^2 s)."""
        if self.horizon is not None:
            b = min(b, self.horizon)
        a = max(a, self._ref_stamps[0])
        if b <= a:
            return 0.0
        stamps, values = self._ref_stamps, self._ref_values
        row = bisect.bisect_right(stamps, a) - 1
        total = 0.0
        while a < b:
            upper = stamps[row + 1] if row + 1 < len(stamps) else b
            upper = min(upper, b)
            error = values[row] - value
            total += error * error * ((upper - a) / NS_PER_S)
            a = upper
            row += 1
        return total

    def add(self, stamp: int, value: float) -> None:
        """Append a sample; stamps must not decrease (a smaller one is taken as the last)."""
        if self.error is not None:
            return
        value = float(value)
        if not math.isfinite(value):
            self.error = (f'{self.topic}: value {value!r} at sample {self.count} is not '
                          'finite')
            return
        stamp = int(stamp)
        if self.last is None:
            self.first = self.last = stamp
        elif stamp < self.last:
            self.reordered += 1
            stamp = self.last
        elif self._since is not None:
            self._since.add(self._piece(self.last, stamp, self.value))
        elif self._mark is not None and stamp >= self._mark:
            self._since = _Sum()
            self._since.add(self._piece(self._mark, stamp, self.value))
        self.last = stamp
        self.value = value
        self.count += 1
        self._history.append(stamp, value)

    def integral(self, a: int, b: int) -> float:
        """``integral_a^b (r - m)^2 dt`` from the kept breakpoints, ``first <= a <= b``."""
        if self.first is None or a < self.first:
            msg = f'{self.topic}: undefined at {a} ns, before its first sample'
            raise ValidationError(msg) from None
        if a >= self.last:
            return self._piece(a, b, self.value)
        stamps, values = self._history.ordered()
        row = bisect.bisect_right(stamps, a) - 1
        if row < 0:
            msg = (f'{self.topic}: {a} ns is before the oldest of the last {len(stamps)} '
                   f'samples kept ({stamps[0]} ns)')
            raise ValidationError(msg) from None
        total = _Sum()
        while a < b:
            upper = min(b, stamps[row + 1]) if row + 1 < len(stamps) else b
            total.add(self._piece(a, upper, values[row]))
            a = max(a, upper)
            row += 1
        return total.value

    def value_at(self, t: int) -> float:
        """Return the held value ``m(t)``."""
        if self.last is not None and t >= self.last:
            return self.value
        stamps, values = self._history.ordered()
        row = bisect.bisect_right(stamps, t) - 1
        if row < 0:
            msg = f'{self.topic}: {t} ns is before the oldest of the samples kept'
            raise ValidationError(msg) from None
        return values[row]

    def mark(self, t: int) -> None:
        """Accumulate from ``t`` on (``t`` at or after the first sample)."""
        self._mark, self._since = t, None
        if self.last is not None and self.last > t:
            try:
                self._since = _Sum()
                self._since.add(self.integral(t, self.last))
            except ValidationError:
                self._since = None  # window_integral says so at the end

    def window_integral(self, start: int, end: int) -> float:
        """``integral_start^end (r - m)^2 dt`` for the marked ``start`` (V^2 s)."""
        try:
            return self.integral(start, end)
        except ValidationError:
            if self._mark != start or self._since is None:
                raise
        if end >= self.last:
            return self._since.value + self._piece(self.last, end, self.value)
        return self._since.value - self.integral(end, self.last)


class Scores(NamedTuple):
    """What :meth:`StreamingScorer.finish` found: the window and eq. 52 per group."""

    window: Optional[Window]
    measures: Dict[str, ErrorMeasure]
    """Group name ('u', 'y') -> eq. 52 over the window, for every group fully recorded."""
    final_values: Dict[str, Tuple[Tuple[float, float], ...]]
    """Group -> per channel (reference, recorded) held values at the window's end."""
    problems: List[str]
    """Why a group or the window could not be scored (one line each)."""


class StreamingScorer:
    """
    Eq. 52 for groups of paired channels (inputs 'u', outputs 'y') against a reference.

    Feed each channel with :meth:`add` once :meth:`start` gave the run's time origin ``t0``
    (samples before it wait in a bounded queue).  :meth:`finish` returns what
    :func:`transelevator_ros.core.metrics.rmse` would on the whole recording with the window
    ``overlap_window(reference series, held=constant references + recorded, start=t0,
    end=end)``.
    """

    PENDING = 10_000
    """Samples kept per channel before ``t0`` is known (only the sim's pause produces any)."""

    def __init__(self, references: Dict[str, Sequence[Signal]], topics: Dict[str, Sequence[str]]):
        self.references = {key: list(signals) for key, signals in references.items()}
        self.topics = {key: list(names) for key, names in topics.items()}
        self.t0: Optional[int] = None
        self.channels: Dict[str, List[HeldChannel]] = {}
        self._pending: Dict[Tuple[str, int], deque] = {
            (key, k): deque(maxlen=self.PENDING)
            for key in self.topics for k in range(len(self.topics[key]))}
        self.start_candidate: Optional[int] = None
        self.series_end: Optional[int] = None

    def start(self, t0: int, duration_ns: int = 0) -> None:
        """Set the time origin (the reference moves onto the run) and feed what waited."""
        self.t0 = int(t0)
        shifted = {key: [Signal(s.topic, s.stamps + np.int64(self.t0), s.values)
                         for s in signals] for key, signals in self.references.items()}
        self.references = shifted
        everything = [s for signals in shifted.values() for s in signals]
        series = [s for s in everything if s.stamps.shape[0] > 1]
        self.series_end = min(int(s.stamps[-1]) for s in series) if series else None
        horizon = self.series_end
        if duration_ns > 0:
            end = self.t0 + int(duration_ns)
            horizon = end if horizon is None else min(horizon, end)
        self.channels = {key: [HeldChannel(topic, ref, horizon)
                               for topic, ref in zip(self.topics[key], shifted[key])]
                         for key in self.topics}
        self.start_candidate = max([self.t0] + [int(s.stamps[0]) for s in everything])
        for (key, k), queue in self._pending.items():
            while queue:
                self.add(key, k, *queue.popleft())

    def add(self, key: str, k: int, stamp: int, value: float) -> None:
        """Feed channel ``k`` of group ``key`` with a sample."""
        if self.t0 is None:
            self._pending[(key, k)].append((int(stamp), float(value)))
            return
        channel = self.channels[key][k]
        new = channel.first is None
        channel.add(stamp, value)
        if new and channel.first is not None and channel.first > self.start_candidate:
            self.start_candidate = channel.first
            for group in self.channels.values():
                for other in group:
                    if other.first is not None:
                        other.mark(self.start_candidate)
        elif new and channel.first is not None:
            channel.mark(self.start_candidate)

    def recorded(self, key: str) -> List[Optional[HeldChannel]]:
        """Return the channels of a group, None where nothing was recorded."""
        return [c if c.first is not None else None for c in self.channels.get(key, [])]

    def window(self, end: int) -> Window:
        """Return the batch window for a recording ending at ``end`` (see the class)."""
        everything = [s for signals in self.references.values() for s in signals]
        series = [s for s in everything if s.stamps.shape[0] > 1]
        held = [s for s in everything if s.stamps.shape[0] == 1]
        for group in self.channels.values():
            held += [Signal(c.topic, np.array([c.first], dtype=np.int64), np.zeros(1))
                     for c in group if c.first is not None]
        return overlap_window(series, held=held, start=self.t0, end=end)

    def _measure(self, key: str, window: Window):
        group = self.channels[key]
        integrals = []
        for channel in group:
            if channel.error is not None:
                raise ValidationError(channel.error)
            integrals.append(channel.window_integral(window.start, window.end))
        duration = window.duration
        references = self.references[key]
        finals = []
        for channel, reference in zip(group, references):
            row = int(np.searchsorted(reference.stamps, window.end, side='right')) - 1
            finals.append((float(reference.values[row]), channel.value_at(window.end)))
        per_channel = tuple(math.sqrt(max(v, 0.0) / duration) for v in integrals)
        total = math.sqrt(max(math.fsum(integrals), 0.0) / duration)
        measure = ErrorMeasure(total, per_channel, tuple(r - m for r, m in finals), window,
                               tuple(c.topic for c in group))
        return measure, tuple(finals)

    def finish(self, end: int) -> Scores:
        """Eq. 52 per fully recorded group over the window ending at ``end`` (ns)."""
        problems: List[str] = []
        try:
            window = self.window(end)
        except ValidationError as exc:
            return Scores(None, {}, {}, [f'no common window: {exc}'])
        measures, finals = {}, {}
        for key in self.channels:
            if any(c is None for c in self.recorded(key)):
                continue
            try:
                measures[key], finals[key] = self._measure(key, window)
            except ValidationError as exc:
                problems.append(f'e_{key}: {exc}')
        return Scores(window, measures, finals, problems)
